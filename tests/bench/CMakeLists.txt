# Benchmarks (build/bench/). Performance is measured here, never asserted in tests.
rehab_benchmark(bench_kinematics SOURCES bench_kinematics.cpp LIBS rehab::kinematics)
rehab_benchmark(bench_ulrr SOURCES bench_ulrr.cpp LIBS rehab::kinematics)
rehab_benchmark(bench_recorder SOURCES bench_recorder.cpp LIBS rehab::recording SQLite::SQLite3)
# What a kill -9 of the recorder would lose (the newest committed sample's age), quiet or under load.
rehab_benchmark(bench_commit_age SOURCES bench_commit_age.cpp LIBS rehab::recording)
rehab_benchmark(bench_device SOURCES bench_device.cpp LIBS rehab::device_service)
rehab_benchmark(bench_calibration SOURCES bench_calibration.cpp LIBS rehab::calibration)
# rehab-review on a long session in each storage format (a simulated device's samples).
rehab_benchmark(bench_review SOURCES bench_review.cpp LIBS rehab::recording rehab::control rehab::sim SQLite::SQLite3)
if(TARGET bench_review AND TARGET rehab-review)
  add_dependencies(bench_review rehab-review)
endif()
# DDS ingestion into rehab-recorder (run inside deploy/netns-exec: tests/bench/run_bench_recorder_ingest.sh).
rehab_benchmark(bench_recorder_ingest SOURCES bench_recorder_ingest.cpp ingest_publisher.cpp ingest_baselines.cpp
  LIBS rehab::recording rehab::recording_pg PkgConfig::PQXX rehab::dds rehab::state_batcher rehab::control rehab::sim SQLite::SQLite3)
if(TARGET bench_recorder_ingest AND TARGET rehab-recorder)
  add_dependencies(bench_recorder_ingest rehab-recorder)
endif()
# No ctest smoke yet: `--devices 2 --seconds 3 --require-zero-loss` fails until the
# device_state loss in clinic/recording/README.md ("DDS ingestion benchmark") is fixed.
# Load benchmark: N simulated home devices (one participant and identity each)
# against the clinic stack (run inside deploy/netns-exec: tests/bench/run_bench_load.sh).
rehab_benchmark(bench_fleet SOURCES bench_fleet.cpp LIBS rehab::dds rehab::silence_ladder rehab::state_batcher CLI11::CLI11)
# State-sample latency, device path vs raw Fast DDS, per transport and library
# (run inside deploy/netns-exec: tests/bench/run_bench_dds_latency.sh).
rehab_benchmark(bench_dds_latency SOURCES bench_dds_latency.cpp LIBS rehab::device_service rehab::dds)
