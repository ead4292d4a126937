#include "clinic/service/fleet.hpp"

#include <algorithm>
#include <utility>

#include "clinic/prescription/timefmt.hpp"
#include "clinic/service/deliveries.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {
constexpr std::int64_t kNsPerS = 1'000'000'000;
}  // namespace

Result<std::vector<DeviceStatus>> Fleet::devices(const Principal& p) {
  std::vector<DeviceStatus> out;
  {
    auto lock = c_.lock();
    auto mine = access::treated(c_, p);
    if (!mine) return tl::unexpected(mine.error());
    // A therapist sees unassigned devices and those of patients in their care.
    auto visible = [&](const std::string& patient_id) {
      return !*mine || (*mine)->count(patient_id) > 0;
    };
    auto ds = c_.store().devices();
    if (!ds) return tl::unexpected(ds.error());
    for (auto& d : *ds) {
      if (!d.assigned_patient_id.empty() && !visible(d.assigned_patient_id)) continue;
      DeviceStatus s;
      auto versions = c_.store().device_versions(d.id);
      if (!versions) return tl::unexpected(versions.error());
      s.target = Deliveries::target_of(*versions);
      s.in_force = Deliveries::in_force_of(*versions);
      // An unassigned device's last prescription may be another therapist's patient's.
      if (s.target && !visible(s.target->patient_id)) s.target.reset();
      if (s.in_force && !visible(s.in_force->patient_id)) s.in_force.reset();
      s.device = std::move(d);
      out.push_back(std::move(s));
    }
  }
  const std::int64_t now = c_.now();
  std::lock_guard<std::mutex> lock(live_mutex_);
  for (auto& s : out) {
    if (auto it = live_.find(s.device.id); it != live_.end()) s.live = it->second;
    const std::int64_t seen = s.live ? std::max(s.live->received_utc_ns, s.device.last_seen_utc_ns)
                                     : s.device.last_seen_utc_ns;
    if (s.live) s.device.last_seen_utc_ns = seen;
    s.online = s.live && online_locked(*s.live, now);
    s.silent = !s.online && silent_.count(s.device.id) != 0;
    if (auto r = recording_.find(s.device.id); r != recording_.end()) s.recording = r->second;
    s.recording_state = recording_state_locked(s.device.id, s.online, s.live ? &*s.live : nullptr, now);
  }
  return out;
}

Result<DeviceStatus> Fleet::device(const Principal& p, const std::string& id) {
  auto all = devices(p);
  if (!all) return tl::unexpected(all.error());
  for (auto& d : *all)
    if (d.device.id == id) return std::move(d);
  auto lock = c_.lock();
  if (auto d = access::device(c_, p, id, "device.read"); !d) return tl::unexpected(d.error());
  return rx::fail(Errc::kNotFound, "device " + id + " does not exist");  // removed meanwhile
}

void Fleet::on_device_info(const rx::DeviceInfoUpdate& u) {
  {
    auto lock = c_.lock();
    auto d = c_.store().apply_device_info(u, c_.system_ctx("device:" + u.id));
    if (!d) {
      c_.log("cannot store DeviceInfo of " + u.id + ": " + d.error().message, rehab::log::Level::kError);
      return;
    }
  }
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    auto& l = live_[u.id];
    l.received_utc_ns = std::max(l.received_utc_ns, u.received_utc_ns);
  }
}

void Fleet::on_device_state(const std::string& device_id, const LiveState& s) {
  std::lock_guard<std::mutex> lock(live_mutex_);
  auto it = live_.find(device_id);
  if (it == live_.end() || it->second.session_id != s.session_id) session_since_[device_id] = s.received_utc_ns;
  live_[device_id] = s;
  seen_pending_[device_id] = s.received_utc_ns;
}

void Fleet::on_recording_progress(const std::string& device_id, RecordingView r) {
  const std::int64_t now = c_.now();
  std::lock_guard<std::mutex> lock(live_mutex_);
  auto it = recording_.find(device_id);
  // Several recorders (multi-site) may report one device: the newest stored sample counts.
  if (it != recording_.end() && r.last_sequence <= it->second.last_sequence &&
      it->second.last_sample_utc_ns >= r.last_sample_utc_ns)
    return;
  r.advanced_utc_ns = now;
  recording_[device_id] = std::move(r);
}

bool Fleet::online_locked(const LiveState& l, std::int64_t now) const {
  return now - l.received_utc_ns < c_.options().offline_after.count() * 1'000'000;
}

RecordingState Fleet::recording_state_locked(const std::string& device_id, bool online, const LiveState* live,
                                                  std::int64_t now) const {
  const auto r = recording_.find(device_id);
  const auto since = session_since_.find(device_id);
  return recording_state(online, live, since == session_since_.end() ? now : since->second,
                         r == recording_.end() ? nullptr : &r->second, now,
                         c_.options().recording_stale_after.count() * 1'000'000);
}

std::string_view to_string(RecordingState s) {
  switch (s) {
    case RecordingState::kOffline: return "offline";
    case RecordingState::kIdle: return "idle";
    case RecordingState::kPending: return "pending";
    case RecordingState::kRecorded: return "recorded";
    case RecordingState::kNotRecorded: return "not_recorded";
  }
  return "unknown";
}

RecordingState recording_state(bool online, const LiveState* live, std::int64_t session_since_utc_ns,
                               const RecordingView* r, std::int64_t now_utc_ns, std::int64_t stale_after_ns) {
  if (!online || live == nullptr) return RecordingState::kOffline;
  if (live->session_id.empty()) return RecordingState::kIdle;
  if (r != nullptr && now_utc_ns - r->advanced_utc_ns < stale_after_ns) return RecordingState::kRecorded;
  if (now_utc_ns - session_since_utc_ns < stale_after_ns) return RecordingState::kPending;
  return RecordingState::kNotRecorded;
}


void Fleet::flush_last_seen() {
  const std::int64_t now = c_.now();
  std::map<std::string, std::int64_t> pending;
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    if (now - last_flush_utc_ns_ < c_.options().last_seen_flush.count() * kNsPerS) return;
    last_flush_utc_ns_ = now;
    pending.swap(seen_pending_);
  }
  auto lock = c_.lock();
  for (const auto& [id, t] : pending) (void)c_.store().record_device_seen(id, t);
  (void)c_.store().purge_auth_sessions(now);
}

void Fleet::set_link_state(bool up, const std::string& detail) {
  std::lock_guard<std::mutex> lock(live_mutex_);
  link_up_ = up;
  link_detail_ = detail;
}

void Fleet::on_link_silent(const std::string& device_id, std::uint32_t step, double silent_s,
                           const std::string& action) {
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    silent_.insert(device_id);
  }
  c_.log("device " + device_id + " matched but silent for " + std::to_string(silent_s) + " s: " + action +
         " (step " + std::to_string(step) + ")", rehab::log::Level::kWarning);
  auto lock = c_.lock();
  (void)c_.store().append_audit({0, c_.now(), "system", "device.link.recover", "device", device_id,
                                 json{{"step", step}, {"silent_s", silent_s}, {"action", action}}.dump()});
}

void Fleet::on_link_heard(const std::string& device_id, bool recovered) {
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    if (silent_.erase(device_id) == 0) return;
  }
  if (!recovered) return;  // its writer went away: offline, nothing recovered
  c_.log("device " + device_id + " heard again after its link's recovery");
  auto lock = c_.lock();
  (void)c_.store().append_audit({0, c_.now(), "system", "device.link.recovered", "device", device_id, "{}"});
}

json Fleet::health() {
  const std::int64_t now = c_.now();
  std::lock_guard<std::mutex> lock(live_mutex_);
  int online = 0, not_recorded = 0, silent = 0;
  for (const auto& [id, l] : live_) {
    const bool on = online_locked(l, now);
    if (on) ++online;
    if (!on && silent_.count(id) != 0) ++silent;
    if (recording_state_locked(id, on, &l, now) == RecordingState::kNotRecorded) ++not_recorded;
  }
  // devices_not_recorded > 0: a session is running whose samples the site
  // database does not get (monitoring alerts on it).
  return {{"status", "ok"},
          {"service", "rehab-clinic"},
          {"time_utc", rx::format_utc(now)},
          {"dds", {{"up", link_up_}, {"detail", link_detail_}}},
          {"devices_online", online},
          {"devices_not_recorded", not_recorded},
          {"devices_silent", silent}};
}


}  // namespace rehab::clinic
