# rehab::core: units, typed results, lock-free queue, clocks, civil dates (header-only).
rehab_library(core PUBLIC tl::expected Threads::Threads)
# rehab::document_limits: the limits on every parsed document (plans, request
# bodies, configurations, calibration CSVs) and the pre-scans that enforce them.
rehab_library(document_limits SOURCES document_limits.cpp PUBLIC rehab::core)
# rehab::log: the programs' one logging facility (log.hpp): severities journald
# shows (sd-daemon <N> prefixes under systemd), timestamps off the journal.
rehab_library(log SOURCES log.cpp PUBLIC Threads::Threads)
# rehab::version: the version line of every executable (version.hpp); the git
# commit comes from a generated source in the build tree (cmake/RehabVersion.cmake).
include(RehabVersion)
# rehab::civil_zone: IANA time zones (local days, offsets) over the system
# tzdata through Howard Hinnant's date/tz; kept out of rehab::core so the
# device's real-time code never links it.
rehab_library(civil_zone SOURCES civil_zone.cpp PUBLIC rehab::core PRIVATE date::date-tz)
