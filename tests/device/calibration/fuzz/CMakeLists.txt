# libFuzzer target of the calibration CSV readers (cmake/RehabFuzz.cmake);
# its corpus is replayed by test_calibration_corpus in every build.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()
set(_cal ${PROJECT_SOURCE_DIR}/device/calibration)
rehab_fuzz_objects(fuzz_objects_calibration_csv
  SOURCES ${_cal}/csv.cpp ${_cal}/recording.cpp ${_cal}/markers.cpp ${PROJECT_SOURCE_DIR}/device/kinematics/spindle.cpp
  LIBS tl::expected Eigen3::Eigen)
rehab_fuzz_target(fuzz_calibration_csv SOURCE fuzz_calibration_csv.cpp CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus
  OBJECTS fuzz_objects_calibration_csv fuzz_objects_doc LIBS tl::expected Eigen3::Eigen)
