// bench_fleet: N simulated home devices in one process for the load
// load benchmark (tests/bench/run_bench_load.sh). DDS code: run only
// inside deploy/netns-exec.
//
//   bench_fleet --devices N --seconds S [--rate-hz 100] [--batch 10] [--prefix fleet-] [--first 1]
//               [--profile rehab_wan_secure] [--pki DIR] [--match-timeout-s 120] [--start-file F]
//
// run_bench_load.sh runs one process per device (--devices 1 --first i):
// with Fast DDS 2.9.1, TCP participants without a listening port beyond the
// first of a process never matched the clinic (seen with 5 per process), and
// real homes are separate hosts anyway. Each device is its own DDS participant (with --pki: its own identity,
// DIR/identities/device-<id>, so the clinic side authenticates and
// access-controls N peers as it would N homes) and behaves on the wire like
// rehab-device: in partition device/<id> it publishes DeviceInfo (transient
// local), a session (SessionEvent START, BLOCK_START ... BLOCK_END, STOP)
// and DeviceState at --rate-hz with consecutive sequence numbers; it reads
// its Prescription and answers each new version with an accepted
// PrescriptionAck; it reads the clinic's Heartbeat (partition "clinic") and
// reports the longest silence (rehab-device trips clinic_link_lost after
// 1 s). Like rehab-device, each sample goes out twice: as DeviceState (the
// clinic's live view) and, through the device's own StateBatcher
// (device/service/state_batcher.hpp, --batch samples, 40 ms age limit), in a
// DeviceStateBatch on rehab/device_state_batch, which the recorder stores.
// --batch 0: per-sample DeviceState only (for a recorder run with
// --per-sample-state). And like rehab-device, the device's own
// StatusTracker (device/service/status_tracker.hpp, 500 ms) writes the
// clinic's DeviceStatus on rehab/device_status (idle, every 500 ms, while the
// fleet waits to match and to start, as a device does before its session).
// DDS transport, discovery and security come from the profile and the usual
// environment (REHAB_DDS_PEERS, REHAB_DISCOVERY_SERVER; docs/deployment.md).
//
// stdout, one line per event ("utc" = CLOCK_REALTIME ns, the same clock as
// the clinic's database on this machine):
//   READY devices=N setup_s=X            every device's endpoints matched the clinic side
//                                        (the clinic's prescription writer included: the
//                                        clinic makes it when the DeviceInfo arrives)
//   RX device=ID prescription=P version=V utc=T     first receipt of a version
//   DEVICE device=ID published=N failed=F batches=K batch_failed=E first_seq=A last_seq=B hb=H hb_max_gap_ms=G
//     (hb_max_gap_ms: the longest silence of the clinic's heartbeat in the publishing
//     window, the silence from the last heartbeat to the window's end included;
//     hb_writers, hb_alive, rx_writers: the clinic's heartbeat writers matched and
//     alive, and its prescription writers matched, at the end)
//   FLEET published=N failed=F skipped_ticks=K late_ticks=L max_late_ms=M cpu_s=C wall_s=W unacked=U maxrss_kb=R
//     (cpu_s: the publishing window only; maxrss_kb: peak RSS of the whole run)
// Exit: 0 done, 1 usage, 5 DDS set-up failed, 6 endpoints did not match in time.
#include <signal.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/dds/silence_ladder.hpp"
#include "device/service/state_batcher.hpp"
#include "device/service/status_tracker.hpp"
#include "device_statusPubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"

using namespace rehab;
namespace rdds = rehab::dds;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

constexpr double kPi = 3.141592653589793;

std::int64_t utc_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
std::int64_t mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
msg::Stamp now_stamp() {
  msg::Stamp s;
  s.utc_ns(utc_now_ns());
  s.mono_ns(mono_now_ns());
  return s;
}
double self_cpu_s() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

// One simulated device's participant and endpoints (RAII, made on the main
// thread while no other thread uses them, deleted after they joined).
struct Connection {
  std::unique_ptr<rdds::Participant> participant;
  std::unique_ptr<rdds::Writer<msg::DeviceInfoPubSubType>> info;
  std::unique_ptr<rdds::Writer<msg::DeviceStatePubSubType>> state;
  std::unique_ptr<rdds::Writer<msg::DeviceStateBatchPubSubType>> batch;  // null with --batch 0
  std::unique_ptr<rdds::Writer<msg::DeviceStatusPubSubType>> status;
  std::unique_ptr<rdds::Writer<msg::SessionEventPubSubType>> events;
  std::unique_ptr<rdds::Writer<msg::PrescriptionAckPubSubType>> acks;
  std::unique_ptr<rdds::Reader<msg::PrescriptionPubSubType>> prescriptions;
  std::unique_ptr<rdds::Reader<msg::HeartbeatPubSubType>> heartbeats;

  Connection() = default;
  Connection(Connection&&) = default;
  Connection& operator=(Connection&& o) noexcept {
    reset();
    participant = std::move(o.participant);
    info = std::move(o.info);
    state = std::move(o.state);
    batch = std::move(o.batch);
    status = std::move(o.status);
    events = std::move(o.events);
    acks = std::move(o.acks);
    prescriptions = std::move(o.prescriptions);
    heartbeats = std::move(o.heartbeats);
    return *this;
  }
  ~Connection() { reset(); }
  void reset() {
    // Endpoints before their participant.
    heartbeats.reset();
    prescriptions.reset();
    acks.reset();
    events.reset();
    status.reset();
    batch.reset();
    state.reset();
    info.reset();
    participant.reset();
  }
};

// One simulated device: its connection and what it has sent and heard
// (which outlives a reconnection, --rejoin-after-s).
struct SimDevice {
  std::string id;
  std::string session;
  Connection dds;
  // Publisher thread only.
  control::StateSample sample{};
  msg::DeviceState message{};
  std::optional<device::StateBatcher> batcher;
  std::uint64_t batch_failed = 0;
  std::optional<device::StatusTracker> status;
  // As if kFirstSequence - 1 idle samples had gone before (0 would mean
  // "no sequence" in a START event).
  static constexpr std::uint64_t kFirstSequence = 1001;
  std::uint64_t seq = kFirstSequence - 1, published = 0, failed = 0, event_seq = 0;
  // Receiver thread only.
  std::map<std::string, std::uint32_t> versions_seen;
  std::int64_t last_hb_mono_ns = 0, max_hb_gap_ns = 0;
  std::int64_t last_hb_in_window_ns = 0;  // the last heartbeat heard while measuring (0: none)
  std::uint64_t heartbeats_seen = 0;
};

// A participant with the device's endpoints (the batch writer when `batch`),
// and its DeviceInfo written (transient local), as rehab-device at start.
Result<Connection> connect(const std::string& id, const std::string& profile, const std::string& pki, double rate_hz,
                           bool batch) {
  Connection c;
  auto po = rdds::options_from_environment({});
  if (!po) return tl::unexpected(po.error());
  po->profile = profile;
  po->name = "bench-fleet/" + id;
  if (!pki.empty()) po->security.directory = pki + "/identities/device-" + id;
  auto p = rdds::Participant::create(*po);
  if (!p) return error(id + ": " + p.error().message);
  c.participant = std::move(*p);
  auto& P = *c.participant;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device(id)}};
  // The clinic link is the clinic's heartbeat from partition "clinic" only, as
  // rehab-device reads it (the device role's permissions allow no other).
  const rdds::EndpointOptions clinic{.partitions = {rdds::partition::kClinic}};
  auto iw = P.writer<msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", own);
  auto sw = P.writer<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", own);
  auto tw = P.writer<msg::DeviceStatusPubSubType>(rdds::topic::kDeviceStatus, "device_status", own);
  auto ew = P.writer<msg::SessionEventPubSubType>(rdds::topic::kSessionEvent, "session_event", own);
  auto aw = P.writer<msg::PrescriptionAckPubSubType>(rdds::topic::kPrescriptionAck, "prescription_ack", own);
  auto rr = P.reader<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription", own);
  auto hr = P.reader<msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat", clinic);
  for (const Error* e : {iw ? nullptr : &iw.error(), sw ? nullptr : &sw.error(), tw ? nullptr : &tw.error(),
                         ew ? nullptr : &ew.error(),
                         aw ? nullptr : &aw.error(), rr ? nullptr : &rr.error(), hr ? nullptr : &hr.error()})
    if (e) return error(id + ": " + e->message);
  c.info = std::move(*iw);
  c.state = std::move(*sw);
  c.status = std::move(*tw);
  c.events = std::move(*ew);
  c.acks = std::move(*aw);
  c.prescriptions = std::move(*rr);
  c.heartbeats = std::move(*hr);
  if (batch) {
    auto bw = P.writer<msg::DeviceStateBatchPubSubType>(rdds::topic::kDeviceStateBatch, "device_state_batch", own);
    if (!bw) return error(id + ": " + bw.error().message);
    c.batch = std::move(*bw);
  }

  msg::DeviceInfo info;
  info.device_id(id);
  info.model(msg::DEVICE_MODEL_SPINDLE);
  info.serial("FLEET-" + id);
  info.software_version("bench-fleet");
  info.hardware_backend("sim");
  info.max_handle_force_N(80.0);
  info.max_handle_torque_Nm(7.0);
  info.control_rate_hz(1000.0);
  info.state_rate_hz(rate_hz);
  info.calibration_version(1);
  info.started(now_stamp());
  c.info->write(info);
  return c;
}

Result<std::unique_ptr<SimDevice>> make_device(const std::string& id, const std::string& profile,
                                               const std::string& pki, double rate_hz, std::size_t batch) {
  if (auto ok = rdds::partition::check_device_id(id); !ok) return tl::unexpected(ok.error());
  auto d = std::make_unique<SimDevice>();
  d->id = id;
  d->session = "S-" + id;
  if (batch > 0) {
    auto b = device::StateBatcher::create(id, msg::DEVICE_MODEL_SPINDLE, {.max_samples = batch});
    if (!b) return error(id + ": " + b.error().message);
    d->batcher.emplace(std::move(*b));
  }
  auto t = device::StatusTracker::create(id, {});
  if (!t) return error(id + ": " + t.error().message);
  d->status.emplace(std::move(*t));
  auto c = connect(id, profile, pki, rate_hz, batch > 0);
  if (!c) return tl::unexpected(c.error());
  d->dds = std::move(*c);
  d->message.device_id(id);
  d->message.session_id(d->session);
  auto& s = d->sample;
  s.mode = control::Mode::kPassiveTrajectory;  // = EXERCISE_MODE_PASSIVE_TRAJECTORY
  s.session_number = 1;
  return d;
}

// A state with every field set, so the serialized (and encrypted) size is a
// real device's.
void fill_state(control::StateSample& s, std::uint64_t seq, double rate_hz, int device) {
  const double t = static_cast<double>(seq) / rate_hz, ph = 0.1 * device;
  const double a = 0.3 * std::sin(2 * kPi * 0.25 * t + ph), da = 0.3 * 2 * kPi * 0.25 * std::cos(2 * kPi * 0.25 * t + ph);
  s.sequence_number = seq;
  s.cycle = seq * 10;
  s.stamp_utc_ns = utc_now_ns();
  s.stamp_mono_ns = mono_now_ns();
  for (std::size_t i = 0; i < 3; ++i) {
    const double k = 1.0 + 0.1 * static_cast<double>(i);
    s.joint_position_si[i] = k * a;
    s.joint_velocity_si[i] = k * da;
    s.joint_effort_si[i] = 0.5 * k * a;
    s.joint_reference_si[i] = k * a + 1e-4;
    s.angular_velocity_rad_s[i] = k * da;
    s.position_m[i] = 0.1 * k * a;
    s.linear_velocity_m_s[i] = 0.1 * k * da;
    s.reference_task_si[i] = k * a + 2e-4;
    s.force_N[i] = 2.0 * k * a;
    s.torque_Nm[i] = 0.1 * k * a;
    s.tracking_md_si[i] = 1e-4 * k;
    s.tracking_rmsd_si[i] = 2e-4 * k;
  }
  s.pose_x = std::sin(a);
  s.pose_y = std::sin(0.5 * a);
  s.pose_phi_rad = 0.2 * a;
  s.orientation_wxyz = {std::cos(a / 2), std::sin(a / 2), 0.0, 0.0};
  s.condition_number = 1.5 + 0.1 * a;
  s.fk_residual = 1e-9;
  s.loop_period_error_ns = 1000;
}

// The batcher's emit: a batch not written becomes a gap at the recorder.
auto batch_writer(SimDevice& d) {
  return [&d](const msg::DeviceStateBatch& b) {
    if (!d.dds.batch->write(b)) ++d.batch_failed;
  };
}

// One sample on both topics, as rehab-device's publisher does.
void publish(SimDevice& d) {
  device::to_device_state(d.sample, d.message);
  if (d.dds.state->write(d.message)) {
    ++d.published;
  } else {
    ++d.failed;
  }
  if (d.batcher) d.batcher->add(d.sample, d.session, batch_writer(d));
  if (d.status->update(d.sample, d.session)) {
    d.status->status().published(now_stamp());
    (void)d.dds.status->write(d.status->status());
  }
}
// Before its session, as rehab-device does from its start: the status
// (idle, no session) every 500 ms, so the clinic hears a device that is
// waiting (its matched-but-silent check would otherwise recreate the
// readers of every device still waiting for the others to match).
void publish_idle_status(std::vector<std::unique_ptr<SimDevice>>& fleet) {
  for (auto& d : fleet) {
    d->status->status().published(now_stamp());
    (void)d->dds.status->write(d->status->status());
  }
}

void flush_due(SimDevice& d, bool all) {
  if (!d.batcher) return;
  const auto emit = batch_writer(d);
  if (all) {
    (void)d.batcher->flush(emit);
  } else {
    (void)d.batcher->flush_due(mono_now_ns(), emit);
  }
}

void session_event(SimDevice& d, msg::SessionEventKind kind) {
  msg::SessionEvent e;
  e.device_id(d.id);
  e.session_id(d.session);
  e.event_sequence(++d.event_seq);
  e.timestamp(now_stamp());
  e.kind(kind);
  e.patient_id("P-" + d.id);
  e.block_index(0);
  e.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  // START carries the last sequence number before the session (the
  // recorder's gap detector expects START + 1 next), the others the current.
  e.state_sequence_number(kind == msg::SESSION_EVENT_BLOCK_START ? d.seq + 1 : d.seq);
  (void)d.dds.events->write(e);
}

// Prescriptions and clinic heartbeats of every device, polled every 5 ms.
void receive_loop(std::vector<std::unique_ptr<SimDevice>>& fleet, const std::atomic<bool>& stop,
                  const std::atomic<bool>& measuring) {
  while (!stop.load()) {
    for (auto& dp : fleet) {
      SimDevice& d = *dp;
      d.dds.prescriptions->take([&](const msg::Prescription& p, const rdds::fdds::SampleInfo&) {
        if (p.device_id().to_string() != d.id) return;  // not addressed to this device
        const std::string pid = p.prescription_id().to_string();
        auto [it, fresh] = d.versions_seen.try_emplace(pid, p.version());
        if (!fresh && it->second >= p.version()) return;  // re-delivery of a version it has
        it->second = p.version();
        const std::int64_t t = utc_now_ns();
        msg::PrescriptionAck a;
        a.device_id(d.id);
        a.prescription_id(pid);
        a.version(p.version());
        a.status(msg::ACK_ACCEPTED);
        a.timestamp(now_stamp());
        const bool sent = d.dds.acks->write(a);
        std::printf("RX device=%s prescription=%s version=%u utc=%lld ack=%d\n", d.id.c_str(), pid.c_str(),
                    p.version(), static_cast<long long>(t), sent ? 1 : 0);
        std::fflush(stdout);
      });
      d.dds.heartbeats->take([&](const msg::Heartbeat& h, const rdds::fdds::SampleInfo&) {
        if (h.role().to_string() != "clinic") return;
        const std::int64_t now = mono_now_ns();
        if (measuring.load()) {
          if (d.last_hb_mono_ns != 0) d.max_hb_gap_ns = std::max(d.max_hb_gap_ns, now - d.last_hb_mono_ns);
          d.last_hb_in_window_ns = now;
        }
        d.last_hb_mono_ns = now;
        ++d.heartbeats_seen;
      });
    }
    std::this_thread::sleep_for(5ms);
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bench_fleet: N simulated home devices for the load benchmark (run_bench_load.sh)"};
  int devices = 50, first = 1;
  std::size_t batch = 10;
  std::string start_file;
  double seconds = 300.0, rate_hz = 100.0, match_timeout_s = 120.0, rejoin_after_s = 0.0;
  std::string prefix = "fleet-", profile = "rehab_wan_secure", pki;
  app.add_option("--devices", devices, "simulated devices")->check(CLI::Range(1, 500))->capture_default_str();
  app.add_option("--seconds", seconds, "publishing time")->check(CLI::Range(1.0, 86400.0))->capture_default_str();
  app.add_option("--rate-hz", rate_hz, "DeviceState rate per device")->check(CLI::Range(1.0, 1000.0))->capture_default_str();
  app.add_option("--batch", batch,
                 "samples per DeviceStateBatch (the recorder's stream, as rehab-device --state-batch); 0: per-sample "
                 "DeviceState only")
      ->check(CLI::Range(std::size_t{0}, device::kMaxStateBatchSamples))
      ->capture_default_str();
  app.add_option("--rejoin-after-s", rejoin_after_s,
                 "climb rehab-device's clinic-link ladder (--clinic-silence-s) when the clinic's heartbeat writer is "
                 "matched and silent this long: readers, then the participant (0: never)")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  app.add_option("--prefix", prefix, "device ids are PREFIX001, PREFIX002, ...")->capture_default_str();
  app.add_option("--first", first, "number of the first device")->check(CLI::Range(1, 999))->capture_default_str();
  app.add_option("--start-file", start_file,
                 "after READY, start publishing only once this file exists (several fleet processes start together)");
  app.add_option("--profile", profile, "DDS participant profile")->capture_default_str();
  app.add_option("--pki", pki, "rehab-pki directory: device identities in DIR/identities/device-<id> (security on)");
  app.add_option("--match-timeout-s", match_timeout_s, "how long every device may take to match the clinic side")
      ->check(CLI::Range(1.0, 3600.0))
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 1;
  }
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  const auto t_setup = clk::now();
  std::vector<std::unique_ptr<SimDevice>> fleet;
  for (int i = first; i < first + devices; ++i) {
    char id[40];
    std::snprintf(id, sizeof id, "%s%03d", prefix.c_str(), i);
    auto d = make_device(id, profile, pki, rate_hz, batch);
    if (!d) {
      std::fprintf(stderr, "bench_fleet: %s\n", d.error().message.c_str());
      return 5;
    }
    fleet.push_back(std::move(*d));
  }
  // Ready when the clinic side reads every device: the status by the clinic,
  // state by the recorder with --batch 0, batches by the recorder, acks by the
  // clinic, and the clinic's prescription writer of the device (made when
  // the clinic reads its DeviceInfo).
  const auto deadline = clk::now() + std::chrono::duration_cast<clk::duration>(std::chrono::duration<double>(match_timeout_s));
  auto last_report = clk::now(), last_status = clk::now() - 1s;
  auto idle_status_when_due = [&] {
    if (clk::now() - last_status < 500ms) return;
    last_status = clk::now();
    publish_idle_status(fleet);
  };
  for (auto& d : fleet) {
    // Polled in slices so a slow start is visible (secure matching over TCP takes seconds per peer).
    const int state_readers = d->dds.batch ? 0 : 1;
    auto batch_readers = [&] { return d->dds.batch ? d->dds.batch->matched() : 1; };
    auto matched = [&] {
      return d->dds.state->matched() >= state_readers && d->dds.status->matched() >= 1 && batch_readers() >= 1 &&
             d->dds.acks->matched() >= 1 &&
             d->dds.events->matched() >= 1 && d->dds.prescriptions->matched() >= 1;
    };
    while (!matched() && clk::now() < deadline && !g_stop.load()) {
      idle_status_when_due();
      std::this_thread::sleep_for(100ms);
      if (clk::now() - last_report >= 10s) {
        last_report = clk::now();
        std::fprintf(stderr, "bench_fleet: waiting for %s: state readers %d, batch %d, ack %d, events %d, "
                     "prescription writer %d, info readers %d\n", d->id.c_str(), d->dds.state->matched(), batch_readers(),
                     d->dds.acks->matched(), d->dds.events->matched(), d->dds.prescriptions->matched(), d->dds.info->matched());
      }
    }
    if (g_stop.load()) return 0;  // stopped while waiting: not a timeout
    if (!matched()) {
      std::fprintf(stderr, "bench_fleet: %s: the clinic side did not match within %.0f s (state readers %d, batch %d, "
                   "ack %d, events %d, prescription writer %d, info readers %d)\n", d->id.c_str(), match_timeout_s,
                   d->dds.state->matched(), batch_readers(), d->dds.acks->matched(), d->dds.events->matched(),
                   d->dds.prescriptions->matched(), d->dds.info->matched());
      return 6;
    }
    if (g_stop.load()) return 0;
  }
  std::printf("READY devices=%d setup_s=%.1f\n", devices, std::chrono::duration<double>(clk::now() - t_setup).count());
  std::fflush(stdout);

  while (!start_file.empty() && !std::filesystem::exists(start_file) && !g_stop.load()) {
    idle_status_when_due();
    std::this_thread::sleep_for(20ms);
  }
  std::atomic<bool> stop_rx{false}, measuring{true};
  std::thread rx([&] { receive_loop(fleet, stop_rx, measuring); });
  // --rejoin-after-s S: a device climbs rehab-device's clinic-link ladder
  // (--clinic-silence-s S, device/dds/silence_ladder.hpp): its clinic
  // heartbeat writer matched and no heartbeat for S, it recreates its
  // Heartbeat and Prescription readers, then, still silent, its participant
  // and endpoints, with the same doubling back-off (capped at 60 s). Its
  // counters, sequence and session carry over.
  std::uint64_t rejoins = 0, reader_recreations = 0, recoveries = 0;
  const auto silence_ns = static_cast<std::int64_t>(rejoin_after_s * 1e9);
  std::vector<rdds::SilenceLadder> ladders(
      fleet.size(), rdds::SilenceLadder({.silence_ns = std::max<std::int64_t>(silence_ns, 1),
                                         .max_backoff_ns = std::max<std::int64_t>(silence_ns, 60'000'000'000)}));
  auto check_rejoin = [&] {
    for (std::size_t i = 0; i < fleet.size(); ++i) {
      SimDevice& d = *fleet[i];
      rdds::SilenceLadder& l = ladders[i];
      const rdds::RecoveryAction a = l.poll(mono_now_ns(), d.dds.heartbeats->matched() > 0, d.last_hb_mono_ns);
      if (l.recovered_now()) {
        ++recoveries;
        std::printf("RECOVERED device=%s\n", d.id.c_str());
        std::fflush(stdout);
      }
      if (a == rdds::RecoveryAction::kNone) continue;
      stop_rx = true;
      rx.join();
      const double silent_s = static_cast<double>(l.silent_ns()) * 1e-9;
      if (a == rdds::RecoveryAction::kRecreateEndpoints) {
        auto& P = *d.dds.participant;
        auto rr = P.reader<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription",
                                                        {.partitions = {rdds::partition::device(d.id)}});
        auto hr = P.reader<msg::HeartbeatPubSubType>(
            rdds::topic::kHeartbeat, "heartbeat", {.partitions = {rdds::partition::kClinic}});
        if (rr && hr) {
          d.dds.prescriptions = std::move(*rr);
          d.dds.heartbeats = std::move(*hr);
          ++reader_recreations;
          std::printf("READERS device=%s silent_s=%.1f step=%u\n", d.id.c_str(), silent_s, l.step());
        } else {
          std::fprintf(stderr, "bench_fleet: %s: reader recreation failed\n", d.id.c_str());
        }
      } else {
        // The new participant is made before the old one goes (a failed
        // attempt keeps the old connection, retried at the next step).
        auto fresh = connect(d.id, profile, pki, rate_hz, d.batcher.has_value());
        if (!fresh) {
          std::fprintf(stderr, "bench_fleet: %s: rejoin failed: %s\n", d.id.c_str(), fresh.error().message.c_str());
        } else {
          std::printf("REJOIN device=%s silent_s=%.1f step=%u\n", d.id.c_str(), silent_s, l.step());
          d.dds = std::move(*fresh);
          ++rejoins;
        }
      }
      std::fflush(stdout);
      stop_rx = false;
      rx = std::thread([&] { receive_loop(fleet, stop_rx, measuring); });
    }
  };
  auto next_check = clk::now() + 1s;

  for (auto& d : fleet) {
    session_event(*d, msg::SESSION_EVENT_START);
    session_event(*d, msg::SESSION_EVENT_BLOCK_START);
  }
  const auto period = std::chrono::duration_cast<clk::duration>(std::chrono::duration<double>(1.0 / rate_hz));
  const auto ticks = static_cast<std::uint64_t>(std::llround(seconds * rate_hz));
  std::uint64_t skipped = 0, late = 0;
  double max_late_ms = 0;
  const double cpu0 = self_cpu_s();
  const auto t0 = clk::now();
  auto next = t0;
  for (std::uint64_t tick = 0; tick < ticks && !g_stop.load(); ++tick) {
    // Like a device's publisher, a late tick is caught up in a burst unless
    // it is more than 200 ms behind: then ticks are skipped and counted
    // (this machine could not generate the load; not a loss on the wire).
    const double late_ms = std::chrono::duration<double, std::milli>(clk::now() - next).count();
    max_late_ms = std::max(max_late_ms, late_ms);
    if (late_ms > 1000.0 / rate_hz) ++late;
    if (late_ms > 200.0) {
      const auto skip = static_cast<std::uint64_t>(late_ms * rate_hz / 1000.0);
      skipped += std::min(skip, ticks - tick);
      tick += skip;
      next += skip * period;
      if (tick >= ticks) break;
    }
    int k = 0;
    for (auto& d : fleet) {
      fill_state(d->sample, ++d->seq, rate_hz, k++);
      publish(*d);
      flush_due(*d, false);
    }
    if (rejoin_after_s > 0 && clk::now() >= next_check) {
      next_check = clk::now() + 1s;
      check_rejoin();
    }
    next += period;
    std::this_thread::sleep_until(next);
  }
  const double wall = std::chrono::duration<double>(clk::now() - t0).count();
  measuring = false;
  const std::int64_t window_end_ns = mono_now_ns();
  for (auto& d : fleet) {
    flush_due(*d, true);  // the partial batch before the session ends
    session_event(*d, msg::SESSION_EVENT_BLOCK_END);
    session_event(*d, msg::SESSION_EVENT_STOP);
  }
  // Reliable delivery of the tail before the writers go away.
  int unacked = 0;
  for (auto& d : fleet) {
    if (d->dds.state->native()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(10, 0)) !=
            eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK ||
        (d->dds.batch && d->dds.batch->native()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(10, 0)) !=
                         eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) ||
        d->dds.events->native()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(10, 0)) !=
            eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK)
      ++unacked;
  }
  const double cpu = self_cpu_s() - cpu0;
  stop_rx = true;
  rx.join();
  // A silence that lasts to the end of the window counts too: a device that
  // heard the clinic once and then never again is the worst case, not a 0.
  const std::int64_t window_start_ns = window_end_ns - static_cast<std::int64_t>(wall * 1e9);
  for (auto& d : fleet) {
    const std::int64_t last = d->last_hb_in_window_ns != 0 ? d->last_hb_in_window_ns : window_start_ns;
    d->max_hb_gap_ns = std::max(d->max_hb_gap_ns, window_end_ns - last);
  }
  std::uint64_t published = 0, failed = 0;
  for (auto& d : fleet) {
    // hb_writers / rx_writers: the clinic's heartbeat and prescription writers
    // matched at the end (a "deaf" device with these matched heard nothing
    // through a match that looked healthy).
    std::printf("DEVICE device=%s published=%llu failed=%llu batches=%llu batch_failed=%llu first_seq=%llu last_seq=%llu "
                "hb=%llu hb_max_gap_ms=%.1f hb_writers=%d hb_alive=%d rx_writers=%d\n",
                d->id.c_str(), static_cast<unsigned long long>(d->published),
                static_cast<unsigned long long>(d->failed),
                static_cast<unsigned long long>(d->batcher ? d->batcher->batches() : 0),
                static_cast<unsigned long long>(d->batch_failed),
                static_cast<unsigned long long>(SimDevice::kFirstSequence),
                static_cast<unsigned long long>(d->seq),
                static_cast<unsigned long long>(d->heartbeats_seen), static_cast<double>(d->max_hb_gap_ns) * 1e-6,
                d->dds.heartbeats->matched(), d->dds.heartbeats->alive_writers(), d->dds.prescriptions->matched());
    published += d->published;
    failed += d->failed;
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("FLEET published=%llu failed=%llu skipped_ticks=%llu late_ticks=%llu max_late_ms=%.1f cpu_s=%.2f "
              "wall_s=%.2f unacked=%d maxrss_kb=%ld rejoins=%llu reader_recreations=%llu recoveries=%llu\n",
              static_cast<unsigned long long>(published), static_cast<unsigned long long>(failed),
              static_cast<unsigned long long>(skipped), static_cast<unsigned long long>(late), max_late_ms, cpu, wall,
              unacked, ru.ru_maxrss, static_cast<unsigned long long>(rejoins),
              static_cast<unsigned long long>(reader_recreations), static_cast<unsigned long long>(recoveries));
  std::fflush(stdout);
  return 0;
}
