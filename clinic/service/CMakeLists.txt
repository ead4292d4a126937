# rehab::clinic_service: the prescription manager's logic (ClinicCore and its
# parts: authentication, directory, prescriptions, deliveries, fleet, sessions,
# calibrations)
# over a ClinicStore; sessions reads the site database through rehab::review.
# Used by rehab-clinic and in-process by rehab-console --db.
rehab_library(clinic_service
  SOURCES passwords.cpp throttle.cpp checks.cpp context.cpp authentication.cpp directory.cpp deliveries.cpp
          prescriptions.cpp fleet.cpp sessions.cpp calibrations.cpp core.cpp attention.cpp
  PUBLIC rehab::prescription rehab::recording rehab::log
  PRIVATE rehab::review PkgConfig::SODIUM)
