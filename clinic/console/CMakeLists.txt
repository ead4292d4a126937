# rehab::console_plan_file: reading and checking the plan files rehab-console
# (services/console) sends.
rehab_library(console_plan_file SOURCES plan_file.cpp PUBLIC rehab::prescription rehab::document_limits)
