// End to end over DDS (run inside deploy/netns-exec), both robots at once:
// rehab-device (sim SPINDLE and sim ULRR) + one rehab-calibrate mocap-sim per
// device (true home-posture offsets injected) + one rehab-calibrate serve.
// A CalibrationRequest per device yields a CalibrationResult that recovers
// every injected offset; ACCEPT_CALIBRATION (rehab-cmd) makes the device
// report the version and offsets in DeviceInfo; a result whose offsets move
// too far is refused with the reason in a FaultEvent notice; ROLLBACK
// returns to version 0. serve handles the two requests one after the other;
// the test checks SPINDLE on the device while serve captures the ULRR.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "rehab/msg/calibrationPubSubTypes.h"
#include "rehab/msg/calibration_progressPubSubTypes.h"
#include "rehab/msg/devicePubSubTypes.h"
#include "device/dds/dds.hpp"
#include "tests/services/process.hpp"

namespace rdds = rehab::dds;
namespace msg = rehab::msg;
using namespace std::chrono_literals;

namespace {

std::string bin(const std::string& name) { return rehab::testing::binary(name); }

using rehab::testing::spawn;

int finish(pid_t pid, std::chrono::seconds timeout) {
  if (pid <= 0) return -3;
  kill(pid, SIGTERM);
  const auto end = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (std::chrono::steady_clock::now() < end) {
    if (waitpid(pid, &status, WNOHANG) == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::this_thread::sleep_for(20ms);
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -2;
}

int run_cmd(const std::vector<std::string>& args) {
  const pid_t pid = spawn(args);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Processes killed however the test ends.
struct Procs {
  std::vector<pid_t> pids;
  ~Procs() {
    // SIGTERM to all first: the devices' shutdowns (hold, then idle) overlap.
    for (pid_t pid : pids)
      if (pid > 0) kill(pid, SIGTERM);
    for (auto it = pids.rbegin(); it != pids.rend(); ++it) finish(*it, 5s);
  }
};

struct Robot {
  std::string id;
  msg::DeviceModel model;
  double truth[3];       // deg, deg, deg (SPINDLE) or mm (ULRR lift)
  double tolerance[3];   // same units
  double capture_s;
};

}  // namespace

TEST(CalibrateDds, BothRobotsRequestFitAcceptRefuseRollback) {
  const Robot sp{"cal-sp", msg::DEVICE_MODEL_SPINDLE, {1.5, -2.0, 2.5}, {0.1, 0.1, 0.1}, 10.0};
  const Robot ul{"cal-ul", msg::DEVICE_MODEL_ULRR, {1.2, -0.8, 3.0}, {0.1, 0.1, 0.3}, 7.0};
  const std::string dir = testing::TempDir() + "calib-e2e-" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);

  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-calibrate-dds";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  // As the clinic: one writer per device partition (a writer in both would
  // be attributed to neither), readers of every device (docs/deployment.md section 2).
  const rdds::EndpointOptions all{.partitions = {rdds::partition::kAllDevices}};
  const rdds::EndpointOptions to_sp{.partitions = {rdds::partition::device(sp.id)}};
  const rdds::EndpointOptions to_ul{.partitions = {rdds::partition::device(ul.id)}};
  auto req_sp = (*p)->writer<msg::CalibrationRequestPubSubType>(rdds::topic::kCalibrationRequest, "calibration_request", to_sp);
  auto req_ul = (*p)->writer<msg::CalibrationRequestPubSubType>(rdds::topic::kCalibrationRequest, "calibration_request", to_ul);
  auto res_r = (*p)->reader<msg::CalibrationResultPubSubType>(rdds::topic::kCalibrationResult, "calibration_result", all);
  auto res_w = (*p)->writer<msg::CalibrationResultPubSubType>(rdds::topic::kCalibrationResult, "calibration_result", to_sp);
  auto info_r = (*p)->reader<msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", all);
  auto fault_r = (*p)->reader<msg::FaultEventPubSubType>(rdds::topic::kFault, "fault", all);
  auto prog_r = (*p)->reader<msg::CalibrationProgressPubSubType>(rdds::topic::kCalibrationProgress,
                                                                 "calibration_progress", all);
  ASSERT_TRUE(req_sp && req_ul && res_r && res_w && info_r && fault_r && prog_r);

  Procs procs;
  for (const Robot* r : {&sp, &ul})
    procs.pids.push_back(spawn({bin("rehab-device"), "--model", r == &sp ? "spindle" : "ulrr", "--hardware", "sim",
                                "--device-id", r->id, "--rt", "none", "--state-dir", dir}));
  procs.pids.push_back(spawn({bin("rehab-calibrate"), "mocap-sim", "--device-id", sp.id, "--offsets", "1.5,-2,2.5",
                              "--noise-deg", "0.1", "--frame-deg", "2,-1,4", "--dropout", "0.02", "--seed", "3"}));
  procs.pids.push_back(spawn({bin("rehab-calibrate"), "mocap-sim", "--device-id", ul.id, "--offsets", "1.2,-0.8,3",
                              "--noise-mm", "0.5", "--dropout", "0.02", "--seed", "4"}));
  // --dump-dir: each capture also lands in dir as a pose CSV (`rehab-calibrate fit` repeats the fit offline).
  procs.pids.push_back(spawn({bin("rehab-calibrate"), "serve", "--dump-dir", dir}));

  // Latest DeviceInfo per device (transient local, keep-last 1).
  std::map<std::string, msg::DeviceInfo> infos;
  auto wait_info = [&](const std::string& id, std::uint32_t version, std::chrono::seconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      (*info_r)->take([&](const msg::DeviceInfo& i, const auto&) { infos[i.device_id().to_string()] = i; });
      if (infos.count(id) && infos[id].calibration_version() == version) return true;
      (*info_r)->wait(100ms);
    }
    return false;
  };
  std::map<std::string, msg::CalibrationResult> results;
  // What serve said of each request while it ran (CalibrationProgress).
  struct Seen {
    int capturing = 0;
    double captured_max = 0.0, needed = 0.0;
    bool excitation = false, fitting = false, done = false, order_ok = true;
    int last_phase = -1;
  };
  std::map<std::string, Seen> seen;
  auto take_progress = [&] {
    (*prog_r)->take([&](const msg::CalibrationProgress& m, const auto&) {
      if (m.request_id().to_string() != "req-" + m.device_id().to_string()) return;
      Seen& s = seen[m.device_id().to_string()];
      const int ph = static_cast<int>(m.phase());
      if (ph < s.last_phase) s.order_ok = false;  // phases only move forward
      s.last_phase = ph;
      if (m.phase() == msg::CALIBRATION_PHASE_CAPTURING) {
        ++s.capturing;
        s.captured_max = std::max(s.captured_max, m.seconds_captured());
        s.needed = m.seconds_needed();
        s.excitation = s.excitation || m.excitation_running();
      }
      s.fitting = s.fitting || m.phase() == msg::CALIBRATION_PHASE_FITTING;
      s.done = s.done || m.phase() == msg::CALIBRATION_PHASE_DONE;
    });
  };
  auto wait_result = [&](const std::string& id, std::chrono::seconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      take_progress();
      (*res_r)->take([&](const msg::CalibrationResult& r, const auto&) {
        if (r.request_id().to_string() == "req-" + r.device_id().to_string()) results[r.device_id().to_string()] = r;
      });
      if (results.count(id)) return true;
      (*res_r)->wait(200ms);
    }
    return false;
  };
  for (const Robot* r : {&sp, &ul}) ASSERT_TRUE(wait_info(r->id, 0, 15s)) << "no DeviceInfo from " << r->id;
  ASSERT_TRUE((*req_sp)->wait_matched(1, 15s) && (*req_ul)->wait_matched(1, 15s)) << "rehab-calibrate serve not discovered";
  std::this_thread::sleep_for(1s);  // serve and the mocap-sims see DeviceInfo and the state streams

  for (const Robot* r : {&sp, &ul}) {
    msg::CalibrationRequest q;
    q.device_id(r->id);
    q.request_id("req-" + r->id);
    q.requested_by("test");
    q.model(r->model);
    q.capture_duration_s(r->capture_s);
    q.run_excitation(true);
    ASSERT_TRUE((r == &sp ? *req_sp : *req_ul)->write(q));
  }

  // Every offset within its tolerance: 0.1 deg is about five reported standard
  // deviations and an order of magnitude below the errors it removes (the
  // SPINDLE paper's 1.4-3.1 deg RMS); the lift within 0.3 mm.
  auto check_result = [&](const Robot& r) {
    const msg::CalibrationResult& res = results[r.id];
    ASSERT_EQ(res.status(), msg::CALIBRATION_SUCCEEDED) << r.id << ": " << res.message().to_string();
    EXPECT_EQ(res.calibration_version(), 1u);
    EXPECT_GT(res.samples(), 500u);
    for (std::size_t k = 0; k < 3; ++k) {
      const bool lift = r.model == msg::DEVICE_MODEL_ULRR && k == 2;
      const double scale = lift ? 1e-3 : kDeg;
      const char* unit = lift ? "mm" : "deg";
      const double v = res.offsets_si()[k] / scale, err = v - r.truth[k];
      std::printf("%s offset %zu: %.4f %s (true %.2f, error %+.4f, stddev %.4f), rms before %.3f after %.3f %s\n",
                  r.id.c_str(), k + 1, v, unit, r.truth[k], err, res.offsets_stddev_si()[k] / scale,
                  res.rms_before_si()[k] / scale, res.rms_after_si()[k] / scale, unit);
      EXPECT_NEAR(err, 0.0, r.tolerance[k]) << r.id << " offset " << k + 1;
      if (!lift) {
        EXPECT_LT(res.rms_after_si()[k], res.rms_before_si()[k]) << r.id << " offset " << k + 1;
      }
    }
  };
  auto accept = [&](const Robot& r) {
    const msg::CalibrationResult& res = results[r.id];
    const std::string ver = std::to_string(res.calibration_version());
    ASSERT_EQ(run_cmd({bin("rehab-cmd"), "--device-id", r.id, "accept-calibration", "--version", ver}), 0);
    ASSERT_TRUE(wait_info(r.id, res.calibration_version(), 15s)) << r.id << " does not report version " << ver;
    for (std::size_t k = 0; k < 3; ++k)
      EXPECT_DOUBLE_EQ(infos[r.id].calibration_offsets_si()[k], res.offsets_si()[k]) << r.id;
    EXPECT_TRUE(std::filesystem::exists(dir + "/calibration-" + r.id + ".txt"));
  };
  auto rollback = [&](const Robot& r) {
    ASSERT_EQ(run_cmd({bin("rehab-cmd"), "--device-id", r.id, "rollback-calibration"}), 0);
    ASSERT_TRUE(wait_info(r.id, 0, 15s)) << r.id << " does not report version 0 after the rollback";
    for (std::size_t k = 0; k < 3; ++k) EXPECT_EQ(infos[r.id].calibration_offsets_si()[k], 0.0) << r.id;
  };

  // SPINDLE (serve captures the ULRR meanwhile).
  ASSERT_TRUE(wait_result(sp.id, 40s)) << "no CalibrationResult for " << sp.id;
  check_result(sp);
  // Its progress, published by serve while it ran: the capture's seconds of
  // the requested duration with the excitation running, then the fit, done.
  std::this_thread::sleep_for(200ms);
  take_progress();
  {
    const Seen& s = seen[sp.id];
    EXPECT_GE(s.capturing, 5) << "progress samples while capturing";
    EXPECT_EQ(s.needed, sp.capture_s);
    EXPECT_GT(s.captured_max, 0.5 * sp.capture_s);
    EXPECT_LE(s.captured_max, sp.capture_s);
    EXPECT_TRUE(s.excitation);
    // Not s.fitting: the fit takes ~15 ms and progress is keep-last 1 on
    // both sides, so "done" may replace it before this reader takes it (a
    // loaded machine showed that); the phases seen must still be in order.
    EXPECT_TRUE(s.done);
    EXPECT_TRUE(s.order_ok) << "a phase went back";
  }
  accept(sp);

  // A successful result that would move offset 3 by 40 deg is refused, with
  // the reason in a FaultEvent notice, and the applied calibration stays.
  {
    msg::CalibrationResult bad = results[sp.id];
    bad.request_id("req-bad");
    bad.calibration_version(7);
    bad.offsets_si()[2] = 42.5 * kDeg;
    ASSERT_TRUE((*res_w)->write(bad));
    std::this_thread::sleep_for(300ms);  // the device has the result before the command
    ASSERT_EQ(run_cmd({bin("rehab-cmd"), "--device-id", sp.id, "accept-calibration", "--version", "7"}), 0);
    std::string notice;
    const auto end = std::chrono::steady_clock::now() + 10s;
    while (notice.empty() && std::chrono::steady_clock::now() < end) {
      (*fault_r)->wait(100ms);
      (*fault_r)->take([&](const msg::FaultEvent& f, const auto&) {
        if (f.device_id().to_string() == sp.id && f.code() == msg::FAULT_NONE) notice = f.message().to_string();
      });
    }
    std::printf("refusal notice: %s\n", notice.c_str());
    EXPECT_NE(notice.find("calibration version 7 refused: offset 3 would change by"), std::string::npos) << notice;
    EXPECT_FALSE(wait_info(sp.id, 7, 1s)) << "the refused calibration was applied";
    EXPECT_EQ(infos[sp.id].calibration_version(), 1u);
  }
  rollback(sp);

  // ULRR.
  ASSERT_TRUE(wait_result(ul.id, 40s)) << "no CalibrationResult for " << ul.id;
  check_result(ul);
  accept(ul);
  rollback(ul);
  // Kept on failure (or with REHAB_TEST_KEEP=1): the captures there refit offline with
  // `rehab-calibrate fit --model spindle|ulrr --input <dir>/<device>-req-<device>.csv`.
  if (HasFailure() || std::getenv("REHAB_TEST_KEEP") != nullptr)
    std::printf("captures kept in %s\n", dir.c_str());
  else
    std::filesystem::remove_all(dir);
}
