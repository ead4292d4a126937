// rehab-device --hardware canopen --can-if virtual, as a separate process
// (run inside deploy/netns-exec): the full CANopen stack with simulated CiA 402
// drives runs each robot through an exercise started by COMMAND_SET_MODE;
// DeviceState must show the motion and no fault, and SIGTERM exits 0.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "rehab/msg/devicePubSubTypes.h"
#include "device/dds/dds.hpp"
#include "tests/services/process.hpp"

namespace rdds = rehab::dds;
using namespace std::chrono_literals;
namespace msg = rehab::msg;

namespace {

std::string device_binary() { return rehab::testing::binary("rehab-device"); }

using rehab::testing::spawn;

using rehab::testing::wait_exit;

void run_robot(const std::string& robot) {
  const std::string id = "can-" + robot;
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-canopen-dds";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  // The device's endpoints live in its partition (the permissions model), in every profile.
  const rdds::EndpointOptions in_device{.partitions = {rdds::partition::device(id)}};
  auto cmd_w = (*p)->writer<msg::ExerciseCommandPubSubType>(rdds::topic::kCommand, "command", in_device);
  auto st_r = (*p)->reader<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", in_device);
  auto info_r = (*p)->reader<msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", in_device);
  ASSERT_TRUE(cmd_w && st_r && info_r);

  const pid_t pid = spawn({device_binary(), "--model", robot, "--hardware", "canopen", "--can-if", "virtual", "--device-id",
                           id, "--state-rate-hz", "100", "--duration-s", "30", "--rt", "try"});
  ASSERT_GT(pid, 0);

  // The device is up when its state arrives.
  bool up = false;
  msg::DeviceState first;
  const auto t_up = std::chrono::steady_clock::now() + 15s;
  while (!up && std::chrono::steady_clock::now() < t_up) {
    (*st_r)->wait(100ms);
    (*st_r)->take([&](const msg::DeviceState& s, const auto&) {
      if (s.device_id().to_string() != id) return;
      if (!up) first = s;
      up = true;
    });
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) FAIL() << "rehab-device exited with status " << status;
  }
  ASSERT_TRUE(up) << "no DeviceState from " << id;
  EXPECT_EQ(first.active_fault(), msg::FAULT_NONE);
  bool info = false;
  (*info_r)->take([&](const msg::DeviceInfo& i, const auto&) { info = info || i.device_id().to_string() == id; });

  // SET_MODE passive: the ULRR circle, the SPINDLE screwdriver profile. Re-sent until taken (discovery).
  msg::ExerciseCommand c;
  c.device_id(id);
  c.kind(msg::COMMAND_SET_MODE);
  c.issuer("test");
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  if (robot == "ulrr") {
    b.trajectory(msg::TRAJECTORY_CIRCLE);
  } else {
    b.trajectory(msg::TRAJECTORY_ADL_PROFILE);
    b.adl_task(msg::ADL_SCREWDRIVER);
  }
  b.repetitions(10);
  c.block(b);

  std::vector<double> q0(3), lo(3, 1e9), hi(3, -1e9);
  bool passive = false;
  std::uint64_t n = 0, faulted = 0;
  unsigned long long seq = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto last_send = t0 - 1s;
  while (std::chrono::steady_clock::now() - t0 < 8s) {
    if (!passive && std::chrono::steady_clock::now() - last_send > 500ms) {
      c.command_sequence(++seq);
      ASSERT_TRUE((*cmd_w)->write(c));
      last_send = std::chrono::steady_clock::now();
    }
    (*st_r)->wait(50ms);
    (*st_r)->take([&](const msg::DeviceState& s, const auto&) {
      if (s.device_id().to_string() != id) return;
      if (s.mode() == msg::EXERCISE_MODE_PASSIVE_TRAJECTORY) passive = true;
      if (!passive) return;
      ++n;
      if (s.active_fault() != msg::FAULT_NONE || s.safety() == msg::SAFETY_FAULT ||
          s.safety() == msg::SAFETY_PROTECTIVE_STOP || s.mode() == msg::EXERCISE_MODE_PROTECTIVE_STOP)
        ++faulted;
      for (std::size_t i = 0; i < 3; ++i) {
        const double v = robot == "ulrr" ? s.position_m()[i] : s.joint_position_si()[i];
        lo[i] = std::min(lo[i], v);
        hi[i] = std::max(hi[i], v);
      }
    });
  }
  EXPECT_TRUE(passive) << "the device never entered the passive mode";
  EXPECT_GT(n, 300u);
  EXPECT_EQ(faulted, 0u);
  double range = 0;
  for (std::size_t i = 0; i < 3; ++i) range = std::max(range, hi[i] - lo[i]);
  // ULRR: the handle moves centimetres along the circle; SPINDLE: the motors turn degrees.
  EXPECT_GT(range, robot == "ulrr" ? 0.02 : 0.05) << robot;
  std::printf("  %s over CANopen: %llu states in passive mode, largest excursion %.4f %s, %llu faulted\n",
              robot.c_str(), static_cast<unsigned long long>(n), range, robot == "ulrr" ? "m" : "rad",
              static_cast<unsigned long long>(faulted));

  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 15s), 0);
}

}  // namespace

TEST(CanopenDds, UlrrRunsAnExerciseOverCanopen) { run_robot("ulrr"); }
TEST(CanopenDds, SpindleRunsAnExerciseOverCanopen) { run_robot("spindle"); }

// --can-capture: the bus traffic of a running device in a pcap file (or a
// candump log); a file that cannot be created ends start-up with exit code 2,
// not a crash (the service's destructor ran without hardware).
TEST(CanopenDds, CaptureFlagWritesTheBusTraffic) {
  const std::string dir = "/tmp/rehab-can-capture-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  {
    const pid_t pid = spawn({device_binary(), "--model", "ulrr", "--hardware", "canopen", "--can-if", "virtual", "--device-id",
                             "cap-bad", "--can-capture", dir + "/missing/bus.pcap"});
    ASSERT_GT(pid, 0);
    EXPECT_EQ(wait_exit(pid, 15s), 64);  // EX_USAGE
  }
  for (const std::string format : {"pcap", "candump"}) {
    const std::string file = dir + "/bus." + format;
    const pid_t pid = spawn({device_binary(), "--model", "ulrr", "--hardware", "canopen", "--can-if", "virtual", "--device-id",
                             "cap-" + format, "--duration-s", "2", "--rt", "none", "--can-capture", file,
                             "--can-capture-format", format});
    ASSERT_GT(pid, 0);
    EXPECT_EQ(wait_exit(pid, 30s), 0);
    std::ifstream in(file, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (format == "pcap") {
      ASSERT_GE(bytes.size(), 24u);
      EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x4D);  // a1b23c4d: nanosecond pcap
      EXPECT_EQ(static_cast<unsigned char>(bytes[20]), 227);  // LINKTYPE_CAN_SOCKETCAN
      EXPECT_EQ((bytes.size() - 24) % 32, 0u);
      EXPECT_GT((bytes.size() - 24) / 32, 4000u) << "frames of 2 s at 1 kHz";
    } else {
      const auto lines = static_cast<std::size_t>(std::count(bytes.begin(), bytes.end(), '\n'));
      EXPECT_GT(lines, 4000u);
      EXPECT_NE(bytes.find(" virtual 080#\n"), std::string::npos) << "a SYNC line";
      EXPECT_EQ(bytes.rfind("(", 0), 0u);
    }
  }
  std::filesystem::remove_all(dir);
}
