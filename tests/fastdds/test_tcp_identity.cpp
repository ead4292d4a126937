// Regression test of the Fast DDS 2.9.1 TCP client identity defect
// (deploy/fastdds/patches/0002-tcp-client-identity-port.patch).
//
// A TCPv4 participant without a listening port (a home behind NAT dialling
// the clinic) announced its process id as the physical port of its locators
// and of its BIND_CONNECTION_REQUEST. Every such participant of one process
// therefore announced the same locator, and the listening side keeps one
// connection per locator: the last client to connect took the others'
// traffic. Seen as "TCP participants without a listening port beyond the
// first of a process never match the clinic" (bench_fleet runs one process
// per device because of it); a process id can also equal a port another
// participant of the host listens on.
//
// One listening participant (the "clinic") writes a Heartbeat every 50 ms;
// kClients participants of this process, TCP without a listening port, each
// with the clinic as initial peer, each read it. The test asserts that
//   * the clients announce pairwise different physical ports, none equal to
//     this process's id (the listener's discovery callback sees their
//     metatraffic locators), and
//   * every client receives the clinic's heartbeats.
// Unpatched, all clients announce the process id and only one of them
// receives. Inside deploy/netns-exec (ctest label dds).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/utils/IPLocator.h>

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/fastdds/support/tcp_qos.hpp"
#include "rehab/msg/devicePubSubTypes.h"

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::types::ReturnCode_t;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kDomain = 43;
// REHAB_FDDS_CLIENTS overrides (1: no two clients share a process id, to compare).
const int kClients = [] {
  const char* v = std::getenv("REHAB_FDDS_CLIENTS");
  return (v != nullptr && std::atoi(v) > 0) ? std::atoi(v) : 4;
}();
constexpr uint16_t kClinicPort = 17411;
const char* const kTopic = "rehab/test/tcp_identity";

fdds::DomainParticipantQos tcp_qos(const std::string& name, uint16_t listening_port) {
  return rehab::fastdds_test::loopback_tcp_qos(name, listening_port, kClinicPort);
}

// The physical ports of the TCP metatraffic locators each remote participant announced.
class AnnouncedPorts : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT) return;
    std::set<uint16_t> ports;
    for (const Locator_t& l : info.info.metatraffic_locators.unicast) {
      if (l.kind == LOCATOR_KIND_TCPv4) ports.insert(IPLocator::getPhysicalPort(l));
    }
    std::lock_guard<std::mutex> lock(mutex);
    by_name[info.info.m_participantName.to_string()] = ports;
  }
  std::map<std::string, std::set<uint16_t>> snapshot() {
    std::lock_guard<std::mutex> lock(mutex);
    return by_name;
  }

 private:
  std::mutex mutex;
  std::map<std::string, std::set<uint16_t>> by_name;
};

class Counter : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    rehab::msg::Heartbeat hb;
    fdds::SampleInfo si;
    while (reader->take_next_sample(&hb, &si) == ReturnCode_t::RETCODE_OK) {
      if (si.valid_data) received.fetch_add(1);
    }
  }
  std::atomic<int> received{0};
};

struct Client {
  fdds::DomainParticipant* participant = nullptr;
  fdds::DataReader* reader = nullptr;
  Counter counter;
};

TEST(FastddsTcpIdentity, ClientsOfOneProcessEachAnnounceTheirOwnPortAndEachReceive) {
  // REHAB_FDDS_LOG=1: Fast DDS's warnings too (on stdout), to diagnose a failure.
  if (const char* v = std::getenv("REHAB_FDDS_LOG"); v != nullptr && *v == '1')
    fdds::Log::SetVerbosity(fdds::Log::Warning);
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  AnnouncedPorts announced;
  fdds::DomainParticipant* clinic = factory->create_participant(kDomain, tcp_qos("clinic", kClinicPort), &announced);
  ASSERT_NE(clinic, nullptr) << "cannot create the listening TCP participant (port " << kClinicPort << ")";
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  ASSERT_EQ(type.register_type(clinic), ReturnCode_t::RETCODE_OK);
  fdds::Topic* topic = clinic->create_topic(kTopic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  ASSERT_NE(topic, nullptr);
  fdds::Publisher* pub = clinic->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  fdds::DataWriterQos wq = fdds::DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  wq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  wq.history().depth = 1;
  fdds::DataWriter* writer = pub->create_datawriter(topic, wq);
  ASSERT_NE(writer, nullptr);

  auto make_client = [&](int i) -> std::unique_ptr<Client> {
    auto c = std::make_unique<Client>();
    c->participant = factory->create_participant(kDomain, tcp_qos("client-" + std::to_string(i), 0));
    if (c->participant == nullptr || type.register_type(c->participant) != ReturnCode_t::RETCODE_OK) return nullptr;
    fdds::Topic* t = c->participant->create_topic(kTopic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    fdds::Subscriber* sub = c->participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
    fdds::DataReaderQos rq = fdds::DATAREADER_QOS_DEFAULT;
    rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
    c->reader = sub->create_datareader(t, rq, &c->counter);
    if (c->reader == nullptr) return nullptr;
    return c;
  };
  auto drop_client = [&](std::unique_ptr<Client>& c) {
    c->participant->delete_contained_entities();
    factory->delete_participant(c->participant);
    c.reset();
  };
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < kClients; ++i) {
    clients.push_back(make_client(i));
    ASSERT_NE(clients.back(), nullptr) << "cannot create client " << i;
  }

  // Heartbeats until every client has some, or 40 s (a client whose bind response came back
  // before its first logical port was added was never discovered: patch 0009).
  rehab::msg::Heartbeat hb;
  hb.participant_id("clinic");
  hb.role("clinic");
  const auto deadline = Clock::now() + std::chrono::seconds(40);
  auto all_received = [&] {
    for (const auto& c : clients)
      if (c->counter.received.load() < 3) return false;
    return true;
  };
  uint64_t seq = 0;
  while (Clock::now() < deadline && !all_received()) {
    hb.heartbeat_sequence(++seq);
    writer->write(&hb);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  const auto ports = announced.snapshot();
  const auto pid16 = static_cast<uint16_t>(getpid());
  for (int i = 0; i < kClients; ++i) {
    const std::string name = "client-" + std::to_string(i);
    std::string list;
    if (const auto it = ports.find(name); it != ports.end())
      for (uint16_t p : it->second) list += " " + std::to_string(p);
    std::printf("%s: announced TCP port(s)%s, received %d of %llu heartbeats\n", name.c_str(),
                list.empty() ? " (not discovered)" : list.c_str(),
                clients[static_cast<std::size_t>(i)]->counter.received.load(), static_cast<unsigned long long>(seq));
  }
  std::set<uint16_t> distinct;
  for (int i = 0; i < kClients; ++i) {
    const std::string name = "client-" + std::to_string(i);
    const auto it = ports.find(name);
    ASSERT_NE(it, ports.end()) << "the clinic never discovered " << name;
    ASSERT_EQ(it->second.size(), 1U) << name << " announced " << it->second.size() << " TCP physical ports";
    const uint16_t port = *it->second.begin();
    EXPECT_NE(port, pid16) << name << " announced the process id (" << getpid() << ") as its TCP port";
    EXPECT_NE(port, 0) << name;
    distinct.insert(port);
  }
  EXPECT_EQ(distinct.size(), static_cast<std::size_t>(kClients))
      << "clients of one process announced the same TCP locator: the clinic keeps one connection per locator";
  for (int i = 0; i < kClients; ++i) {
    EXPECT_GE(clients[static_cast<std::size_t>(i)]->counter.received.load(), 3)
        << "client-" << i << " received " << clients[static_cast<std::size_t>(i)]->counter.received.load()
        << " of " << seq << " heartbeats";
  }

  for (auto& c : clients) drop_client(c);
  clinic->delete_contained_entities();
  factory->delete_participant(clinic);
}

}  // namespace
