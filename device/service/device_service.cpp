// The device service: its DDS link (readers, writers, the state and
// telemetry publishers), the real-time controller it hands plans and
// commands to, and its run loop. Message conversions are in
// device_messages.cpp, the calibration history in calibration_store.cpp.
#include "device/service/device_service.hpp"

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/plant_bus.hpp"

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "idl/contract/ids.hpp"
#include "idl/names.hpp"
#include "device/control/plan.hpp"
#include "device/core/clock.hpp"
#include "device/core/log.hpp"
#include "device/kinematics/spindle.hpp"
#include "device/sim/sim_backend.hpp"
#include "rehab/msg/calibrationPubSubTypes.h"
#include "rehab/msg/devicePubSubTypes.h"
#include "rehab/msg/device_statusPubSubTypes.h"
#include "rehab/msg/prescriptionPubSubTypes.h"
#include "rehab/msg/sessionPubSubTypes.h"
#include "rehab/msg/state_batchPubSubTypes.h"
#include "device/core/version.hpp"
#include "device/dds/dds.hpp"
#include "device/dds/silence_ladder.hpp"
#include "device/service/device_messages.hpp"
#include "device/service/state_batcher.hpp"
#include "device/service/status_tracker.hpp"

namespace rehab::device {

namespace msg = rehab::msg;
using hardware::FaultCode;

std::optional<hardware::DeviceModel> parse_model(const std::string& s) {
  if (s == "spindle") return hardware::DeviceModel::kSpindle;
  if (s == "ulrr") return hardware::DeviceModel::kUlrr;
  return std::nullopt;
}

std::string default_session_id(const std::string& device_id, std::uint64_t session_number) {
  const std::time_t t = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&t, &utc);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &utc);
  std::string id = device_id.substr(0, 40) + "-" + stamp + "-" + std::to_string(session_number);
  return id.substr(0, 63);
}

// ---------------------------------------------------------------- service

// The device's DDS entities: made together at start and again when the
// clinic link's recovery ladder recreates the participant. Declaration
// order is teardown order reversed: endpoints go before their participant.
struct DeviceDds {
  std::unique_ptr<dds::Participant> participant;
  std::unique_ptr<dds::Writer<msg::DeviceInfoPubSubType>> w_info;
  std::unique_ptr<dds::Writer<msg::DeviceStatePubSubType>> w_state;
  std::unique_ptr<dds::Writer<msg::DeviceStateBatchPubSubType>> w_batch;  // the recorder's state stream
  std::unique_ptr<dds::Writer<msg::DeviceStatusPubSubType>> w_status;     // the clinic's low-rate view
  std::unique_ptr<dds::Writer<msg::FaultEventPubSubType>> w_fault;
  std::unique_ptr<dds::Writer<msg::SessionEventPubSubType>> w_session;
  std::unique_ptr<dds::Writer<msg::PrescriptionAckPubSubType>> w_ack;
  std::unique_ptr<dds::Reader<msg::ExerciseCommandPubSubType>> r_cmd;
  std::unique_ptr<dds::Reader<msg::PrescriptionPubSubType>> r_rx;
  std::unique_ptr<dds::Reader<msg::HeartbeatPubSubType>> r_hb;
  std::unique_ptr<dds::Reader<msg::CalibrationResultPubSubType>> r_cal;

  // Permissions model (docs/deployment.md section 2): everything the device
  // writes and everything addressed to it is in its own partition, in every
  // profile, so open and secure deployments behave alike. The clinic's
  // heartbeat is read from partition "clinic" only: the home's display may
  // write into device/<id>, so a heartbeat from there would let it hide a
  // lost clinic link.
  static dds::EndpointOptions own(const std::string& id) { return {.partitions = {dds::partition::device(id)}}; }
  static dds::EndpointOptions heartbeats() { return {.partitions = {dds::partition::kClinic}}; }

  // The readers of what the clinic writes (its heartbeat, the prescription)
  // on this participant: the endpoints the ladder's first step recreates.
  Status make_clinic_readers(const std::string& id) {
    auto hb = participant->reader<msg::HeartbeatPubSubType>(dds::topic::kHeartbeat, "heartbeat", heartbeats());
    if (!hb) return tl::unexpected(hb.error());
    auto rx = participant->reader<msg::PrescriptionPubSubType>(dds::topic::kPrescription, "prescription", own(id));
    if (!rx) return tl::unexpected(rx.error());
    r_hb = std::move(*hb);
    r_rx = std::move(*rx);
    return {};
  }

  static Result<DeviceDds> make(const ServiceOptions& opt) {
    DeviceDds d;
    dds::ParticipantOptions po;
    po.domain_id = opt.dds_domain;
    po.profile = opt.dds_profile;
    po.name = "rehab-device/" + opt.id;
    auto part = dds::Participant::create(po);
    if (!part) return tl::unexpected(part.error());
    d.participant = std::move(*part);
    auto& P = *d.participant;
#define REHAB_MAKE(var, expr)                              \
  {                                                        \
    auto x = (expr);                                       \
    if (!x) return tl::unexpected(x.error());              \
    d.var = std::move(*x);                                 \
  }
    const dds::EndpointOptions mine = own(opt.id);
    REHAB_MAKE(w_info, P.writer<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", mine));
    REHAB_MAKE(w_state, P.writer<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", mine));
    REHAB_MAKE(w_batch, P.writer<msg::DeviceStateBatchPubSubType>(dds::topic::kDeviceStateBatch, "device_state_batch", mine));
    REHAB_MAKE(w_status, P.writer<msg::DeviceStatusPubSubType>(dds::topic::kDeviceStatus, "device_status", mine));
    REHAB_MAKE(w_fault, P.writer<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", mine));
    REHAB_MAKE(w_session, P.writer<msg::SessionEventPubSubType>(dds::topic::kSessionEvent, "session_event", mine));
    REHAB_MAKE(w_ack, P.writer<msg::PrescriptionAckPubSubType>(dds::topic::kPrescriptionAck, "prescription_ack", mine));
    REHAB_MAKE(r_cmd, P.reader<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", mine));
    REHAB_MAKE(r_cal, P.reader<msg::CalibrationResultPubSubType>(dds::topic::kCalibrationResult, "calibration_result", mine));
#undef REHAB_MAKE
    if (auto r = d.make_clinic_readers(opt.id); !r) return tl::unexpected(r.error());
    return d;
  }
};

struct DeviceService::Impl : DeviceDds {
  ServiceOptions opt;
  std::unique_ptr<hardware::ConfigFile> config;
  std::unique_ptr<hardware::HardwareSystem> hw;
  control::ControlConfig ccfg;
  control::ControllerLink link;
  std::unique_ptr<control::DeviceController> ctl;
  std::unique_ptr<control::TaskModel> planner;  // for validation (subscriber thread)
  control::RtLoop loop;
  CalibrationStore calib{""};
  std::int64_t started_utc = 0, started_mono = 0;

  std::optional<StateBatcher> batcher;                                     // publisher thread only
  std::uint64_t batch_write_failures = 0;                                  // publisher thread only
  std::optional<StatusTracker> status;                                      // publisher thread only
  StateLatency state_latency;                                               // publisher thread only
  // Held by the publisher thread while it uses the writers (each pass of its
  // loop) and by the subscriber thread while it swaps in a recreated
  // participant: the swap is a few pointer moves, so the publisher waits
  // microseconds; making and deleting the participants happen outside it.
  std::mutex dds_mu;
  // The clinic link's matched-but-silent ladder (subscriber thread only).
  std::optional<dds::SilenceLadder> clinic_ladder;

  // Shared by the two non-RT threads.
  std::mutex mu;
  std::map<const control::Plan*, std::unique_ptr<control::Plan>> plans;
  std::map<std::uint64_t, std::string> session_ids;                 // session number -> id
  std::map<std::uint64_t, std::pair<std::string, std::uint32_t>> plan_rx;  // plan id -> prescription id, version
  std::map<std::uint32_t, msg::CalibrationResult> cal_results;      // by version
  struct PendingCal {
    std::uint64_t seq = 0;
    Calibration cal;
    bool rollback = false;
  };
  std::vector<PendingCal> pending_cal;
  // Prescriptions handed to the controller, acknowledged on the DDS side
  // only when the controller's own CommandAck says it took the plan.
  struct PendingRx {
    std::uint64_t seq = 0;
    std::string prescription_id;
    std::uint32_t version = 0;
  };
  std::vector<PendingRx> pending_rx;
  std::string patient_id;
  std::pair<std::string, std::uint32_t> last_rx{"", 0};
  std::uint64_t plan_counter = 0;
  std::uint64_t session_counter = 0;
  std::uint64_t request_seq = 1'000'000'000;
  std::uint64_t fault_seq = 0;
  std::atomic<bool> threads_stop{false};
  std::thread publisher, subscriber;

  void log(const std::string& s) const {
    // Never from the control thread: its messages come here through the queues.
    if (!opt.quiet) rehab::log::info("[%s] %s", opt.id.c_str(), s.c_str());
  }

  bool push(const control::ControlRequest& r) {
    for (int i = 0; i < 100; ++i) {
      if (link.requests.try_push(r)) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    log("controller request queue full; request dropped");
    return false;
  }

  const control::Plan* own(std::unique_ptr<control::Plan> p) {
    std::lock_guard<std::mutex> g(mu);
    const control::Plan* raw = p.get();
    plans.emplace(raw, std::move(p));
    return raw;
  }

  void publish_info() {
    if (!w_info) return;
    msg::DeviceInfo i;
    i.device_id(opt.id);
    i.model(static_cast<msg::DeviceModel>(opt.model));
    i.serial(hw->info().serial.substr(0, 64));
    i.software_version(rehab::version::project());
    i.hardware_backend(opt.hardware);
    const kin::SpindleGeometry g = kin::SpindleGeometry::built();
    i.spindle().alpha1_rad(g.alpha1_rad);
    i.spindle().alpha2_rad(g.alpha2_rad);
    i.spindle().gamma1_rad(g.gamma1_rad);
    i.spindle().gamma2_rad(g.gamma2_rad);
    const kin::UlrrGeometry u = kin::UlrrGeometry::built();
    i.ulrr().l1_m(u.l1_m);
    i.ulrr().l2_m(u.l2_m);
    i.ulrr().l3_m(u.l3_m);
    i.ulrr().l4_m(u.l4_m);
    i.ulrr().lift_min_m(ccfg.safety.joints[2].position_min_si);
    i.ulrr().lift_max_m(ccfg.safety.joints[2].position_max_si);
    for (std::size_t k = 0; k < 3; ++k) {
      const auto& j = ccfg.safety.joints[k];
      i.joint_limits()[k].position_si().lower_si(j.position_min_si);
      i.joint_limits()[k].position_si().upper_si(j.position_max_si);
      i.joint_limits()[k].max_velocity_si(j.max_velocity_si);
      i.joint_limits()[k].max_effort_si(j.max_effort_si);
    }
    i.max_handle_force_N(ccfg.safety.max_handle_force_N);
    i.max_handle_torque_Nm(ccfg.safety.max_handle_torque_Nm);
    i.singularity_condition_limit(opt.model == hardware::DeviceModel::kSpindle ? 1.0 / ccfg.safety.singularity_margin
                                                                               : 0.0);
    i.control_rate_hz(ccfg.rate_hz);
    i.state_rate_hz(ccfg.state_rate_hz);
    const Calibration c = calib.current();
    i.calibration_version(c.version);
    for (std::size_t k = 0; k < 3; ++k) i.calibration_offsets_si()[k] = c.offsets[k];
    i.started(stamp(started_utc, started_mono));
    (void)w_info->write(i);
  }

  void ack_prescription(const std::string& prescription_id, std::uint32_t version, bool ok, const std::string& reason) {
    msg::PrescriptionAck a;
    a.device_id(opt.id);
    a.prescription_id(prescription_id);
    a.version(version);
    a.status(ok ? msg::ACK_ACCEPTED : msg::ACK_REJECTED);
    a.reject_reason(reason.substr(0, 255));
    a.timestamp(stamp(utc_ns(), mono_ns()));
    if (w_ack) (void)w_ack->write(a);
    log("prescription " + prescription_id + " v" + std::to_string(version) + (ok ? " accepted" : " rejected: " + reason));
  }

  // Hands a prescription (plan, or null for a revocation) to the controller;
  // the acknowledgement follows from the controller's answer (on_ack). A
  // request the controller cannot take is rejected here, and its plan freed.
  void hand_over(const std::pair<std::string, std::uint32_t>& key, const control::Plan* plan) {
    control::ControlRequest r;
    r.kind = control::ControlRequest::Kind::kSetPrescription;
    r.plan = plan;
    {
      std::lock_guard<std::mutex> g(mu);
      r.command_sequence = ++request_seq;
      pending_rx.push_back({r.command_sequence, key.first, key.second});
    }
    if (push(r)) {
      last_rx = key;
      return;
    }
    {
      std::lock_guard<std::mutex> g(mu);
      std::erase_if(pending_rx, [&](const PendingRx& x) { return x.seq == r.command_sequence; });
      if (plan) {
        plan_rx.erase(plan->id);
        plans.erase(plan);
      }
    }
    ack_prescription(key.first, key.second, false, "the device's controller did not take the plan (request queue full)");
  }

  void on_prescription(const msg::Prescription& p) {
    if (p.device_id().to_string() != opt.id) return;
    const std::pair<std::string, std::uint32_t> key{p.prescription_id().to_string(), p.version()};
    if (key == last_rx) return;  // re-delivery of the one we have
    if (!p.active()) return hand_over(key, nullptr);
    control::PlanRequest rq;
    rq.limits = to_limits(p.limits());
    for (const auto& b : p.blocks()) rq.blocks.push_back(to_block(b));
    auto plan = control::build_plan(rq, ccfg, *planner, ++plan_counter);
    if (!plan) {
      // The previous prescription stays active.
      ack_prescription(key.first, key.second, false, plan.error().message);
      return;
    }
    const control::Plan* raw = own(std::move(*plan));
    {
      std::lock_guard<std::mutex> g(mu);
      plan_rx[raw->id] = key;
      patient_id = p.patient_id().to_string();
    }
    hand_over(key, raw);
  }

  void on_command(const msg::ExerciseCommand& c) {
    if (c.device_id().to_string() != opt.id) return;  // keyed by device: not ours
    link.last_command_ns.store(mono_ns(), std::memory_order_relaxed);
    const auto kind = static_cast<control::CommandKind>(c.kind());
    if (kind != control::CommandKind::kHeartbeat)
      log("command " + std::to_string(static_cast<int>(c.kind())) + " (#" + std::to_string(c.command_sequence()) +
          ") from " + c.issuer().to_string());
    control::ControlRequest r;
    r.kind = control::ControlRequest::Kind::kCommand;
    r.command = kind;
    r.command_sequence = c.command_sequence();
    switch (kind) {
      case control::CommandKind::kHeartbeat:
      case control::CommandKind::kNone:
        return;
      case control::CommandKind::kSetMode: {
        control::PlanRequest rq;
        rq.prescription = false;
        rq.blocks.push_back(to_block(c.block()));
        control::SafetyLimits lim{};
        auto plan = control::build_plan(rq, ccfg, *planner, ++plan_counter);
        (void)lim;
        if (!plan) {
          log("SET_MODE refused: " + plan.error().message);
          return;
        }
        r.plan = own(std::move(*plan));
        break;
      }
      case control::CommandKind::kStartSession: {
        std::lock_guard<std::mutex> g(mu);
        r.session_number = ++session_counter;
        std::string sid = c.session_id().to_string();
        // "default: the device chooses": unique per device and start time, so
        // the recorder can file the session (it ignores state without one).
        if (sid.empty()) sid = default_session_id(opt.id, r.session_number);
        session_ids[r.session_number] = sid;
        log("session " + sid + " requested");
        break;
      }
      case control::CommandKind::kAcceptCalibration:
      case control::CommandKind::kRollbackCalibration: {
        PendingCal pc;
        if (kind == control::CommandKind::kAcceptCalibration) {
          std::lock_guard<std::mutex> g(mu);
          auto it = cal_results.find(c.calibration_version());
          if (it == cal_results.end() || it->second.status() != msg::CALIBRATION_SUCCEEDED)
            return calibration_notice(c.calibration_version(), "no successful calibration result with that version");
          pc.cal.version = c.calibration_version();
          hardware::Axes sd{};
          for (std::size_t k = 0; k < 3; ++k) {
            pc.cal.offsets[k] = it->second.offsets_si()[k];
            sd[k] = it->second.offsets_stddev_si()[k];
          }
          const std::string why = calibration_refusal(opt.model, calib.current(), pc.cal.offsets, sd,
                                                      opt.calibration_limits);
          if (!why.empty()) return calibration_notice(c.calibration_version(), why);
        } else {
          pc.rollback = true;
        }
        r.kind = control::ControlRequest::Kind::kCalibration;
        {
          std::lock_guard<std::mutex> g(mu);
          if (pc.rollback) {
            // The one before the current; store and file unchanged until the controller accepts.
            auto prev = calib.previous();
            if (!prev) {
              log("ROLLBACK_CALIBRATION refused: " + prev.error().message);
              return;
            }
            pc.cal = *prev;
          }
          r.offsets = pc.cal.offsets;
          r.calibration_version = pc.cal.version;
          r.command_sequence = pc.seq = ++request_seq;
          pending_cal.push_back(pc);
        }
        break;
      }
      default:
        break;
    }
    push(r);
  }

  // A refused calibration change: logged and published as a FaultEvent
  // notice (code NONE, severity WARNING, not active, fault_sequence 0: no
  // controller fault transition), so the operator's display and the
  // recorder see the reason. Called with `mu` held or not; takes no lock.
  void calibration_notice(std::uint32_t version, const std::string& why) {
    publish_notice("calibration version " + std::to_string(version) + " refused: " + why, false);
  }
  // The same notice form for a hardware link condition (active: it holds).
  void publish_notice(const std::string& m, bool active) {
    log(m);
    msg::FaultEvent ev;
    ev.device_id(opt.id);
    ev.fault_sequence(0);
    ev.timestamp(stamp(utc_ns(), mono_ns()));
    ev.code(msg::FAULT_NONE);
    ev.severity(msg::FAULT_SEVERITY_WARNING);
    ev.active(active);
    ev.axis(0xFFFFFFFFu);
    ev.message(m.substr(0, 255));
    if (w_fault) (void)w_fault->write(ev);
  }

  void on_ack(const control::CommandAck& a) {
    PendingCal pc;
    bool is_cal = false;
    std::optional<PendingRx> rx;
    {
      std::lock_guard<std::mutex> g(mu);
      for (auto it = pending_rx.begin(); it != pending_rx.end(); ++it) {
        if (it->seq == a.command_sequence) {
          rx = *it;
          pending_rx.erase(it);
          break;
        }
      }
      for (auto it = pending_cal.begin(); it != pending_cal.end(); ++it) {
        if (it->seq == a.command_sequence) {
          pc = *it;
          pending_cal.erase(it);
          is_cal = true;
          break;
        }
      }
    }
    if (rx) {
      ack_prescription(rx->prescription_id, rx->version, a.accepted,
                       a.accepted ? "" : "the device's controller refused the plan");
      return;
    }
    if (is_cal) {
      if (!a.accepted)
        return calibration_notice(pc.cal.version, "the device is moving (stop the exercise first)");
      std::lock_guard<std::mutex> g(mu);
      Status s = pc.rollback ? Status(calib.rollback().map([](const Calibration&) {})) : calib.push(pc.cal);
      if (!s) log("calibration not persisted: " + s.error().message);
      log("calibration version " + std::to_string(calib.current().version) + " applied");
      publish_info();
      return;
    }
    // Any other refused command: a notice (same form as a refused
    // calibration), so whoever sent it sees why; rehab-cmd --wait matches its
    // own by the "(#sequence)" in the text.
    if (!a.accepted) {
      std::string m = "command " + std::string(msg::name(static_cast<msg::CommandKind>(a.command))) + " (#" +
                      std::to_string(a.command_sequence) + ") refused: " + std::string(control::to_string(a.reason));
      if (a.blocking_fault != hardware::FaultCode::kNone)
        m += " (fault " + std::string(hardware::to_string(a.blocking_fault)) + ")";
      publish_notice(m, false);
    }
  }

  void subscriber_loop() {
    msg::ExerciseCommand dummy;
    (void)dummy;
    while (!threads_stop.load()) {
      if (r_cmd) r_cmd->wait(std::chrono::milliseconds(5));
      if (r_hb)
        r_hb->take([&](const msg::Heartbeat& h, const auto&) {
          // The reader is in partition "clinic" only, which on a secure
          // domain only the clinic identity may write (roles/clinic.xml.in);
          // the role field alone proves nothing (any writer can set it).
          if (h.role().to_string() == "clinic") link.last_heartbeat_ns.store(mono_ns(), std::memory_order_relaxed);
        });
      if (r_cal)
        r_cal->take([&](const msg::CalibrationResult& c, const auto&) {
          if (c.device_id().to_string() != opt.id) return;
          std::lock_guard<std::mutex> g(mu);
          cal_results[c.calibration_version()] = c;
        });
      if (r_rx) r_rx->take([&](const msg::Prescription& p, const auto&) { on_prescription(p); });
      if (r_cmd) r_cmd->take([&](const msg::ExerciseCommand& c, const auto&) { on_command(c); });
      if (clinic_ladder && mono_ns() >= next_link_check_ns) {
        supervise_clinic_link();
        next_link_check_ns = mono_ns() + 100'000'000;
      }
    }
  }

  std::int64_t next_link_check_ns = 0;  // subscriber thread

  // The clinic link's recovery ladder (dds::SilenceLadder), on the
  // subscriber thread: never in a callback, never on the control thread. The
  // safe behaviour does not wait for it: the control loop's clinic-link
  // deadline (safety.clinic_deadline_s, 1 s) has already brought an
  // exercise to a protective stop; a recovered link only lets the next one run.
  void supervise_clinic_link() {
    dds::SilenceLadder& l = *clinic_ladder;
    const dds::RecoveryAction a =
        l.poll(mono_ns(), r_hb && r_hb->matched() > 0, link.last_heartbeat_ns.load(std::memory_order_relaxed));
    char silent[32];
    std::snprintf(silent, sizeof silent, "%.1f s", static_cast<double>(l.silent_ns()) * 1e-9);
    if (l.recovered_now()) {
      publish_notice("clinic link recovered: the clinic's heartbeat is heard again (recovery " +
                         std::to_string(l.recoveries()) + ")",
                     false);
      return;
    }
    if (a == dds::RecoveryAction::kNone) return;
    const std::string next = " (step " + std::to_string(l.step()) + ", next in " +
                             std::to_string(l.next_delay_ns() / 1'000'000'000) + " s while silent)";
    if (a == dds::RecoveryAction::kRecreateEndpoints) {
      const int matched = r_hb ? r_hb->matched() : 0;
      if (auto r = make_clinic_readers(opt.id); !r) {
        publish_notice("clinic link silent for " + std::string(silent) + ": cannot recreate its readers: " +
                           r.error().message + next,
                       true);
        return;
      }
      publish_notice("clinic link silent for " + std::string(silent) + " with its heartbeat writer matched (" +
                         std::to_string(matched) + "): heartbeat and prescription readers recreated" + next,
                     true);
      return;
    }
    // A new participant with every endpoint, made while the old one still
    // publishes, swapped in under dds_mu; the old one is deleted after, at
    // the end of this block (endpoints, then the participant; bounded).
    {
      auto fresh = DeviceDds::make(opt);
      if (!fresh) {
        publish_notice("clinic link silent for " + std::string(silent) + ": cannot recreate the participant: " +
                           fresh.error().message + next,
                       true);
        return;
      }
      {
        std::lock_guard<std::mutex> g(dds_mu);
        std::swap(static_cast<DeviceDds&>(*this), *fresh);
      }
      std::lock_guard<std::mutex> g(mu);  // the calibration store
      publish_info();
    }
    publish_notice("clinic link silent for " + std::string(silent) + ": participant recreated" + next, true);
  }

  // sid: the id of s.session_number, looked up when the number changes.
  void session_of(const control::StateSample& s, std::string& sid, std::uint64_t& sid_num) {
    if (s.session_number != sid_num) {
      std::lock_guard<std::mutex> g(mu);
      auto it = session_ids.find(s.session_number);
      sid = it == session_ids.end() ? "" : it->second;
      sid_num = s.session_number;
    }
  }

  void write_state(const control::StateSample& s, msg::DeviceState& m, std::string& sid, std::uint64_t& sid_num) {
    session_of(s, sid, sid_num);
    device::to_device_state(s, m);
    m.session_id(sid);
  }

  // The publisher thread's scheduling (ServiceOptions::publisher_priority),
  // set from the thread itself when it starts.
  void publisher_priority() {
    const int prio = effective_publisher_priority(opt);
    if (prio <= 0) return;
    sched_param sp{};
    sp.sched_priority = prio;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); e != 0)
      rehab::log::warning("[%s] publisher thread: SCHED_FIFO priority %d refused (%s): normal scheduling, state "
                          "samples may wait behind other processes",
                          opt.id.c_str(), prio, std::strerror(e));
  }

  void publisher_loop(std::atomic<std::uint64_t>& written) {
    msg::DeviceState m;
    m.device_id(opt.id);
    std::string sid;
    std::uint64_t sid_num = 0;
    control::StateSample s;
    control::FaultRecord f;
    control::SessionEventRecord e;
    control::CommandAck a;
    const control::Plan* retired;
    bool last = false;
    // The tick of the next state sample (its DeviceState timestamp), for the spin.
    const std::int64_t spin_ns = opt.publisher_spin_ns;
    const std::int64_t lead_ns = spin_ns > 0 ? opt.publisher_lead_ns : 0;
    const std::int64_t loop_period_ns = static_cast<std::int64_t>(std::llround(1e9 / ccfg.rate_hz));
    const std::int64_t state_period_ns =
        loop_period_ns * static_cast<std::int64_t>(std::max(1.0, std::round(ccfg.rate_hz / ccfg.state_rate_hz)));
    std::int64_t next_state_tick = 0;
    std::int64_t last_write_end_ns = 0;  // this pass's last state write returned (0: none)
    // A batch that could not be written is lost to the recorder; it records
    // the missing sequence numbers as a gap.
    auto write_batch = [this](const msg::DeviceStateBatch& b) {
      if (!w_batch->write(b)) ++batch_write_failures;
    };
    const bool batching = opt.dds_publish_state && w_batch && batcher;
    const std::int64_t info_period_ns = static_cast<std::int64_t>(opt.info_period_s * 1e9);
    std::int64_t next_info_ns = mono_ns() + info_period_ns;
    std::uint64_t link_notice_seen = 0;
    while (true) {
      // Read before draining: a sample pushed after this wakes the wait below.
      const std::uint32_t pushed = link.state_ready.generation();
      std::unique_lock<std::mutex> dds_guard(dds_mu);  // the writers stay while this pass uses them
      // The state samples first: the rest of the pass (notices, DeviceInfo,
      // batches, status, faults, ...) does not stand between a sample and
      // its write.
      while (link.state.try_pop(s)) {
        // The loop's wake-up (tick + wake-up error) -> queued -> this pass.
        state_latency.build.add(s.pushed_mono_ns - s.stamp_mono_ns - s.loop_period_error_ns);
        const std::int64_t pass_ns = mono_ns();
        state_latency.handoff.add(pass_ns - s.pushed_mono_ns);
        next_state_tick = s.stamp_mono_ns + state_period_ns;
        if (opt.dds_publish_state && w_state) {
          write_state(s, m, sid, sid_num);
          const std::int64_t write_ns = mono_ns();
          (void)w_state->write(m);
          last_write_end_ns = mono_ns();
          state_latency.convert.add(write_ns - pass_ns);
          state_latency.write.add(last_write_end_ns - write_ns);
          if (batching) batcher->add(s, sid, write_batch);
        }
        session_of(s, sid, sid_num);
        if (w_status && status->update(s, sid)) {
          status->status().published(stamp(utc_ns(), mono_ns()));
          (void)w_status->write(status->status());
        }
        written.fetch_add(1, std::memory_order_relaxed);
      }
      if (auto n = hw->joint_sensors().link_notice(); n.sequence != link_notice_seen) {
        link_notice_seen = n.sequence;
        publish_notice(n.text, n.present);  // e.g. the CAN bus went error-passive
      }
      if (info_period_ns > 0 && mono_ns() >= next_info_ns) {
        std::lock_guard<std::mutex> g(mu);  // the calibration store
        publish_info();
        next_info_ns += info_period_ns;
      }
      if (batching) {
        if (last) batcher->flush(write_batch);  // shutdown: the partial batch too
        else (void)batcher->flush_due(mono_ns(), write_batch);
      }
      while (link.faults.try_pop(f)) {
        msg::FaultEvent ev;
        ev.device_id(opt.id);
        ev.fault_sequence(f.fault_sequence);
        ev.timestamp(stamp(f.stamp_utc_ns, f.stamp_mono_ns));
        ev.code(static_cast<msg::FaultCode>(f.code));
        ev.severity(static_cast<msg::FaultSeverity>(f.severity));
        ev.active(f.active);
        ev.axis(f.axis);
        ev.measured_si(f.measured_si);
        ev.limit_si(f.limit_si);
        ev.message(std::string(hardware::to_string(f.code)) + (f.active ? " raised" : " cleared"));
        if (w_fault) (void)w_fault->write(ev);
        log(std::string("fault ") + std::string(hardware::to_string(f.code)) + (f.active ? " raised" : " cleared") +
            " (measured " + std::to_string(f.measured_si) + ", limit " + std::to_string(f.limit_si) + ")");
      }
      while (link.sessions.try_pop(e)) {
        msg::SessionEvent ev;
        ev.device_id(opt.id);
        {
          std::lock_guard<std::mutex> g(mu);
          auto it = session_ids.find(e.session_number);
          ev.session_id(it == session_ids.end() ? "" : it->second);
          auto pr = plan_rx.find(e.plan_id);
          if (pr != plan_rx.end()) {
            ev.prescription_id(pr->second.first);
            ev.prescription_version(pr->second.second);
          }
          ev.patient_id(patient_id);
        }
        ev.event_sequence(e.event_sequence);
        ev.timestamp(stamp(e.stamp_utc_ns, e.stamp_mono_ns));
        ev.kind(static_cast<msg::SessionEventKind>(e.kind));
        ev.block_index(e.block_index);
        ev.repetition(e.repetition);
        ev.mode(static_cast<msg::ExerciseMode>(e.mode));
        ev.state_sequence_number(e.state_sequence_number);
        std::ostringstream d;
        if (e.cause != FaultCode::kNone) d << "fault " << hardware::to_string(e.cause) << "; ";
        if (e.kind == control::SessionEventKind::kBlockEnd) {
          d.precision(4);
          d << "range";
          for (std::size_t k = 0; k < 3; ++k) d << " [" << e.range_min[k] << ", " << e.range_max[k] << "]";
          d << " md";
          for (std::size_t k = 0; k < 3; ++k) d << ' ' << e.tracking_md_si[k];
          d << " rmsd";
          for (std::size_t k = 0; k < 3; ++k) d << ' ' << e.tracking_rmsd_si[k];
        }
        ev.detail(d.str().substr(0, 255));
        if (w_session) (void)w_session->write(ev);
      }
      while (link.acks.try_pop(a)) on_ack(a);
      while (link.retired.try_pop(retired)) {
        std::lock_guard<std::mutex> g(mu);
        plans.erase(retired);
      }
      if (last) break;
      dds_guard.unlock();
      if (threads_stop.load()) last = true;  // one more drain after the loop ended
      // Woken by the control thread's next state sample; at the latest 1 ms
      // after this pass for the other queues (faults, session events, acks,
      // retired plans), the batch and status deadlines and the shutdown.
      // (Polling alone, every 1 ms, made a sample wait up to a whole period
      // for the pass: tests/bench/bench_dds_latency.cpp.) With a spin, the
      // thread also wakes at the next sample's tick, when the control thread
      // wakes, and polls for the sample: its own wake-up (tens of us on a
      // VM) then runs beside the control thread's instead of after it.
      const std::int64_t now = mono_ns(), poll = now + 1'000'000;
      if (last_write_end_ns != 0) {
        state_latency.after_write.add(now - last_write_end_ns);
        last_write_end_ns = 0;
      }
      bool ready = false;
      if (spin_ns > 0 && next_state_tick > 0 && next_state_tick < poll && now < next_state_tick + spin_ns) {
        ready = next_state_tick - lead_ns > now && link.state_ready.wait_until(pushed, next_state_tick - lead_ns);
        if (!ready) ready = link.state_ready.spin_until(pushed, next_state_tick + spin_ns);
      }
      if (!ready) (void)link.state_ready.wait_until(pushed, poll);
    }
  }
};

int effective_publisher_priority(const ServiceOptions& opt) {
  if (opt.rt_policy == control::RtPolicy::kNone) return 0;
  return opt.publisher_priority < 0 ? std::max(opt.rt_priority - 10, 0) : opt.publisher_priority;
}

Result<std::unique_ptr<DeviceService>> DeviceService::create(const ServiceOptions& opt) {
  std::unique_ptr<DeviceService> s(new DeviceService());
  s->impl_ = std::make_unique<Impl>();
  Impl& im = *s->impl_;
  im.opt = opt;
  if (!contract::id_length_ok(opt.id, contract::kDeviceIdMaxLength))
    return error("--id must be 1.." + std::to_string(contract::kDeviceIdMaxLength) + " characters");
  if (!(opt.info_period_s >= 0.0 && opt.info_period_s <= 3600.0))
    return error("--info-period-s must lie in 0..3600 s, got " + std::to_string(opt.info_period_s));
  if (auto ok = dds::partition::check_device_id(opt.id); !ok) return error("--id: " + ok.error().message);
  if (opt.publisher_priority < -1 || opt.publisher_priority > 98)
    return error("--publisher-priority must lie in 0..98 (or -1: --rt-priority - 10), got " +
                 std::to_string(opt.publisher_priority));
  if (opt.publisher_spin_ns < 0 || opt.publisher_spin_ns > 900'000)
    return error("--publisher-spin-us must lie in 0..900, got " + std::to_string(opt.publisher_spin_ns / 1000));
  if (opt.publisher_lead_ns < 0 || opt.publisher_lead_ns > 500'000)
    return error("--publisher-lead-us must lie in 0..500, got " + std::to_string(opt.publisher_lead_ns / 1000));
  if (opt.publisher_priority > 0 && opt.publisher_priority >= opt.rt_priority)
    return error("--publisher-priority (" + std::to_string(opt.publisher_priority) + ") must lie below --rt-priority (" +
                 std::to_string(opt.rt_priority) + "): the control loop must preempt the publisher");
  auto cf = hardware::ConfigFile::open(opt.config_file);
  if (!cf) return tl::unexpected(cf.error());
  im.config = std::move(*cf);
  im.config->allow_table("canopen");  // read by the CANopen backend when selected

  hardware::Registry reg;
  if (auto r = sim::register_backend(reg); !r) return tl::unexpected(r.error());
  {
    canopen::BackendOptions co;
    co.interface = opt.can_interface;
    co.torque_drives = opt.can_torque;
    co.capture_path = opt.can_capture;
    co.capture_format = opt.can_capture_candump ? can::CaptureFormat::candump : can::CaptureFormat::pcap;
    co.simulation = canopen::plant_drives();  // --can-if virtual: the drives move the simulated robot
    if (auto r = canopen::register_backend(reg, co); !r) return tl::unexpected(r.error());
  }
  hardware::HardwareConfig hc;
  hc.model = opt.model;
  hc.device_id = opt.id;
  hc.config_file = opt.config_file;
  hc.config = im.config.get();
  hc.state_dir = opt.state_dir;
  hc.seed = opt.seed;
  auto hw = reg.create(opt.hardware, hc);
  if (!hw) return tl::unexpected(hw.error());
  im.hw = std::move(*hw);
  if (auto c = im.hw->configure(); !c) return error("hardware " + opt.hardware + ": " + c.error().message);

  auto cc = control::read_control_config(opt.model, im.hw->info(), *im.config);
  if (!cc) return tl::unexpected(cc.error());
  im.ccfg = *cc;
  // Position-only drives (CANopen IP / CSP): position commands unless the file chooses.
  if ((im.hw->info().command_modes & hardware::mode_bit(hardware::CommandMode::kEffort)) == 0 &&
      !im.config->section("control").has("command_mode")) {
    im.ccfg.command_mode = hardware::CommandMode::kPosition;
  }
  if (opt.rate_hz > 0.0) im.ccfg.rate_hz = opt.rate_hz;
  if (opt.state_rate_hz > 0.0) im.ccfg.state_rate_hz = opt.state_rate_hz;
  if (im.ccfg.state_rate_hz > im.ccfg.rate_hz)
    return error("--state-rate-hz (" + std::to_string(im.ccfg.state_rate_hz) + ") must not exceed the loop rate (" +
                 std::to_string(im.ccfg.rate_hz) + ")");
  if (auto f = im.config->finish(); !f) return tl::unexpected(f.error());

  if (!opt.state_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(opt.state_dir, ec);
    if (ec) return error("--state-dir " + opt.state_dir + ": " + ec.message());
    im.calib = CalibrationStore(opt.state_dir + "/calibration-" + opt.id + ".txt");
    if (auto l = im.calib.load(); !l) return tl::unexpected(l.error());
  }

  im.ctl = std::make_unique<control::DeviceController>(*im.hw, control::make_task_model(opt.model), im.ccfg, im.link);
  // The persisted calibration is in force from the first reading on.
  if (im.calib.current().version != 0) im.ctl->set_startup_calibration(im.calib.current().offsets, im.calib.current().version);
  if (auto p = im.ctl->prepare(); !p) return tl::unexpected(p.error());
  im.planner = control::make_task_model(opt.model);
  {
    auto b = StateBatcher::create(opt.id, static_cast<msg::DeviceModel>(opt.model), StateBatchOptions{opt.state_batch});
    if (!b) return tl::unexpected(b.error());
    im.batcher.emplace(std::move(*b));
    auto t = StatusTracker::create(opt.id, StatusOptions{opt.status_period_ms * 1'000'000});
    if (!t) return tl::unexpected(t.error());
    im.status.emplace(std::move(*t));
  }
  im.started_utc = utc_ns();
  im.started_mono = mono_ns();

  // DDS entities: all created here, before any thread runs.
  auto d = DeviceDds::make(opt);
  if (!d) return tl::unexpected(d.error());
  static_cast<DeviceDds&>(im) = std::move(*d);
  if (opt.clinic_silence_s > 0.0) {
    const dds::SilenceLadderOptions lo{.silence_ns = static_cast<std::int64_t>(opt.clinic_silence_s * 1e9),
                                       .max_backoff_ns = static_cast<std::int64_t>(opt.clinic_recovery_max_s * 1e9),
                                       .participant_steps = true};
    if (auto v = dds::validate(lo); !v)
      return error("--clinic-silence-s / --clinic-recovery-max-s: " + v.error().message);
    im.clinic_ladder.emplace(lo);
  }
  im.publish_info();
  return s;
}

DeviceService::~DeviceService() {
  if (!impl_) return;
  impl_->threads_stop.store(true);
  impl_->loop.stop();
  if (impl_->subscriber.joinable()) impl_->subscriber.join();
  if (impl_->publisher.joinable()) impl_->publisher.join();
  if (impl_->hw) impl_->hw->shutdown();  // null when the hardware could not be built
}

Status DeviceService::run() {
  Impl& im = *impl_;
  control::RtOptions ro;
  ro.policy = im.opt.rt_policy;
  ro.priority = im.opt.rt_priority;
  ro.cpu = im.opt.rt_cpu;
  ro.spin_ns = im.opt.rt_spin_ns;
  im.link.publish_state.store(true);
  im.publisher = std::thread([&] {
    im.publisher_priority();
    im.publisher_loop(states_written_);
  });
  im.subscriber = std::thread([&] { im.subscriber_loop(); });
  const auto period = static_cast<std::int64_t>(std::llround(1e9 / im.ccfg.rate_hz));
  auto st = im.loop.start(period, ro, [this, &im](const control::CycleInfo& ci) {
    const bool more = im.ctl->cycle(ci);
    if ((ci.cycle & 1023u) == 0) {
      timespec ts{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
      rt_cpu_s_.store(static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec), std::memory_order_relaxed);
    }
    return more;
  });
  if (!st) {
    im.threads_stop.store(true);
    im.subscriber.join();
    im.publisher.join();
    return st;
  }
  im.log(std::string("running: ") + (im.opt.model == hardware::DeviceModel::kSpindle ? "spindle" : "ulrr") + " on " +
         im.opt.hardware + ", " + std::to_string(static_cast<int>(im.ccfg.rate_hz)) + " Hz loop, state at " +
         std::to_string(static_cast<int>(im.ccfg.state_rate_hz)) + " Hz, real-time " +
         (im.loop.setup_report().fifo ? "SCHED_FIFO" : "off") + (im.loop.setup_report().memory_locked ? "+mlock" : ""));
  const std::int64_t t0 = mono_ns();
  bool asked = false;
  while (im.loop.running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const bool timeout = im.opt.duration_s > 0.0 && static_cast<double>(mono_ns() - t0) * 1e-9 >= im.opt.duration_s;
    if ((stop_.load() || timeout) && !asked) {
      im.link.shutdown_requested.store(true);  // drives to hold, then idle, then the loop ends
      asked = true;
    }
  }
  im.loop.join();
  im.threads_stop.store(true);
  im.subscriber.join();
  im.publisher.join();
  const auto ls = im.loop.stats();
  im.log("stopped after " + std::to_string(ls.cycles) + " cycles, " + std::to_string(ls.overruns) +
         " overruns (longest run " + std::to_string(ls.longest_streak) + "; wake-up late p99 " +
         std::to_string(ls.wake_error.quantile_ns(0.99) / 1000) + " us, max " + std::to_string(ls.max_period_error_ns / 1000) +
         " us; cycle p99 " + std::to_string(ls.exec_time.quantile_ns(0.99) / 1000) + " us, max " +
         std::to_string(ls.max_cycle_ns / 1000) + " us), state samples written " + std::to_string(states_written_.load()) +
         " (queued to written p99 " + std::to_string(im.state_latency.handoff.quantile_ns(0.99) / 1000) + " us), dropped " +
         std::to_string(im.link.state.dropped()) + "; state batches " + std::to_string(im.batcher->batches()) +
         " (" + std::to_string(im.batch_write_failures) + " not written)" +
         (im.clinic_ladder ? "; clinic link recovery: " + std::to_string(im.clinic_ladder->endpoint_recreations()) +
                                 " reader and " + std::to_string(im.clinic_ladder->participant_recreations()) +
                                 " participant recreations, " + std::to_string(im.clinic_ladder->recoveries()) +
                                 " recovered"
                           : std::string()));
  (void)im.hw->deactivate();
  return {};
}

control::LoopStats DeviceService::loop_stats() const { return impl_->loop.stats(); }
const control::RtSetupReport& DeviceService::rt_report() const { return impl_->loop.setup_report(); }
std::uint64_t DeviceService::states_dropped() const noexcept { return impl_->link.state.dropped(); }
StateLatency DeviceService::state_latency() const { return impl_->state_latency; }

}  // namespace rehab::device