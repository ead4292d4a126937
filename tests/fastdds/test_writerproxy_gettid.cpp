// Regression test of the gettid-per-sample cost of Fast DDS 2.9.1
// (deploy/fastdds/patches/0006-writerproxy-no-gettid-per-sample.patch).
//
// WriterProxy's mutex-owner assertions called syscall(__NR_gettid) in the
// methods the receive path and take() run for every sample, in every build
// that keeps assertions (Debian's and ours): several system calls per
// sample, 60 % of rehab-recorder's system calls under load. This test
// counts the gettid calls Fast DDS makes through syscall() (this executable
// defines syscall(), which the library's calls resolve to) while one
// reliable writer sends kSamples samples to a reader of another participant
// of this process, which takes them all. Unpatched: at least one call per
// sample (twelve with our build before the patch, rehab.3); patched: none.
// Inside deploy/netns-exec (ctest label dds).
#include <dlfcn.h>
#include <gtest/gtest.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdarg>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastrtps/types/TypesBase.h>

#include "rehab/msg/devicePubSubTypes.h"

namespace {
std::atomic<long> g_gettid_calls{0};
}  // namespace

// Every syscall() of the process (Fast DDS's included) comes here: gettid is
// counted and answered by glibc's gettid(), which does not call syscall();
// anything else goes on to glibc's syscall() with the six argument registers.
extern "C" long int syscall(long int number, ...) noexcept {
  if (number == SYS_gettid) {
    g_gettid_calls.fetch_add(1, std::memory_order_relaxed);
    return gettid();
  }
  va_list ap;
  va_start(ap, number);
  long a[6];
  for (auto& x : a) x = va_arg(ap, long);
  va_end(ap);
  using Real = long (*)(long, ...);
  static const auto real = reinterpret_cast<Real>(dlsym(RTLD_NEXT, "syscall"));
  return real(number, a[0], a[1], a[2], a[3], a[4], a[5]);
}

namespace {

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;
constexpr int kSamples = 500;

TEST(FastddsWriterProxy, ReceivingAndTakingSamplesMakesNoGettidCalls) {
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipant* a = factory->create_participant(23, fdds::PARTICIPANT_QOS_DEFAULT);
  fdds::DomainParticipant* b = factory->create_participant(23, fdds::PARTICIPANT_QOS_DEFAULT);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  ASSERT_EQ(type.register_type(a), ReturnCode_t::RETCODE_OK);
  ASSERT_EQ(type.register_type(b), ReturnCode_t::RETCODE_OK);
  fdds::Topic* ta = a->create_topic("gettid_test", type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::Topic* tb = b->create_topic("gettid_test", type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::DataWriterQos wq = fdds::DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  wq.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
  wq.resource_limits().max_samples = kSamples;
  wq.resource_limits().max_instances = 1;
  wq.resource_limits().max_samples_per_instance = kSamples;  // one instance: Fast DDS's default is 400
  fdds::DataWriter* writer = a->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)->create_datawriter(ta, wq);
  fdds::DataReaderQos rq = fdds::DATAREADER_QOS_DEFAULT;
  rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  rq.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
  rq.resource_limits().max_samples = kSamples;
  rq.resource_limits().max_instances = 1;
  rq.resource_limits().max_samples_per_instance = kSamples;
  fdds::DataReader* reader = b->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT)->create_datareader(tb, rq);
  ASSERT_NE(writer, nullptr);
  ASSERT_NE(reader, nullptr);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  fdds::PublicationMatchedStatus matched;
  while ((writer->get_publication_matched_status(matched), matched.current_count) < 1 &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(matched.current_count, 1) << "the reader did not match in 20 s";
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the reader's side of the match

  const long before = g_gettid_calls.load();
  rehab::msg::Heartbeat hb;
  hb.participant_id("gettid");
  int taken = 0;
  for (int i = 0; i < kSamples; ++i) {
    hb.heartbeat_sequence(static_cast<uint64_t>(i + 1));
    ASSERT_TRUE(writer->write(&hb));
  }
  fdds::SampleInfo si;
  while (taken < kSamples && std::chrono::steady_clock::now() < deadline) {
    if (reader->take_next_sample(&hb, &si) == ReturnCode_t::RETCODE_OK) {
      taken += si.valid_data ? 1 : 0;
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  const long calls = g_gettid_calls.load() - before;
  EXPECT_EQ(taken, kSamples);
  EXPECT_LT(calls, kSamples / 10) << calls << " gettid calls for " << kSamples << " samples";
  std::printf("%ld gettid calls for %d samples received and taken\n", calls, taken);
  a->delete_contained_entities();
  b->delete_contained_entities();
  factory->delete_participant(a);
  factory->delete_participant(b);
}

}  // namespace
