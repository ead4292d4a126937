// RTPS interoperability: a Cyclone DDS publisher (built from the same IDL
// with idlc) and a Fast DDS subscriber meet on domain 0 with default
// discovery. Runs inside a private network namespace (label dds).
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <thread>

#include "devicePubSubTypes.h"
#include "device/dds/dds.hpp"

#ifndef REHAB_CYCLONE_PUBLISHER
#error "REHAB_CYCLONE_PUBLISHER must name the Cyclone publisher binary"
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

}  // namespace
}  // namespace rehab::dds
