// display_fake_device: a scripted stand-in for rehab-device, for the patient
// display's tests. Publishes DeviceInfo, Prescription, DeviceState (500 Hz),
// SessionEvent and FaultEvent for one device and obeys the display's
// ExerciseCommands (PAUSE, RESUME, PROTECTIVE_STOP). It knows nothing of
// rehab-device's internals: only the DDS contract (idl/, device/dds/).
//
//   display_fake_device --device-id ID [--model ulrr|spindle] [--rate 500] [--time-scale 3]
//
// Script on stdin, one command a line:
//   model ulrr|spindle     publish that device's info and plan (ends any session)
//   start [BLOCK]          start a session at block BLOCK (default 0)
//   fault CODE             the supervisor stops: FaultEvent + safety stop (CODE: range_of_motion,
//                          handle_force_limit, speed_limit, emergency_stop, sensor_fault ...)
//   warn                   a safety warning (speed) without a stop
//   rearm                  clear faults and stops, continue the session
//   silence | unsilence    stop / restart publishing DeviceState
//   language TAG|-         republish the plan with Prescription.language TAG ("-": none)
//   rest [SECONDS]         end the block here and rest SECONDS (default 30; the plan is republished)
//   finish                 the last block's last repetition, then the session's end ("completed")
//   quit                   (end of input quits too)
// Reports on stdout, one JSON object a line: {"event":"ready"}, {"event":"ok","line":...},
// {"event":"command","kind":"pause","issuer":"display","sequence":N,"session_id":...},
// {"event":"session","kind":"repetition","block":B,"rep":R}.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <iostream>
#include <mutex>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Geometry>

#include "device/core/clock.hpp"
#include "device/kinematics/spindle.hpp"
#include "device/kinematics/trajectory.hpp"
#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "device/dds/dds.hpp"
#include "sessionPubSubTypes.h"

namespace {

namespace msg = rehab::msg;
namespace dds = rehab::dds;
namespace kin = rehab::kin;
using rehab::mono_ns;
using rehab::utc_ns;
constexpr double kDeg = std::numbers::pi / 180.0;

void report(const std::string& json) {
  std::printf("%s\n", json.c_str());
  std::fflush(stdout);
}

std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    o += c;
  }
  return o + "\"";
}

std::optional<msg::FaultCode> fault_code(const std::string& s) {
  static const std::pair<const char*, msg::FaultCode> k[] = {
      {"range_of_motion", msg::FAULT_RANGE_OF_MOTION}, {"handle_force_limit", msg::FAULT_HANDLE_FORCE_LIMIT},
      {"speed_limit", msg::FAULT_SPEED_LIMIT},         {"emergency_stop", msg::FAULT_EMERGENCY_STOP},
      {"sensor_fault", msg::FAULT_SENSOR_FAULT},       {"joint_position_limit", msg::FAULT_JOINT_POSITION_LIMIT},
      {"drive_fault", msg::FAULT_DRIVE_FAULT},         {"clinic_link_lost", msg::FAULT_CLINIC_LINK_LOST}};
  for (const auto& [n, c] : k)
    if (s == n) return c;
  return std::nullopt;
}

msg::Stamp stamp_now() {
  msg::Stamp s;
  s.utc_ns(utc_ns());
  s.mono_ns(mono_ns());
  return s;
}

msg::ExerciseBlock ulrr_block(msg::ExerciseMode mode, msg::TrajectoryKind k, std::uint32_t reps, double rest_s) {
  msg::ExerciseBlock b;
  b.mode(mode);
  b.trajectory(k);
  b.path_speed_m_s(0.1);
  b.spring_stiffness_N_m(20.0);
  b.repetitions(reps);
  b.rest_s(rest_s);
  return b;
}

msg::ExerciseBlock adl_block(msg::AdlTask t, std::uint32_t reps) {
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  b.trajectory(msg::TRAJECTORY_ADL_PROFILE);
  b.adl_task(t);
  b.repetitions(reps);
  return b;
}

// SPINDLE pose (x, y, phi) of an ADL task at phase s of a repetition (0..1).
kin::SpindlePose adl_pose(msg::AdlTask t, double s) {
  const double out_back = (1.0 - std::cos(2.0 * std::numbers::pi * s)) / 2.0;  // 0 -> 1 -> 0
  const double alt = std::sin(2.0 * std::numbers::pi * s);                    // 0 -> 1 -> -1 -> 0
  switch (t) {
    case msg::ADL_JAR: return {0.0, 0.0, 70.0 * kDeg * out_back};
    case msg::ADL_LADLE: {
      const double a = std::sin(14.0 * kDeg);
      return {a * std::sin(2.0 * std::numbers::pi * s), -a * std::cos(2.0 * std::numbers::pi * s) * out_back, 0.0};
    }
    case msg::ADL_PITCHER: return {std::sin(55.0 * kDeg * out_back), 0.0, 0.0};
    case msg::ADL_BOOK: return {-std::sin(75.0 * kDeg * out_back), 0.0, 0.0};
    case msg::ADL_CUP: return {std::sin(60.0 * kDeg * out_back), 0.0, 0.0};
    case msg::ADL_SCREWDRIVER: return {0.0, 0.0, 50.0 * kDeg * alt};
    default: return {};
  }
}

class FakeDevice {
 public:
  FakeDevice(std::string id, double rate_hz, double time_scale)
      : id_(std::move(id)), rate_hz_(rate_hz), time_scale_(time_scale) {}

  bool setup() {
    auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "fake-device"});
    if (!p) return fail(p.error().message);
    participant_ = std::move(*p);
    // In the device's partition, as rehab-device (docs/deployment.md section 2).
    const dds::EndpointOptions own{.partitions = {dds::partition::device(id_)}};
    auto info = participant_->writer<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", own);
    auto state = participant_->writer<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
    auto ev = participant_->writer<msg::SessionEventPubSubType>(dds::topic::kSessionEvent, "session_event", own);
    auto fault = participant_->writer<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", own);
    auto rx = participant_->writer<msg::PrescriptionPubSubType>(dds::topic::kPrescription, "prescription", own);
    auto cmd = participant_->reader<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", own);
    if (!info || !state || !ev || !fault || !rx || !cmd) return fail("cannot create the DDS endpoints");
    info_w_ = std::move(*info);
    state_w_ = std::move(*state);
    event_w_ = std::move(*ev);
    fault_w_ = std::move(*fault);
    rx_w_ = std::move(*rx);
    cmd_r_ = std::move(*cmd);
    return true;
  }

  void set_model(const std::string& m) {
    end_session("model changed");
    model_ = m == "spindle" ? msg::DEVICE_MODEL_SPINDLE : msg::DEVICE_MODEL_ULRR;
    msg::DeviceInfo info;
    info.device_id(id_);
    info.model(model_);
    info.serial(model_ == msg::DEVICE_MODEL_ULRR ? "FAKE-ULRR-1" : "FAKE-SPINDLE-1");
    info.software_version("fake-1");
    info.hardware_backend("fake");
    info.control_rate_hz(rate_hz_);
    info.state_rate_hz(rate_hz_);
    info.started(stamp_now());
    info_w_->write(info);

    blocks_.clear();
    if (model_ == msg::DEVICE_MODEL_ULRR) {
      blocks_.push_back(ulrr_block(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY, msg::TRAJECTORY_CIRCLE, 3, 2.0));
      blocks_.push_back(ulrr_block(msg::EXERCISE_MODE_COOPERATIVE_SPRING, msg::TRAJECTORY_COOPERATIVE_CIRCLE, 3, 0.0));
      blocks_.push_back(ulrr_block(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY, msg::TRAJECTORY_SQUARE, 1, 0.0));
      blocks_.push_back(ulrr_block(msg::EXERCISE_MODE_ASSIST_AS_NEEDED, msg::TRAJECTORY_EIGHT, 1, 0.0));
    } else {
      for (auto t : {msg::ADL_JAR, msg::ADL_LADLE, msg::ADL_PITCHER, msg::ADL_BOOK, msg::ADL_CUP, msg::ADL_SCREWDRIVER})
        blocks_.push_back(adl_block(t, 3));
    }
    publish_prescription();
  }

  // A new version of the plan (the blocks, the patient's language).
  void publish_prescription() {
    msg::Prescription p;
    p.device_id(id_);
    p.prescription_id(model_ == msg::DEVICE_MODEL_ULRR ? "rx-fake-ulrr" : "rx-fake-spindle");
    p.version(++rx_version_);
    p.patient_id("patient-fake");
    p.therapist_id("therapist-fake");
    p.issued(stamp_now());
    p.active(true);
    p.blocks(blocks_);
    p.language(language_);
    rx_w_->write(p);
  }

  void run() {
    std::thread input([this] { read_stdin(); });
    input.detach();  // blocked in getline; the process ends with main
    report("{\"event\":\"ready\"}");
    const auto period = std::chrono::nanoseconds(static_cast<std::int64_t>(1e9 / rate_hz_));
    auto next = std::chrono::steady_clock::now();
    while (!quit_) {
      next += period;
      std::this_thread::sleep_until(next);
      handle_lines();
      handle_commands();
      if (rest_in_ > 0 && --rest_in_ == 0 && session_) start_rest();
      step(1.0 / rate_hz_);
      if (!silent_) publish_state();
    }
  }

 private:
  bool fail(const std::string& m) {
    std::fprintf(stderr, "display_fake_device: %s\n", m.c_str());
    return false;
  }

  void read_stdin() {
    std::string line;
    while (std::getline(std::cin, line)) {
      std::lock_guard<std::mutex> lock(lines_mutex_);
      lines_.push_back(line);
    }
    std::lock_guard<std::mutex> lock(lines_mutex_);
    lines_.push_back("quit");
  }

  void handle_lines() {
    std::deque<std::string> lines;
    {
      std::lock_guard<std::mutex> lock(lines_mutex_);
      lines.swap(lines_);
    }
    for (const auto& line : lines) {
      std::istringstream in(line);
      std::string cmd, arg;
      in >> cmd >> arg;
      if (cmd.empty()) continue;
      bool ok = true;
      if (cmd == "model") set_model(arg);
      else if (cmd == "start") start_session(arg.empty() ? 0U : static_cast<std::uint32_t>(std::stoul(arg)));
      else if (cmd == "fault") ok = raise_fault(arg);
      else if (cmd == "warn") warning_ = true;
      else if (cmd == "rearm") rearm();
      else if (cmd == "silence") silent_ = true;
      else if (cmd == "unsilence") silent_ = false;
      else if (cmd == "quit") quit_ = true;
      else if (cmd == "language") set_language(arg);
      else if (cmd == "rest") ok = rest(arg.empty() ? 30.0 : std::stod(arg));
      else if (cmd == "finish") ok = finish();
      else ok = false;
      report(std::string("{\"event\":\"") + (ok ? "ok" : "error") + "\",\"line\":" + quoted(line) + "}");
    }
  }

  void handle_commands() {
    cmd_r_->take([&](const msg::ExerciseCommand& c, const auto&) {
      if (c.device_id().to_string() != id_) return;
      const char* kind = "other";
      switch (c.kind()) {
        case msg::COMMAND_PAUSE:
          kind = "pause";
          if (session_ && !paused_) {
            paused_ = true;
            emit(msg::SESSION_EVENT_PAUSE, "paused by the display");
          }
          break;
        case msg::COMMAND_RESUME:
          kind = "resume";
          if (session_ && paused_ && safety_ == msg::SAFETY_OK) {
            paused_ = false;
            emit(msg::SESSION_EVENT_RESUME, "");
          }
          break;
        case msg::COMMAND_PROTECTIVE_STOP:
          kind = "protective_stop";
          stop_for(msg::FAULT_PROTECTIVE_STOP_COMMANDED, msg::FAULT_SEVERITY_PROTECTIVE_STOP,
                   "protective stop commanded by " + c.issuer().to_string(), 0xFFFFFFFFU, 0.0, 0.0);
          break;
        case msg::COMMAND_REARM:
          kind = "rearm";
          rearm();
          break;
        default:
          break;
      }
      report(std::string("{\"event\":\"command\",\"kind\":\"") + kind + "\",\"issuer\":" +
             quoted(c.issuer().to_string()) + ",\"sequence\":" + std::to_string(c.command_sequence()) +
             ",\"session_id\":" + quoted(c.session_id().to_string()) + "}");
    });
  }

  // The patient's language as the clinic sends it ("-": none).
  void set_language(const std::string& tag) {
    language_ = tag == "-" ? "" : tag;
    if (blocks_.empty()) set_model("ulrr");
    else publish_prescription();
  }

  // The current block ends here and a rest of `seconds` starts: the plan
  // says so (republished with that rest), and the rest starts 0.2 s later
  // so that the display has the new plan first (topics are not ordered).
  bool rest(double seconds) {
    if (!session_ || !(seconds > 0.0)) return false;
    blocks_[block_].rest_s(seconds);
    publish_prescription();
    rest_in_ = std::max(1, static_cast<int>(0.2 * rate_hz_));
    return true;
  }
  void start_rest() {
    emit(msg::SESSION_EVENT_BLOCK_END, "");
    resting_ = true;
    rest_left_ = blocks_[block_].rest_s();
    emit(msg::SESSION_EVENT_REST_START, "");
  }

  // Every block done: the last block's repetitions, then the session's end.
  bool finish() {
    if (!session_) return false;
    resting_ = false;
    block_ = static_cast<std::uint32_t>(blocks_.size() - 1);
    rep_ = blocks_[block_].repetitions();
    emit(msg::SESSION_EVENT_BLOCK_START, "");
    emit(msg::SESSION_EVENT_REPETITION, "");
    emit(msg::SESSION_EVENT_BLOCK_END, "");
    end_session("completed");
    return true;
  }

  void start_session(std::uint32_t block) {
    if (blocks_.empty()) set_model("ulrr");
    session_id_ = "fake-session-" + std::to_string(++sessions_);
    session_ = true;
    paused_ = false;
    block_ = std::min<std::uint32_t>(block, static_cast<std::uint32_t>(blocks_.size() - 1));
    emit(msg::SESSION_EVENT_START, "");
    begin_block(block_);
  }

  void begin_block(std::uint32_t b) {
    block_ = b;
    rep_ = 0;
    t_ = 0.0;
    resting_ = false;
    traj_.reset();
    const auto& blk = blocks_[b];
    if (model_ == msg::DEVICE_MODEL_ULRR) {
      const auto ex = blk.trajectory() == msg::TRAJECTORY_SQUARE   ? kin::UlrrExercise::kSquare
                      : blk.trajectory() == msg::TRAJECTORY_EIGHT ? kin::UlrrExercise::kEight
                      : blk.trajectory() == msg::TRAJECTORY_ARC   ? kin::UlrrExercise::kArc
                      : blk.trajectory() == msg::TRAJECTORY_COOPERATIVE_CIRCLE ? kin::UlrrExercise::kCooperativeCircle
                                                                               : kin::UlrrExercise::kCircle;
      auto t = kin::make_ulrr_trajectory(ex);
      if (t) traj_ = std::move(*t);
      rep_period_ = traj_ ? traj_->duration_s() : 5.0;
    } else {
      rep_period_ = 6.0;  // seconds of simulated time per repetition
    }
    emit(msg::SESSION_EVENT_BLOCK_START, "");
  }

  void end_session(const std::string& detail) {
    if (!session_) return;
    emit(msg::SESSION_EVENT_STOP, detail);
    session_ = false;
    session_id_.clear();
  }

  bool raise_fault(const std::string& name) {
    const auto code = fault_code(name);
    if (!code) return false;
    if (*code == msg::FAULT_EMERGENCY_STOP) {
      stop_for(*code, msg::FAULT_SEVERITY_EMERGENCY_STOP, "emergency stop button pressed", 0xFFFFFFFFU, 0, 0);
    } else if (*code == msg::FAULT_RANGE_OF_MOTION) {
      stop_for(*code, msg::FAULT_SEVERITY_PROTECTIVE_STOP, "handle beyond the prescribed range", 1, 0.43, 0.40);
    } else {
      stop_for(*code, msg::FAULT_SEVERITY_PROTECTIVE_STOP, "fake fault " + name, 0xFFFFFFFFU, 0, 0);
    }
    return true;
  }

  void stop_for(msg::FaultCode code, msg::FaultSeverity sev, const std::string& text, std::uint32_t axis,
                double measured, double limit) {
    safety_ = sev == msg::FAULT_SEVERITY_EMERGENCY_STOP ? msg::SAFETY_EMERGENCY_STOP
              : (code == msg::FAULT_SENSOR_FAULT || code == msg::FAULT_DRIVE_FAULT) ? msg::SAFETY_FAULT
                                                                                      : msg::SAFETY_PROTECTIVE_STOP;
    fault_ = code;
    active_faults_.push_back(code);
    msg::FaultEvent e;
    e.device_id(id_);
    e.fault_sequence(++fault_seq_);
    e.timestamp(stamp_now());
    e.code(code);
    e.severity(sev);
    e.active(true);
    e.axis(axis);
    e.measured_si(measured);
    e.limit_si(limit);
    e.message(text);
    fault_w_->write(e);
  }

  void rearm() {
    for (auto code : active_faults_) {
      msg::FaultEvent e;
      e.device_id(id_);
      e.fault_sequence(++fault_seq_);
      e.timestamp(stamp_now());
      e.code(code);
      e.active(false);
      e.axis(0xFFFFFFFFU);
      e.message("cleared");
      fault_w_->write(e);
    }
    active_faults_.clear();
    safety_ = msg::SAFETY_OK;
    fault_ = msg::FAULT_NONE;
    warning_ = false;
  }

  void emit(msg::SessionEventKind k, const std::string& detail) {
    msg::SessionEvent e;
    e.device_id(id_);
    e.session_id(session_id_);
    e.event_sequence(++event_seq_);
    e.timestamp(stamp_now());
    e.kind(k);
    e.patient_id("patient-fake");
    e.prescription_id(model_ == msg::DEVICE_MODEL_ULRR ? "rx-fake-ulrr" : "rx-fake-spindle");
    e.prescription_version(rx_version_);
    e.block_index(block_);
    e.repetition(rep_);
    e.mode(blocks_.empty() ? msg::EXERCISE_MODE_IDLE : blocks_[block_].mode());
    e.state_sequence_number(seq_);
    e.detail(detail);
    event_w_->write(e);
    static const char* names[] = {"start", "block_start", "repetition", "block_end", "rest_start",
                                  "rest_end", "pause", "resume", "stop", "abort"};
    report(std::string("{\"event\":\"session\",\"kind\":\"") + names[k] + "\",\"block\":" + std::to_string(block_) +
           ",\"rep\":" + std::to_string(rep_) + "}");
  }

  bool moving() const { return session_ && !paused_ && !resting_ && safety_ == msg::SAFETY_OK; }

  void step(double dt) {
    if (!session_ || paused_ || safety_ != msg::SAFETY_OK) return;
    if (resting_) {
      rest_left_ -= dt;
      if (rest_left_ <= 0.0) {
        resting_ = false;
        emit(msg::SESSION_EVENT_REST_END, "");
        next_block();
      }
      return;
    }
    t_ += dt * time_scale_;
    if (t_ >= rep_period_ * (rep_ + 1)) {
      ++rep_;
      emit(msg::SESSION_EVENT_REPETITION, "");
      if (rep_ >= blocks_[block_].repetitions()) {
        emit(msg::SESSION_EVENT_BLOCK_END, "");
        if (blocks_[block_].rest_s() > 0.0) {
          resting_ = true;
          rest_left_ = blocks_[block_].rest_s();
          emit(msg::SESSION_EVENT_REST_START, "");
        } else {
          next_block();
        }
      }
    }
  }

  void next_block() {
    if (block_ + 1 < blocks_.size()) begin_block(block_ + 1);
    else end_session("completed");
  }

  void publish_state() {
    msg::DeviceState s;
    s.device_id(id_);
    s.sequence_number(++seq_);
    s.cycle(seq_);
    s.session_id(session_id_);
    s.block_index(block_);
    s.repetition(session_ ? rep_ : 0);
    s.safety(safety_ == msg::SAFETY_OK && warning_ ? msg::SAFETY_WARNING : safety_);
    s.active_fault(fault_);
    const msg::ExerciseBlock* blk = session_ ? &blocks_[block_] : nullptr;
    if (safety_ != msg::SAFETY_OK) s.mode(msg::EXERCISE_MODE_PROTECTIVE_STOP);
    else if (!session_ || resting_ || paused_) s.mode(msg::EXERCISE_MODE_HOLD);
    else s.mode(blk->mode());
    const double tr = std::fmod(t_, rep_period_);  // time within the repetition

    if (model_ == msg::DEVICE_MODEL_ULRR) {
      if (moving() && traj_) {
        const auto ref = traj_->sample(tr);
        ref_ = {ref.p_m.x(), ref.p_m.y()};
        if (blk->mode() == msg::EXERCISE_MODE_COOPERATIVE_SPRING) {
          // The patient leads: around the circle with a radial wobble that leaves it now and then.
          const double wobble = 0.022 * std::sin(2.0 * std::numbers::pi * t_ / 2.3);
          const Eigen::Vector2d c(0.0, 0.22);
          Eigen::Vector2d d = ref.p_m - c;
          const double r = d.norm();
          if (r > 0.05) pos_ = c + d / r * (r + wobble);
          else pos_ = ref.p_m + Eigen::Vector2d(wobble * 0.3, 0.0);
        } else {
          // Guided: a little behind the reference, a little to the side.
          const auto lag = traj_->sample(std::max(0.0, tr - 0.03 * time_scale_));
          pos_ = lag.p_m + Eigen::Vector2d(0.003 * std::sin(t_ * 3.1), 0.003 * std::cos(t_ * 2.3));
        }
      }
      s.position_m({pos_.x(), pos_.y(), 0.05});
      s.reference_task_si({ref_.x(), ref_.y(), 0.05});
    } else {
      if (moving()) {
        const double ph = tr / rep_period_;
        ref_pose_ = adl_pose(blk->adl_task(), ph);
        pose_ = adl_pose(blk->adl_task(), std::max(0.0, ph - 0.03));
      }
      const Eigen::Quaterniond q(kin::rotation_from_pose(pose_));
      s.pose_x(pose_.x);
      s.pose_y(pose_.y);
      s.pose_phi_rad(pose_.phi_rad);
      s.orientation_wxyz({q.w(), q.x(), q.y(), q.z()});
      s.reference_task_si({ref_pose_.x, ref_pose_.y, ref_pose_.phi_rad});
    }
    // The sensor read is now: the timestamp the display's latency starts from.
    s.timestamp(stamp_now());
    state_w_->write(s);
  }

  std::string id_;
  double rate_hz_;
  double time_scale_;
  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Writer<msg::DeviceInfoPubSubType>> info_w_;
  std::unique_ptr<dds::Writer<msg::DeviceStatePubSubType>> state_w_;
  std::unique_ptr<dds::Writer<msg::SessionEventPubSubType>> event_w_;
  std::unique_ptr<dds::Writer<msg::FaultEventPubSubType>> fault_w_;
  std::unique_ptr<dds::Writer<msg::PrescriptionPubSubType>> rx_w_;
  std::string language_;  // Prescription::language
  int rest_in_ = 0;       // cycles until a scripted rest starts
  std::unique_ptr<dds::Reader<msg::ExerciseCommandPubSubType>> cmd_r_;

  std::mutex lines_mutex_;
  std::deque<std::string> lines_;
  std::atomic<bool> quit_{false};
  bool silent_ = false;

  msg::DeviceModel model_ = msg::DEVICE_MODEL_ULRR;
  std::vector<msg::ExerciseBlock> blocks_;
  std::uint32_t rx_version_ = 0;
  bool session_ = false;
  bool paused_ = false;
  bool resting_ = false;
  double rest_left_ = 0.0;
  std::string session_id_;
  int sessions_ = 0;
  std::uint32_t block_ = 0;
  std::uint32_t rep_ = 0;
  double t_ = 0.0;
  double rep_period_ = 5.0;
  std::optional<kin::Trajectory> traj_;
  Eigen::Vector2d pos_{0.0, 0.22};
  Eigen::Vector2d ref_{0.0, 0.22};
  kin::SpindlePose pose_{};
  kin::SpindlePose ref_pose_{};
  msg::SafetyStatus safety_ = msg::SAFETY_OK;
  msg::FaultCode fault_ = msg::FAULT_NONE;
  std::vector<msg::FaultCode> active_faults_;
  bool warning_ = false;
  std::uint64_t seq_ = 0;
  std::uint64_t fault_seq_ = 0;
  std::uint64_t event_seq_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::string id = "fake-device";
  std::string model = "ulrr";
  double rate = 500.0;
  double scale = 3.0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    const std::string v = argv[i + 1];
    if (k == "--device-id") id = v;
    else if (k == "--model") model = v;
    else if (k == "--rate") rate = std::stod(v);
    else if (k == "--time-scale") scale = std::stod(v);
    else {
      std::fprintf(stderr, "display_fake_device: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  if (!(rate >= 1.0 && rate <= 2000.0) || !(scale > 0.0 && scale <= 100.0)) {
    std::fprintf(stderr, "display_fake_device: --rate must lie in 1..2000 and --time-scale in (0, 100]\n");
    return 2;
  }
  FakeDevice dev(id, rate, scale);
  if (!dev.setup()) return 1;
  dev.set_model(model);
  dev.run();
  return 0;
}
