# libFuzzer target of the plan reader (cmake/RehabFuzz.cmake); its corpus is
# replayed by test_plan_corpus in every build.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()
rehab_fuzz_target(fuzz_plan_reader SOURCE fuzz_plan_reader.cpp CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus
  OBJECTS fuzz_objects_plan fuzz_objects_doc
  LIBS tl::expected nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
