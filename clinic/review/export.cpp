// CSV and MCAP export of a recorded session.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <limits>
#include <vector>

#include <Eigen/Geometry>
#include <bit>
#include <map>

#include "clinic/review/channels.hpp"
#include "clinic/review/mcap_messages.hpp"
#include "clinic/review/mcap_writer.hpp"
#include "clinic/review/review.hpp"
#include "device/core/atomic_file.hpp"
#include "device/kinematics/spindle.hpp"
#include "idl/names.hpp"

namespace rehab::review {

using nlohmann::json;
using recording::SessionInfo;
using recording::SessionStore;
using recording::StateSample;

namespace {

tl::unexpected<ReviewError> fail(ErrorKind k, std::string m) { return tl::unexpected<ReviewError>({k, std::move(m)}); }

// Shortest text that reads back to the same double; NaN as empty.
std::string g17(double v) {
  if (std::isnan(v)) return "";
  char b[32];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

constexpr const char* kAxesGroups[] = {"joint_position_si", "joint_velocity_si", "joint_effort_si",
                                       "joint_reference_si", "task_position_si",  "task_velocity_si",
                                       "task_reference_si",  "force_N",           "torque_Nm"};

const recording::Axes& group(const StateSample& s, int g) {
  switch (g) {
    case 0: return s.joint_position_si;
    case 1: return s.joint_velocity_si;
    case 2: return s.joint_effort_si;
    case 3: return s.joint_reference_si;
    case 4: return s.task_position_si;
    case 5: return s.task_velocity_si;
    case 6: return s.task_reference_si;
    case 7: return s.force_N;
    default: return s.torque_Nm;
  }
}

}  // namespace

ReviewResult<std::uint64_t> export_csv(SessionStore& store, const SessionInfo& s, const std::string& path) {
  files::AtomicFile f(path, files::kPrivateMode, std::ios::out);
  if (!f.opened()) return fail(ErrorKind::kOutput, f.status().error().message);
  auto& o = f.out();
  o << "t_utc_ns,t_s,sequence,cycle,t_mono_ns,block_index,repetition,mode,safety,active_fault";
  for (const char* g : kAxesGroups) {
    for (int i = 0; i < 3; ++i) o << ',' << g << '_' << i;
  }
  o << ",condition_number,loop_overruns\n";
  std::uint64_t rows = 0;
  const std::int64_t t0 = s.record.started_utc_ns;
  auto st = store.for_each_sample(s.record.key, {}, [&](const StateSample& x) {
    o << x.t_utc_ns << ',' << g17(static_cast<double>(x.t_utc_ns - t0) * 1e-9) << ',' << x.sequence << ',' << x.cycle
      << ',' << x.t_mono_ns << ',' << x.block_index << ',' << x.repetition << ',' << x.mode << ',' << x.safety << ','
      << x.active_fault;
    for (int g = 0; g < 9; ++g) {
      for (double v : group(x, g)) o << ',' << g17(v);
    }
    o << ',' << g17(x.condition_number) << ',' << x.loop_overruns << '\n';
    ++rows;
    return static_cast<bool>(o);
  });
  if (!st) return fail(ErrorKind::kDatabase, st.error().message);
  if (auto c = f.commit(); !c) return fail(ErrorKind::kOutput, c.error().message);
  return rows;
}

namespace {

// ---------------------------------------------------------------- MCAP messages

// SPINDLE's handle pose from its stored task coordinates (a_x, a_y, phi),
// the inverse of the recorder's conversion (clinic/recorder/convert.cpp):
// Z' = (a_y sinc|a|, -a_x sinc|a|, cos|a|).
kin::SpindlePose spindle_pose(const recording::Axes& q) {
  const double psi = std::hypot(q[0], q[1]);
  const double k = psi < 1e-12 ? 1.0 : std::sin(psi) / psi;
  return {q[1] * k, -q[0] * k, q[2]};
}

}  // namespace

void to_device_state(const StateSample& x, recording::DeviceModel model, msg::DeviceState& m) {
  m.device_id(std::string(x.device_id.view()));
  m.sequence_number(x.sequence);
  m.cycle(x.cycle);
  m.timestamp().utc_ns(x.t_utc_ns);
  m.timestamp().mono_ns(x.t_mono_ns);
  m.joint_position_si(x.joint_position_si);
  m.joint_velocity_si(x.joint_velocity_si);
  m.joint_effort_si(x.joint_effort_si);
  m.joint_reference_si(x.joint_reference_si);
  if (model == recording::DeviceModel::kSpindle) {
    const auto pose = spindle_pose(x.task_position_si);
    m.pose_x(pose.x);
    m.pose_y(pose.y);
    m.pose_phi_rad(pose.phi_rad);
    const Eigen::Quaterniond q(kin::rotation_from_pose(pose));
    m.orientation_wxyz({q.w(), q.x(), q.y(), q.z()});
    m.angular_velocity_rad_s(x.task_velocity_si);
    m.position_m({0.0, 0.0, 0.0});
    m.linear_velocity_m_s({0.0, 0.0, 0.0});
  } else {
    m.pose_x(0.0);
    m.pose_y(0.0);
    m.pose_phi_rad(0.0);
    m.orientation_wxyz({1.0, 0.0, 0.0, 0.0});
    m.angular_velocity_rad_s({0.0, 0.0, 0.0});
    m.position_m(x.task_position_si);
    m.linear_velocity_m_s(x.task_velocity_si);
  }
  m.reference_task_si(x.task_reference_si);
  m.force_N(x.force_N);
  m.torque_Nm(x.torque_Nm);
  m.mode(static_cast<msg::ExerciseMode>(x.mode));
  m.safety(static_cast<msg::SafetyStatus>(x.safety));
  m.active_fault(static_cast<msg::FaultCode>(x.active_fault));
  m.session_id(std::string(x.session_id.view()));
  m.block_index(x.block_index);
  m.repetition(x.repetition);
  // Not recorded: the device's online tracking error, FK residual and loop
  // period error (zero here).
  m.tracking_md_si({0.0, 0.0, 0.0});
  m.tracking_rmsd_si({0.0, 0.0, 0.0});
  m.condition_number(x.condition_number);
  m.fk_residual(0.0);
  m.loop_overruns(x.loop_overruns);
  m.loop_period_error_ns(0);
}

ReviewResult<std::uint64_t> export_mcap(SessionStore& store, const SessionInfo& s, const std::string& path) {
  auto events = store.events(s.record.key);
  auto faults = store.faults(s.record.key);
  auto gaps = store.gaps(s.record.key);
  if (!events || !faults || !gaps) return fail(ErrorKind::kDatabase, "cannot read session " + s.record.key.session_id);
  McapWriter w;
  if (auto st = w.open(path); !st) return fail(ErrorKind::kOutput, st.error().message);

  // Schemas: the platform's IDL (generated from idl/ at build time) and
  // Foxglove's, as the live bridge advertises them (channels.hpp).
  namespace ch = channels;
  const std::map<std::string, std::string> meta = {{"device_id", s.record.key.device_id},
                                                   {"session_id", s.record.key.session_id},
                                                   {"patient_id", s.record.patient_id},
                                                   {"device_model", std::string(msg::name(static_cast<msg::DeviceModel>(s.model)))}};
  auto add = [&](ch::Channel c) {
    const auto sc = ch::schema(c);
    const auto sid = w.add_schema(std::string(sc.schema_name), std::string(ch::kSchemaEncoding), sc.schema);
    return w.add_channel(sid, std::string(sc.topic), std::string(ch::kMessageEncoding), meta);
  };
  const auto state_ch = add(ch::Channel::kState);
  const auto event_ch = add(ch::Channel::kEvents);
  const auto fault_ch = add(ch::Channel::kFaults);
  const auto gap_ch = add(ch::Channel::kGaps);
  const auto tf_ch = add(ch::Channel::kTf);
  const auto log_ch = add(ch::Channel::kLog);

  ch::CdrSerializer cdr;
  const std::string& device = s.record.key.device_id;
  auto log_message = [&](std::int64_t t, ch::LogLevel level, const std::string& text) {
    return ch::log(t, level, text, device);
  };

  auto ns = [](std::int64_t t) { return static_cast<std::uint64_t>(std::max<std::int64_t>(t, 0)); };
  // Events, faults and gaps are merged into the sample stream in time order,
  // so each chunk covers a compact time range.
  struct Other {
    std::int64_t t;
    std::uint16_t channel;
    std::string data;
  };
  std::vector<Other> others;
  for (const auto& e : *events) {
    if (static_cast<int>(e.kind) < 1000) {  // recorder notes (>= 1000) have no SessionEventKind
      msg::SessionEvent m;
      m.device_id(e.device_id);
      m.session_id(e.session_id);
      m.event_sequence(e.event_sequence);
      m.timestamp().utc_ns(e.t_utc_ns);
      m.kind(static_cast<msg::SessionEventKind>(e.kind));
      m.patient_id(e.patient_id);
      m.prescription_id(e.prescription_id);
      m.prescription_version(e.prescription_version);
      m.block_index(e.block_index);
      m.repetition(e.repetition);
      m.mode(static_cast<msg::ExerciseMode>(e.mode));
      m.state_sequence_number(e.state_sequence);
      m.detail(e.detail);
      others.push_back({e.t_utc_ns, event_ch, cdr.event(m)});
      const auto line = ch::event_log(m);
      others.push_back({e.t_utc_ns, log_ch, log_message(e.t_utc_ns, line.level, line.text)});
    } else {
      std::string text = recording::to_string(e.kind);
      if (!e.detail.empty()) text += ": " + e.detail;
      others.push_back({e.t_utc_ns, log_ch, log_message(e.t_utc_ns, ch::LogLevel::kWarning, text)});
    }
  }
  for (const auto& f : *faults) {
    msg::FaultEvent m;
    m.device_id(f.device_id);
    m.fault_sequence(f.fault_sequence);
    m.timestamp().utc_ns(f.t_utc_ns);
    m.code(static_cast<msg::FaultCode>(f.code));
    m.severity(static_cast<msg::FaultSeverity>(f.severity));
    m.active(f.active);
    m.axis(f.axis);
    m.measured_si(f.measured_si);
    m.limit_si(f.limit_si);
    m.message(f.message);
    others.push_back({f.t_utc_ns, fault_ch, cdr.fault(m)});
    const auto line = ch::fault_log(m);
    others.push_back({f.t_utc_ns, log_ch, log_message(f.t_utc_ns, line.level, line.text)});
  }
  for (const auto& g : *gaps) {
    msg::SequenceGap m;
    m.device_id(g.device_id);
    m.session_id(g.session_id);
    m.first_missing(g.first_missing);
    m.count(g.count);
    m.before().utc_ns(g.before_utc_ns);
    m.after().utc_ns(g.after_utc_ns);
    others.push_back({g.after_utc_ns, gap_ch, cdr.gap(m)});
    others.push_back({g.after_utc_ns, log_ch,
                      log_message(g.after_utc_ns, ch::LogLevel::kWarning,
                                  std::to_string(g.count) + " state sample(s) lost from sequence " +
                                      std::to_string(g.first_missing))});
  }
  std::stable_sort(others.begin(), others.end(), [](const Other& a, const Other& b) { return a.t < b.t; });
  std::map<std::uint16_t, std::uint32_t> seq;  // per channel
  std::size_t next_other = 0;
  std::uint64_t n = 0;
  auto emit_others_until = [&](std::int64_t t) {
    for (; next_other < others.size() && others[next_other].t <= t; ++next_other) {
      const auto& o = others[next_other];
      w.write_message(o.channel, seq[o.channel]++, ns(o.t), ns(o.t), o.data);
      ++n;
    }
  };
  // The handle's pose for the 3D panel (SPINDLE: the platform's rotation
  // about the sphere centre; ULRR: the handle's position), from the
  // DeviceState as the bridge makes it from the live one.
  msg::DeviceState m;
  bool serialised = true;
  std::uint32_t state_seq = 0, tf_seq = 0;
  auto st = store.for_each_sample(s.record.key, {}, [&](const StateSample& x) {
    emit_others_until(x.t_utc_ns);
    to_device_state(x, s.model, m);
    const auto bytes = cdr.state(m);
    if (bytes.empty()) {
      serialised = false;
      return false;
    }
    w.write_message(state_ch, state_seq++, ns(x.t_utc_ns), ns(x.t_utc_ns), bytes);
    w.write_message(tf_ch, tf_seq++, ns(x.t_utc_ns), ns(x.t_utc_ns), ch::frame_transform(m));
    n += 2;
    return true;
  });
  if (!st) return fail(ErrorKind::kDatabase, st.error().message);
  if (!serialised) return fail(ErrorKind::kDatabase, "session " + s.record.key.session_id + ": a sample does not fit DeviceState");
  emit_others_until(std::numeric_limits<std::int64_t>::max());
  if (auto c = w.close(); !c) return fail(ErrorKind::kOutput, c.error().message);
  return n;
}

}  // namespace rehab::review
