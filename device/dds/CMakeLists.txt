# rehab::dds: RAII wrappers over Fast DDS participants, writers and readers;
# topic names; QoS from deploy/dds/rehab_profiles.xml.
# OpenSSL (libcrypto): why a secure participant was refused (the CRL in the
# identity CA file lapsed or revokes its certificate).
rehab_library(dds
  SOURCES dds.cpp fastdds_log.cpp
  PUBLIC rehab::core rehab::idl fastrtps fastcdr
  PRIVATE OpenSSL::Crypto rehab::log)
# The matched-but-silent recovery ladder (no DDS: unit-tested alone).
rehab_library(silence_ladder
  SOURCES silence_ladder.cpp
  PUBLIC rehab::core)
# The profiles are data installed beside the executables (share/rehablink,
# found from the executable: device/core/data_dir.hpp); the build tree gets
# the same layout, so build/bin, build/tests and build/bench find them too.
rehab_data_file(${PROJECT_SOURCE_DIR}/deploy/dds/rehab_profiles.xml)
