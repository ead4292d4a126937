// Regression test of deploy/fastdds/patches/0024-tcp-receive-connections-concurrently.patch:
// a message whose processing blocks on one TCP connection does not stop the
// messages arriving on another connection to the same listening port.
//
// With TCP every connection has its own receive thread, but all of them
// deliver to the one receiver of a logical port, and Fast DDS 2.9.1 holds that
// receiver's mutex for the whole processing of a message (decryption, the
// readers' listeners, handshake steps, synchronous sends). One connection's
// slow message holds up every other connection's: in the 50-home secure
// start-up, 47-49 of the clinic's TCP receive threads waited for that mutex.
//
// One listening participant L with two readers, of topics "a" and "b", and
// two TCP clients, A and B (no listening port, L their only peer), A with a
// writer of "a", B with a writer of "b". Once everything matched and both
// topics delivered, L's reader of "a" blocks kBlock in its listener on A's
// next sample (A's connection's receive thread is inside the listener); then
// B writes kSamples samples of "b", which L must receive within kBound, well
// before the block ends. With 2.9.1 they arrive only after it.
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
#include <cstdio>
#include <string>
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

constexpr std::uint16_t kPort = 17641;
// Below the leases (10 s) and the TCP keep-alive timeout: A stays discovered
// and connected through the block.
constexpr auto kBlock = 6s;
constexpr int kSamples = 20;
constexpr auto kPace = 10ms;
// B's samples are written in about kSamples * kPace = 0.2 s; they must all be
// received within this of the first write, a third of the block.
constexpr auto kBound = 2s;
constexpr const char* kTopicA = "rehab/test_tcp_receive_concurrent/a";
constexpr const char* kTopicB = "rehab/test_tcp_receive_concurrent/b";

using Listener = rehab::fastdds_test::BlockOnceListener;
using rehab::fastdds_test::make_batch_topic;

fdds::DataReaderQos reader_qos() {
  fdds::DataReaderQos q;
  q.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  q.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  q.history().depth = 100;
  q.data_sharing().off();
  return q;
}

fdds::DataWriterQos writer_qos() {
  fdds::DataWriterQos q;
  q.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  q.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  q.history().depth = 100;
  q.data_sharing().off();
  return q;
}

struct Client {
  fdds::DomainParticipant* participant = nullptr;
  fdds::DataWriter* writer = nullptr;
};

Client make_client(const char* name, const char* topic) {
  Client c;
  c.participant = fdds::DomainParticipantFactory::get_instance()->create_participant(
      0, rehab::fastdds_test::loopback_tcp_qos(name, 0, kPort));
  if (c.participant == nullptr) return c;
  c.writer = c.participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)
                 ->create_datawriter(make_batch_topic(c.participant, topic), writer_qos());
  return c;
}

void destroy(fdds::DomainParticipant*& p) {
  if (p == nullptr) return;
  p->delete_contained_entities();
  fdds::DomainParticipantFactory::get_instance()->delete_participant(p);
  p = nullptr;
}

void write(fdds::DataWriter* w, const char* device, std::uint64_t n) {
  rehab::msg::DeviceStateBatch b;
  b.device_id(device);
  b.batch_sequence(n);
  w->write(&b);
}

using rehab::fastdds_test::wait_until;

TEST(FastddsTcpReceiveConcurrent, ABlockedConnectionDoesNotStopAnother) {
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
  // Participants of one process must talk over TCP, not intraprocess.
  eprosima::fastrtps::LibrarySettingsAttributes lib;
  lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);

  fdds::DomainParticipant* l = fdds::DomainParticipantFactory::get_instance()->create_participant(
      0, rehab::fastdds_test::loopback_tcp_qos("receive-concurrent-l", kPort, 0));
  ASSERT_NE(l, nullptr);
  Listener listener_a(std::chrono::duration_cast<std::chrono::milliseconds>(kBlock)),
      listener_b(std::chrono::milliseconds(0));
  fdds::Subscriber* sub = l->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  fdds::DataReader* reader_a = sub->create_datareader(make_batch_topic(l, kTopicA), reader_qos(), &listener_a);
  fdds::DataReader* reader_b = sub->create_datareader(make_batch_topic(l, kTopicB), reader_qos(), &listener_b);
  ASSERT_NE(reader_a, nullptr);
  ASSERT_NE(reader_b, nullptr);

  Client a = make_client("receive-concurrent-a", kTopicA);
  Client b = make_client("receive-concurrent-b", kTopicB);
  ASSERT_NE(a.writer, nullptr);
  ASSERT_NE(b.writer, nullptr);

  fdds::SubscriptionMatchedStatus ma, mb;
  fdds::PublicationMatchedStatus pa, pb;
  ASSERT_TRUE(wait_until(
      [&] {
        reader_a->get_subscription_matched_status(ma);
        reader_b->get_subscription_matched_status(mb);
        a.writer->get_publication_matched_status(pa);
        b.writer->get_publication_matched_status(pb);
        return ma.current_count == 1 && mb.current_count == 1 && pa.current_count == 1 && pb.current_count == 1;
      },
      20s))
      << "matched: L's readers " << ma.current_count << " and " << mb.current_count << ", the writers "
      << pa.current_count << " and " << pb.current_count;

  // Both connections deliver before the block.
  std::uint64_t na = 0, nb = 0;
  ASSERT_TRUE(wait_until(
      [&] {
        write(a.writer, "a", ++na);
        write(b.writer, "b", ++nb);
        return listener_a.received.load() > 0 && listener_b.received.load() > 0;
      },
      10s, 100ms))
      << "no delivery before the block: a " << listener_a.received.load() << ", b " << listener_b.received.load();
  // Settle: what was written so far is received (reliable), nothing pending.
  ASSERT_TRUE(wait_until(
      [&] {
        return listener_a.received.load() == static_cast<int>(na) &&
               listener_b.received.load() == static_cast<int>(nb);
      },
      5s));

  // A's next sample blocks its connection's receive thread at L.
  listener_a.armed.store(true);
  write(a.writer, "a", ++na);
  ASSERT_TRUE(wait_until([&] { return listener_a.blocking.load(); }, 5s, 5ms))
      << "A's sample did not reach L's listener";

  const int b_before = listener_b.received.load();
  const auto start = clk::now();
  for (int i = 0; i < kSamples; ++i) {
    write(b.writer, "b", ++nb);
    std::this_thread::sleep_for(kPace);
  }
  const bool all_in_time =
      wait_until([&] { return listener_b.received.load() - b_before >= kSamples; }, kBound, 5ms);
  const auto took = clk::now() - start;
  const bool still_blocked = listener_a.blocking.load();
  std::printf("B's %d samples: %d received in %.2f s, A's connection %s\n", kSamples,
              listener_b.received.load() - b_before, std::chrono::duration<double>(took).count(),
              still_blocked ? "still blocked" : "no longer blocked");
  EXPECT_TRUE(all_in_time) << "B's samples waited behind A's blocked message: " << listener_b.received.load() - b_before
                           << " of " << kSamples << " in " << std::chrono::duration<double>(took).count() << " s";
  EXPECT_TRUE(!all_in_time || still_blocked) << "the block ended before B's samples were counted: proved nothing";

  // The blocked connection carries A's samples again afterwards.
  ASSERT_TRUE(wait_until([&] { return listener_a.block_ended.load(); }, kBlock + 5s));
  const int a_after = listener_a.received.load();
  EXPECT_TRUE(wait_until(
      [&] {
        write(a.writer, "a", ++na);
        return listener_a.received.load() > a_after;
      },
      5s, 100ms))
      << "A's connection delivered nothing after the block";
  // And B's samples all arrived, late or not.
  EXPECT_TRUE(wait_until([&] { return listener_b.received.load() - b_before >= kSamples; }, 5s));

  destroy(a.participant);
  destroy(b.participant);
  destroy(l);
}

}  // namespace
