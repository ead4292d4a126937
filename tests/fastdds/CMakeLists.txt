# Regression tests of RehabLink's Fast DDS patches (deploy/fastdds). Added
# only with REHAB_FASTDDS_TESTS (ON by default when the patched Fast DDS is
# used): against Debian's library they reproduce its defects and fail.
rehab_executable(fastdds_deadlock_reader SOURCES deadlock_reader.cpp LIBS rehab::idl fastrtps)

# The writer / flow-controller deadlock (patch 0001). heavy: it loads a CPU
# on purpose and pins itself to one.
rehab_test(test_fastdds_writer_deadlock SOURCES test_writer_deadlock.cpp LIBS rehab::idl fastrtps
  LABELS dds heavy TIMEOUT 150)
if(TARGET test_fastdds_writer_deadlock)
  add_dependencies(test_fastdds_writer_deadlock fastdds_deadlock_reader)
  target_compile_definitions(test_fastdds_writer_deadlock PRIVATE
    REHAB_DEADLOCK_READER="$<TARGET_FILE:fastdds_deadlock_reader>"
    REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
  if(REHAB_FASTDDS_PATCHED)
    target_compile_definitions(test_fastdds_writer_deadlock PRIVATE
      REHAB_FASTDDS_EXPECTED_LIBDIR="${REHAB_FASTDDS_LIBDIR}")
  endif()
  set_tests_properties(test_fastdds_writer_deadlock PROPERTIES RESOURCE_LOCK heavy)
endif()

# TCP participants without a listening port announce a port of their own, not
# the process id (patch 0002): several in one process each get their data.
rehab_test(test_fastdds_tcp_identity SOURCES test_tcp_identity.cpp LIBS rehab::idl fastrtps
  LABELS dds TIMEOUT 90)

# Listening TCP participants that name each other as peers dial each other at
# once (patch 0005): every link keeps its framing and its data, no receive
# thread spins, every participant is deleted. Two rounds of three processes (REHAB_FDDS_ROUNDS).
rehab_test(test_fastdds_tcp_mutual_dial SOURCES test_tcp_mutual_dial.cpp LIBS rehab::idl fastrtps
  LABELS dds heavy TIMEOUT 300)

# No gettid system call per sample received or taken (patch 0006): the test
# counts Fast DDS's syscall(SYS_gettid) calls through its own syscall().
rehab_test(test_fastdds_writerproxy_gettid SOURCES test_writerproxy_gettid.cpp LIBS rehab::idl fastrtps ${CMAKE_DL_LIBS}
  LABELS dds TIMEOUT 60)

# A TCP client whose bind response came back before its first logical port
# was added is never discovered by the listener (patch 0009): the test delays
# the library's connect() (interposed) to make that happen every time.
rehab_test(test_fastdds_tcp_bind_response SOURCES test_tcp_bind_response.cpp LIBS fastrtps ${CMAKE_DL_LIBS}
  LABELS dds TIMEOUT 120)

# A listener's open-logical-port request on an accepted connection records its
# transaction before the response can arrive (patch 0005): no response is
# dropped as unknown. Pinned to one CPU (so alone: RESOURCE_LOCK heavy); 12
# rounds of 4 clients.
# A TCP reader whose receive thread stops (a slow listener) does not stop the
# writer's other readers (patch 0021): the writer's sends to it are dropped
# while its socket is full, as UDP datagrams would be, never cut. About 25 s.
rehab_test(test_fastdds_tcp_stalled_reader SOURCES test_tcp_stalled_reader.cpp LIBS rehab::idl fastrtps
  LABELS dds TIMEOUT 120)

# A message whose processing blocks on one TCP connection (a listener
# sleeping 6 s) does not stop the messages of another connection to the same
# listening port (patch 0024): the port's receiver processes its connections
# concurrently. About 8 s.
rehab_test(test_fastdds_tcp_receive_concurrent SOURCES test_tcp_receive_concurrent.cpp LIBS rehab::idl fastrtps
  LABELS dds TIMEOUT 90)

# A keyed topic's samples carry the writer's key hash (patch 0025): the
# reader deserializes each sample once, not once more to compute its key.
# About 2 s.
rehab_test(test_fastdds_key_hash SOURCES test_key_hash.cpp LIBS rehab::idl fastrtps
  LABELS dds TIMEOUT 60)

# The discovery code's pool of temporary proxies (patch 0026) makes a proxy
# when all are in use instead of waiting: a Discovery Server wedged with 50
# TCP clients starting at once. A fraction of a second.
rehab_test(test_fastdds_proxy_pool SOURCES test_proxy_pool.cpp LIBS fastrtps
  LABELS dds TIMEOUT 30)

rehab_test(test_fastdds_tcp_logical_port SOURCES test_tcp_logical_port.cpp LIBS rehab::idl fastrtps
  LABELS dds heavy TIMEOUT 240)
if(TARGET test_fastdds_tcp_logical_port)
  set_tests_properties(test_fastdds_tcp_logical_port PROPERTIES RESOURCE_LOCK heavy)
endif()

# An in-process transport and a participant on it (tests/fastdds/support):
# the RTPS receive path without sockets, for the malformed-message tests, the
# RTPS fuzz target and its seed capture.
rehab_library(fastdds_test_rig SOURCES support/inject_transport.cpp support/rtps_rig.cpp PUBLIC fastrtps)
rehab_executable(fastdds_capture_rtps_seeds SOURCES fuzz/capture_rtps_seeds.cpp LIBS rehab::fastdds_test_rig)

# Crafted RTPS messages: lengths, counts, fragment numbers and GAP ranges the
# receive path trusted (patch 0003). Each case runs in a child process.
rehab_test(test_fastdds_malformed_rtps SOURCES test_malformed_rtps.cpp LIBS rehab::fastdds_test_rig
  LABELS dds TIMEOUT 120)

# A change removed from a writer's history while another thread removes
# another (patch 0015): the lookup and the erase under one hold of the
# writer's mutex, else the change stays in the history after its release and
# deleting the writer aborts. The library's pthread_mutex_lock is interposed
# to open the window every time; on the inject transport (no sockets).
rehab_test(test_fastdds_writer_history_reuse SOURCES test_writer_history_reuse.cpp LIBS rehab::fastdds_test_rig
  LABELS dds TIMEOUT 60)

# A remote participant dropped (its lease expiring) while the receive thread
# is still discovering it (patch 0023): the removal waits for the discovery,
# nothing stays matched with the dropped participant. The user's listener
# holds the discovery open; on the inject transport (no sockets).
rehab_test(test_fastdds_pdp_removal_during_discovery SOURCES test_pdp_removal_during_discovery.cpp
  LIBS rehab::fastdds_test_rig LABELS dds TIMEOUT 60)
add_subdirectory(fuzz)
# The PDP lease-check race (patch 0004): remote participants removed by their
# goodbye while their lease callback runs. heavy: 40 s of one core.
rehab_executable(fastdds_pdp_lease_race SOURCES pdp_lease_race.cpp LIBS rehab::fastdds_test_rig)
if(REHAB_BUILD_TESTS)
  add_test(NAME test_fastdds_pdp_lease_race COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:fastdds_pdp_lease_race>)
  set_tests_properties(test_fastdds_pdp_lease_race PROPERTIES LABELS "dds;heavy" TIMEOUT 120 RESOURCE_LOCK heavy)
endif()

# Rediscovery through a restarted Discovery Server: a TCP client without a
# listening port and a listening one, the server (on the library under test)
# killed and started 12 times. heavy: about 45 s.
rehab_executable(fastdds_ds_server SOURCES ds_server.cpp LIBS fastrtps)
rehab_executable(fastdds_ds_client SOURCES ds_client.cpp LIBS rehab::idl fastrtps)
rehab_test(test_fastdds_ds_rediscovery SOURCES test_ds_rediscovery.cpp LIBS rehab::idl fastrtps
  LABELS dds heavy TIMEOUT 600)
if(TARGET test_fastdds_ds_rediscovery)
  add_dependencies(test_fastdds_ds_rediscovery fastdds_ds_server fastdds_ds_client)
  target_compile_definitions(test_fastdds_ds_rediscovery PRIVATE
    REHAB_DS_SERVER="$<TARGET_FILE:fastdds_ds_server>"
    REHAB_DS_CLIENT="$<TARGET_FILE:fastdds_ds_client>"
    REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
  set_tests_properties(test_fastdds_ds_rediscovery PROPERTIES RESOURCE_LOCK heavy)
endif()

# Every binary of the build (services, tests, benchmarks) and the patched
# Discovery Server load the patched library, not Debian's (same SONAME).
if(REHAB_FASTDDS_PATCHED)
  set(_linkage_extra)
  if(REHAB_FASTDDS_BINDIR)
    list(APPEND _linkage_extra "${REHAB_FASTDDS_BINDIR}/fast-discovery-server")
  endif()
  add_test(NAME test_fastdds_linkage COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_linkage.sh
    ${CMAKE_BINARY_DIR} ${REHAB_FASTDDS_LIBDIR} ${_linkage_extra})
  set_tests_properties(test_fastdds_linkage PROPERTIES LABELS unit TIMEOUT 120)
endif()
# Concurrent DDS-Security handshakes and the secure teardown (patch 0008):
# 16 secure homes (one process each) authenticate with one clinic at once,
# then everything is deleted; 3 rounds. heavy: 17 secure participants.
rehab_executable(fastdds_secure_handshake_storm SOURCES secure_handshake_storm.cpp LIBS rehab::dds rehab::idl)
if(TARGET fastdds_secure_handshake_storm)
  target_compile_definitions(fastdds_secure_handshake_storm PRIVATE REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
endif()
if(REHAB_BUILD_TESTS)
  add_test(NAME test_fastdds_secure_handshake_storm COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:fastdds_secure_handshake_storm>)
  set_tests_properties(test_fastdds_secure_handshake_storm PROPERTIES LABELS "dds;heavy" TIMEOUT 400 RESOURCE_LOCK heavy)
endif()

# Which permissions CA the access-control plugin trusts (the CVE table:
# CVE-2025-24807): a PKI made with rehab-pki, documents signed by a foreign,
# an expired, a not yet valid and an intermediate permissions CA, and a peer
# with foreign-signed permissions, each through rehab-dds-probe (tests/deploy).
if(REHAB_BUILD_TESTS AND TARGET rehab-dds-probe)
  add_test(NAME test_fastdds_permissions_ca COMMAND ${REHAB_NETNS_FRESH}
    ${CMAKE_CURRENT_SOURCE_DIR}/test_permissions_ca.sh $<TARGET_FILE:rehab-dds-probe>)
  set_tests_properties(test_fastdds_permissions_ca PROPERTIES LABELS "dds;security" TIMEOUT 90)
endif()

# A secure pair one side of which dropped the other (patch 0012): a home and a
# clinic participant of one process over UDP behind a filtering chaining
# transport; one side silent for 8 s so that its lease expires at the other
# only, then both pairs must deliver again. Also a probe of the key exchange
# (`fastdds_secure_rediscovery probe ...`, see the source).
rehab_executable(fastdds_secure_rediscovery SOURCES secure_rediscovery.cpp LIBS rehab::idl fastrtps)
if(TARGET fastdds_secure_rediscovery)
  target_compile_definitions(fastdds_secure_rediscovery PRIVATE REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
endif()
if(REHAB_BUILD_TESTS)
  add_test(NAME test_fastdds_secure_rediscovery COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:fastdds_secure_rediscovery>)
  set_tests_properties(test_fastdds_secure_rediscovery PROPERTIES LABELS "dds;security" TIMEOUT 150)
endif()

# Handshake messages to their destination only (patch 0014): a clinic and three
# homes of one process over UDP, each counting the handshake messages it
# receives that are meant for another participant.
rehab_executable(fastdds_secure_handshake_destination SOURCES secure_handshake_destination.cpp LIBS rehab::idl fastrtps)
if(TARGET fastdds_secure_handshake_destination)
  target_compile_definitions(fastdds_secure_handshake_destination PRIVATE REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
endif()
if(REHAB_BUILD_TESTS)
  add_test(NAME test_fastdds_secure_handshake_destination
    COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:fastdds_secure_handshake_destination>)
  set_tests_properties(test_fastdds_secure_handshake_destination PROPERTIES LABELS "dds;security" TIMEOUT 90)
endif()

# A protected RTPS message announcing more protected bytes than it holds
# (patch 0019): a clinic and a home of one process over UDP; the clinic's
# transport hands its receiver such a message with the home's prefix.
rehab_executable(fastdds_secure_body_bounds SOURCES secure_body_bounds.cpp LIBS rehab::idl fastrtps)
if(TARGET fastdds_secure_body_bounds)
  target_compile_definitions(fastdds_secure_body_bounds PRIVATE REHAB_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
endif()
if(REHAB_BUILD_TESTS)
  add_test(NAME test_fastdds_secure_body_bounds COMMAND ${REHAB_NETNS_FRESH} $<TARGET_FILE:fastdds_secure_body_bounds>)
  set_tests_properties(test_fastdds_secure_body_bounds PROPERTIES LABELS "dds;security" TIMEOUT 90)
endif()
