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

#include "clinic/review/mcap_messages.hpp"
#include "clinic/review/mcap_writer.hpp"
#include "clinic/review/review.hpp"
#include "device/kinematics/spindle.hpp"
#include "devicePubSubTypes.h"
#include "idl/idl_text.hpp"
#include "idl/names.hpp"
#include "recordingPubSubTypes.h"
#include "sessionPubSubTypes.h"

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

// Writes through "<path>.partial" and renames; removes the partial file on failure.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path) : path_(std::move(path)), out_(path_ + ".partial", std::ios::trunc) {}
  ~AtomicFile() {
    if (!done_) {
      out_.close();
      std::error_code ec;
      std::filesystem::remove(path_ + ".partial", ec);
    }
  }
  std::ofstream& out() { return out_; }
  bool opened() const { return static_cast<bool>(out_); }
  ReviewResult<void> commit() {
    out_.flush();
    const bool good = static_cast<bool>(out_);
    out_.close();
    if (!good) return fail(ErrorKind::kOutput, path_ + ": write failed (disk full?)");
    std::error_code ec;
    std::filesystem::rename(path_ + ".partial", path_, ec);
    if (ec) return fail(ErrorKind::kOutput, path_ + ": " + ec.message());
    done_ = true;
    return {};
  }

 private:
  std::string path_;
  std::ofstream out_;
  bool done_ = false;
};

}  // namespace

ReviewResult<std::uint64_t> export_csv(SessionStore& store, const SessionInfo& s, const std::string& path) {
  AtomicFile f(path);
  if (!f.opened()) return fail(ErrorKind::kOutput, path + ": cannot create");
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
  if (auto c = f.commit(); !c) return tl::unexpected(c.error());
  return rows;
}

namespace {

// ---------------------------------------------------------------- MCAP messages

// Foxglove's own schemas (foxglove::FrameTransform, foxglove::Log) in OMG
// IDL, as its schema generator writes them (@foxglove/schemas; the e2e test
// decodes every message with the definitions generated there).
constexpr std::string_view kFoxgloveFrameTransformIdl = R"idl(module foxglove {
struct Time {
  uint32 sec;
  uint32 nsec;
};
struct Vector3 {
  double x;
  double y;
  double z;
};
struct Quaternion {
  double x;
  double y;
  double z;
  @default(1.0)
  double w;
};
struct FrameTransform {
  Time timestamp;
  string parent_frame_id;
  string child_frame_id;
  Vector3 translation;
  Quaternion rotation;
};
};
)idl";

constexpr std::string_view kFoxgloveLogIdl = R"idl(module foxglove {
enum LogLevel {
  UNKNOWN,
  DEBUG,
  INFO,
  WARNING,
  ERROR,
  FATAL
};
struct Time {
  uint32 sec;
  uint32 nsec;
};
struct Log {
  Time timestamp;
  LogLevel level;
  string message;
  string name;
  string file;
  uint32 line;
};
};
)idl";

enum class LogLevel : std::uint32_t { kUnknown = 0, kDebug = 1, kInfo = 2, kWarning = 3, kError = 4, kFatal = 5 };

// Plain CDR, little endian, with its encapsulation header (what the
// fastddsgen types write, for the two Foxglove types that have none here).
class Cdr {
 public:
  Cdr() { b_.assign("\x00\x01\x00\x00", 4); }
  Cdr& u32(std::uint32_t v) { return put(&v, 4); }
  Cdr& f64(double v) { return put(&v, 8); }
  Cdr& str(std::string_view s) {
    u32(static_cast<std::uint32_t>(s.size() + 1));
    b_.append(s.data(), s.size());
    b_.push_back('\0');
    return *this;
  }
  Cdr& time(std::int64_t utc_ns) {
    const std::int64_t t = std::max<std::int64_t>(utc_ns, 0);
    return u32(static_cast<std::uint32_t>(t / 1'000'000'000)).u32(static_cast<std::uint32_t>(t % 1'000'000'000));
  }
  std::string take() { return std::move(b_); }

 private:
  Cdr& put(const void* p, std::size_t n) {
    static_assert(std::endian::native == std::endian::little);
    while ((b_.size() - 4) % n) b_.push_back('\0');  // alignment counts from after the header
    b_.append(static_cast<const char*>(p), n);
    return *this;
  }
  std::string b_;
};

// What the fastddsgen type serialises (the bytes DDS puts on the wire for it).
template <class PubSub, class Msg>
std::string cdr_of(PubSub& type, Msg& m, eprosima::fastrtps::rtps::SerializedPayload_t& payload) {
  payload.length = 0;
  payload.pos = 0;
  if (!type.serialize(&m, &payload)) return {};
  return std::string(reinterpret_cast<const char*>(payload.data), payload.length);
}

// SPINDLE's handle pose from its stored task coordinates (a_x, a_y, phi),
// the inverse of the recorder's conversion (services/recorder/convert.cpp):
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

  // Schemas: the platform's IDL (generated from idl/ at build time) and Foxglove's.
  const auto device_idl = std::string(idl_text::device());
  const auto state_sid = w.add_schema("rehab::msg::DeviceState", "omgidl", device_idl);
  const auto event_sid = w.add_schema("rehab::msg::SessionEvent", "omgidl", std::string(idl_text::session()));
  const auto fault_sid = w.add_schema("rehab::msg::FaultEvent", "omgidl", device_idl);
  const auto gap_sid = w.add_schema("rehab::msg::SequenceGap", "omgidl", std::string(idl_text::recording()));
  const auto tf_sid = w.add_schema("foxglove::FrameTransform", "omgidl", std::string(kFoxgloveFrameTransformIdl));
  const auto log_sid = w.add_schema("foxglove::Log", "omgidl", std::string(kFoxgloveLogIdl));
  const std::map<std::string, std::string> meta = {{"device_id", s.record.key.device_id},
                                                   {"session_id", s.record.key.session_id},
                                                   {"patient_id", s.record.patient_id},
                                                   {"device_model", std::string(msg::name(static_cast<msg::DeviceModel>(s.model)))}};
  const auto state_ch = w.add_channel(state_sid, "/state", "cdr", meta);
  const auto event_ch = w.add_channel(event_sid, "/events", "cdr", meta);
  const auto fault_ch = w.add_channel(fault_sid, "/faults", "cdr", meta);
  const auto gap_ch = w.add_channel(gap_sid, "/gaps", "cdr", meta);
  const auto tf_ch = w.add_channel(tf_sid, "/tf", "cdr", meta);
  const auto log_ch = w.add_channel(log_sid, "/log", "cdr", meta);

  eprosima::fastrtps::rtps::SerializedPayload_t payload(1 << 16);
  msg::DeviceStatePubSubType state_type;
  msg::SessionEventPubSubType event_type;
  msg::FaultEventPubSubType fault_type;
  msg::SequenceGapPubSubType gap_type;
  const std::string& device = s.record.key.device_id;
  auto log_message = [&](std::int64_t t, LogLevel level, const std::string& text) {
    return Cdr().time(t).u32(static_cast<std::uint32_t>(level)).str(text).str(device).str("").u32(0).take();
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
    std::string text = recording::to_string(e.kind);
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
      others.push_back({e.t_utc_ns, event_ch, cdr_of(event_type, m, payload)});
      text += " (block " + std::to_string(e.block_index) + ", repetition " + std::to_string(e.repetition) + ", " +
              std::string(msg::name(static_cast<msg::ExerciseMode>(e.mode))) + ")";
    }
    if (!e.detail.empty()) text += ": " + e.detail;
    const bool note = static_cast<int>(e.kind) >= 1000 || e.kind == recording::EventKind::kAbort;
    others.push_back({e.t_utc_ns, log_ch, log_message(e.t_utc_ns, note ? LogLevel::kWarning : LogLevel::kInfo, text)});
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
    others.push_back({f.t_utc_ns, fault_ch, cdr_of(fault_type, m, payload)});
    static constexpr LogLevel kBySeverity[] = {LogLevel::kInfo, LogLevel::kWarning, LogLevel::kError, LogLevel::kFatal};
    const auto level = f.severity >= 0 && f.severity < 4 ? kBySeverity[f.severity] : LogLevel::kUnknown;
    std::string text = "fault " + std::string(msg::name(static_cast<msg::FaultCode>(f.code))) +
                       (f.active ? " raised" : " cleared");
    if (f.axis != 0xFFFFFFFFu) text += " on axis " + std::to_string(f.axis);
    if (!f.message.empty()) text += ": " + f.message;
    others.push_back({f.t_utc_ns, log_ch, log_message(f.t_utc_ns, level, text)});
  }
  for (const auto& g : *gaps) {
    msg::SequenceGap m;
    m.device_id(g.device_id);
    m.session_id(g.session_id);
    m.first_missing(g.first_missing);
    m.count(g.count);
    m.before().utc_ns(g.before_utc_ns);
    m.after().utc_ns(g.after_utc_ns);
    others.push_back({g.after_utc_ns, gap_ch, cdr_of(gap_type, m, payload)});
    others.push_back({g.after_utc_ns, log_ch,
                      log_message(g.after_utc_ns, LogLevel::kWarning,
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
  // The handle's pose for the 3D panel: SPINDLE's platform rotation about
  // the sphere centre, the ULRR's handle position.
  const bool spindle = s.model == recording::DeviceModel::kSpindle;
  msg::DeviceState m;
  bool serialised = true;
  std::uint32_t state_seq = 0, tf_seq = 0;
  auto st = store.for_each_sample(s.record.key, {}, [&](const StateSample& x) {
    emit_others_until(x.t_utc_ns);
    to_device_state(x, s.model, m);
    const auto bytes = cdr_of(state_type, m, payload);
    if (bytes.empty()) {
      serialised = false;
      return false;
    }
    w.write_message(state_ch, state_seq++, ns(x.t_utc_ns), ns(x.t_utc_ns), bytes);
    const auto& o = m.orientation_wxyz();
    Cdr tf;
    tf.time(x.t_utc_ns).str("base").str("handle");
    if (spindle) {
      tf.f64(0.0).f64(0.0).f64(0.0).f64(o[1]).f64(o[2]).f64(o[3]).f64(o[0]);
    } else {
      tf.f64(x.task_position_si[0]).f64(x.task_position_si[1]).f64(x.task_position_si[2]);
      tf.f64(0.0).f64(0.0).f64(0.0).f64(1.0);
    }
    w.write_message(tf_ch, tf_seq++, ns(x.t_utc_ns), ns(x.t_utc_ns), tf.take());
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
