<?xml version="1.0" encoding="UTF-8" ?>
<!--
  RehabLink Fast DDS profiles (Fast DDS 2.9).

  Participant profiles (choose with the services' dds-profile option, see
  device/dds/dds.hpp):
    rehab_local    one machine: shared memory + UDP on 127.0.0.1 only, unicast
                   discovery to 127.0.0.1 (no multicast): nothing leaves the host.
                   The default of every service and of the demo.
    rehab_default  Fast DDS built-in transports and multicast discovery; for
                   private network namespaces and LANs.
  Deployment profiles (docs/deployment.md):
    rehab_local_secure  rehab_local with DDS-Security required.
    rehab_lan          a site network: UDPv4 multicast discovery (239.255.0.1)
                       and UDP unicast between hosts, shared memory on a host.
    rehab_lan_secure   rehab_lan with DDS-Security required.
    rehab_wan          a home device reaching a clinic over the internet:
                       discovery through the clinic's Discovery Server over
                       TCPv4 (REHAB_DISCOVERY_SERVER=[PREFIX@]HOST:PORT); the
                       participant connects out (NAT-friendly) unless it is
                       given a listening port (REHAB_DDS_TCP_PORT, clinic side);
                       shared memory between participants of one host.
    rehab_wan_secure   rehab_wan with DDS-Security required.
  The Discovery Server's own profiles are in discovery_server.xml.
  "DDS-Security required" is the property rehab.security=required: the
  rehab::dds wrapper then refuses to create the participant unless security
  files are configured and enforced (REHAB_DDS_SECURITY_DIR).

  Endpoint profiles are named after the topic they serve and carry its QoS
  (reliability, durability, history, deadline, liveliness, resource limits,
  preallocated history memory). Every keyed topic names its resource limits:
  Fast DDS's default is max_instances 10, so a clinic reader of DeviceInfo
  (one instance per device) silently held only 10 devices (found by the
  50-device load benchmark: 40 devices "do not exist" at the clinic). Up to
  1024 instances each; state readers keep their tuned limits.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>rehab_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>rehab_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- up to 120 participants on one host are reached by unicast discovery -->
        <maxInitialPeersRange>120</maxInitialPeersRange>
      </transport_descriptor>
      <!-- Site network: every interface (restrict with interfaceWhiteList in a
           copy of this profile on multi-homed hosts). -->
      <transport_descriptor>
        <transport_id>rehab_udp_lan</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
      <!-- Internet: TCP (one connection per peer, through NAT). No listening
           port here: home participants connect out; clinic-side participants
           get one from REHAB_DDS_TCP_PORT. RTCP keep-alives every second find a
           dead connection within 3 s, so a restarted Discovery Server is
           reconnected quickly. Socket buffers of 4 MB (net.core.wmem_max and
           rmem_max must allow it; Fast DDS otherwise sets the 208 KB
           default, which also turns off the kernel's autotuning): Fast DDS
           2.9.1 sends on TCP blocking, under locks its receive threads
           need, so a full peer socket during a burst of secure handshakes
           (many homes at once) stalled whole services (docs/deployment.md
           section 10). -->
      <transport_descriptor>
        <transport_id>rehab_tcp_wan</transport_id>
        <type>TCPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <keep_alive_frequency_ms>1000</keep_alive_frequency_ms>
        <keep_alive_timeout_ms>3000</keep_alive_timeout_ms>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="rehab_local">
      <rtps>
        <userTransports>
          <transport_id>rehab_shm</transport_id>
          <transport_id>rehab_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
        </builtin>
      </rtps>
    </participant>

    <participant profile_name="rehab_default">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- ===== deployment profiles (docs/deployment.md) ===== -->
    <participant profile_name="rehab_local_secure">
      <rtps>
        <userTransports>
          <transport_id>rehab_shm</transport_id>
          <transport_id>rehab_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
        </builtin>
        <propertiesPolicy>
          <properties>
            <property><name>rehab.security</name><value>required</value></property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>

    <participant profile_name="rehab_lan">
      <rtps>
        <userTransports>
          <transport_id>rehab_shm</transport_id>
          <transport_id>rehab_udp_lan</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>SIMPLE</discoveryProtocol>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <participant profile_name="rehab_lan_secure">
      <rtps>
        <userTransports>
          <transport_id>rehab_shm</transport_id>
          <transport_id>rehab_udp_lan</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>SIMPLE</discoveryProtocol>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <propertiesPolicy>
          <properties>
            <property><name>rehab.security</name><value>required</value></property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>

    <!-- Discovery client of the clinic's Discovery Server (servers from
         REHAB_DISCOVERY_SERVER; none here, so a missing variable is an
         error, not a silent default). The server's lease (discovery_server.xml)
         tells clients within 3 s that it is gone; they then ping it until it
         is back and resend their discovery data. -->
    <participant profile_name="rehab_wan">
      <rtps>
        <userTransports>
          <transport_id>rehab_tcp_wan</transport_id>
          <transport_id>rehab_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>CLIENT</discoveryProtocol>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
            <clientAnnouncementPeriod><sec>0</sec><nanosec>500000000</nanosec></clientAnnouncementPeriod>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- Secure WAN. Fast DDS 2.9.1 cannot run the Discovery Server in a
         secured domain (clients never authenticate each other through it;
         docs/deployment.md), so secure participants discover each other by
         unicast SPDP over TCP: home participants connect out to the clinic
         services' listening ports (REHAB_DDS_PEERS=clinic.example.org:11812;...),
         clinic-side participants listen on REHAB_DDS_TCP_PORT and list each
         other as peers. -->
    <participant profile_name="rehab_wan_secure">
      <rtps>
        <userTransports>
          <transport_id>rehab_tcp_wan</transport_id>
          <transport_id>rehab_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>SIMPLE</discoveryProtocol>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <propertiesPolicy>
          <properties>
            <property><name>rehab.security</name><value>required</value></property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>

    <!-- ===== device service ===== -->
    <data_writer profile_name="device_info">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="device_info">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- State at up to the loop rate. Reliable keep-last so a recorder sees
         every sample while it keeps up; the liveliness lease tells the clinic
         a device has gone. Memory is preallocated (fixed-size type). -->
    <!-- device_state: the writer keeps 1 s of samples at 1 kHz and announces
         them every 250 ms, so a sample a starved reader dropped is still in
         the history when its NACK arrives (with 256 samples and the default
         3 s heartbeat, a drop was overwritten before it could be repaired,
         and a reader whose first samples were dropped never saw them as
         missing). Faster heartbeats made an overloaded reader worse (more
         repair rounds). Samples older than 1 s are lost and recorded as gaps. -->
    <data_writer profile_name="device_state">
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>0</sec><nanosec>0</nanosec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration><announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
        <publishMode><kind>SYNCHRONOUS</kind></publishMode>
      </qos>
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1000</depth></historyQos>
        <resourceLimitsQos><max_samples>1000</max_samples><max_instances>1</max_instances><max_samples_per_instance>1000</max_samples_per_instance><allocated_samples>1000</allocated_samples></resourceLimitsQos>
      </topic>
      <times><heartbeatPeriod><sec>0</sec><nanosec>250000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="device_state">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration><announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>256</depth></historyQos>
        <resourceLimitsQos><max_samples>65536</max_samples><max_instances>256</max_instances><max_samples_per_instance>256</max_samples_per_instance><allocated_samples>4096</allocated_samples></resourceLimitsQos>
      </topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- The recorder's reader of every device's state. Shallow on purpose:
         Fast DDS 2.9 searches the reader history linearly for each received
         change, so a reader that falls behind with many devices collapses
         (rehab-recorder, 25 devices x 1 kHz, 20 s: depth 256 stored 11 % of
         the samples, 64 stored 97 %, 32 stored 99.9 %). It takes every 5 ms;
         a burst beyond 32 samples per device is lost and recorded as a gap
         (never silent). clinic/recording/README.md. -->
    <data_reader profile_name="device_state_recorder">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration><announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>32</depth></historyQos>
        <resourceLimitsQos><max_samples>65536</max_samples><max_instances>256</max_instances><max_samples_per_instance>32</max_samples_per_instance><allocated_samples>4096</allocated_samples></resourceLimitsQos>
      </topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- device_state_batch (idl/state_batch.idl): a device's state samples,
         up to 64 per message (rehab-device sends 40 by default, at most
         40 ms old), for the recorder. Why: a DDS message costs the receiver
         ~50 us of CPU, so 100 devices x 1 kHz cannot be received one sample
         per message on 2 cores. The writer keeps 100 batches (4 s of 40
         samples at 1 kHz, 1 s of 10) and announces them every 250 ms, as
         device_state, so a dropped batch is still there when its NACK
         arrives. History and payloads are preallocated (64 samples of ~330
         bytes, ~21 KB per message: 2.1 MB per device). One message is one
         UDP datagram (below Fast DDS's 64000-byte limit: no DDS
         fragmentation; IP fragments on a 1500-byte MTU LAN). -->
    <data_writer profile_name="device_state_batch">
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>0</sec><nanosec>0</nanosec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration><announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
        <publishMode><kind>SYNCHRONOUS</kind></publishMode>
      </qos>
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>100</depth></historyQos>
        <resourceLimitsQos><max_samples>100</max_samples><max_instances>1</max_instances><max_samples_per_instance>100</max_samples_per_instance><allocated_samples>100</allocated_samples></resourceLimitsQos>
      </topic>
      <times><heartbeatPeriod><sec>0</sec><nanosec>250000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_writer>
    <!-- The recorder's reader of every device's batches. Shallow per device
         for the reason of device_state_recorder (Fast DDS 2.9's linear
         history search): 32 batches = 1.3 s of one device at 1 kHz in the
         default batches of 40 (320 ms in batches of 10), while the
         recorder takes every 5 ms. 256 devices x 32 batches
         at most; 256 payloads of ~21 KB preallocated (~5.5 MB), the rest on
         demand. No liveliness lease (infinite; compatible with the writers'
         1 s): with a finite one Fast DDS 2.9 asserts the liveliness of every
         automatic writer the participant tracks, under a lock each, for every
         message received (LivelinessManager::assert_liveliness), and rearms a
         timer of the event thread; the recorder does not use the writers'
         liveliness (a device's end is its STOP event, a silent one a gap). -->
    <data_reader profile_name="device_state_batch_recorder">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>DURATION_INFINITY</sec></lease_duration></liveliness>
      </qos>
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>32</depth></historyQos>
        <resourceLimitsQos><max_samples>8192</max_samples><max_instances>256</max_instances><max_samples_per_instance>32</max_samples_per_instance><allocated_samples>256</allocated_samples></resourceLimitsQos>
      </topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- device_status (idl/device_status.idl): what the clinic shows of a
         device, at 2 Hz and at once on a change of mode, safety, fault,
         session or block, instead of the full-rate state. Transient-local
         keep-last 1: a clinic that starts later gets every running device's
         current status at once (from the device's writer: a device whose
         process is gone replays nothing). The clinic calls a device offline
         when no status arrived for its offline_after (3 s by default) on its
         own clock: no deadline QoS (Fast DDS only reports a missed deadline
         to a listener, and the clinic polls). The liveliness lease of 3 s
         drops a gone writer from the clinic's reader within that time. -->
    <data_writer profile_name="device_status">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>3</sec></lease_duration><announcement_period><sec>1</sec></announcement_period></liveliness>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1</max_samples><max_instances>1</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="device_status">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>3</sec></lease_duration><announcement_period><sec>1</sec></announcement_period></liveliness>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <data_writer profile_name="fault">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>256</depth></historyQos><resourceLimitsQos><max_samples>262144</max_samples><max_instances>1024</max_instances><max_samples_per_instance>256</max_samples_per_instance><allocated_samples>64</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="fault">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>256</depth></historyQos><resourceLimitsQos><max_samples>262144</max_samples><max_instances>1024</max_instances><max_samples_per_instance>256</max_samples_per_instance><allocated_samples>64</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <data_writer profile_name="session_event">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1024</depth></historyQos><resourceLimitsQos><max_samples>1048576</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1024</max_samples_per_instance><allocated_samples>64</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="session_event">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1024</depth></historyQos><resourceLimitsQos><max_samples>1048576</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1024</max_samples_per_instance><allocated_samples>64</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- Commands: reliable, never replayed to a late joiner (a stale Start
         must not move a robot). The deadline is the command-stream watchdog. -->
    <data_writer profile_name="command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos><resourceLimitsQos><max_samples>16384</max_samples><max_instances>1024</max_instances><max_samples_per_instance>16</max_samples_per_instance><allocated_samples>16</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos><resourceLimitsQos><max_samples>16384</max_samples><max_instances>1024</max_instances><max_samples_per_instance>16</max_samples_per_instance><allocated_samples>16</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <data_writer profile_name="heartbeat">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration><announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="heartbeat">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- ===== prescriptions: latest version per device, delivered to late joiners ===== -->
    <data_writer profile_name="prescription">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="prescription">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>
    <data_writer profile_name="prescription_ack">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="prescription_ack">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- ===== recorder ===== -->
    <data_writer profile_name="session_summary">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="session_summary">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- Recording progress (idl/recording.idl): re-published every second, so
         volatile; a late clinic hears of every device within a second, and
         never takes an old report for a fresh one. -->
    <data_writer profile_name="recording_progress">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="recording_progress">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>

    <!-- ===== calibration ===== -->
    <data_writer profile_name="mocap">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>32</depth></historyQos><resourceLimitsQos><max_samples>32768</max_samples><max_instances>1024</max_instances><max_samples_per_instance>32</max_samples_per_instance><allocated_samples>32</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="mocap">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>256</depth></historyQos><resourceLimitsQos><max_samples>262144</max_samples><max_instances>1024</max_instances><max_samples_per_instance>256</max_samples_per_instance><allocated_samples>64</allocated_samples></resourceLimitsQos></topic>
    </data_reader>
    <data_writer profile_name="calibration_request">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>4096</max_samples><max_instances>1024</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="calibration_request">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>4096</max_samples><max_instances>1024</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos></topic>
    </data_reader>
    <data_writer profile_name="calibration_result">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="calibration_result">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>
    <!-- The calibration service's progress per request: the newest phase
         and the seconds captured, about 4 Hz while capturing. Keep-last 1
         per device, volatile: a reader that joins late waits for the next
         sample (a quarter second during a capture) instead of taking an old
         one for the current state; the result itself is transient-local. -->
    <data_writer profile_name="calibration_progress">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_writer>
    <data_reader profile_name="calibration_progress">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos><resourceLimitsQos><max_samples>1024</max_samples><max_instances>1024</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos></topic>
    </data_reader>
  </profiles>
</dds>
