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
if(REHAB_FASTDDS_TESTS_ENABLED)
  add_subdirectory(fastdds)
endif()

# CTest starts the longest tests first only when it knows their durations
# (Testing/Temporary/CTestCostData.txt, written by every ctest run). A new
# build dir (CI's clean clone) has none: the long tests, declared last and
# serialised by RESOURCE_LOCK heavy, then ran at the end one at a time, with
# the second core idle (CI: 448 s of CTest at -j2, 333 s with these times).
# ctest_costs.txt seeds it with measured seconds (tests of 2 s or more, "name
# runs seconds"); ctest refines them from then on. Unlisted tests start after.
set(_rehab_cost_data ${PROJECT_BINARY_DIR}/Testing/Temporary/CTestCostData.txt)
if(NOT EXISTS ${_rehab_cost_data})
  file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/Testing/Temporary)
  file(COPY_FILE ${CMAKE_CURRENT_SOURCE_DIR}/ctest_costs.txt ${_rehab_cost_data})
endif()
