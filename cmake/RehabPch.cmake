# Precompiled third-party headers of the GoogleTest programs (REHAB_PCH, ON by
# default; OFF builds every source from its own #includes, which is how to
# check that none is missing).
#
# GoogleTest/GoogleMock are parsed once per build instead of once per test
# source, and so are Eigen (1.3 s a source) and nlohmann/json (1.7 s) for the
# tests that use them. A PCH is only valid with the flags it was built with
# (GCC silently parses the plain headers otherwise): a dummy executable with a
# test's exact flags (-O0, -fPIE, the sanitizers) builds it, and every test
# target reuses it (REUSE_FROM). One PCH per set of headers, chosen from what
# the test links, directly or through PUBLIC/INTERFACE dependencies: gtest
# alone (rehab_test_pch), + json if nlohmann_json, + eigen if Eigen3. CMake
# compiles PCH users with -Winvalid-pch: a PCH GCC cannot use is a warning,
# not a silent slowdown. rehab_test registers its target; the PCHs are attached at
# the end of the top-level CMakeLists.txt, when every target's links are known.
#
# Tests only: the libraries and executables are compiled with optimisation,
# where GCC 12 with a PCH reported -Warray-bounds in libstdc++ (inlined into
# device/calibration/calibrate.cpp) that the plain build does not; at -O0
# those middle-end warnings do not run. (An Eigen PCH did save 1.1-2.5 s of
# the 3-4 s of each device/control source.)
include_guard(GLOBAL)

option(REHAB_PCH "Precompile the tests' heavy third-party headers (GoogleTest, nlohmann json, Eigen)" ON)

# rehab_pch_register(<test target>): called by rehab_test.
function(rehab_pch_register target)
  if(REHAB_PCH)
    set_property(GLOBAL APPEND PROPERTY REHAB_PCH_TARGETS ${target})
  endif()
endfunction()

# The targets whose usage requirements reach <target>: its own links and,
# recursively, their INTERFACE_LINK_LIBRARIES ($<LINK_ONLY:> links carry no
# headers and are skipped).
function(_rehab_pch_closure target out)
  set(seen)
  get_target_property(queue ${target} LINK_LIBRARIES)
  if(NOT queue)
    set(queue)
  endif()
  while(queue)
    list(POP_FRONT queue lib)
    if(lib MATCHES "^\\$<LINK_ONLY:" OR NOT TARGET "${lib}")
      continue()
    endif()
    get_target_property(aliased ${lib} ALIASED_TARGET)
    if(aliased)
      set(lib ${aliased})
    endif()
    if(lib IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${lib})
    get_target_property(next ${lib} INTERFACE_LINK_LIBRARIES)
    if(next)
      list(APPEND queue ${next})
    endif()
  endwhile()
  set(${out} ${seen} PARENT_SCOPE)
endfunction()

# The dummy test executable that builds the PCH of gtest + <sets> (json, eigen).
function(_rehab_pch_provider sets out)
  set(name rehab_test_pch)
  foreach(s IN LISTS sets)
    string(APPEND name _${s})
  endforeach()
  set(${out} ${name} PARENT_SCOPE)
  if(TARGET ${name})
    return()
  endif()
  add_executable(${name} ${PROJECT_SOURCE_DIR}/cmake/pch.cpp)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests/pch)
  rehab_target_defaults(${name})  # -Wpedantic changes predefined macros: the PCH must see it too
  target_compile_options(${name} PRIVATE -O0)
  target_link_libraries(${name} PRIVATE GTest::gtest GTest::gmock)
  set(headers <gtest/gtest.h> <gmock/gmock.h>)
  if("json" IN_LIST sets)
    target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json)
    list(APPEND headers <nlohmann/json.hpp>)
  endif()
  if("eigen" IN_LIST sets)
    target_link_libraries(${name} PRIVATE Eigen3::Eigen)
    list(APPEND headers <Eigen/Dense>)
  endif()
  target_precompile_headers(${name} PRIVATE ${headers})
endfunction()

function(_rehab_pch_apply)
  get_property(targets GLOBAL PROPERTY REHAB_PCH_TARGETS)
  foreach(t IN LISTS targets)
    _rehab_pch_closure(${t} deps)
    set(sets)
    if("nlohmann_json::nlohmann_json" IN_LIST deps)
      list(APPEND sets json)
    endif()
    if("Eigen3::Eigen" IN_LIST deps)
      list(APPEND sets eigen)
    endif()
    _rehab_pch_provider("${sets}" provider)
    target_precompile_headers(${t} REUSE_FROM ${provider})
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL _rehab_pch_apply)
