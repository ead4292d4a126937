# The plan files the console sends, checked before sending (the library and the binary).
rehab_test(test_console_plan_file SOURCES test_console_plan_file.cpp LIBS rehab::console_plan_file LABELS unit TIMEOUT 60)
if(TARGET test_console_plan_file)
  target_compile_definitions(test_console_plan_file PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             REHAB_CONSOLE_BIN="$<TARGET_FILE:rehab-console>")
  add_dependencies(test_console_plan_file rehab-console)
endif()
