// DDS wrapper: runs inside a private network namespace (deploy/netns-exec).
#include "device/dds/dds.hpp"
#include <fastrtps/attributes/PublisherAttributes.h>
#include <fastrtps/attributes/SubscriberAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <regex>
#include <thread>
#include <utility>
#include <vector>

#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"

namespace rehab::dds {
namespace {

using namespace std::chrono_literals;

ParticipantOptions options(const std::string& profile, const std::string& file = {}, int domain = 0) {
  ParticipantOptions o;
  o.profile = profile;
  o.profiles_file = file;
  o.domain_id = domain;
  return o;
}

std::unique_ptr<Participant> make(const std::string& name, const std::string& profile = "rehab_local") {
  auto p = Participant::create({.domain_id = 0, .profiles_file = {}, .profile = profile, .name = name});
  EXPECT_TRUE(p) << (p ? "" : p.error().message);
  return p ? std::move(*p) : nullptr;
}

TEST(Dds, StateFlowsBetweenParticipantsInOrder) {
  auto pub = make("pub");
  auto sub = make("sub");
  ASSERT_TRUE(pub && sub);
  auto w = pub->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state");
  auto r = sub->reader<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state");
  ASSERT_TRUE(w && r);
  ASSERT_TRUE((*w)->wait_matched(1, 10s)) << "discovery on loopback failed";
  ASSERT_TRUE((*r)->wait_matched(1, 10s));
  msg::DeviceState s;
  s.device_id("dev-1");
  for (unsigned long long i = 1; i <= 200; ++i) {
    s.sequence_number(i);
    ASSERT_TRUE((*w)->write(s));
  }
  unsigned long long expect = 1;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (expect <= 200 && std::chrono::steady_clock::now() < end) {
    (*r)->wait(100ms);
    (*r)->take([&](const msg::DeviceState& got, const auto&) {
      EXPECT_EQ(got.sequence_number(), expect);
      EXPECT_EQ(got.device_id().to_string(), "dev-1");
      ++expect;
    });
  }
  EXPECT_EQ(expect, 201u) << "reliable keep-last 256: no sample lost";
}

TEST(Dds, TransientLocalReachesLateJoiner) {
  auto clinic = make("clinic");
  ASSERT_TRUE(clinic);
  auto w = clinic->writer<msg::PrescriptionPubSubType>(topic::kPrescription, "prescription");
  ASSERT_TRUE(w);
  msg::Prescription p;
  p.device_id("dev-1");
  p.prescription_id("rx-1");
  p.version(3);
  ASSERT_TRUE((*w)->write(p));
  // The device starts after the prescription was issued.
  auto device = make("device");
  ASSERT_TRUE(device);
  auto r = device->reader<msg::PrescriptionPubSubType>(topic::kPrescription, "prescription");
  ASSERT_TRUE(r);
  unsigned got = 0;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (got == 0 && std::chrono::steady_clock::now() < end) {
    (*r)->wait(100ms);
    (*r)->take([&](const msg::Prescription& rx, const auto&) { got = rx.version(); });
  }
  EXPECT_EQ(got, 3u);
}

// A writer knows which participants' readers it matched: the command goes
// out once the device's own reader matched (rehab-cmd), not merely any.
// The participant is learned from a sample the device wrote.
TEST(Dds, WriterTellsWhichParticipantsReadersMatched) {
  auto device = make("device");
  auto recorder = make("recorder");
  auto cmd = make("cmd");
  ASSERT_TRUE(device && recorder && cmd);
  auto info_w = device->writer<msg::DeviceInfoPubSubType>(topic::kDeviceInfo, "device_info");
  ASSERT_TRUE(info_w);
  msg::DeviceInfo info;
  info.device_id("dev-1");
  ASSERT_TRUE((*info_w)->write(info));
  auto info_r = cmd->reader<msg::DeviceInfoPubSubType>(topic::kDeviceInfo, "device_info");
  ASSERT_TRUE(info_r);
  eprosima::fastrtps::rtps::GuidPrefix_t writer_participant;
  bool got = false;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (!got && std::chrono::steady_clock::now() < end) {
    (*info_r)->wait(100ms);
    (*info_r)->take([&](const msg::DeviceInfo&, const fdds::SampleInfo& si) {
      writer_participant = participant_of(si);
      got = true;
    });
  }
  ASSERT_TRUE(got);
  EXPECT_EQ(writer_participant, device->native()->guid().guidPrefix);

  auto w = cmd->writer<msg::ExerciseCommandPubSubType>(topic::kCommand, "command");
  ASSERT_TRUE(w);
  // Only the recorder reads commands so far: matched, but not the device.
  auto rec_r = recorder->reader<msg::ExerciseCommandPubSubType>(topic::kCommand, "command");
  ASSERT_TRUE(rec_r);
  ASSERT_TRUE((*w)->wait_matched(1, 10s));
  (void)(*w)->matched();  // reading the status in between must not confuse the listener
  EXPECT_TRUE((*w)->wait_matched_participant(recorder->native()->guid().guidPrefix, 1s));
  EXPECT_FALSE((*w)->wait_matched_participant(writer_participant, 300ms));
  {
    auto dev_r = device->reader<msg::ExerciseCommandPubSubType>(topic::kCommand, "command");
    ASSERT_TRUE(dev_r);
    EXPECT_TRUE((*w)->wait_matched_participant(writer_participant, 10s));
  }
  // The device's reader is gone: unmatched again.
  EXPECT_TRUE(detail::wait_until([&] { return !(*w)->wait_matched_participant(writer_participant, 0ms); }, 10s));
  EXPECT_TRUE((*w)->wait_matched_participant(recorder->native()->guid().guidPrefix, 0ms));
}

// A reader of "device/*" attributes each sample to its writer's device
// partition and drops a sample whose key names another device, or whose
// writer is in no single device partition (DDS-Security binds partitions,
// not keys, to identities: docs/deployment.md section 2).
TEST(Dds, TakeFromDevicesAttributesByWriterPartition) {
  // One writer each: the device_state writer profile holds one instance.
  auto dev1 = make("dev-1");
  auto spoof = make("spoofer");
  auto both = make("two-partitions");
  auto clinic = make("clinic");
  ASSERT_TRUE(dev1 && spoof && both && clinic);
  auto w1 = dev1->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state",
                                                     {.partitions = {partition::device("dev-1")}});
  auto ws = spoof->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state",
                                                      {.partitions = {partition::device("dev-1")}});
  auto w2 = both->writer<msg::DeviceStatePubSubType>(
      topic::kDeviceState, "device_state", {.partitions = {partition::device("dev-1"), partition::device("dev-2")}});
  auto r = clinic->reader<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state",
                                                      {.partitions = {partition::kAllDevices}});
  ASSERT_TRUE(w1 && ws && w2 && r);
  ASSERT_TRUE((*r)->wait_matched(3, 10s));
  msg::DeviceState s;
  s.device_id("dev-1");
  s.sequence_number(1);
  ASSERT_TRUE((*w1)->write(s));  // attributed
  s.device_id("dev-2");
  s.sequence_number(2);
  ASSERT_TRUE((*ws)->write(s));  // key of another device than the partition's: dropped
  s.device_id("dev-1");
  s.sequence_number(3);
  ASSERT_TRUE((*w2)->write(s));  // writer in two device partitions: dropped
  std::vector<std::pair<std::string, unsigned long long>> got;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while ((got.size() + (*r)->dropped_foreign() < 3) && std::chrono::steady_clock::now() < end) {
    (*r)->wait(100ms);
    (*r)->take_from_devices([](const msg::DeviceState& m) { return m.device_id().to_string(); },
                            [&](const msg::DeviceState& m, const auto&, const std::string& device) {
                              got.emplace_back(device, m.sequence_number());
                            });
  }
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].first, "dev-1");
  EXPECT_EQ(got[0].second, 1u);
  EXPECT_EQ((*r)->dropped_foreign(), 2u);
}

TEST(Dds, DeviceIdsNamePartitions) {
  EXPECT_TRUE(partition::check_device_id("dev-1"));
  EXPECT_TRUE(partition::check_device_id("A.b_c-9"));
  for (const char* bad : {"", "dev*", "dev?", "dev/1", "dev 1", "[a]", "123456789012345678901234567890123"})
    EXPECT_FALSE(partition::check_device_id(bad)) << bad;
  EXPECT_EQ(partition::device_of({"device/dev-1"}), "dev-1");
  EXPECT_EQ(partition::device_of({"device/*"}), "");
  EXPECT_EQ(partition::device_of({"device/dev-1", "device/dev-2"}), "");
  EXPECT_EQ(partition::device_of({"clinic"}), "");
  EXPECT_EQ(partition::device_of({}), "");
}

TEST(Dds, ClearErrorsForBadConfiguration) {
  auto bad_profile = Participant::create(options("no_such_profile"));
  ASSERT_FALSE(bad_profile);
  EXPECT_NE(bad_profile.error().message.find("no_such_profile"), std::string::npos);
  auto bad_file = Participant::create(options("rehab_local", "/nonexistent/profiles.xml"));
  ASSERT_FALSE(bad_file);
  EXPECT_NE(bad_file.error().message.find("not found"), std::string::npos);
  auto bad_domain = Participant::create(options("rehab_local", {}, 999));
  ASSERT_FALSE(bad_domain);
  auto p = make("p");
  ASSERT_TRUE(p);
  auto w = p->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "no_such_endpoint_profile");
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("no_such_endpoint_profile"), std::string::npos);
}


// Fast DDS's default max_instances is 10: a keyed endpoint without limits of
// its own held only 10 devices (the clinic knew 10 of 50 in the load
// benchmark). Every endpoint profile of a topic keyed by device must hold
// a clinic's fleet.
TEST(DdsProfiles, KeyedEndpointsHoldMoreThanTenDevices) {
  namespace xp = eprosima::fastrtps::xmlparser;
  ASSERT_EQ(xp::XMLProfileManager::loadXMLFile(default_profiles_file()), xp::XMLP_ret::XML_OK) << default_profiles_file();
  for (const char* name : {"device_info", "fault", "session_event", "command", "prescription", "prescription_ack",
                           "session_summary", "recording_progress", "calibration_request", "calibration_result",
                           "calibration_progress",
                           "heartbeat"}) {
    eprosima::fastrtps::SubscriberAttributes sub;
    ASSERT_EQ(xp::XMLProfileManager::fillSubscriberAttributes(name, sub, false), xp::XMLP_ret::XML_OK) << name;
    EXPECT_GE(sub.topic.resourceLimitsQos.max_instances, 1024) << "reader profile " << name;
    EXPECT_GE(sub.topic.resourceLimitsQos.max_samples_per_instance, sub.topic.historyQos.depth) << name;
    eprosima::fastrtps::PublisherAttributes pub;
    ASSERT_EQ(xp::XMLProfileManager::fillPublisherAttributes(name, pub, false), xp::XMLP_ret::XML_OK) << name;
    EXPECT_GE(pub.topic.resourceLimitsQos.max_instances, 1024) << "writer profile " << name;
  }
  // Every reader profile in the file, the ones named above and any added
  // later: a reader holds one instance per device (or participant), so none
  // may fall back to Fast DDS's 10. The state readers keep their tuned
  // limits (256 devices).
  std::ifstream xml(default_profiles_file());
  const std::string text((std::istreambuf_iterator<char>(xml)), std::istreambuf_iterator<char>());
  const std::regex reader_profile(R"re(<data_reader\s+profile_name="([^"]+)")re");
  int readers = 0;
  for (std::sregex_iterator it(text.begin(), text.end(), reader_profile), end; it != end; ++it) {
    const std::string name = (*it)[1];
    eprosima::fastrtps::SubscriberAttributes sub;
    ASSERT_EQ(xp::XMLProfileManager::fillSubscriberAttributes(name, sub, false), xp::XMLP_ret::XML_OK) << name;
    EXPECT_GE(sub.topic.resourceLimitsQos.max_instances, 256) << "reader profile " << name;
    ++readers;
  }
  EXPECT_GE(readers, 14) << "reader profiles found in " << default_profiles_file();
}

}  // namespace
}  // namespace rehab::dds
