#include "device/display/model.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "device/kinematics/spindle.hpp"
#include "device/display/names.hpp"
#include "device/http/boundary.hpp"
#include "idl/contract/language.hpp"

namespace rehab::display {

using nlohmann::json;

namespace {

constexpr std::int64_t kMaxScoreStep_ns = 100'000'000;

// Rounded for the wire: 1 um / 1 urad is far below what a screen shows.
double r6(double v) { return std::isfinite(v) ? std::round(v * 1e6) / 1e6 : 0.0; }
double r3(double v) { return std::isfinite(v) ? std::round(v * 1e3) / 1e3 : 0.0; }

template <std::size_t N>
json arr6(const std::array<double, N>& a) {
  json j = json::array();
  for (double v : a) j.push_back(r6(v));
  return j;
}

bool is_exercise_mode(msg::ExerciseMode m) {
  return m == msg::EXERCISE_MODE_PASSIVE_TRAJECTORY || m == msg::EXERCISE_MODE_COOPERATIVE_SPRING ||
         m == msg::EXERCISE_MODE_ADMITTANCE || m == msg::EXERCISE_MODE_ASSIST_AS_NEEDED;
}

Eigen::Quaterniond quat_of(const std::array<double, 4>& wxyz) {
  Eigen::Quaterniond q(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
  if (!(q.norm() > 0.5)) return Eigen::Quaterniond::Identity();
  return q.normalized();
}

Eigen::Quaterniond quat_of_pose(double x, double y, double phi) {
  // Keep (x, y) on the unit disc: a bad reference must not produce NaNs.
  const double r = std::hypot(x, y);
  if (r > 1.0) {
    x /= r;
    y /= r;
  }
  return Eigen::Quaterniond(kin::rotation_from_pose(kin::SpindlePose{x, y, phi})).normalized();
}

std::array<double, 4> wxyz(const Eigen::Quaterniond& q) { return {q.w(), q.x(), q.y(), q.z()}; }

// The device's own quaternion when it sent one, else the one of its pose.
Eigen::Quaterniond orientation_of(const msg::DeviceState& s) {
  const auto& o = s.orientation_wxyz();
  const double n = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]);
  if (n > 0.5) return quat_of(o);
  return quat_of_pose(s.pose_x(), s.pose_y(), s.pose_phi_rad());
}

json block_json(const msg::ExerciseBlock& b, const std::vector<Point2>& path, std::uint32_t index) {
  json p = json::array();
  for (const auto& pt : path) p.push_back(json::array({r6(pt[0]), r6(pt[1])}));
  const auto drawn = drawn_trajectory(b);
  return json{{"index", index},
              {"mode", name(b.mode())},
              {"trajectory", name(drawn ? *drawn : b.trajectory())},
              {"adl", name(b.adl_task())},
              {"repetitions", b.repetitions()},
              {"duration_s", r3(b.duration_s())},
              {"rest_s", r3(b.rest_s())},
              {"path_size_m", r6(b.path_size_m())},
              {"path", std::move(p)}};
}

}  // namespace

std::string_view to_string(Phase p) {
  switch (p) {
    case Phase::kNoSession: return "no_session";
    case Phase::kRunning: return "running";
    case Phase::kPaused: return "paused";
    case Phase::kRest: return "rest";
    case Phase::kComplete: return "complete";
    case Phase::kStopped: return "stopped";
    case Phase::kAborted: return "aborted";
  }
  return "unknown";
}

std::string encode_frame(const Frame& f) {
  json j{{"t", "frame"}, {"rev", f.hello_revision}, {"state", f.have_state},
         {"stale", f.stale}, {"alive", f.device_alive}};
  if (f.have_state) {
    j["seq"] = f.sequence;
    // Milliseconds since the epoch as a double: exact to well below 1 us
    // (nanoseconds would exceed JavaScript's 2^53 integers).
    j["ts"] = static_cast<double>(f.state_utc_ns / 1000) / 1000.0;
    j["age"] = r3(f.age_ms);
    j["model"] = name(f.model);
    j["mode"] = name(f.mode);
    j["safety"] = name(f.safety);
    j["fault"] = name(f.active_fault);
    j["p"] = arr6(f.position_m);
    j["ref"] = arr6(f.reference_si);
    j["pose"] = arr6(f.pose);
    j["q"] = arr6(f.orientation_wxyz);
    j["rq"] = arr6(f.reference_wxyz);
    j["f"] = arr6(f.force_N);
  }
  j["s"] = json{{"id", f.session_id},
                {"phase", to_string(f.phase)},
                {"block", f.block_index},
                {"blocks", f.blocks_total},
                {"done", f.reps_done},
                {"total", f.reps_total},
                {"elapsed", r3(f.block_elapsed_s)},
                {"duration", r3(f.block_duration_s)},
                {"rest_left", r3(f.rest_left_s)},
                {"rest_total", r3(f.rest_total_s)},
                {"detail", f.detail}};
  const double pct = f.scored_s > 0.0 ? 100.0 * f.on_target_s / f.scored_s : 0.0;
  j["score"] = json{{"active", f.scoring},
                    {"on", f.on_target},
                    {"err", r6(f.error_si)},
                    {"pct", std::round(pct * 10.0) / 10.0},
                    {"on_s", r3(f.on_target_s)},
                    {"time_s", r3(f.scored_s)}};
  json faults = json::array();
  for (const auto& a : f.faults)
    faults.push_back(json{{"code", name(a.code)},
                          {"severity", name(a.severity)},
                          {"axis", a.axis <= 2 ? json(a.axis) : json(nullptr)},
                          {"measured", r6(a.measured_si)},
                          {"limit", r6(a.limit_si)},
                          {"message", a.message}});
  j["faults"] = std::move(faults);
  // Invalid UTF-8 from a peer's strings is replaced, never thrown on.
  return http::json_text(j);
}

DisplayModel::DisplayModel(ModelOptions opt) : opt_(std::move(opt)) {}

const msg::ExerciseBlock* DisplayModel::block(std::uint32_t index) const {
  if (!prescription_ || index >= prescription_->blocks().size()) return nullptr;
  return &prescription_->blocks()[index];
}

bool DisplayModel::on_info(const msg::DeviceInfo& info) {
  if (info.device_id().to_string() != opt_.device_id) return false;
  info_ = info;
  ++hello_revision_;
  return true;
}

bool DisplayModel::on_prescription(const msg::Prescription& p) {
  if (p.device_id().to_string() != opt_.device_id) return false;
  prescription_ = p;
  paths_.clear();
  for (const auto& b : p.blocks()) paths_.push_back(target_path(b));
  ++hello_revision_;
  return true;
}

void DisplayModel::on_device_alive(bool alive) { alive_ = alive; }

void DisplayModel::push_event(std::string j) {
  events_.push_back(std::move(j));
  while (events_.size() > opt_.max_events) events_.pop_front();
}

std::vector<std::string> DisplayModel::take_events() {
  std::vector<std::string> out(std::make_move_iterator(events_.begin()), std::make_move_iterator(events_.end()));
  events_.clear();
  return out;
}

void DisplayModel::start_block(std::uint32_t index, std::int64_t utc_ns) {
  block_index_ = index;
  reps_done_ = 0;
  block_start_utc_ns_ = utc_ns;
  paused_ns_ = 0;
  on_target_s_ = 0.0;
  scored_s_ = 0.0;
  have_last_scored_ = false;
}

bool DisplayModel::on_session_event(const msg::SessionEvent& e) {
  if (e.device_id().to_string() != opt_.device_id) return false;
  const std::int64_t t = e.timestamp().utc_ns();
  const std::string sid = e.session_id().to_string();
  if (!sid.empty() && sid != session_id_) {
    // A new session: forget the old one's progress.
    session_id_ = sid;
    start_block(e.block_index(), t);
    detail_.clear();
  }
  switch (e.kind()) {
    case msg::SESSION_EVENT_START:
      phase_ = Phase::kRunning;
      start_block(e.block_index(), t);
      detail_.clear();
      break;
    case msg::SESSION_EVENT_BLOCK_START:
      phase_ = Phase::kRunning;
      start_block(e.block_index(), t);
      break;
    case msg::SESSION_EVENT_REPETITION:
      if (e.block_index() != block_index_) start_block(e.block_index(), t);
      reps_done_ = std::max(reps_done_, e.repetition());
      break;
    case msg::SESSION_EVENT_BLOCK_END:
      if (e.block_index() == block_index_) reps_done_ = std::max(reps_done_, e.repetition());
      break;
    case msg::SESSION_EVENT_REST_START: {
      phase_ = Phase::kRest;
      rest_start_utc_ns_ = t;
      const auto* b = block(e.block_index());
      rest_total_s_ = b != nullptr ? b->rest_s() : 0.0;
      break;
    }
    case msg::SESSION_EVENT_REST_END:
      phase_ = Phase::kRunning;
      rest_total_s_ = 0.0;
      break;
    case msg::SESSION_EVENT_PAUSE:
      if (phase_ != Phase::kPaused) {
        phase_before_pause_ = phase_ == Phase::kRest ? Phase::kRest : Phase::kRunning;
        phase_ = Phase::kPaused;
        pause_start_utc_ns_ = t;
      }
      break;
    case msg::SESSION_EVENT_RESUME:
      if (phase_ == Phase::kPaused) {
        phase_ = phase_before_pause_;
        if (pause_start_utc_ns_ > 0 && t > pause_start_utc_ns_) paused_ns_ += t - pause_start_utc_ns_;
        // The rest countdown does not run while paused.
        if (phase_ == Phase::kRest && t > pause_start_utc_ns_) rest_start_utc_ns_ += t - pause_start_utc_ns_;
      }
      break;
    case msg::SESSION_EVENT_STOP: {
      const std::size_t n = prescription_ ? prescription_->blocks().size() : 0;
      const auto* b = block(block_index_);
      const bool last_block_done = n > 0 && e.block_index() + 1 >= n &&
                                   (b == nullptr || b->repetitions() == 0 || reps_done_ >= b->repetitions());
      phase_ = last_block_done ? Phase::kComplete : Phase::kStopped;
      finished_utc_ns_ = t;
      detail_ = e.detail().to_string();
      break;
    }
    case msg::SESSION_EVENT_ABORT:
      phase_ = Phase::kAborted;
      finished_utc_ns_ = t;
      detail_ = e.detail().to_string();
      break;
    default:
      break;
  }
  push_event(http::json_text(json{{"t", "event"},
                                  {"kind", name(e.kind())},
                                  {"block", e.block_index()},
                                  {"rep", e.repetition()},
                                  {"detail", e.detail().to_string()}}));
  return true;
}

bool DisplayModel::on_fault(const msg::FaultEvent& e) {
  if (e.device_id().to_string() != opt_.device_id) return false;
  const auto it = std::find_if(faults_.begin(), faults_.end(), [&](const auto& f) { return f.code == e.code(); });
  if (e.active()) {
    ActiveFault f;
    f.code = e.code();
    f.severity = e.severity();
    f.axis = e.axis();
    f.measured_si = e.measured_si();
    f.limit_si = e.limit_si();
    f.message = e.message().to_string();
    f.utc_ns = e.timestamp().utc_ns();
    if (it != faults_.end()) *it = std::move(f);
    else faults_.push_back(std::move(f));
  } else if (it != faults_.end()) {
    faults_.erase(it);
  }
  push_event(http::json_text(json{{"t", "fault"},
                                  {"code", name(e.code())},
                                  {"severity", name(e.severity())},
                                  {"active", e.active()},
                                  {"message", e.message().to_string()}}));
  return true;
}

bool DisplayModel::on_state(const msg::DeviceState& s, std::int64_t rx_mono_ns) {
  if (s.device_id().to_string() != opt_.device_id) return false;
  if (have_state_ && s.sequence_number() > state_.sequence_number() + 1)
    lost_ += s.sequence_number() - state_.sequence_number() - 1;
  state_ = s;
  have_state_ = true;
  state_rx_mono_ns_ = rx_mono_ns;
  alive_ = true;
  ++states_;

  // The device's state is the authority when events were missed.
  const std::string sid = s.session_id().to_string();
  if (!sid.empty() && sid != session_id_) {
    session_id_ = sid;
    phase_ = Phase::kRunning;
    start_block(s.block_index(), s.timestamp().utc_ns());
  } else if (sid.empty() && (phase_ == Phase::kRunning || phase_ == Phase::kPaused || phase_ == Phase::kRest)) {
    phase_ = Phase::kStopped;
    finished_utc_ns_ = s.timestamp().utc_ns();
  }
  if (!sid.empty() && s.block_index() != block_index_ && phase_ == Phase::kRunning)
    start_block(s.block_index(), s.timestamp().utc_ns());
  if (!sid.empty() && s.block_index() == block_index_) reps_done_ = std::max(reps_done_, s.repetition());
  score(s);
  return true;
}

void DisplayModel::score(const msg::DeviceState& s) {
  const bool model_known = info_.has_value();
  const auto model = model_known ? info_->model() : msg::DEVICE_MODEL_UNKNOWN;
  scoring_ = phase_ == Phase::kRunning && is_exercise_mode(s.mode()) &&
             (s.safety() == msg::SAFETY_OK || s.safety() == msg::SAFETY_WARNING) &&
             (model == msg::DEVICE_MODEL_ULRR || model == msg::DEVICE_MODEL_SPINDLE);
  if (!scoring_) {
    have_last_scored_ = false;
    return;
  }
  if (model == msg::DEVICE_MODEL_ULRR) {
    const Point2 p{s.position_m()[0], s.position_m()[1]};
    const auto* b = block(block_index_);
    const bool cooperative = s.mode() == msg::EXERCISE_MODE_COOPERATIVE_SPRING ||
                             (b != nullptr && b->trajectory() == msg::TRAJECTORY_COOPERATIVE_CIRCLE);
    if (cooperative && block_index_ < paths_.size() && !paths_[block_index_].empty()) {
      error_si_ = distance_to_polyline(paths_[block_index_], p);
    } else {
      error_si_ = std::hypot(p[0] - s.reference_task_si()[0], p[1] - s.reference_task_si()[1]);
    }
    on_target_ = error_si_ <= opt_.tolerance_m;
  } else {
    const auto qa = orientation_of(s);
    const auto qr = quat_of_pose(s.reference_task_si()[0], s.reference_task_si()[1], s.reference_task_si()[2]);
    error_si_ = qa.angularDistance(qr);
    on_target_ = error_si_ <= opt_.tolerance_rad;
  }
  const std::int64_t t = s.timestamp().mono_ns();
  if (have_last_scored_ && t > last_scored_mono_ns_) {
    const double dt = static_cast<double>(std::min(t - last_scored_mono_ns_, kMaxScoreStep_ns)) * 1e-9;
    scored_s_ += dt;
    if (on_target_) on_target_s_ += dt;
  }
  last_scored_mono_ns_ = t;
  have_last_scored_ = true;
}

Frame DisplayModel::frame(std::int64_t now_mono_ns, std::int64_t now_utc_ns) const {
  Frame f;
  f.hello_revision = hello_revision_;
  f.have_state = have_state_;
  f.device_alive = alive_;
  f.model = info_ ? info_->model() : msg::DEVICE_MODEL_UNKNOWN;
  if (have_state_) {
    const auto& s = state_;
    f.stale = now_mono_ns - state_rx_mono_ns_ > opt_.stale_after_ns || !alive_;
    f.sequence = s.sequence_number();
    f.state_utc_ns = s.timestamp().utc_ns();
    f.age_ms = static_cast<double>(now_utc_ns - f.state_utc_ns) * 1e-6;
    f.mode = s.mode();
    f.safety = s.safety();
    f.active_fault = s.active_fault();
    f.position_m = s.position_m();
    f.reference_si = s.reference_task_si();
    f.pose = {s.pose_x(), s.pose_y(), s.pose_phi_rad()};
    f.orientation_wxyz = wxyz(orientation_of(s));
    f.reference_wxyz = wxyz(quat_of_pose(f.reference_si[0], f.reference_si[1], f.reference_si[2]));
    f.force_N = s.force_N();
  } else {
    f.stale = true;
  }

  f.session_id = session_id_;
  f.phase = phase_;
  if ((phase_ == Phase::kComplete || phase_ == Phase::kStopped || phase_ == Phase::kAborted) &&
      now_utc_ns - finished_utc_ns_ > opt_.finished_shown_ns)
    f.phase = Phase::kNoSession;
  f.block_index = block_index_;
  f.blocks_total = prescription_ ? static_cast<std::uint32_t>(prescription_->blocks().size()) : 0U;
  f.reps_done = reps_done_;
  if (const auto* b = block(block_index_)) {
    f.reps_total = b->repetitions();
    f.block_duration_s = b->repetitions() == 0 ? b->duration_s() : 0.0;
  }
  if (phase_ == Phase::kRunning || phase_ == Phase::kPaused || phase_ == Phase::kRest) {
    std::int64_t paused = paused_ns_;
    if (phase_ == Phase::kPaused && pause_start_utc_ns_ > 0) paused += now_utc_ns - pause_start_utc_ns_;
    if (block_start_utc_ns_ > 0)
      f.block_elapsed_s = std::max(0.0, static_cast<double>(now_utc_ns - block_start_utc_ns_ - paused) * 1e-9);
  }
  const bool resting = phase_ == Phase::kRest || (phase_ == Phase::kPaused && phase_before_pause_ == Phase::kRest);
  if (resting) {
    f.rest_total_s = rest_total_s_;
    const std::int64_t now = phase_ == Phase::kPaused ? pause_start_utc_ns_ : now_utc_ns;
    f.rest_left_s = std::max(0.0, rest_total_s_ - static_cast<double>(now - rest_start_utc_ns_) * 1e-9);
  }
  f.detail = detail_;
  f.scoring = scoring_ && !f.stale;
  f.on_target = on_target_;
  f.error_si = error_si_;
  f.on_target_s = on_target_s_;
  f.scored_s = scored_s_;
  f.faults = faults_;
  return f;
}

std::string DisplayModel::hello_json() const {
  json device{{"id", opt_.device_id}, {"known", info_.has_value()}};
  if (info_) {
    device["model"] = name(info_->model());
    device["serial"] = info_->serial().to_string();
    device["software"] = info_->software_version().to_string();
    device["backend"] = info_->hardware_backend().to_string();
    device["state_rate_hz"] = r3(info_->state_rate_hz());
  } else {
    device["model"] = "unknown";
  }
  json plan{{"known", prescription_.has_value()}};
  if (prescription_) {
    plan["id"] = prescription_->prescription_id().to_string();
    plan["version"] = prescription_->version();
    plan["active"] = prescription_->active();
    json blocks = json::array();
    for (std::size_t i = 0; i < prescription_->blocks().size(); ++i)
      blocks.push_back(block_json(prescription_->blocks()[i], paths_[i], static_cast<std::uint32_t>(i)));
    plan["blocks"] = std::move(blocks);
  } else {
    plan["blocks"] = json::array();
  }
  // The patient's language comes with the prescription (the patient
  // record's); the display's own is the fallback. The page picks the
  // closest catalogue it has.
  json language{{"tag", opt_.language}, {"from", "display"}};
  if (prescription_) {
    const std::string tag = prescription_->language().to_string();
    if (!tag.empty() && !contract::language_tag_problem(tag))
      language = {{"tag", contract::canonical_language_tag(tag)}, {"from", "prescription"}};
  }
  json j{{"t", "hello"},
         {"rev", hello_revision_},
         {"device", std::move(device)},
         {"plan", std::move(plan)},
         {"language", std::move(language)},
         {"config",
          {{"tolerance_m", r6(opt_.tolerance_m)},
           {"tolerance_rad", r6(opt_.tolerance_rad)},
           {"stale_ms", static_cast<double>(opt_.stale_after_ns) * 1e-6}}}};
  return http::json_text(j);
}

}  // namespace rehab::display
