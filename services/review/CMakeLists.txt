# rehab-review: session review on the command line (clinic/review: queries,
# CSV/MCAP export, HTML reports).
rehab_executable(rehab-review SOURCES main.cpp LIBS rehab::review rehab::stores rehab::version rehab::cli CLI11::CLI11)
