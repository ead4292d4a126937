#include "clinic/review/channels.hpp"

#include <algorithm>
#include <bit>

#include "devicePubSubTypes.h"
#include "idl/idl_text.hpp"
#include "idl/names.hpp"
#include "recordingPubSubTypes.h"
#include "sessionPubSubTypes.h"

namespace rehab::review::channels {

namespace {

// Foxglove's own schemas (foxglove::FrameTransform, foxglove::Log) in OMG
// IDL, as its schema generator writes them (@foxglove/schemas; the e2e
// tests decode every message with the definitions generated there).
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

}  // namespace

Schema schema(Channel c) {
  switch (c) {
    case Channel::kState: return {"/state", "rehab::msg::DeviceState", std::string(idl_text::device())};
    case Channel::kEvents: return {"/events", "rehab::msg::SessionEvent", std::string(idl_text::session())};
    case Channel::kFaults: return {"/faults", "rehab::msg::FaultEvent", std::string(idl_text::device())};
    case Channel::kGaps: return {"/gaps", "rehab::msg::SequenceGap", std::string(idl_text::recording())};
    case Channel::kTf: return {"/tf", "foxglove::FrameTransform", std::string(kFoxgloveFrameTransformIdl)};
    case Channel::kLog: return {"/log", "foxglove::Log", std::string(kFoxgloveLogIdl)};
  }
  return {};
}

struct CdrSerializer::Impl {
  eprosima::fastrtps::rtps::SerializedPayload_t payload{1 << 16};
  msg::DeviceStatePubSubType state;
  msg::SessionEventPubSubType event;
  msg::FaultEventPubSubType fault;
  msg::SequenceGapPubSubType gap;

  template <class PubSub, class Msg>
  std::string of(PubSub& type, const Msg& m) {
    payload.length = 0;
    payload.pos = 0;
    if (!type.serialize(const_cast<Msg*>(&m), &payload)) return {};
    return std::string(reinterpret_cast<const char*>(payload.data), payload.length);
  }
};

CdrSerializer::CdrSerializer() : impl_(std::make_unique<Impl>()) {}
CdrSerializer::~CdrSerializer() = default;
std::string CdrSerializer::state(const msg::DeviceState& m) { return impl_->of(impl_->state, m); }
std::string CdrSerializer::event(const msg::SessionEvent& m) { return impl_->of(impl_->event, m); }
std::string CdrSerializer::fault(const msg::FaultEvent& m) { return impl_->of(impl_->fault, m); }
std::string CdrSerializer::gap(const msg::SequenceGap& m) { return impl_->of(impl_->gap, m); }

std::string frame_transform(const msg::DeviceState& s, std::string_view parent_frame, std::string_view child_frame) {
  const auto& p = s.position_m();
  const auto& o = s.orientation_wxyz();
  Cdr tf;
  tf.time(s.timestamp().utc_ns()).str(parent_frame).str(child_frame);
  tf.f64(p[0]).f64(p[1]).f64(p[2]);
  tf.f64(o[1]).f64(o[2]).f64(o[3]).f64(o[0]);
  return tf.take();
}

std::string log(std::int64_t utc_ns, LogLevel level, std::string_view message, std::string_view name) {
  return Cdr().time(utc_ns).u32(static_cast<std::uint32_t>(level)).str(message).str(name).str("").u32(0).take();
}

LogLine event_log(const msg::SessionEvent& e) {
  LogLine l;
  l.level = e.kind() == msg::SESSION_EVENT_ABORT ? LogLevel::kWarning : LogLevel::kInfo;
  l.text = std::string(msg::name(e.kind())) + " (block " + std::to_string(e.block_index()) + ", repetition " +
           std::to_string(e.repetition()) + ", " + std::string(msg::name(e.mode())) + ")";
  if (const std::string detail = e.detail().to_string(); !detail.empty()) l.text += ": " + detail;
  return l;
}

LogLine fault_log(const msg::FaultEvent& f) {
  static constexpr LogLevel kBySeverity[] = {LogLevel::kInfo, LogLevel::kWarning, LogLevel::kError, LogLevel::kFatal};
  const auto sev = static_cast<std::uint32_t>(f.severity());
  LogLine l;
  l.level = sev < 4 ? kBySeverity[sev] : LogLevel::kUnknown;
  l.text = "fault " + std::string(msg::name(f.code())) + (f.active() ? " raised" : " cleared");
  if (f.axis() != 0xFFFFFFFFu) l.text += " on axis " + std::to_string(f.axis());
  if (const std::string message = f.message().to_string(); !message.empty()) l.text += ": " + message;
  return l;
}

}  // namespace rehab::review::channels
