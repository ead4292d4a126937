# libFuzzer targets (-DREHAB_FUZZ=ON with clang; deploy/run-tests --sanitize
# builds them in build-fuzz/ and runs each for a while, docs/fuzzing.md).
#
# The project code under test is compiled with coverage instrumentation and
# ASan + UBSan into OBJECT libraries, once, and linked into every target that
# needs it; libraries from Debian (toml++, SQLite, libsodium, OpenSSL) and
# the generated DDS types are linked as they are. Each target is registered
# with CTest (label fuzz, 5 s) and added to the target `fuzz_all`, and its
# seed corpus directory is written to <build>/fuzz/<target>.corpus for the
# CI script. Seeds are in the source tree (read-only to the fuzzer); new
# inputs go to <build>/fuzz/corpus_<target>.
# Included once, by tests/CMakeLists.txt, before the test directories: the
# packages found here are then visible to every fuzz directory.
include_guard(GLOBAL)

set(REHAB_FUZZ_ENABLED OFF)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "REHAB_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang): "
                  "fuzz targets skipped")
  return()
endif()
set(REHAB_FUZZ_ENABLED ON)

# -gline-tables-only: sanitizer reports need line tables, nothing more.
# -fno-sanitize-recover: undefined behaviour is a crash (saved, failing the
# run), as in the ASan+UBSan build, not a line in the log.
set(REHAB_FUZZ_FLAGS ${REHAB_WARNING_FLAGS} -O1 -gline-tables-only -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)

if(NOT TARGET fuzz_all)
  add_custom_target(fuzz_all)
endif()

# rehab_fuzz_objects(<name> SOURCES <project sources...> [LIBS <targets for headers/links>...])
function(rehab_fuzz_objects name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  if(TARGET ${name})
    return()
  endif()
  add_library(${name} OBJECT ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${REHAB_FUZZ_FLAGS} -fsanitize=fuzzer-no-link,address,undefined)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
endfunction()

# rehab_fuzz_target(<name> SOURCE <fuzz_x.cpp> CORPUS <seed dir>
#                   [OBJECTS <object libraries>...] [LIBS <libraries>...])
function(rehab_fuzz_target name)
  cmake_parse_arguments(ARG "" "SOURCE;CORPUS" "OBJECTS;LIBS" ${ARGN})
  set(objects)
  foreach(o IN LISTS ARG_OBJECTS)
    list(APPEND objects $<TARGET_OBJECTS:${o}>)
  endforeach()
  add_executable(${name} ${ARG_SOURCE} ${objects})
  target_compile_options(${name} PRIVATE ${REHAB_FUZZ_FLAGS} -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  set(work ${PROJECT_BINARY_DIR}/fuzz/corpus_${name})
  file(MAKE_DIRECTORY ${work})
  file(WRITE ${PROJECT_BINARY_DIR}/fuzz/${name}.corpus "${ARG_CORPUS}\n")
  add_test(NAME ${name} COMMAND ${name} -max_total_time=5 -timeout=10 -rss_limit_mb=1024
           -artifact_prefix=${PROJECT_BINARY_DIR}/fuzz/ ${work} ${ARG_CORPUS})
  set_tests_properties(${name} PROPERTIES LABELS fuzz TIMEOUT 60)
  add_dependencies(fuzz_all ${name})
endfunction()

# Project code shared by several targets.
rehab_fuzz_objects(fuzz_objects_doc
  SOURCES ${PROJECT_SOURCE_DIR}/device/core/document_limits.cpp
  LIBS tl::expected)
set(_rx ${PROJECT_SOURCE_DIR}/clinic/prescription)
rehab_fuzz_objects(fuzz_objects_plan
  SOURCES ${_rx}/errors.cpp ${_rx}/domain.cpp ${_rx}/timefmt.cpp ${_rx}/capabilities.cpp ${_rx}/plan.cpp
          ${_rx}/plan_check.cpp ${_rx}/plan_convert.cpp ${_rx}/plan_schema.cpp ${_rx}/json_codec.cpp
          ${PROJECT_SOURCE_DIR}/idl/contract/catalogue.cpp
  LIBS tl::expected nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
