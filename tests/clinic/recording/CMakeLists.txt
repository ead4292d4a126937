rehab_test(test_recording
  SOURCES test_sqlite_store.cpp store_conformance.cpp test_recorder_core.cpp test_recorder.cpp test_summaries.cpp
          test_handover.cpp
  LIBS rehab::recording SQLite::SQLite3
  LABELS unit TIMEOUT 180)
rehab_test(test_sample_block SOURCES test_sample_block.cpp LIBS rehab::recording rehab::sim PkgConfig::ZSTD LABELS unit TIMEOUT 120)
