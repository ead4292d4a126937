#include "clinic/service/calibrations.hpp"

#include <charconv>
#include <cmath>
#include <utility>

#include <nlohmann/json.hpp>

#include "clinic/service/passwords.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;
using contract::CalibrationPhase;
using contract::CalibrationStatus;

namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
// A running job without news for its capture's duration and this long is
// taken as lost (the service stopped): a new calibration may start.
constexpr std::int64_t kLostAfterNs = 60 * kNsPerS;

CalibrationState from_phase(CalibrationPhase ph) {
  switch (ph) {
    case CalibrationPhase::kQueued: return CalibrationState::kQueued;
    case CalibrationPhase::kPreparing: return CalibrationState::kPreparing;
    case CalibrationPhase::kCapturing: return CalibrationState::kCapturing;
    case CalibrationPhase::kFitting:
    case CalibrationPhase::kDone: return CalibrationState::kFitting;  // DONE: the result follows
  }
  return CalibrationState::kRequested;
}

std::string_view status_name(CalibrationStatus s) {
  switch (s) {
    case CalibrationStatus::kSucceeded: return "succeeded";
    case CalibrationStatus::kFailed: return "failed";
    case CalibrationStatus::kRefused: return "refused";
  }
  return "unknown";
}

bool lost(const CalibrationJob& j, std::int64_t now) {
  const auto capture_ns = static_cast<std::int64_t>(j.params.capture_duration_s * 1e9);
  return now - j.updated_utc_ns > capture_ns + kLostAfterNs;
}

json triple(const std::array<double, 3>& a) { return json::array({a[0], a[1], a[2]}); }

}  // namespace

std::string_view to_string(CalibrationState s) {
  switch (s) {
    case CalibrationState::kSending: return "sending";
    case CalibrationState::kRequested: return "requested";
    case CalibrationState::kQueued: return "queued";
    case CalibrationState::kPreparing: return "preparing";
    case CalibrationState::kCapturing: return "capturing";
    case CalibrationState::kFitting: return "fitting";
    case CalibrationState::kSucceeded: return "succeeded";
    case CalibrationState::kFailed: return "failed";
    case CalibrationState::kRefused: return "refused";
    case CalibrationState::kAccepted: return "accepted";
    case CalibrationState::kApplied: return "applied";
    case CalibrationState::kDeviceRefused: return "device_refused";
    case CalibrationState::kRejected: return "rejected";
    case CalibrationState::kUndelivered: return "undelivered";
  }
  return "unknown";
}

bool running(CalibrationState s) {
  switch (s) {
    case CalibrationState::kSending:
    case CalibrationState::kRequested:
    case CalibrationState::kQueued:
    case CalibrationState::kPreparing:
    case CalibrationState::kCapturing:
    case CalibrationState::kFitting: return true;
    default: return false;
  }
}

Result<DeviceStatus> Calibrations::visible(const Principal& p, const std::string& device_id, const std::string& action) {
  {
    // The device rule, a refusal audited with this call's action.
    auto lock = c_.lock();
    if (auto d = access::device(c_, p, device_id, action); !d) return tl::unexpected(d.error());
  }
  // With the live status this needs (online, session).
  return fleet_.device(p, device_id);
}

void Calibrations::audit(const std::string& actor, const std::string& action, const std::string& device_id,
                         const json& detail) {
  // Store lock held by the caller.
  (void)c_.store().append_audit({0, c_.now(), actor, action, "device", device_id, detail.dump()});
}

Result<CalibrationJob> Calibrations::start(const Principal& p, const std::string& device_id,
                                           const CalibrationParams& params) {
  if (!std::isfinite(params.capture_duration_s) || params.capture_duration_s < kMinCaptureS ||
      params.capture_duration_s > kMaxCaptureS)
    return rx::fail(Errc::kInvalid, "capture_duration_s must lie in [1, 600] s, got " +
                                        json(params.capture_duration_s).dump());
  auto d = visible(p, device_id, "calibration.request");
  if (!d) return tl::unexpected(d.error());
  if (d->device.model != contract::DeviceModel::kSpindle && d->device.model != contract::DeviceModel::kUlrr)
    return rx::fail(Errc::kConflict, "device " + device_id + " has no known model to calibrate");
  if (!d->online) return rx::fail(Errc::kConflict, "device " + device_id + " is offline: it must be running to be calibrated");
  if (d->live && !d->live->session_id.empty())
    return rx::fail(Errc::kConflict, "device " + device_id + " is in session " + d->live->session_id +
                                         ": calibrate it between sessions (the excitation moves the device)");
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  if (!link_up_)
    return rx::fail(Errc::kUnavailable,
                    "this clinic process has no DDS link (a local --db console, or rehab-clinic without DDS): "
                    "calibration requests go to the calibration service over DDS");
  const std::int64_t now = c_.now();
  if (auto it = jobs_.find(device_id); it != jobs_.end() && running(it->second.state) && !lost(it->second, now))
    return rx::fail(Errc::kConflict, "calibration " + it->second.request_id + " of device " + device_id + " is " +
                                         std::string(to_string(it->second.state)) + ": wait for its result");
  CalibrationJob j;
  j.device_id = device_id;
  j.model = d->device.model;
  j.request_id = "CAL-" + random_code(8);
  j.requested_by = p.actor();
  j.requested_utc_ns = now;
  j.params = params;
  j.state = CalibrationState::kSending;
  j.updated_utc_ns = now;
  jobs_[device_id] = j;
  CalibrationOutgoing o;
  o.kind = CalibrationOutgoing::Kind::kRequest;
  o.device_id = device_id;
  o.request_id = j.request_id;
  o.model = j.model;
  o.params = params;
  o.requested_by = p.actor().substr(0, 32);
  outgoing_.push_back(o);
  audit(p.actor(), "calibration.request", device_id,
        {{"request_id", j.request_id},
         {"capture_duration_s", params.capture_duration_s},
         {"run_excitation", params.run_excitation},
         {"fit_time_offset", params.fit_time_offset}});
  c_.log("calibration " + j.request_id + " of " + device_id + " requested by " + p.actor());
  return j;
}

Result<CalibrationJob> Calibrations::latest(const Principal& p, const std::string& device_id) {
  auto d = visible(p, device_id, "calibration.read");
  if (!d) return tl::unexpected(d.error());
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto it = jobs_.find(device_id);
  if (it == jobs_.end()) return rx::fail(Errc::kNotFound, "device " + device_id + " has no calibration yet");
  return it->second;
}

Result<CalibrationJob*> Calibrations::latest_locked(const std::string& device_id, const std::string& request_id) {
  auto it = jobs_.find(device_id);
  if (it == jobs_.end() || it->second.request_id != request_id)
    return rx::fail(Errc::kNotFound, "calibration " + request_id + " is not device " + device_id +
                                         "'s latest calibration" +
                                         (it == jobs_.end() ? std::string() : " (that is " + it->second.request_id + ")"));
  return &it->second;
}

Result<CalibrationJob> Calibrations::accept(const Principal& p, const std::string& device_id,
                                            const std::string& request_id) {
  auto d = visible(p, device_id, "calibration.accept");
  if (!d) return tl::unexpected(d.error());
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto latest = latest_locked(device_id, request_id);
  if (!latest) return tl::unexpected(latest.error());
  CalibrationJob& j = **latest;
  if (!j.result || (j.state != CalibrationState::kSucceeded && j.state != CalibrationState::kDeviceRefused))
    return rx::fail(Errc::kConflict, "calibration " + request_id + " is " + std::string(to_string(j.state)) +
                                         ": only a succeeded result (or one the device refused, to retry) can be accepted");
  if (!link_up_)
    return rx::fail(Errc::kUnavailable, "this clinic process has no DDS link: the device cannot be told");
  const std::int64_t now = c_.now();
  j.state = CalibrationState::kAccepted;
  j.decided_by = p.actor();
  j.decided_utc_ns = now;
  j.reason.clear();
  j.updated_utc_ns = now;
  CalibrationOutgoing o;
  o.kind = CalibrationOutgoing::Kind::kAccept;
  o.device_id = device_id;
  o.request_id = request_id;
  o.model = j.model;
  o.requested_by = p.actor().substr(0, 32);
  o.version = j.result->version;
  outgoing_.push_back(o);
  audit(p.actor(), "calibration.accept", device_id,
        {{"request_id", request_id}, {"version", j.result->version}, {"offsets_si", triple(j.result->offsets_si)}});
  return j;
}

Result<CalibrationJob> Calibrations::reject(const Principal& p, const std::string& device_id,
                                            const std::string& request_id, const std::string& reason) {
  if (reason.size() > 256) return rx::fail(Errc::kInvalid, "reason: at most 256 bytes");
  auto d = visible(p, device_id, "calibration.reject");
  if (!d) return tl::unexpected(d.error());
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto latest = latest_locked(device_id, request_id);
  if (!latest) return tl::unexpected(latest.error());
  CalibrationJob& j = **latest;
  if (j.state != CalibrationState::kSucceeded && j.state != CalibrationState::kDeviceRefused)
    return rx::fail(Errc::kConflict, "calibration " + request_id + " is " + std::string(to_string(j.state)) +
                                         ": only a succeeded result waiting for a decision can be rejected");
  const std::int64_t now = c_.now();
  j.state = CalibrationState::kRejected;
  j.decided_by = p.actor();
  j.decided_utc_ns = now;
  j.reason = reason;
  j.updated_utc_ns = now;
  audit(p.actor(), "calibration.reject", device_id,
        {{"request_id", request_id}, {"version", j.result ? j.result->version : 0u}, {"reason", reason}});
  return j;
}

void Calibrations::set_link(bool up) {
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  link_up_ = up;
}

std::vector<CalibrationOutgoing> Calibrations::take_outgoing() {
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  std::vector<CalibrationOutgoing> out;
  out.swap(outgoing_);
  return out;
}

void Calibrations::on_sent(const CalibrationOutgoing& o) {
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto it = jobs_.find(o.device_id);
  if (it == jobs_.end() || it->second.request_id != o.request_id) return;
  if (o.kind == CalibrationOutgoing::Kind::kRequest && it->second.state == CalibrationState::kSending) {
    it->second.state = CalibrationState::kRequested;
    it->second.updated_utc_ns = c_.now();
  }
}

void Calibrations::on_undelivered(const CalibrationOutgoing& o, const std::string& why) {
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto it = jobs_.find(o.device_id);
  if (it == jobs_.end() || it->second.request_id != o.request_id) return;
  CalibrationJob& j = it->second;
  // A late answer of the service (its progress or result) wins over this.
  if (o.kind == CalibrationOutgoing::Kind::kRequest && j.state != CalibrationState::kSending) return;
  if (o.kind == CalibrationOutgoing::Kind::kAccept && j.state != CalibrationState::kAccepted) return;
  j.state = CalibrationState::kUndelivered;
  j.reason = why;
  j.updated_utc_ns = c_.now();
  audit("system:dds", "calibration.undelivered", o.device_id,
        {{"request_id", o.request_id}, {"what", o.kind == CalibrationOutgoing::Kind::kRequest ? "request" : "accept"},
         {"reason", why}});
  c_.log("calibration " + o.request_id + " of " + o.device_id + ": " + why);
}

CalibrationJob& Calibrations::job_for_locked(const std::string& device_id, const std::string& request_id) {
  auto it = jobs_.find(device_id);
  if (it != jobs_.end() && it->second.request_id == request_id) return it->second;
  // A request this clinic did not send (another clinic, rehab-cal-request):
  // it is the device's latest calibration now.
  CalibrationJob j;
  j.device_id = device_id;
  j.request_id = request_id;
  j.state = CalibrationState::kRequested;
  j.requested_utc_ns = c_.now();
  j.updated_utc_ns = j.requested_utc_ns;
  return jobs_[device_id] = std::move(j);
}

void Calibrations::on_progress(const std::string& device_id, const CalibrationProgressView& v) {
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto it = jobs_.find(device_id);
  // A progress sample of an older request (reordered, or from before a
  // restart) is not news.
  if (it != jobs_.end() && it->second.request_id != v.request_id && !running(it->second.state) &&
      it->second.state != CalibrationState::kUndelivered && v.phase == CalibrationPhase::kDone)
    return;
  CalibrationJob& j = job_for_locked(device_id, v.request_id);
  // DONE carries no counts: the capture's last ones stay what is shown.
  if (v.phase == CalibrationPhase::kDone && j.progress && j.progress->request_id == v.request_id) {
    j.progress->phase = v.phase;
  } else {
    j.progress = v;
  }
  if (v.seconds_needed > 0.0) j.params.capture_duration_s = v.seconds_needed;
  if (running(j.state) || j.state == CalibrationState::kUndelivered) j.state = from_phase(v.phase);
  j.updated_utc_ns = c_.now();
}

void Calibrations::on_result(const std::string& device_id, const CalibrationResultView& r) {
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  auto it = jobs_.find(device_id);
  // The same result again (transient-local re-delivery): nothing new.
  if (it != jobs_.end() && it->second.result && it->second.result->request_id == r.request_id &&
      it->second.result->version == r.version)
    return;
  CalibrationJob& j = job_for_locked(device_id, r.request_id);
  j.result = r;
  j.state = r.status == CalibrationStatus::kSucceeded ? CalibrationState::kSucceeded
            : r.status == CalibrationStatus::kRefused ? CalibrationState::kRefused
                                                      : CalibrationState::kFailed;
  j.updated_utc_ns = c_.now();
  audit("system:calibration", "calibration.result", device_id,
        {{"request_id", r.request_id},
         {"version", r.version},
         {"status", std::string(status_name(r.status))},
         {"message", r.message},
         {"offsets_si", triple(r.offsets_si)},
         {"offsets_stddev_si", triple(r.offsets_stddev_si)},
         {"rms_after_si", triple(r.rms_after_si)}});
}

CalibrationJob* Calibrations::awaiting_device_locked(const std::string& device_id, std::uint32_t version) {
  auto it = jobs_.find(device_id);
  if (it == jobs_.end() || it->second.state != CalibrationState::kAccepted || !it->second.result ||
      it->second.result->version != version)
    return nullptr;
  return &it->second;
}

void Calibrations::on_device_calibration(const std::string& device_id, std::uint32_t version) {
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  CalibrationJob* found = awaiting_device_locked(device_id, version);
  if (found == nullptr) return;
  CalibrationJob& j = *found;
  j.state = CalibrationState::kApplied;
  j.updated_utc_ns = c_.now();
  audit("device:" + device_id, "calibration.applied", device_id,
        {{"request_id", j.request_id}, {"version", version}, {"offsets_si", triple(j.result->offsets_si)}});
  c_.log("device " + device_id + " applied calibration version " + std::to_string(version));
}

void Calibrations::on_device_notice(const std::string& device_id, const std::string& message) {
  // rehab-device's form (device/service): "calibration version N refused: why".
  static constexpr std::string_view kHead = "calibration version ";
  static constexpr std::string_view kRefused = " refused: ";
  if (message.rfind(kHead, 0) != 0) return;
  const std::size_t at = message.find(kRefused, kHead.size());
  if (at == std::string::npos) return;
  std::uint32_t version = 0;
  const char* first = message.data() + kHead.size();
  const char* last = message.data() + at;
  auto [end, ec] = std::from_chars(first, last, version);
  if (ec != std::errc() || end != last) return;
  const std::string why = message.substr(at + kRefused.size());
  auto store_lock = c_.lock();
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  CalibrationJob* found = awaiting_device_locked(device_id, version);
  if (found == nullptr) return;
  CalibrationJob& j = *found;
  j.state = CalibrationState::kDeviceRefused;
  j.reason = why;
  j.updated_utc_ns = c_.now();
  audit("device:" + device_id, "calibration.refused", device_id,
        {{"request_id", j.request_id}, {"version", version}, {"reason", why}});
  c_.log("device " + device_id + " refused calibration version " + std::to_string(version) + ": " + why, rehab::log::Level::kWarning);
}

}  // namespace rehab::clinic
