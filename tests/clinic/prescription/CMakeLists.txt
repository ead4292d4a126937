# rehab::prescription: plan validation, the store rules, SQLite store and migrations.
rehab_test(test_plan SOURCES test_plan.cpp LIBS rehab::prescription LABELS unit TIMEOUT 60)
if(TARGET test_plan)
  target_compile_definitions(test_plan PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
rehab_test(test_sqlite_store SOURCES test_sqlite_store.cpp store_conformance.cpp store_conformance_care_team.cpp LIBS rehab::prescription SQLite::SQLite3 LABELS unit TIMEOUT 60)
# ClinicRules over in-memory rows: the conformance cases and the rules' transactions.
rehab_test(test_clinic_rules SOURCES test_clinic_rules.cpp memory_rows.cpp store_conformance.cpp store_conformance_care_team.cpp LIBS rehab::prescription LABELS unit TIMEOUT 60)
rehab_test(test_adl_presets_match SOURCES test_adl_presets_match.cpp LIBS rehab::prescription rehab::control LABELS unit TIMEOUT 30)
rehab_test(test_timefmt SOURCES test_timefmt.cpp LIBS rehab::prescription LABELS unit TIMEOUT 30)
# The plan reader's fuzz corpus replayed in every build (fuzz/: the libFuzzer target).
rehab_test(test_plan_corpus SOURCES test_plan_corpus.cpp LIBS rehab::prescription LABELS unit TIMEOUT 120)
if(TARGET test_plan_corpus)
  target_compile_definitions(test_plan_corpus PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_plan_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
add_subdirectory(fuzz)
