# Compiler flags for project code. Generated DDS code is built without them
# (it is not ours and is not warning-clean under -Wconversion).

set(REHAB_WARNING_FLAGS -Wall -Wextra -Wconversion -Wshadow -Wpedantic -Wnon-virtual-dtor)
if(REHAB_WERROR)
  list(APPEND REHAB_WARNING_FLAGS -Werror)
endif()

if(REHAB_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# GCC builds link with GNU gold: about half ld.bfd's CPU time per executable
# (0.24 s less a link in the normal build, 0.28 s under ASan), with bfd's
# semantics where they matter here: archives searched in command-line order
# (a missing target_link_libraries still fails the link) and DT_RUNPATH.
# -DREHAB_LINKER= (empty) keeps the compiler's default linker.
set(REHAB_LINKER gold CACHE STRING "Linker of GCC builds (-fuse-ld=<this>); empty: the default")
if(REHAB_LINKER AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_link_options(-fuse-ld=${REHAB_LINKER})
endif()

# The prefix that runs a DDS test in a network namespace of its own.
set(REHAB_NETNS_FRESH ${PROJECT_SOURCE_DIR}/deploy/netns-exec --fresh)

# rehab_hot_path(<target>): numeric code (Eigen) that the tests run for many
# simulated seconds. The sanitizer build is otherwise -O0, where Eigen runs
# some 20x slower and the control-mode tests alone took 160 s; -O1 keeps
# ASan/UBSan exact (no checks are removed) and costs little compile time.
function(rehab_hot_path target)
  if(REHAB_SANITIZE)
    target_compile_options(${target} PRIVATE -O1)
  endif()
endfunction()

# rehab_target_defaults(<target>): warnings and the project include root.
function(rehab_target_defaults target)
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    target_include_directories(${target} INTERFACE ${PROJECT_SOURCE_DIR})
  else()
    target_compile_options(${target} PRIVATE ${REHAB_WARNING_FLAGS})
    target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR})
  endif()
endfunction()

# Unity builds of the libraries: the sources of one library compiled a batch at a
# time, so the headers and the inline code they share (nlohmann::json, Eigen,
# Fast DDS) are parsed and generated once a batch instead of once a file.
# Off by default: a developer's build compiles each file alone, which shows a
# file that misses an #include; deploy/run-tests turns it on.
option(REHAB_UNITY_BUILD "Compile each library's sources in unity batches" OFF)
set(REHAB_UNITY_BATCH 8 CACHE STRING "Sources per unity batch (REHAB_UNITY_BUILD)")
# Sources compiled alone even then: each defines, in an anonymous namespace,
# a name that another file of its library defines too (a constant, a helper,
# a struct of another layout), which one batch would see twice. A clash
# fails the unity build (redefinition, ambiguous call): add the file here.
set(REHAB_UNITY_SKIP
  device/calibration/calibrate.cpp device/calibration/markers.cpp device/calibration/ulrr_fit.cpp
  device/kin_cli/trajectory_cmd.cpp device/kin_cli/ulrr_cmd.cpp
  device/kinematics/trajectory.cpp
  clinic/service/calibrations.cpp
  clinic/review/export.cpp clinic/review/report.cpp)

# rehab_library(<name> SOURCES ... [PUBLIC ...] [PRIVATE ...])
# Adds library rehab_<name> with alias rehab::<name>.
function(rehab_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  if(ARG_SOURCES)
    add_library(rehab_${name} STATIC ${ARG_SOURCES})
    target_link_libraries(rehab_${name} PUBLIC ${ARG_PUBLIC} PRIVATE ${ARG_PRIVATE})
    if(REHAB_UNITY_BUILD)
      set_target_properties(rehab_${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${REHAB_UNITY_BATCH})
      foreach(_src IN LISTS ARG_SOURCES)
        get_filename_component(_abs ${_src} ABSOLUTE BASE_DIR ${CMAKE_CURRENT_SOURCE_DIR})
        file(RELATIVE_PATH _rel ${PROJECT_SOURCE_DIR} ${_abs})
        if(_rel IN_LIST REHAB_UNITY_SKIP)
          set_source_files_properties(${_src} PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
        endif()
      endforeach()
    endif()
  else()
    add_library(rehab_${name} INTERFACE)
    target_link_libraries(rehab_${name} INTERFACE ${ARG_PUBLIC})
  endif()
  add_library(rehab::${name} ALIAS rehab_${name})
  rehab_target_defaults(rehab_${name})
endfunction()

# The Debian package (CPack component, cmake/RehabPackaging.cmake) of each
# shipped executable: what one kind of host runs.
set(REHAB_PACKAGE_OF_rehab-device device)
set(REHAB_PACKAGE_OF_rehab-display device)
set(REHAB_PACKAGE_OF_rehab-clinic clinic)
set(REHAB_PACKAGE_OF_rehab-recorder clinic)
set(REHAB_PACKAGE_OF_rehab-calibrate clinic)
set(REHAB_PACKAGE_OF_rehab-bridge clinic)
set(REHAB_PACKAGE_OF_rehab-console tools)
set(REHAB_PACKAGE_OF_rehab-review tools)
set(REHAB_PACKAGE_OF_rehab-cmd tools)
set(REHAB_PACKAGE_OF_rehab-kin tools)

# rehab_executable(<name> SOURCES ... [LIBS ...]): an executable in build/bin,
# installed to <prefix>/bin with its man page (except the test programs under
# tests/), in the package REHAB_PACKAGE_OF_<name> names.
function(rehab_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  rehab_target_defaults(${name})
  file(RELATIVE_PATH _rel ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  if(NOT _rel MATCHES "^tests(/|$)")
    if(NOT DEFINED REHAB_PACKAGE_OF_${name})
      message(FATAL_ERROR "${name} is shipped but in no package: add REHAB_PACKAGE_OF_${name} (cmake/RehabOptions.cmake)")
    endif()
    install(TARGETS ${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT ${REHAB_PACKAGE_OF_${name}})
    rehab_man_page(${name} ${REHAB_PACKAGE_OF_${name}})
    # Every shipped executable answers --version (tests/device/core/check_version.cmake).
    set_property(GLOBAL APPEND PROPERTY REHAB_SHIPPED_EXECUTABLES ${name})
  endif()
endfunction()

# rehab_data_file(<file>): read-only data the executables look up in
# <prefix>/share/rehablink, relative to themselves (device/core/data_dir.hpp):
# installed there, and copied to build/share/rehablink (at configure time, again
# whenever it changes) so that the build tree has the same layout.
function(rehab_data_file file)
  get_filename_component(_name ${file} NAME)
  configure_file(${file} ${PROJECT_BINARY_DIR}/share/rehablink/${_name} COPYONLY)
  install(FILES ${file} DESTINATION ${CMAKE_INSTALL_DATADIR}/rehablink COMPONENT common)
endfunction()

# The GoogleTest headers, precompiled once and reused by every test target:
# parsing gtest.h and gmock.h cost 3-4 s in each of ~60 test sources. The
# PCH is built by a dummy executable so that its flags are a test's flags
# (-fPIE, -O0, the sanitizers); GCC falls back to the plain headers if a
# target's flags ever make the PCH unusable. -DREHAB_PCH=OFF builds every test
# source from its own #includes (which shows one that misses a header).
option(REHAB_PCH "Precompile the GoogleTest headers of the tests" ON)
function(rehab_test_pch)
  if(TARGET rehab_test_pch)
    return()
  endif()
  add_executable(rehab_test_pch ${PROJECT_SOURCE_DIR}/cmake/test_pch.cpp)
  target_link_libraries(rehab_test_pch PRIVATE GTest::gtest GTest::gmock)
  rehab_target_defaults(rehab_test_pch)  # -Wpedantic changes predefined macros: the PCH must see it too
  target_compile_options(rehab_test_pch PRIVATE -O0)
  target_precompile_headers(rehab_test_pch PRIVATE <gtest/gtest.h> <gmock/gmock.h>)
  set_target_properties(rehab_test_pch PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests/pch)
endfunction()

# rehab_test(<name> SOURCES ... LIBS ... [LABELS ...] [TIMEOUT s])
# A GoogleTest executable registered with CTest as one test per binary
# (fast to discover; gtest filters still work when run by hand).
function(rehab_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT REHAB_BUILD_TESTS)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  rehab_target_defaults(${name})
  # Test sources are compiled without optimisation: the code under test is in
  # the libraries, built as shipped; gtest/gmock code at -O2 cost about a
  # third more compile time for nothing (test_plan.cpp: 20 s against 13.5 s).
  target_compile_options(${name} PRIVATE -O0)
  if(REHAB_PCH)
    rehab_test_pch()
    target_precompile_headers(${name} REUSE_FROM rehab_test_pch)
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if("dds" IN_LIST ARG_LABELS)
    # Each DDS test gets a network namespace of its own: tests cannot see
    # each other's participants and run in parallel.
    add_test(NAME ${name} COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:${name}> --gtest_brief=1)
  else()
    add_test(NAME ${name} COMMAND ${name} --gtest_brief=1)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  # ASan+UBSan runs the same tests 3-10x slower: give them room, not a pass.
  if(REHAB_SANITIZE)
    math(EXPR ARG_TIMEOUT "${ARG_TIMEOUT} * 5")
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "REHAB_SOURCE_DIR=${PROJECT_SOURCE_DIR};REHAB_BINARY_DIR=${PROJECT_BINARY_DIR}")
  # The sanitizer build compiles only what `ctest -L unit` runs.
  if("unit" IN_LIST ARG_LABELS)
    if(NOT TARGET rehab_unit_tests)
      add_custom_target(rehab_unit_tests)
    endif()
    add_dependencies(rehab_unit_tests ${name})
  endif()
endfunction()

# rehab_benchmark(<name> SOURCES ... LIBS ...)
function(rehab_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  if(NOT REHAB_BUILD_BENCHMARKS)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} benchmark::benchmark)
  rehab_target_defaults(${name})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endfunction()
