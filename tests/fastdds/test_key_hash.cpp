// Regression test of deploy/fastdds/patches/0025-keyed-data-carries-its-key-hash.patch:
// a sample of a keyed topic is deserialized once by the reader, not twice.
//
// Fast DDS 2.9.1's writer sends the key hash it computed (PID_KEY_HASH in the
// DATA submessage's inline QoS) only to readers that expect inline QoS. Every
// other reader deserializes each sample of a keyed topic in its receive thread
// to compute the key hash before the sample enters its history
// (DataReaderHistory's compute_key_for_change), and again when the
// application takes it: in the device-state latency benchmark, 100
// deserializations for 50 samples, on the path from the control loop to the
// clinic. Readers that expect inline QoS are no way out: Cyclone DDS 0.10
// does not match them ("AARGH - it expects inline QoS" in its discovery trace,
// and test_interop receives nothing).
//
// Two participants of one process (intraprocess delivery off) over UDP on
// 127.0.0.1, a DeviceState writer with the platform's defaults and a reader
// that does not expect inline QoS, whose type counts its deserializations.
// The writer writes kSamples samples of kKeys devices; the reader must take
// every one, each with the instance handle the writer computed for its key,
// with exactly one deserialization per sample (the take's). 2.9.1: two.
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastrtps/attributes/LibrarySettingsAttributes.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <atomic>
#include <chrono>
#include <map>
#include <string>
#include <thread>

#include "rehab/msg/devicePubSubTypes.h"
#include "tests/fastdds/support/hook_transport.hpp"
#include "tests/fastdds/support/wait.hpp"

namespace fdds = eprosima::fastdds::dds;
using ReturnCode_t = eprosima::fastrtps::types::ReturnCode_t;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr int kKeys = 4;
constexpr int kSamples = 40;
constexpr const char* kTopic = "rehab/test_key_hash/device_state";

// The platform's DeviceState type, counting what the reader deserializes.
class CountingDeviceStateType : public rehab::msg::DeviceStatePubSubType {
 public:
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override {
    deserializations.fetch_add(1);
    return rehab::msg::DeviceStatePubSubType::deserialize(payload, data);
  }
  std::atomic<int> deserializations{0};
};

std::string device(int k) { return "kh-" + std::to_string(k); }

class KeyHash : public ::testing::Test {
 protected:
  void SetUp() override {
    fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
    // Participants of one process must talk over UDP: intraprocess delivery
    // hands the writer's change, key hash included, to the reader directly.
    eprosima::fastrtps::LibrarySettingsAttributes lib;
    lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
    eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);

    auto* f = fdds::DomainParticipantFactory::get_instance();
    reader_p_ = f->create_participant(0, rehab::fastdds_test::loopback_udp_qos("key-hash-reader", 0, 2, nullptr));
    writer_p_ = f->create_participant(0, rehab::fastdds_test::loopback_udp_qos("key-hash-writer", 1, 2, nullptr));
    ASSERT_NE(reader_p_, nullptr);
    ASSERT_NE(writer_p_, nullptr);

    counting_ = new CountingDeviceStateType();
    fdds::TypeSupport rt(counting_);  // owns it
    ASSERT_EQ(rt.register_type(reader_p_), ReturnCode_t::RETCODE_OK);
    fdds::TypeSupport wt(new rehab::msg::DeviceStatePubSubType());
    ASSERT_EQ(wt.register_type(writer_p_), ReturnCode_t::RETCODE_OK);
    auto* rtopic = reader_p_->create_topic(kTopic, rt.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    auto* wtopic = writer_p_->create_topic(kTopic, wt.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    ASSERT_NE(rtopic, nullptr);
    ASSERT_NE(wtopic, nullptr);

    fdds::DataReaderQos rq;
    rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
    rq.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
    rq.expects_inline_qos(false);  // the default, and what the platform's readers have
    rq.data_sharing().off();
    reader_ = reader_p_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT)->create_datareader(rtopic, rq);
    fdds::DataWriterQos wq;
    wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
    wq.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
    wq.data_sharing().off();
    writer_ = writer_p_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)->create_datawriter(wtopic, wq);
    ASSERT_NE(reader_, nullptr);
    ASSERT_NE(writer_, nullptr);
  }

  void TearDown() override {
    auto* f = fdds::DomainParticipantFactory::get_instance();
    for (auto* p : {writer_p_, reader_p_}) {
      if (p == nullptr) continue;
      p->delete_contained_entities();
      f->delete_participant(p);
    }
  }

  fdds::DomainParticipant* reader_p_ = nullptr;
  fdds::DomainParticipant* writer_p_ = nullptr;
  fdds::DataReader* reader_ = nullptr;
  fdds::DataWriter* writer_ = nullptr;
  CountingDeviceStateType* counting_ = nullptr;
};

TEST_F(KeyHash, EachSampleOfAKeyedTopicIsDeserializedOnceByTheReader) {
  ASSERT_TRUE(rehab::fastdds_test::wait_until(
      [&] { return rehab::fastdds_test::pair_matched(writer_, reader_); }, 15s, 50ms))
      << "writer and reader did not match over UDP on 127.0.0.1";

  // The writer's instance handles: what the reader must file each sample under.
  std::map<std::string, fdds::InstanceHandle_t> writer_handle;
  rehab::msg::DeviceState s;
  for (int k = 0; k < kKeys; ++k) {
    s.device_id() = device(k);
    writer_handle[device(k)] = writer_->register_instance(&s);
    ASSERT_TRUE(writer_handle[device(k)].isDefined());
  }
  for (int i = 0; i < kSamples; ++i) {
    s.device_id() = device(i % kKeys);
    s.sequence_number(static_cast<unsigned long long>(i));
    ASSERT_TRUE(writer_->write(&s));
    std::this_thread::sleep_for(2ms);
  }

  int taken = 0;
  int wrong_handle = 0;
  const auto end = clk::now() + 10s;
  while (taken < kSamples && clk::now() < end) {
    fdds::SampleInfo info;
    rehab::msg::DeviceState got;
    if (reader_->take_next_sample(&got, &info) != ReturnCode_t::RETCODE_OK) {
      std::this_thread::sleep_for(5ms);
      continue;
    }
    if (!info.valid_data) continue;
    ++taken;
    if (info.instance_handle != writer_handle[got.device_id().to_string()]) ++wrong_handle;
  }
  ASSERT_EQ(taken, kSamples);
  EXPECT_EQ(wrong_handle, 0) << "samples filed under another instance than the writer's";
  // One per sample, the take's. Without the key hash: one more in the
  // receive thread, kSamples * 2.
  EXPECT_EQ(counting_->deserializations.load(), kSamples)
      << "the reader deserialized each sample "
      << static_cast<double>(counting_->deserializations.load()) / kSamples << " times";
}

}  // namespace
