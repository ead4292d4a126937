# rehab-recorder: DDS subscriber that feeds rehab::recording::Recorder (clinic/recorder).
rehab_executable(rehab-recorder SOURCES main.cpp LIBS rehab::recorder_convert rehab::recording_pg rehab::dds rehab::version rehab::device_watchdog rehab::cli CLI11::CLI11)
