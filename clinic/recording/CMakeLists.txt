# rehab::recording: session storage (SessionStore, SQLite), recorder core and
# threaded recorder, per-block / per-session metrics of stored sessions.
rehab_library(recording
  SOURCES store.cpp sqlite_store.cpp sqlite_write.cpp sqlite_read.cpp block_writer.cpp sample_block.cpp
          sample_stream.cpp shard.cpp recorder_core.cpp recorder.cpp summaries.cpp
  PUBLIC rehab::core rehab::contract rehab::metrics
  PRIVATE rehab::sqlite SQLite::SQLite3 Threads::Threads PkgConfig::ZSTD)
# Blocks are decoded with plain IEEE operations: no fused multiply-add on
# any platform, so every build rebuilds the same bits (sample_block.cpp).
set_source_files_properties(sample_block.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
