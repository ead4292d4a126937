# Helpers shared by test binaries.
if(NOT REHAB_BUILD_TESTS)
  return()
endif()
# Counting operator new/delete (alloc_counter.hpp). OBJECT, so the
# replacement reaches every executable that links it.
add_library(rehab_test_alloc_counter OBJECT alloc_counter.cpp)
add_library(rehab::test_alloc_counter ALIAS rehab_test_alloc_counter)
target_include_directories(rehab_test_alloc_counter PUBLIC ${PROJECT_SOURCE_DIR})
rehab_target_defaults(rehab_test_alloc_counter)
