add_subdirectory(contract)
rehab_test(test_idl_roundtrip SOURCES test_roundtrip.cpp LIBS rehab::idl)
rehab_test(test_idl_names SOURCES test_names.cpp LIBS rehab::idl rehab::hardware)
rehab_test(test_idl_contract SOURCES test_contract.cpp LIBS rehab::idl_text rehab::contract)

# The types are plain OMG IDL: Cyclone DDS's idlc compiles every file too
# (-x final: the extensibility Fast DDS 2.9 uses for these structs).
find_program(CYCLONE_IDLC idlc)
if(CYCLONE_IDLC)
  foreach(idl common exercise device prescription session calibration state_batch recording device_status calibration_progress)
    add_test(NAME idl_cyclone_idlc_${idl}
      COMMAND ${CMAKE_COMMAND} -E chdir ${CMAKE_CURRENT_BINARY_DIR}
              ${CYCLONE_IDLC} -x final -I ${PROJECT_SOURCE_DIR}/idl ${PROJECT_SOURCE_DIR}/idl/${idl}.idl)
    set_tests_properties(idl_cyclone_idlc_${idl} PROPERTIES LABELS "unit;interop")
  endforeach()
else()
  message(WARNING "idlc (cyclonedds-tools) not found: the Cyclone IDL check is not run")
endif()

# RTPS interop with Cyclone DDS: its publisher and subscriber built from our IDL by idlc.
if(CycloneDDS_FOUND AND CYCLONE_IDLC)
  set(cyc_out ${CMAKE_CURRENT_BINARY_DIR}/cyclone)
  file(MAKE_DIRECTORY ${cyc_out})
  set(cyc_srcs)
  foreach(idl common exercise device)
    list(APPEND cyc_srcs ${cyc_out}/${idl}.c)
    add_custom_command(OUTPUT ${cyc_out}/${idl}.c ${cyc_out}/${idl}.h
      COMMAND ${CYCLONE_IDLC} -x final -I ${PROJECT_SOURCE_DIR}/idl -o ${cyc_out} ${PROJECT_SOURCE_DIR}/idl/${idl}.idl
      DEPENDS ${PROJECT_SOURCE_DIR}/idl/${idl}.idl VERBATIM)
  endforeach()
  add_executable(cyclone_publisher interop/cyclone_publisher.c ${cyc_srcs})
  target_include_directories(cyclone_publisher PRIVATE ${cyc_out})
  target_link_libraries(cyclone_publisher PRIVATE CycloneDDS::ddsc)
  set_target_properties(cyclone_publisher PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  add_executable(cyclone_subscriber interop/cyclone_subscriber.c ${cyc_srcs})
  target_include_directories(cyclone_subscriber PRIVATE ${cyc_out})
  target_link_libraries(cyclone_subscriber PRIVATE CycloneDDS::ddsc)
  set_target_properties(cyclone_subscriber PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  rehab_test(test_interop SOURCES interop/test_interop.cpp LIBS rehab::dds LABELS dds TIMEOUT 60)
  if(TARGET test_interop)
    target_compile_definitions(test_interop PRIVATE REHAB_CYCLONE_PUBLISHER="$<TARGET_FILE:cyclone_publisher>"
      REHAB_CYCLONE_SUBSCRIBER="$<TARGET_FILE:cyclone_subscriber>")
    add_dependencies(test_interop cyclone_publisher cyclone_subscriber)
  endif()
else()
  message(WARNING "Cyclone DDS not found: the RTPS interop test is not built")
endif()
