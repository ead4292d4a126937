// RTPS interoperability with Cyclone DDS (its publisher and subscriber built
// from the same IDL with idlc), both directions, on domain 0 with default
// discovery. Runs inside a private network namespace (label dds).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>

#include "devicePubSubTypes.h"
#include "device/dds/dds.hpp"

#if !defined(REHAB_CYCLONE_PUBLISHER) || !defined(REHAB_CYCLONE_SUBSCRIBER)
#error "REHAB_CYCLONE_PUBLISHER and REHAB_CYCLONE_SUBSCRIBER must name the Cyclone binaries"
#endif

namespace rehab::dds {
namespace {

using namespace std::chrono_literals;

TEST(Interop, FastDdsReceivesCycloneDeviceState) {
  ParticipantOptions o;
  o.profile = "rehab_default";  // built-in transports and multicast discovery, as Cyclone's defaults
  auto p = Participant::create(o);
  ASSERT_TRUE(p) << p.error().message;
  auto r = (*p)->reader<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state");
  ASSERT_TRUE(r) << r.error().message;

  constexpr int kCount = 50;
  std::thread pub([] {
    const std::string cmd = std::string(REHAB_CYCLONE_PUBLISHER) + " cyclone-dev " + std::to_string(kCount);
    EXPECT_EQ(std::system(cmd.c_str()), 0);
  });
  unsigned long long last = 0;
  int received = 0;
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (last < kCount && std::chrono::steady_clock::now() < end) {
    (*r)->wait(100ms);
    (*r)->take([&](const msg::DeviceState& s, const auto&) {
      EXPECT_EQ(s.device_id().to_string(), "cyclone-dev");
      EXPECT_EQ(s.mode(), msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
      EXPECT_DOUBLE_EQ(s.force_N()[2], -2.5);
      EXPECT_DOUBLE_EQ(s.joint_position_si()[0], 0.001 * static_cast<double>(s.sequence_number()));
      last = s.sequence_number();
      ++received;
    });
  }
  pub.join();
  EXPECT_EQ(last, static_cast<unsigned long long>(kCount));
  EXPECT_GT(received, kCount / 2);
}

// The other direction: the platform's device_state writer, whose DATA
// submessages carry the key hash in their inline QoS (patch 0025), and a
// Cyclone DDS reader, which must take every sample in order, fields intact.
TEST(Interop, CycloneReceivesFastDdsDeviceState) {
  ParticipantOptions o;
  o.profile = "rehab_default";
  auto p = Participant::create(o);
  ASSERT_TRUE(p) << p.error().message;
  auto w = (*p)->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state");
  ASSERT_TRUE(w) << w.error().message;

  constexpr int kCount = 50;
  const std::string cmd = std::string(REHAB_CYCLONE_SUBSCRIBER) + " fastdds-dev " + std::to_string(kCount) + " 20";
  // Closed (and waited for) however the test ends; the subscriber exits by
  // itself within its 20 s.
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(::popen(cmd.c_str(), "r"), ::pclose);
  ASSERT_NE(pipe, nullptr);
  FILE* sub = pipe.get();
  ASSERT_TRUE((*w)->wait_matched(1, 10s)) << "the Cyclone reader did not match";
  // Write once the Cyclone reader has matched the writer too: its first line.
  std::string out;
  char line[256];
  while (out.find("matched") == std::string::npos && std::fgets(line, sizeof line, sub) != nullptr) out += line;
  ASSERT_NE(out.find("cyclone_subscriber: matched"), std::string::npos) << out;
  msg::DeviceState s;
  s.device_id() = "fastdds-dev";
  s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  s.force_N()[2] = -2.5;
  for (int i = 1; i <= kCount; ++i) {
    s.sequence_number(static_cast<unsigned long long>(i));
    s.joint_position_si()[0] = 0.001 * i;
    ASSERT_TRUE((*w)->write(s));
    std::this_thread::sleep_for(2ms);
  }
  while (std::fgets(line, sizeof line, sub) != nullptr) out += line;
  const int status = ::pclose(pipe.release());
  EXPECT_EQ(status, 0) << out;
  EXPECT_NE(out.find("received 50, last sequence 50, out of order 0, wrong fields 0"), std::string::npos) << out;
}

}  // namespace
}  // namespace rehab::dds
