// Regression test of deploy/fastdds/patches/0021-tcp-send-never-blocks.patch:
// a TCP peer that stops reading does not stop a writer's other readers.
//
// Fast DDS 2.9.1 writes an RTPS message to a TCP connection with asio::write,
// which blocks until the peer has read enough, with no timeout, while the
// writer's mutex is held. A peer whose receive thread stops (here: its
// DataReader listener sleeping, as a slow application callback does; in the
// 50-home secure load, receive threads waiting for a mutex held by a thread
// blocked the same way towards the other side) fills its receive buffer and
// then the writer's send buffer: the writer's next write() blocks, and every
// other reader of that writer, every thread needing its mutex, waits until
// the peer reads again.
//
// One listening participant W with a best-effort DeviceStateBatch writer
// (64 samples, about 14 KB a message) and two TCP clients, S and H, each with
// a reader. Once both matched, S's listener sleeps kStall on its next sample
// (its TCP receive thread stops reading), and W writes kBurst batches, one
// every kPace. The burst must be written within kBurstLimit, well
// before the stall ends, and H must receive at least half of it meanwhile
// (best effort; it received all of it in our runs, 14 of 600 with 2.9.1).
// Then, after the stall, S must receive a new batch again: the connection
// kept its framing (a message is sent whole or not at all).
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
#include <fastrtps/attributes/LibrarySettingsAttributes.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

#include "rehab/msg/state_batchPubSubTypes.h"
#include "tests/fastdds/support/batch_listener.hpp"
#include "tests/fastdds/support/tcp_qos.hpp"
#include "tests/fastdds/support/wait.hpp"

namespace fdds = eprosima::fastdds::dds;
using ReturnCode_t = eprosima::fastrtps::types::ReturnCode_t;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr std::uint16_t kPort = 17621;
// Shorter than the TCP keep-alive timeout (15 s) and the leases (10 s): the
// peer stays connected and discovered through its stall.
constexpr auto kStall = 9s;
constexpr int kBurst = 600;
constexpr auto kPace = 5ms;
constexpr auto kBurstLimit = 6s;

using Listener = rehab::fastdds_test::BlockOnceListener;

struct Peer {
  fdds::DomainParticipant* participant = nullptr;
  fdds::DataWriter* writer = nullptr;
  fdds::DataReader* reader = nullptr;
};

fdds::Topic* make_topic(fdds::DomainParticipant* p) {
  return rehab::fastdds_test::make_batch_topic(p, "rehab/test_tcp_stalled_reader");
}

Peer make_reader(const char* name, Listener* listener) {
  Peer peer;
  peer.participant = fdds::DomainParticipantFactory::get_instance()->create_participant(
      0, rehab::fastdds_test::loopback_tcp_qos(name, 0, kPort));
  if (peer.participant == nullptr) return peer;
  fdds::Topic* topic = make_topic(peer.participant);
  fdds::DataReaderQos rq;
  rq.reliability().kind = fdds::BEST_EFFORT_RELIABILITY_QOS;
  rq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  rq.history().depth = 100;
  peer.reader = peer.participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT)
                    ->create_datareader(topic, rq, listener);
  return peer;
}

void destroy(Peer& peer) {
  if (peer.participant == nullptr) return;
  peer.participant->delete_contained_entities();
  fdds::DomainParticipantFactory::get_instance()->delete_participant(peer.participant);
  peer.participant = nullptr;
}

rehab::msg::DeviceStateBatch full_batch(std::uint64_t n) {
  rehab::msg::DeviceStateBatch b;
  b.device_id("stalled-reader-test");
  b.batch_sequence(n);
  b.samples().resize(rehab::msg::STATE_BATCH_MAX_SAMPLES);
  for (std::size_t i = 0; i < b.samples().size(); ++i) b.samples()[i].sequence_number(n * 64 + i);
  return b;
}

using rehab::fastdds_test::wait_until;

TEST(FastddsTcpStalledReader, AReaderThatStopsReadingDoesNotStopTheWriter) {
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
  // Three participants of one process must talk over TCP: intraprocess
  // delivery would run S's listener in W's writing thread.
  eprosima::fastrtps::LibrarySettingsAttributes lib;
  lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);
  Peer w;
  w.participant = fdds::DomainParticipantFactory::get_instance()->create_participant(
      0, rehab::fastdds_test::loopback_tcp_qos("stalled-reader-writer", kPort, 0));
  ASSERT_NE(w.participant, nullptr);
  fdds::DataWriterQos wq;
  wq.reliability().kind = fdds::BEST_EFFORT_RELIABILITY_QOS;
  wq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  wq.history().depth = 1;
  w.writer = w.participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)
                 ->create_datawriter(make_topic(w.participant), wq);
  ASSERT_NE(w.writer, nullptr);

  Listener stalled_listener(std::chrono::duration_cast<std::chrono::milliseconds>(kStall)),
      healthy_listener(std::chrono::milliseconds(0));
  Peer s = make_reader("stalled-reader-s", &stalled_listener);
  Peer h = make_reader("stalled-reader-h", &healthy_listener);
  ASSERT_NE(s.reader, nullptr);
  ASSERT_NE(h.reader, nullptr);

  fdds::PublicationMatchedStatus matched;
  ASSERT_TRUE(wait_until(
      [&] {
        w.writer->get_publication_matched_status(matched);
        return matched.current_count == 2;
      },
      30s))
      << "the writer matched " << matched.current_count << " of 2 readers";
  // Both receive before the stall (the connections work).
  std::uint64_t n = 0;
  ASSERT_TRUE(wait_until(
      [&] {
        rehab::msg::DeviceStateBatch b = full_batch(++n);
        w.writer->write(&b);
        return stalled_listener.received.load() > 0 && healthy_listener.received.load() > 0;
      },
      10s));

  stalled_listener.armed.store(true);
  const int healthy_before = healthy_listener.received.load();
  const auto burst_start = clk::now();
  for (int i = 0; i < kBurst && clk::now() - burst_start < kStall; ++i) {
    rehab::msg::DeviceStateBatch b = full_batch(++n);
    w.writer->write(&b);
    std::this_thread::sleep_for(kPace);
  }
  const auto burst = clk::now() - burst_start;
  // Let the healthy reader drain what it was sent.
  std::this_thread::sleep_for(500ms);
  const int healthy_during = healthy_listener.received.load() - healthy_before;
  const bool still_stalled = !stalled_listener.block_ended.load();
  std::printf("burst of %d written in %.2f s, the healthy reader received %d of it, the stalled reader %s\n", kBurst,
              std::chrono::duration<double>(burst).count(), healthy_during,
              still_stalled ? "still stalled" : "no longer stalled");
  EXPECT_LT(burst, kBurstLimit) << "writes blocked behind the stalled reader";
  EXPECT_GE(healthy_during, kBurst / 2) << "the healthy reader starved behind the stalled one";
  EXPECT_TRUE(still_stalled) << "the stall ended before the burst was measured: the test proved nothing";

  // After the stall, the stalled reader's connection still carries whole
  // messages.
  ASSERT_TRUE(wait_until([&] { return stalled_listener.block_ended.load(); }, kStall + 10s));
  const int stalled_after = stalled_listener.received.load();
  EXPECT_TRUE(wait_until(
      [&] {
        rehab::msg::DeviceStateBatch b = full_batch(++n);
        w.writer->write(&b);
        return stalled_listener.received.load() > stalled_after;
      },
      10s))
      << "the stalled reader received nothing after its stall: the connection lost its framing";

  destroy(s);
  destroy(h);
  destroy(w);
}

}  // namespace
