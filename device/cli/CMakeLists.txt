# rehab::cli: the command-line style every rehab-* program shares (options.hpp):
# the shared option names with their deprecated spellings, the exit codes,
# --log-level.
rehab_library(cli SOURCES options.cpp PUBLIC CLI11::CLI11 rehab::log PRIVATE rehab::contract)
