# rehab::dds: RAII wrappers over Fast DDS participants, writers and readers;
# topic names; QoS from deploy/dds/rehab_profiles.xml.
# OpenSSL (libcrypto): why a secure participant was refused (the CRL in the
# identity CA file lapsed or revokes its certificate).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
rehab_library(dds
  SOURCES dds.cpp fastdds_log.cpp
  PUBLIC rehab::core rehab::idl fastrtps fastcdr
  PRIVATE OpenSSL::Crypto)
target_compile_definitions(rehab_dds PRIVATE
  REHAB_SOURCE_PROFILES="${PROJECT_SOURCE_DIR}/deploy/dds/rehab_profiles.xml")
