# rehab::core: units, typed results, lock-free queue, clocks, civil dates (header-only).
rehab_library(core PUBLIC tl::expected Threads::Threads)
# rehab::document_limits: the limits on every parsed document (plans, request
# bodies, configurations, calibration CSVs) and the pre-scans that enforce them.
rehab_library(document_limits SOURCES document_limits.cpp PUBLIC rehab::core)
# rehab::version: the version line of every executable (version.hpp); the git
# commit comes from a generated source in the build tree (cmake/RehabVersion.cmake).
include(RehabVersion)
