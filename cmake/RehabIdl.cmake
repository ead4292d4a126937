# rehab_idl_library(<target> IDL_FILES a.idl b.idl ...)
# Runs fastddsgen at build time (generated code is never committed) and
# builds the generated types and their PubSubTypes into one library.

find_program(FASTDDSGEN fastddsgen REQUIRED)

function(rehab_idl_library target)
  cmake_parse_arguments(ARG "" "" "IDL_FILES" ${ARGN})
  set(out_dir ${CMAKE_CURRENT_BINARY_DIR}/generated)
  file(MAKE_DIRECTORY ${out_dir}/rehab/msg)
  set(idl_paths)
  set(generated)
  foreach(idl ${ARG_IDL_FILES})
    get_filename_component(stem ${idl} NAME_WE)
    list(APPEND idl_paths ${CMAKE_CURRENT_SOURCE_DIR}/${idl})
    list(APPEND generated
      ${out_dir}/rehab/msg/${stem}.cxx ${out_dir}/rehab/msg/${stem}PubSubTypes.cxx
      ${out_dir}/rehab/msg/${stem}.h ${out_dir}/rehab/msg/${stem}PubSubTypes.h)
  endforeach()
  add_custom_command(
    OUTPUT ${generated}
    COMMAND ${FASTDDSGEN} -replace -d ${out_dir}/rehab/msg -I ${CMAKE_CURRENT_SOURCE_DIR} ${idl_paths}
    DEPENDS ${idl_paths}
    COMMENT "fastddsgen: generating DDS types from ${ARG_IDL_FILES}"
    VERBATIM)
  add_library(${target} STATIC ${generated})
  # The generated headers alone (the fuzz build needs the enumerations, not the types' code).
  add_custom_target(${target}_headers DEPENDS ${generated})
  # Generated headers include each other by bare name.
  target_include_directories(${target} SYSTEM PUBLIC ${out_dir} ${out_dir}/rehab/msg)
  target_link_libraries(${target} PUBLIC fastcdr fastrtps)
endfunction()
