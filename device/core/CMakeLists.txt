# rehab::core: units, typed results, lock-free queue, clocks, civil dates (header-only).
rehab_library(core PUBLIC tl::expected Threads::Threads)
