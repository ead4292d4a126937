#pragma once
// A Fast DDS participant QoS on TCPv4 over 127.0.0.1 only (no UDP, no shared
// memory: in one process SHM would carry the data past TCP), as the TCP
// regression tests under tests/fastdds build their listener and clients.
// listening_port != 0: a listener on that port; 0: a client without a
// listening port whose only peer is 127.0.0.1:peer_port (the logical ports
// are left to Fast DDS). Leases of 10 s, announced every second.
#include <cstdint>
#include <memory>
#include <string>

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

namespace rehab::fastdds_test {

inline eprosima::fastdds::dds::DomainParticipantQos loopback_tcp_qos(const std::string& name,
                                                                     std::uint16_t listening_port,
                                                                     std::uint16_t peer_port) {
  using eprosima::fastrtps::rtps::IPLocator;
  using eprosima::fastrtps::rtps::Locator_t;
  eprosima::fastdds::dds::DomainParticipantQos q;
  q.name(name);
  q.transport().use_builtin_transports = false;
  auto tcp = std::make_shared<eprosima::fastdds::rtps::TCPv4TransportDescriptor>();
  tcp->interfaceWhiteList.push_back("127.0.0.1");
  if (listening_port != 0) tcp->add_listener_port(listening_port);
  q.transport().user_transports.push_back(tcp);
  if (listening_port == 0) {
    Locator_t peer;
    peer.kind = LOCATOR_KIND_TCPv4;
    IPLocator::setIPv4(peer, "127.0.0.1");
    IPLocator::setPhysicalPort(peer, peer_port);
    q.wire_protocol().builtin.initialPeersList.push_back(peer);
  }
  q.wire_protocol().builtin.discovery_config.leaseDuration = {10, 0};
  q.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod = {1, 0};
  return q;
}

}  // namespace rehab::fastdds_test
