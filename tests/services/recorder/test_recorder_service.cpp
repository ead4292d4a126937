// rehab-recorder end to end over DDS (label dds: run inside deploy/netns-exec).
// A simulated device publishes DeviceInfo, session events and 1 kHz state
// with a deliberate sequence gap; the recorder process stores the session,
// records the gap and publishes the SessionSummary; SIGTERM stops it cleanly.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <thread>

#include "clinic/recording/sqlite_store.hpp"
#include "devicePubSubTypes.h"
#include "services/dds/dds.hpp"
#include "sessionPubSubTypes.h"

using namespace rehab;
using namespace std::chrono_literals;

namespace {

msg::SessionEvent event(msg::SessionEventKind k, std::uint64_t seq, long long t) {
  msg::SessionEvent e;
  e.device_id("ulrr-dds");
  e.session_id("S-DDS");
  e.event_sequence(seq);
  e.timestamp().utc_ns(t);
  e.kind(k);
  e.patient_id("P-DDS");
  e.prescription_id("RX-DDS");
  e.prescription_version(1);
  e.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  return e;
}

}  // namespace

TEST(RecorderService, StoresASessionFromDdsAndPublishesItsSummary) {
  const char* bin = std::getenv("REHAB_BINARY_DIR");
  ASSERT_NE(bin, nullptr) << "run through ctest";
  std::random_device rd;
  const auto dir = std::filesystem::temp_directory_path() / ("rehab-recorder-dds-" + std::to_string(rd()));
  std::filesystem::create_directories(dir);
  const std::string db = (dir / "site.db").string();
  const std::string exe = std::string(bin) + "/bin/rehab-recorder";

  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    execl(exe.c_str(), exe.c_str(), "--db", db.c_str(), "--stats-s", "0", static_cast<char*>(nullptr));
    _exit(127);
  }

  rehab::dds::ParticipantOptions popt;
  popt.name = "device-sim";
  auto part = rehab::dds::Participant::create(popt);
  ASSERT_TRUE(part) << part.error().message;
  auto info_w = (*part)->writer<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info");
  auto event_w = (*part)->writer<msg::SessionEventPubSubType>(rehab::dds::topic::kSessionEvent, "session_event");
  auto state_w = (*part)->writer<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state");
  auto summary_r = (*part)->reader<msg::SessionSummaryPubSubType>(rehab::dds::topic::kSessionSummary, "session_summary");
  ASSERT_TRUE(info_w && event_w && state_w && summary_r);
  rehab::dds::ParticipantOptions probe_opt;
  probe_opt.name = "probe";
  auto probe = rehab::dds::Participant::create(probe_opt);
  auto probe_r = (*probe)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state");
  std::size_t probed = 0;
  ASSERT_TRUE((*state_w)->wait_matched(2, 20s)) << "rehab-recorder did not subscribe";
  ASSERT_TRUE((*event_w)->wait_matched(1, 10s));
  ASSERT_TRUE((*info_w)->wait_matched(1, 10s));

  msg::DeviceInfo info;
  info.device_id("ulrr-dds");
  info.model(msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE((*info_w)->write(info));
  const long long t0 = 1'760'000'000'000'000'000LL;
  // A device publishes idle state from start-up (sequence 1..1000 here) and
  // its START event names the last sample before the session, so a loss
  // at the session's head is a recorded gap too.
  const int idle = 1000;
  {
    msg::DeviceState s;
    s.device_id("ulrr-dds");
    auto next = std::chrono::steady_clock::now();
    for (int i = 1; i <= idle; ++i) {
      s.sequence_number(static_cast<unsigned long long>(i));
      s.timestamp().utc_ns(t0 - (idle - i + 1) * 1'000'000LL);
      ASSERT_TRUE((*state_w)->write(s));
      probed += (*probe_r)->take([](const msg::DeviceState&, const auto&) {});
      next += 1ms;
      std::this_thread::sleep_until(next);
    }
  }
  std::uint64_t ev = 1;
  auto start = event(msg::SESSION_EVENT_START, ev++, t0);
  start.state_sequence_number(idle);
  ASSERT_TRUE((*event_w)->write(start));
  auto bs = event(msg::SESSION_EVENT_BLOCK_START, ev++, t0);
  ASSERT_TRUE((*event_w)->write(bs));
  std::this_thread::sleep_for(100ms);
  // 2 s at 1 kHz, well past the 256 samples at which this stream used to
  // stall between two processes (writer history 256, heartbeat 3 s: see the
  // device_state profile in deploy/dds/rehab_profiles.xml).
  const int n = 2000;
  msg::DeviceState s;
  s.device_id("ulrr-dds");
  s.session_id("S-DDS");
  s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  auto next = std::chrono::steady_clock::now();
  for (int i = 1; i <= n; ++i) {
    if (i > 100 && i <= 110) continue;  // ten samples the "network" lost
    const double t = i * 1e-3, w = 2 * 3.141592653589793 / 0.24;
    s.sequence_number(static_cast<unsigned long long>(idle + i));
    s.timestamp().utc_ns(t0 + i * 1'000'000LL);
    s.reference_task_si({0.1 * std::sin(w * t), 0.28 + 0.1 * std::cos(w * t), 0.0});
    s.position_m({0.1 * std::sin(w * t) + 0.002, 0.28 + 0.1 * std::cos(w * t), 0.0});
    s.linear_velocity_m_s({0.1 * w * std::cos(w * t), -0.1 * w * std::sin(w * t), 0.0});
    s.force_N({1.0, 0.0, 0.0});
    ASSERT_TRUE((*state_w)->write(s));
    probed += (*probe_r)->take([](const msg::DeviceState&, const auto&) {});
    next += 1ms;
    std::this_thread::sleep_until(next);
  }
  std::this_thread::sleep_for(200ms);
  probed += (*probe_r)->take([](const msg::DeviceState&, const auto&) {});
  EXPECT_EQ(probed, static_cast<std::size_t>(idle + n - 10)) << "in-process reader";
  ASSERT_TRUE((*event_w)->write(event(msg::SESSION_EVENT_BLOCK_END, ev++, t0 + n * 1'000'000LL)));
  ASSERT_TRUE((*event_w)->write(event(msg::SESSION_EVENT_STOP, ev++, t0 + n * 1'000'000LL)));

  // The summary comes once the late-sample grace (1 s) has passed.
  bool got = false;
  msg::SessionSummary summary;
  const auto until = std::chrono::steady_clock::now() + 30s;
  while (!got && std::chrono::steady_clock::now() < until) {
    (*summary_r)->wait(200ms);
    (*summary_r)->take([&](const msg::SessionSummary& m, const auto&) {
      summary = m;
      got = true;
    });
  }
  kill(child, SIGTERM);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
  ASSERT_TRUE(got) << "no SessionSummary published";
  EXPECT_EQ(summary.session_id().to_string(), "S-DDS");
  EXPECT_EQ(summary.samples_recorded(), static_cast<unsigned long long>(n - 10));
  EXPECT_EQ(summary.samples_lost(), 10u);
  EXPECT_EQ(summary.gaps(), 1u);
  EXPECT_NEAR(summary.session_metrics().tracking_md_si()[0], 0.002, 1e-9);

  recording::SqliteOptions o;
  o.read_only = true;
  auto store = recording::SqliteStore::open(db, o);
  ASSERT_TRUE(store) << store.error().message;
  auto sess = (*store)->session({"ulrr-dds", "S-DDS"});
  ASSERT_TRUE(sess && *sess);
  EXPECT_EQ((*sess)->record.patient_id, "P-DDS");
  EXPECT_EQ((*sess)->record.samples_recorded, static_cast<std::uint64_t>(n - 10)) << db;
  EXPECT_EQ((*sess)->model, recording::DeviceModel::kUlrr);
  auto gaps = (*store)->gaps({"ulrr-dds", "S-DDS"});
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, static_cast<std::uint64_t>(idle + 101));
  EXPECT_EQ((*gaps)[0].count, 10u);
  auto runs = (*store)->runs();
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_GT((*runs)[0].stopped_utc_ns, 0) << "clean stop recorded";
  if (!HasFailure()) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
}
