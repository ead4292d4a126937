// rehab-recorder end to end over DDS (label dds: run inside deploy/netns-exec).
// A simulated device publishes DeviceInfo, session events and 1 kHz state
// with a deliberate sequence gap; the recorder process stores the session,
// records the gap and publishes the SessionSummary; SIGTERM stops it cleanly.
// Twice: state in DeviceStateBatch messages (what rehab-device sends and the
// recorder reads), made by the device's own StateBatcher, and one DeviceState
// per sample with the recorder's --per-sample-state (older devices).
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

#include "clinic/recording/sample_block.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "devicePubSubTypes.h"
#include "recordingPubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/service/state_batcher.hpp"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"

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

enum class StateStream { kBatches, kPerSample };

class RecorderService : public ::testing::TestWithParam<StateStream> {};

}  // namespace

TEST_P(RecorderService, StoresASessionFromDdsAndPublishesItsSummary) {
  const bool batches = GetParam() == StateStream::kBatches;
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
    if (batches) {
      execl(exe.c_str(), exe.c_str(), "--db", db.c_str(), "--stats-s", "0", static_cast<char*>(nullptr));
    } else {
      execl(exe.c_str(), exe.c_str(), "--db", db.c_str(), "--stats-s", "0", "--per-sample-state",
            static_cast<char*>(nullptr));
    }
    _exit(127);
  }

  rehab::dds::ParticipantOptions popt;
  popt.name = "device-sim";
  auto part = rehab::dds::Participant::create(popt);
  ASSERT_TRUE(part) << part.error().message;
  // Everything a device writes is in its own partition (the recorder reads "device/*").
  const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device("ulrr-dds")}};
  auto info_w = (*part)->writer<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info", own);
  auto event_w = (*part)->writer<msg::SessionEventPubSubType>(rehab::dds::topic::kSessionEvent, "session_event", own);
  auto state_w = (*part)->writer<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
  auto batch_w = (*part)->writer<msg::DeviceStateBatchPubSubType>(rehab::dds::topic::kDeviceStateBatch,
                                                                  "device_state_batch", own);
  auto summary_r = (*part)->reader<msg::SessionSummaryPubSubType>(rehab::dds::topic::kSessionSummary, "session_summary",
                                                                  {.partitions = {rehab::dds::partition::kRecorder}});
  // What the store holds of the device, for the clinic (idl/recording.idl).
  auto progress_r = (*part)->reader<msg::RecordingProgressPubSubType>(
      rehab::dds::topic::kRecordingProgress, "recording_progress", {.partitions = {rehab::dds::partition::kRecorder}});
  ASSERT_TRUE(info_w && event_w && state_w && batch_w && summary_r && progress_r);
  // A second reader in another process's place, to tell a DDS loss from a recorder loss.
  rehab::dds::ParticipantOptions probe_opt;
  probe_opt.name = "probe";
  auto probe = rehab::dds::Participant::create(probe_opt);
  const rehab::dds::EndpointOptions all{.partitions = {rehab::dds::partition::kAllDevices}};
  auto probe_r = (*probe)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", all);
  auto probe_b = (*probe)->reader<msg::DeviceStateBatchPubSubType>(rehab::dds::topic::kDeviceStateBatch,
                                                                   "device_state_batch_recorder", all);
  ASSERT_TRUE(probe_r && probe_b);
  std::size_t probed = 0;
  auto probe_take = [&] {
    if (!batches) return (*probe_r)->take([](const msg::DeviceState&, const auto&) {});
    std::size_t k = 0;
    (*probe_b)->take([&](const msg::DeviceStateBatch& b, const auto&) { k += b.samples().size(); });
    return k;
  };
  if (batches) {
    ASSERT_TRUE((*batch_w)->wait_matched(2, 20s)) << "rehab-recorder did not subscribe to the batches";
    std::this_thread::sleep_for(500ms);
    EXPECT_EQ((*state_w)->matched(), 1) << "without --per-sample-state the recorder reads no per-sample state";
  } else {
    ASSERT_TRUE((*state_w)->wait_matched(2, 20s)) << "rehab-recorder did not subscribe";
  }
  ASSERT_TRUE((*event_w)->wait_matched(1, 10s));
  ASSERT_TRUE((*info_w)->wait_matched(1, 10s));
  auto batcher = device::StateBatcher::create("ulrr-dds", msg::DEVICE_MODEL_ULRR, device::StateBatchOptions{});
  ASSERT_TRUE(batcher) << batcher.error().message;
  auto write_batch = [&](const msg::DeviceStateBatch& b) { ASSERT_TRUE((*batch_w)->write(b)); };
  // One sample out, as rehab-device's publisher thread sends it.
  auto publish = [&](const msg::DeviceState& m, std::uint64_t session_number) {
    if (!batches) {
      ASSERT_TRUE((*state_w)->write(m));
      return;
    }
    control::StateSample c;
    c.sequence_number = m.sequence_number();
    c.stamp_utc_ns = m.timestamp().utc_ns();
    c.stamp_mono_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::steady_clock::now().time_since_epoch()).count();
    c.reference_task_si = m.reference_task_si();
    c.position_m = m.position_m();
    c.linear_velocity_m_s = m.linear_velocity_m_s();
    c.force_N = m.force_N();
    c.mode = static_cast<control::Mode>(m.mode());
    c.session_number = session_number;
    batcher->add(c, m.session_id().to_string(), write_batch);
    (void)batcher->flush_due(c.stamp_mono_ns, write_batch);
  };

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
      publish(s, 0);
      probed += probe_take();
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
    publish(s, 1);
    probed += probe_take();
    next += 1ms;
    std::this_thread::sleep_until(next);
  }
  batcher->flush(write_batch);
  std::this_thread::sleep_for(200ms);
  probed += probe_take();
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
  // Once a second the recorder reports the newest stored sample: the session's last.
  msg::RecordingProgress progress;
  const auto progress_until = std::chrono::steady_clock::now() + 5s;
  while (progress.last_sequence() != static_cast<unsigned long long>(idle + n) &&
         std::chrono::steady_clock::now() < progress_until) {
    (*progress_r)->wait(200ms);
    (*progress_r)->take([&](const msg::RecordingProgress& m, const auto&) {
      if (m.device_id().to_string() == "ulrr-dds") progress = m;
    });
  }
  kill(child, SIGTERM);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
  ASSERT_TRUE(got) << "no SessionSummary published";
  EXPECT_EQ(progress.last_sequence(), static_cast<unsigned long long>(idle + n)) << "RecordingProgress of ulrr-dds";
  EXPECT_EQ(progress.last_sample().utc_ns(), t0 + n * 1'000'000LL);
  EXPECT_GT(progress.stored().utc_ns(), 0);
  EXPECT_NE(progress.recorder_id().to_string().find('/'), std::string::npos) << progress.recorder_id().to_string();
  EXPECT_EQ(summary.session_id().to_string(), "S-DDS");
  // The batch stream is the recorder's: exactly the deliberate gap. The
  // per-sample reader is shallow (32 samples = 32 ms per device), so on a
  // loaded machine it can lose more (a starved reader thread); then every
  // loss must still be accounted for as a gap, never silent.
  if (batches) {
    EXPECT_EQ(summary.samples_recorded(), static_cast<unsigned long long>(n - 10));
    EXPECT_EQ(summary.samples_lost(), 10u);
    EXPECT_EQ(summary.gaps(), 1u);
  }
  EXPECT_EQ(summary.samples_recorded() + summary.samples_lost(), static_cast<unsigned long long>(n));
  // Task positions and references are stored to the ULRR's quantum (sample blocks).
  EXPECT_NEAR(summary.session_metrics().tracking_md_si()[0], 0.002,
              2 * recording::max_error(recording::sensor_policy(recording::DeviceModel::kUlrr).columns[12]));

  recording::SqliteOptions o;
  o.read_only = true;
  auto store = recording::SqliteStore::open(db, o);
  ASSERT_TRUE(store) << store.error().message;
  auto sess = (*store)->session({"ulrr-dds", "S-DDS"});
  ASSERT_TRUE(sess && *sess);
  EXPECT_EQ((*sess)->record.patient_id, "P-DDS");
  EXPECT_EQ((*sess)->record.samples_recorded, summary.samples_recorded()) << db;
  EXPECT_EQ((*sess)->model, recording::DeviceModel::kUlrr);
  auto gaps = (*store)->gaps({"ulrr-dds", "S-DDS"});
  ASSERT_TRUE(gaps);
  if (batches) {
    ASSERT_EQ(gaps->size(), 1u);
    EXPECT_EQ((*gaps)[0].first_missing, static_cast<std::uint64_t>(idle + 101));
    EXPECT_EQ((*gaps)[0].count, 10u);
  }
  // The deliberate loss is inside one recorded gap, and the gaps add up to the session's lost samples.
  std::uint64_t in_gaps = 0;
  bool deliberate = false;
  for (const auto& g : *gaps) {
    in_gaps += g.count;
    deliberate = deliberate || (g.first_missing <= static_cast<std::uint64_t>(idle + 101) &&
                                g.first_missing + g.count >= static_cast<std::uint64_t>(idle + 111));
  }
  EXPECT_TRUE(deliberate) << "no gap covers sequence " << idle + 101 << ".." << idle + 110;
  EXPECT_EQ(in_gaps, (*sess)->record.samples_lost);
  auto runs = (*store)->runs();
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_GT((*runs)[0].stopped_utc_ns, 0) << "clean stop recorded";
  if (!HasFailure()) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
}

INSTANTIATE_TEST_SUITE_P(StateStreams, RecorderService,
                         ::testing::Values(StateStream::kBatches, StateStream::kPerSample),
                         [](const ::testing::TestParamInfo<StateStream>& i) {
                           return i.param == StateStream::kBatches ? std::string("Batches") : std::string("PerSample");
                         });
