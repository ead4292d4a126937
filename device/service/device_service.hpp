#pragma once
// rehab-device: the process that owns one robot.
//
// Threads:
//   control    RtLoop at rate_hz running DeviceController::cycle (RT);
//   publisher  drains the controller's SPSC queues when the control thread
//              signals a state sample (ControllerLink::state_ready), at the
//              latest every millisecond, and
//              writes DeviceState / FaultEvent / SessionEvent (non-RT), and
//              the recorder's DeviceStateBatch of the same samples
//              (StateBatcher: full at --state-batch samples, or at most
//              40 ms after its oldest sample), and the clinic's low-rate
//              DeviceStatus (StatusTracker: every --status-period-ms, and
//              with the first sample that changes mode, safety, fault,
//              session or block);
//   subscriber waits on the readers (ExerciseCommand, Prescription,
//              Heartbeat, CalibrationResult), validates, builds plans and
//              pushes requests to the controller (non-RT); and watches the
//              clinic link: matched but silent, it recreates the clinic's
//              readers, then the whole participant (ServiceOptions::
//              clinic_silence_s).
// All DDS entities are created in create() and deleted after the threads
// end, except those the subscriber thread recreates for the clinic link
// (the publisher thread waits for the swap); none is created or deleted in
// a callback (there are no callbacks).
//
// Calibration: COMMAND_ACCEPT_CALIBRATION applies the offsets of the latest
// CalibrationResult with that version (status SUCCEEDED, this device);
// COMMAND_ROLLBACK_CALIBRATION returns to the previous one. The history is
// persisted in <state_dir>/calibration-<id>.txt and reported in DeviceInfo.
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "device/control/controller.hpp"
#include "device/control/rt_loop.hpp"
#include "device/hardware/system.hpp"

namespace rehab::device {

// Bounds on accepting a calibration. Why: a wrong fit (e.g. 39 deg on one
// motor) applied while holding re-references the controller by that much
// and trips kinematic_inconsistency, handle_force_limit and
// joint_velocity_limit; a home-posture correction is a few degrees. A bound
// <= 0 disables that check (the explicit override: rehab-device
// --calibration-max-change-deg 0 ...). Rollback is not bounded: it returns
// to a calibration that was accepted before.
struct CalibrationLimits {
  double max_change_rad = 0.17453292519943295;  // 10 deg per angle encoder, |new - applied|
  double max_change_m = 0.010;                  // ULRR lift, |new - applied|
  double max_stddev_rad = 0.008726646259971648; // 0.5 deg: the fit's reported standard deviation
  double max_stddev_m = 0.002;                  // ULRR lift
};

struct ServiceOptions {
  hardware::DeviceModel model = hardware::DeviceModel::kSpindle;
  std::string hardware = "sim";
  std::string can_interface;   // --hardware canopen: "virtual", "can0", ... ("" = from the config)
  bool can_torque = false;     // --can-torque: every drive in CST (mode 10), effort commands
  std::string can_capture;     // --can-capture FILE: every bus frame to FILE ("" = none)
  bool can_capture_candump = false;  // --can-capture-format candump (default pcap)
  std::string id;
  double rate_hz = 0.0;        // 0: from the config file (default 1000)
  double state_rate_hz = 0.0;  // 0: from the config file (default 100)
  std::string config_file;
  int dds_domain = 0;          // --dds-domain
  std::string dds_profile = "rehab_local";
  std::string state_dir;
  double duration_s = 0.0;     // 0: until SIGINT / SIGTERM
  control::RtPolicy rt_policy = control::RtPolicy::kTry;
  int rt_priority = 80;
  int rt_cpu = -1;
  std::int64_t rt_spin_ns = 0;  // hybrid wait margin (control::RtOptions::spin_ns)
  // SCHED_FIFO priority of the publisher thread, below rt_priority so the
  // control loop always preempts it: -1 = rt_priority - 10, 0 = normal
  // scheduling. Why: the control thread wakes it for every state sample; at
  // normal priority that wake-up waited behind whatever else ran (compilers
  // on a loaded 2-core host: tens of us at the median, milliseconds in the
  // tail). Not with rt_policy kNone; refused (no RLIMIT_RTPRIO): one warning,
  // normal scheduling, whatever the policy (the control loop is what kRequire
  // guarantees).
  int publisher_priority = -1;
  // The publisher thread also wakes at each state sample's tick and polls
  // for the sample, for at most this long after the tick (0: it sleeps until
  // the control thread wakes it). Why: on a VM a sleeping thread wakes tens
  // of us late; woken by the same tick as the control thread, that delay is
  // paid once, not twice. Costs the poll from the publisher's wake-up to the
  // sample (a few us a period; more when the loop is late): the publisher
  // thread took 7 % of a core with it, 8 % without (1 kHz, docs/device-service.md).
  std::int64_t publisher_spin_ns = 200'000;
  // With the poll: the publisher thread wakes this long before the tick
  // (0: at the tick). Why: both threads wake late from their timers, each
  // by its own error; when the publisher's is the larger by more than the
  // cycle's work, the sample waits for its wake-up (the hand-off's tail).
  // Costs the same time polled per state sample.
  std::int64_t publisher_lead_ns = 0;
  bool dds_publish_state = true;  // false: state samples drained, not written (benchmark baseline)
  // Samples per DeviceStateBatch for the recorder (1..64; device/service/state_batcher.hpp).
  std::size_t state_batch = 40;
  // DeviceInfo is written at start, on a calibration change and again every
  // info_period_s (0: never again). Transient-local durability gives it to a
  // late reader; the repeat covers one that lost it (seen in the 50-device
  // open-mode run: a clinic that never listed a device).
  double info_period_s = 30.0;
  // DeviceStatus (the clinic's view) at least this often while the loop
  // runs, and at once on a change (device/service/status_tracker.hpp);
  // 10..60000 ms. Written whether or not dds_publish_state is set.
  std::int64_t status_period_ms = 500;
  // The clinic link's recovery (device/dds/silence_ladder.hpp): the clinic's
  // heartbeat writer matched and no heartbeat for clinic_silence_s, the
  // subscriber thread recreates the heartbeat and prescription readers,
  // then the participant, clinic_silence_s later, then again after 2x, 4x ...
  // up to clinic_recovery_max_s, each step a notice (FaultEvent, FAULT_NONE).
  // 0: off. Independent of the safety deadline (safety.clinic_deadline_s),
  // which stops an exercise first.
  double clinic_silence_s = 5.0;
  double clinic_recovery_max_s = 60.0;
  CalibrationLimits calibration_limits;
  std::uint64_t seed = 1;
  bool quiet = false;
};

// One calibration: version and offsets (rad, or m for the ULRR lift).
struct Calibration {
  std::uint32_t version = 0;
  hardware::Axes offsets{};
};


// Why `offsets` (with the fit's standard deviations `stddev`) may not
// replace the applied calibration `current`; empty when it may. Names the
// encoder, the value and the bound (deg or mm). Non-finite values are
// always refused. Pure; thread-safe.
std::string calibration_refusal(hardware::DeviceModel model, const Calibration& current,
                                const hardware::Axes& offsets, const hardware::Axes& stddev,
                                const CalibrationLimits& limits);

// The persisted history; back() is the applied one. Not thread-safe.
class CalibrationStore {
 public:
  explicit CalibrationStore(std::string path) : path_(std::move(path)) {}
  Status load();
  Status save() const;
  Calibration current() const { return history_.empty() ? Calibration{} : history_.back(); }
  Status push(const Calibration& c);
  // Drops the current one; returns the one now applied (version 0: none).
  Result<Calibration> rollback();
  // What rollback() would apply, changing nothing (memory or file).
  Result<Calibration> previous() const;
  const std::string& path() const { return path_; }
  std::size_t size() const { return history_.size(); }

 private:
  std::string path_;
  std::vector<Calibration> history_;
};

// Per state sample, measured by the publisher thread: `build`, from the
// control loop's wake-up to the sample queued (the cycle's own work: read,
// control, write); `handoff`, from queued to the publisher thread's pass that
// writes it (its wake-up).
struct StateLatency {
  control::LatencyHistogram build;
  control::LatencyHistogram handoff;
  // After the hand-off: the DeviceState conversion (pass -> write() called),
  // the DDS write itself (key, serialization, the send with SYNCHRONOUS
  // publishing), and the rest of the pass after the last write of the pass
  // until the thread sleeps again (the CPU it holds while the subscriber's
  // threads may be waiting for one).
  control::LatencyHistogram convert;
  control::LatencyHistogram write;
  control::LatencyHistogram after_write;
};

class DeviceService {
 public:
  static Result<std::unique_ptr<DeviceService>> create(const ServiceOptions& opt);
  ~DeviceService();
  // Runs until stop() / the duration / a completed shutdown.
  Status run();
  // Async-signal-safe: asks for a clean shutdown (drives to hold, then idle).
  void stop() noexcept { stop_.store(true, std::memory_order_relaxed); }

  control::LoopStats loop_stats() const;
  const control::RtSetupReport& rt_report() const;
  std::uint64_t states_written() const noexcept { return states_written_.load(); }
  std::uint64_t states_dropped() const noexcept;
  double control_thread_cpu_s() const noexcept { return rt_cpu_s_.load(); }
  // Where a state sample's time goes before DDS has it. Read after run() returns.
  StateLatency state_latency() const;

  struct Impl;

 private:
  DeviceService() = default;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> states_written_{0};
  std::atomic<double> rt_cpu_s_{0.0};
};

// "spindle" / "ulrr".
std::optional<hardware::DeviceModel> parse_model(const std::string& s);

// The publisher thread's SCHED_FIFO priority these options give (0: normal scheduling).
int effective_publisher_priority(const ServiceOptions& opt);

/// Session id the device gives a START_SESSION that names none:
/// "<device id>-<UTC yyyymmddThhmmssZ>-<n>" (n = the device's session counter),
/// at most 63 characters. Not real-time safe (allocates; subscriber thread).
std::string default_session_id(const std::string& device_id, std::uint64_t session_number);

}  // namespace rehab::device
