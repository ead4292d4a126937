// Regression test of the Fast DDS 2.9.1 TCP logical-port transaction race
// (the logical-port part of deploy/fastdds/patches/0005-tcp-mutual-dial-channel.patch).
//
// A listening TCP participant (the "clinic") that discovers a participant
// which connected to it sends to that participant over the accepted
// connection, and first asks it to open the logical ports it sends to
// (TCPChannelResource::add_logical_port). Unpatched, the request is sent with
// the channel's mutex released and its transaction recorded only after the
// send: when the response is processed first (the sending thread preempted),
// it is dropped as unknown, the port stays pending for ever and every message
// to it is dropped silently. The clinic hears the client, the client never
// hears the clinic (test_deploy_three_hosts: the clinic never sees dev-1).
//
// The process is pinned to one CPU, so that the receive threads woken by the
// request and its response run while the sending thread is preempted (a
// loaded machine's timing). In rounds, kClients TCP participants without a
// listening port connect to the clinic, which writes a Heartbeat every 20 ms;
// each client should receive one within kServedWithin. The test asserts that
// Fast DDS never dropped a logical-port response as unknown (its warning "the
// transaction id wasn't registered", counted by a log consumer) and that every
// client was served (a client whose bind response was ignored, patch 0009, was
// never served either). Inside deploy/netns-exec (ctest labels dds;heavy).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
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

#include <sched.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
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

constexpr int kDomain = 44;
constexpr uint16_t kClinicPort = 17431;
constexpr int kClients = 4;
// REHAB_FDDS_ROUNDS overrides the number of rounds (each about 1-3 s).
const int kRounds = [] {
  const char* v = std::getenv("REHAB_FDDS_ROUNDS");
  return (v != nullptr && std::atoi(v) > 0) ? std::atoi(v) : 12;
}();
constexpr auto kServedWithin = std::chrono::seconds(10);
const char* const kTopic = "rehab/test/tcp_logical_port";

std::atomic<int> g_unknown_responses{0};

// Counts the warning add_logical_port_response logs when it drops a response it has no transaction for.
class DroppedResponseCounter : public fdds::LogConsumer {
 public:
  void Consume(const fdds::Log::Entry& e) override {
    if (e.message.find("transaction id wasn't registered") != std::string::npos) g_unknown_responses.fetch_add(1);
    if (e.kind == fdds::Log::Kind::Error) std::printf("fastdds error: %s\n", e.message.c_str());
  }
};

fdds::DomainParticipantQos tcp_qos(const std::string& name, uint16_t listening_port) {
  return rehab::fastdds_test::loopback_tcp_qos(name, listening_port, kClinicPort);
}

class Counter : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    rehab::msg::Heartbeat hb;
    fdds::SampleInfo si;
    while (reader->take_next_sample(&hb, &si) == ReturnCode_t::RETCODE_OK)
      if (si.valid_data) received.fetch_add(1);
  }
  std::atomic<int> received{0};
};

struct Client {
  fdds::DomainParticipant* participant = nullptr;
  Counter counter;
};

TEST(FastddsTcpLogicalPort, EveryClientOfTheListenerIsServedOverItsOwnConnection) {
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(sched_getcpu() < 0 ? 0 : sched_getcpu(), &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof(one), &one), 0) << "cannot pin the test to one CPU";
  fdds::Log::ClearConsumers();
  fdds::Log::RegisterConsumer(std::make_unique<DroppedResponseCounter>());
  fdds::Log::SetVerbosity(fdds::Log::Warning);

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipant* clinic = factory->create_participant(kDomain, tcp_qos("clinic", kClinicPort));
  ASSERT_NE(clinic, nullptr) << "cannot create the listening TCP participant (port " << kClinicPort << ")";
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  ASSERT_EQ(type.register_type(clinic), ReturnCode_t::RETCODE_OK);
  fdds::Topic* topic = clinic->create_topic(kTopic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  ASSERT_NE(topic, nullptr);
  fdds::DataWriterQos wq = fdds::DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  wq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  wq.history().depth = 1;
  fdds::DataWriter* writer = clinic->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)->create_datawriter(topic, wq);
  ASSERT_NE(writer, nullptr);

  rehab::msg::Heartbeat hb;
  hb.participant_id("clinic");
  hb.role("clinic");
  uint64_t seq = 0;
  int stranded = 0, served = 0;
  for (int round = 0; round < kRounds; ++round) {
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < kClients; ++i) {
      auto c = std::make_unique<Client>();
      c->participant = factory->create_participant(kDomain, tcp_qos("client-" + std::to_string(i), 0));
      ASSERT_NE(c->participant, nullptr) << "round " << round << ": cannot create client " << i;
      ASSERT_EQ(type.register_type(c->participant), ReturnCode_t::RETCODE_OK);
      fdds::Topic* t = c->participant->create_topic(kTopic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
      fdds::DataReaderQos rq = fdds::DATAREADER_QOS_DEFAULT;
      rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
      ASSERT_NE(c->participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT)->create_datareader(t, rq, &c->counter),
                nullptr);
      clients.push_back(std::move(c));
    }
    const auto start = Clock::now();
    auto all_served = [&] {
      for (const auto& c : clients)
        if (c->counter.received.load() == 0) return false;
      return true;
    };
    while (Clock::now() - start < kServedWithin && !all_served()) {
      hb.heartbeat_sequence(++seq);
      writer->write(&hb);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    for (int i = 0; i < kClients; ++i) {
      if (clients[static_cast<std::size_t>(i)]->counter.received.load() == 0) {
        ++stranded;
        std::printf("round %d: client-%d received nothing from the clinic in %lld s\n", round, i,
                    static_cast<long long>(kServedWithin.count()));
      } else {
        ++served;
      }
    }
    for (auto& c : clients) {
      c->participant->delete_contained_entities();
      factory->delete_participant(c->participant);
    }
  }
  clinic->delete_contained_entities();
  factory->delete_participant(clinic);
  fdds::Log::Flush();  // the log is consumed on its own thread
  std::printf("%d of %d clients served; %d logical-port responses dropped as unknown\n", served,
              kRounds * kClients, g_unknown_responses.load());
  EXPECT_EQ(g_unknown_responses.load(), 0)
      << "Fast DDS dropped open-logical-port responses whose transaction it had not recorded yet";
  EXPECT_EQ(stranded, 0) << "clients never heard the listener";
}

}  // namespace
