rehab_test(test_dds SOURCES test_dds.cpp LIBS rehab::dds LABELS dds TIMEOUT 60)

# The default profile is verified to keep every datagram on 127.0.0.1.
add_test(NAME dds_default_profile_loopback_only
  COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/check_loopback_only.sh $<TARGET_FILE:test_dds>
          --gtest_filter=Dds.StateFlowsBetweenParticipantsInOrder:Dds.TransientLocalReachesLateJoiner)
set_tests_properties(dds_default_profile_loopback_only PROPERTIES LABELS "dds" TIMEOUT 60)

# The bounded Fast DDS log and the teardown deadline (no participants).
rehab_test(test_fastdds_log SOURCES test_fastdds_log.cpp LIBS rehab::dds)
# Where the default profiles come from (no participant: unit).
rehab_test(test_dds_profiles SOURCES test_dds_profiles.cpp LIBS rehab::dds)
# The matched-but-silent recovery ladder (no participant: unit).
rehab_test(test_silence_ladder SOURCES test_silence_ladder.cpp LIBS rehab::silence_ladder)
