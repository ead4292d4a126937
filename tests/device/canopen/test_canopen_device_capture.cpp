// The bus capture (--can-capture) of a demo exercise over CANopen, read by
// tshark's CANopen dissector and by can-utils; no allocation per cycle with
// the capture on.
#include <gtest/gtest.h>

#include <linux/can.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "tests/device/canopen/canopen_device_rig.hpp"
#include "tests/support/alloc_counter.hpp"

using namespace rehab;
using namespace rehab::control;
using namespace rehab::canopen_device_test;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("rehab-can-" + std::to_string(::getpid()) + "-" + name)).string();
}

bool have_tool(const char* name) { return std::system((std::string("command -v ") + name + " >/dev/null 2>&1").c_str()) == 0; }

// Runs a shell command; its stdout lines.
std::vector<std::string> run_lines(const std::string& cmd, int* status = nullptr) {
  std::vector<std::string> out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[512];
  std::string line;
  while (std::fgets(buf, sizeof buf, p)) {
    line += buf;
    if (!line.empty() && line.back() == '\n') {
      line.pop_back();
      out.push_back(line);
      line.clear();
    }
  }
  const int st = ::pclose(p);
  if (status) *status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

// The SPINDLE demo plan over CANopen with the bus captured (at least its
// passive block), then an over-current on node 2 and its re-arm (EMCY and
// error-reset EMCY), on a simulated clock. Returns the frames written.
std::uint64_t capture_demo(const co::CaptureOptions& capture, std::string& why) {
  auto params = sim::default_sim_params(DeviceModel::kSpindle);
  params.seed = params.patient.seed = 7;
  std::uint64_t written = 0;
  {
    CanRig r(on_simulated_clock, DeviceModel::kSpindle, params, {}, false, capture);
    if (!r.ok) {
      why = r.message;
      return 0;
    }
    const auto blocks = run_demo(r, DeviceModel::kSpindle, why);
    if (blocks.empty()) return 0;
    if (blocks.size() < 3) {
      // An interaction block may end in a safety stop with position drives (docs/canopen.md):
      // the capture goes on through the stop, the fault and the re-arm below.
      std::printf("  [ measured ] the plan stopped in block %zu: %s\n", blocks.size(), why.c_str());
      why.clear();
    }
    r.drive(1).inject(co::SimFault::over_current);
    r.run(0.3);
    r.command(CommandKind::kRearm);
    r.run(0.3);
    rehab::can::CanCapture* cap = r.bus().capture();
    if (cap == nullptr) {
      why = "no capture";
      return 0;
    }
    if (cap->dropped() != 0) why = "dropped " + std::to_string(cap->dropped()) + " frames";
    r.sys->shutdown();
    if (auto c = cap->close(); !c) why = c.error().message;
    written = cap->written();
    EXPECT_EQ(written, cap->recorded());
  }
  return written;
}

}  // namespace

// The capture of a full demo exercise, decoded by tshark's CANopen dissector
// (Debian 12's tshark 4.0 enables it for SocketCAN frames with
// "-d can.subdissector,canopen"): every service is recognised, nothing is malformed.
TEST(CanopenCapture, DemoExercisePcapDecodesAsCanopenInTshark) {
  if (!have_tool("tshark")) GTEST_SKIP() << "tshark is not installed (deploy/install-deps installs it)";
  const std::string pcap = temp_path("demo.pcap");
  std::string why;
  const std::uint64_t written = capture_demo({pcap, rehab::can::CaptureFormat::pcap}, why);
  ASSERT_GT(written, 10000u) << why;
  EXPECT_TRUE(why.empty()) << why;
  int st = -1;
  const std::string tshark = "tshark -n -r '" + pcap + "' -d can.subdissector,canopen 2>/dev/null";
  const auto info = run_lines(tshark + " -T fields -e _ws.col.Protocol -e _ws.col.Info", &st);
  ASSERT_EQ(st, 0);
  EXPECT_EQ(info.size(), written) << "tshark read a different number of frames";
  std::size_t nmt = 0, sync = 0, sdo = 0, pdo = 0, heartbeat = 0, bootup = 0, emcy = 0, other = 0;
  for (const auto& l : info) {
    if (l.rfind("CANopen\t", 0) != 0) ++other;
    else if (l.find("\tNMT Error Control") != std::string::npos) {
      (l.find("Boot-up") != std::string::npos ? bootup : heartbeat)++;
    } else if (l.find("\tNMT") != std::string::npos) ++nmt;
    else if (l.find("\tSYNC") != std::string::npos) ++sync;
    else if (l.find("SDO") != std::string::npos) ++sdo;
    else if (l.find("PDO") != std::string::npos) ++pdo;
    else if (l.find("\tEMCY") != std::string::npos) ++emcy;
    else ++other;
  }
  std::printf("  [ measured ] %llu frames: NMT %zu, SYNC %zu, SDO %zu, PDO %zu, heartbeat %zu, boot-up %zu, EMCY %zu, "
              "other %zu\n",
              static_cast<unsigned long long>(written), nmt, sync, sdo, pdo, heartbeat, bootup, emcy, other);
  EXPECT_GT(nmt, 0u);
  EXPECT_GT(sync, 1000u);
  EXPECT_GT(sdo, 100u);
  EXPECT_GT(pdo, 3000u);
  EXPECT_GT(heartbeat, 100u);
  EXPECT_GE(bootup, 3u);
  EXPECT_GE(emcy, 2u);  // the over-current and its error reset
  EXPECT_EQ(other, 0u) << "frames tshark did not take for CANopen";
  const auto bad = run_lines(tshark + " -Y '_ws.malformed || _ws.expert.severity >= error'", &st);
  EXPECT_EQ(st, 0);
  EXPECT_TRUE(bad.empty()) << bad.size() << " malformed frames, first: " << bad.front();
  // Time stamps in order (the writer reorders frames the master read late).
  const auto times = run_lines(tshark + " -T fields -e frame.time_epoch");
  double prev = 0;
  std::size_t backwards = 0;
  for (const auto& t : times) {
    const double v = std::atof(t.c_str());
    backwards += v < prev;
    prev = v;
  }
  EXPECT_EQ(backwards, 0u);
  std::filesystem::remove(pcap);
}

// The candump log of the same exercise: every line parses with can-utils
// (log2long needs no CAN socket), and canplayer accepts it in a dry run
// (it prints instead of sending with "stdout=<interface>", but it opens a CAN socket first).
TEST(CanopenCapture, DemoExerciseCandumpLogIsReadByCanUtils) {
  if (!have_tool("log2long") || !have_tool("canplayer")) {
    GTEST_SKIP() << "can-utils is not installed (deploy/install-deps installs it)";
  }
  const std::string log = temp_path("demo.log");
  std::string why;
  const std::uint64_t written = capture_demo({log, rehab::can::CaptureFormat::candump}, why);
  ASSERT_GT(written, 10000u) << why;
  int st = -1;
  const auto lines = run_lines("log2long < '" + log + "'", &st);
  EXPECT_EQ(st, 0) << "log2long refused the log";
  EXPECT_EQ(lines.size(), written);
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines.front().find("virtual"), std::string::npos) << lines.front();
  const int fd = ::socket(AF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) {
    const std::string e = std::strerror(errno);
    std::filesystem::remove(log);
    GTEST_SKIP() << "canplayer dry run skipped: this kernel has no SocketCAN (socket(AF_CAN): " << e
                 << "); log2long read all " << written << " lines";
  }
  ::close(fd);
  const auto played = run_lines("canplayer -I '" + log + "' -t stdout=virtual", &st);
  EXPECT_EQ(st, 0) << "canplayer refused the log";
  EXPECT_EQ(played.size(), written);
  std::filesystem::remove(log);
}

// The control cycle over CANopen allocates nothing, also with the bus
// captured: frames go through the SPSC queue to the capture's writer thread,
// which allocates nothing per frame either (the counter is process-wide).
TEST(CanopenCapture, CycleWithCaptureAllocatesNothing) {
  const std::string pcap = temp_path("alloc.pcap");
  CanRig r(on_simulated_clock, DeviceModel::kUlrr, std::nullopt, {}, false, {pcap, rehab::can::CaptureFormat::pcap});
  ASSERT_TRUE(r.ok) << r.message;
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.0);  // warm-up: queues, stdio buffer, the writer's heap
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const std::uint64_t written0 = r.bus().capture()->written();
  FaultRecord f;
  SessionEventRecord s;
  CommandAck a;
  StateSample x;
  const Plan* p;
  const std::uint64_t before = rehab::testing::allocations();
  for (int k = 0; k < 3000; ++k) {
    r.t_ns += kPeriodNs;
    CycleInfo ci;
    ci.cycle = r.cycle++;
    ci.period_ns = kPeriodNs;
    ci.scheduled_ns = ci.woke_ns = r.t_ns;
    (void)r.ctl->cycle(ci);
    while (r.link.faults.try_pop(f)) {
    }
    while (r.link.sessions.try_pop(s)) {
    }
    while (r.link.acks.try_pop(a)) {
    }
    while (r.link.state.try_pop(x)) {
    }
    while (r.link.retired.try_pop(p)) {
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the writer catches up (its reorder window)
  const std::uint64_t allocs = rehab::testing::allocations() - before;
  EXPECT_EQ(allocs, 0u);
  EXPECT_TRUE(r.ctl->in_session());
  EXPECT_GT(r.bus().capture()->written(), written0 + 3000u * 7u) << "the capture wrote the cycles' frames meanwhile";
  EXPECT_EQ(r.bus().capture()->dropped(), 0u);
  r.sys->shutdown();
  std::filesystem::remove(pcap);
}
