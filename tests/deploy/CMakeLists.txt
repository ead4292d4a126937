# Deployment tests: DDS-Security, Discovery Server over TCP, restarts
# (docs/deployment.md). Every test runs inside a private network namespace.
rehab_executable(rehab-dds-probe SOURCES dds_probe.cpp LIBS rehab::dds CLI11::CLI11)
# One CalibrationRequest -> its CalibrationResult (test_kill9.sh, operators).
rehab_executable(rehab-cal-request SOURCES cal_request.cpp LIBS rehab::dds CLI11::CLI11 nlohmann_json::nlohmann_json)

# The test PKI, generated at test time into the build tree (never committed).
set(REHAB_TEST_PKI ${CMAKE_CURRENT_BINARY_DIR}/pki)
set(deploy_env "PROBE=$<TARGET_FILE:rehab-dds-probe>;PKI=${REHAB_TEST_PKI}")
if(TARGET rehab-bridge)
  list(APPEND deploy_env "BRIDGE=$<TARGET_FILE:rehab-bridge>")
endif()
if(REHAB_BUILD_TESTS)
  add_test(NAME deploy_test_pki COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/make_test_pki.sh ${REHAB_TEST_PKI})
  set_tests_properties(deploy_test_pki PROPERTIES FIXTURES_SETUP deploy_pki LABELS "security" TIMEOUT 120)

  add_test(NAME test_deploy_security COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_security.sh)
  set(refuse_args)
  foreach(svc rehab-recorder rehab-clinic rehab-device rehab-display rehab-bridge)
    if(TARGET ${svc})
      list(APPEND refuse_args "${svc}=$<TARGET_FILE:${svc}>")
    endif()
  endforeach()
  add_test(NAME test_deploy_refuse_open COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_refuse_open.sh ${refuse_args})
  add_test(NAME test_deploy_discovery_server COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_discovery_server.sh)
  # Revocation: a revoked device, a lapsed CRL at start and while running.
  add_test(NAME test_deploy_crl COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_crl.sh)
  foreach(t test_deploy_security test_deploy_refuse_open test_deploy_discovery_server test_deploy_crl)
    # dds: each in a network namespace of its own, like rehab_test's dds tests.
    set_tests_properties(${t} PROPERTIES LABELS "dds;security" TIMEOUT 90
      FIXTURES_REQUIRED deploy_pki ENVIRONMENT "${deploy_env}")
  endforeach()
endif()

# The README's main job (deploy/run-demo), both robots, traffic checked to stay on loopback.
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic AND TARGET rehab-recorder AND TARGET rehab-device)
  foreach(model spindle ulrr)
    add_test(NAME test_main_job_${model} COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_main_job.sh ${CMAKE_BINARY_DIR} ${model})
    set_tests_properties(test_main_job_${model} PROPERTIES LABELS "dds;e2e" TIMEOUT 400 RESOURCE_LOCK heavy)
  endforeach()
endif()

# Link cut between home and clinic during an exercise (two namespaces, veth).
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic AND TARGET rehab-recorder AND TARGET rehab-device)
  add_test(NAME test_deploy_link_cut COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_link_cut.sh ${CMAKE_BINARY_DIR}/bin)
  # heavy: device, clinic and recorder; beside test_main_job_spindle it made the
  # demo's control loop overrun (loop_overrun_streak, seen in CI).
  set_tests_properties(test_deploy_link_cut PROPERTIES LABELS "dds;e2e" TIMEOUT 180 RESOURCE_LOCK heavy
    FIXTURES_REQUIRED deploy_pki ENVIRONMENT "${deploy_env}")
endif()

# kill -9 of each service in turn during a session (one namespace, SQLite):
# the others keep running, the restarted one recovers, nothing stored is lost.
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic AND TARGET rehab-recorder AND TARGET rehab-device AND TARGET rehab-calibrate)
  add_test(NAME test_deploy_kill9 COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_kill9.sh ${CMAKE_BINARY_DIR}/bin)
  # heavy: five services; beside the main jobs it made their control loops overrun (loop_overrun_streak).
  set_tests_properties(test_deploy_kill9 PROPERTIES LABELS "dds;e2e" TIMEOUT 300 RESOURCE_LOCK heavy ENVIRONMENT "${deploy_env}")
endif()

# Two recorders --share-devices on one PostgreSQL site, kill -9 of one
# mid-session: the other takes its devices over, the hand-over is a gap.
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic AND TARGET rehab-recorder AND TARGET rehab-device)
  add_test(NAME test_deploy_recorders_shared COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_recorders_shared.sh ${CMAKE_BINARY_DIR}/bin)
  set_tests_properties(test_deploy_recorders_shared PROPERTIES LABELS "dds;e2e;pg" TIMEOUT 400 RESOURCE_LOCK heavy
    ENVIRONMENT "${deploy_env}")
endif()

# The real services over rehab_wan_secure (TCP peers, DDS-Security, test PKI)
# between a clinic and a home namespace: prescription delivered and acked,
# session stored by the recorder, a device identity kept out of another's partition.
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic AND TARGET rehab-recorder AND TARGET rehab-device AND TARGET rehab-calibrate)
  add_test(NAME test_deploy_secure_wan COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_secure_wan.sh ${CMAKE_BINARY_DIR}/bin)
  set_tests_properties(test_deploy_secure_wan PROPERTIES LABELS "dds;security;e2e" TIMEOUT 120 RESOURCE_LOCK heavy
    FIXTURES_REQUIRED deploy_pki ENVIRONMENT "${deploy_env}")
endif()

# The Debian packages (cmake --build build --target package, which deploy/run-tests
# builds after the normal build) installed with dpkg into a throw-away root:
# account, directories, units, man pages, the private patched Fast DDS of every
# installed binary, rehab-clinic over HTTPS (docs/deployment.md, "Packages").
# Then test_deploy_secure_wan once more, on the installed binaries and profiles.
if(REHAB_BUILD_TESTS AND REHAB_FASTDDS_PATCHED AND TARGET rehab-clinic AND TARGET rehab-device)
  get_filename_component(_pkg_fastdds "${REHAB_FASTDDS_LIBDIR}" DIRECTORY)
  get_filename_component(_pkg_fastdds "${_pkg_fastdds}" NAME)
  string(REGEX REPLACE "^fastdds-" "" _pkg_fastdds "${_pkg_fastdds}")
  add_test(NAME test_deploy_packages COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_packages.sh
    ${CMAKE_BINARY_DIR} ${PROJECT_VERSION} ${_pkg_fastdds})
  set_tests_properties(test_deploy_packages PROPERTIES LABELS "install;dds" TIMEOUT 120
    FIXTURES_SETUP packages_installed)
  add_test(NAME test_deploy_secure_wan_installed COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_secure_wan.sh
    ${CMAKE_BINARY_DIR}/package/root/usr/bin)
  set_tests_properties(test_deploy_secure_wan_installed PROPERTIES LABELS "install;dds;security;e2e" TIMEOUT 120
    RESOURCE_LOCK heavy FIXTURES_REQUIRED "deploy_pki;packages_installed" ENVIRONMENT "${deploy_env}")
  # Three machines (clinic host, home, therapist's workstation), each its own
  # dpkg --root install of only its packages; every service started from its
  # installed unit and env file; the console over HTTPS (PKI from the installed rehab-pki).
  # 59 s at load 10, 121-145 s at load 20-35 (its waits are bounded in seconds):
  # the timeout leaves room for its own diagnostics.
  add_test(NAME test_deploy_three_hosts COMMAND ${REHAB_NETNS_FRESH} ${CMAKE_CURRENT_SOURCE_DIR}/test_three_hosts.sh
    ${CMAKE_BINARY_DIR} ${PROJECT_VERSION})
  set_tests_properties(test_deploy_three_hosts PROPERTIES LABELS "install;dds;security;e2e" TIMEOUT 240
    RESOURCE_LOCK heavy FIXTURES_REQUIRED packages_installed ENVIRONMENT "${deploy_env}")
endif()
