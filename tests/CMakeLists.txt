# Tests mirror the source tree: tests/<dir>/ tests <dir>/.
# libFuzzer targets (fuzz/ folders beside the tests): cmake/RehabFuzz.cmake.
set(REHAB_FUZZ_ENABLED OFF)
if(REHAB_FUZZ)
  include(RehabFuzz)
endif()
add_subdirectory(support)
add_subdirectory(idl)
add_subdirectory(device)
add_subdirectory(services)
add_subdirectory(clinic)
add_subdirectory(bench)
add_subdirectory(deploy)
