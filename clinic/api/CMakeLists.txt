# rehab::clinic_api: the HTTP-agnostic JSON API (ApiRouter's route table)
# over ClinicCore; served by clinic/web's HTTP server and called in-process
# by rehab-console --db.
rehab_library(clinic_api
  SOURCES router.cpp route_helpers.cpp routes_session.cpp routes_directory.cpp routes_devices.cpp routes_prescriptions.cpp
          routes_sessions.cpp routes_calibration.cpp routes_attention.cpp
  PUBLIC rehab::clinic_service
  PRIVATE rehab::idl rehab::http_boundary rehab::document_limits rehab::review)
