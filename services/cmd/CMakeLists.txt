# rehab-cmd: operator tool that sends one ExerciseCommand (or waits for state).
rehab_executable(rehab-cmd SOURCES main.cpp LIBS rehab::dds rehab::version rehab::cli CLI11::CLI11)
