# rehab::clinic_dds: the clinic's DDS link (prescriptions out; acks, device
# info and state, session summaries and recording progress in; heartbeat)
# and the IDL conversions.
rehab_library(clinic_dds
  SOURCES idl_convert.cpp dds_link.cpp
  PUBLIC rehab::clinic_service rehab::dds rehab::idl
  PRIVATE rehab::document_limits rehab::log rehab::silence_ladder)
