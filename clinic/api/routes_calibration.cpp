// Routes: a device's calibration as a job a therapist starts and decides
// (Calibrations, clinic/service/calibrations.hpp; deploy/clinic/README.md,
// "Calibration"):
//   POST /api/devices/ID/calibration                 start {capture_duration_s, run_excitation, fit_time_offset}
//   GET  /api/devices/ID/calibration                 the latest: state, progress, result
//   POST /api/devices/ID/calibration/REQUEST/accept  the device is told to apply it
//   POST /api/devices/ID/calibration/REQUEST/reject  {reason}
#include <cmath>

#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::clinic {

using namespace api;
using rx::Errc;

namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

const char* phase_name(contract::CalibrationPhase p) {
  switch (p) {
    case contract::CalibrationPhase::kQueued: return "queued";
    case contract::CalibrationPhase::kPreparing: return "preparing";
    case contract::CalibrationPhase::kCapturing: return "capturing";
    case contract::CalibrationPhase::kFitting: return "fitting";
    case contract::CalibrationPhase::kDone: return "done";
  }
  return "unknown";
}
const char* status_name(contract::CalibrationStatus s) {
  switch (s) {
    case contract::CalibrationStatus::kSucceeded: return "succeeded";
    case contract::CalibrationStatus::kFailed: return "failed";
    case contract::CalibrationStatus::kRefused: return "refused";
  }
  return "unknown";
}

json triple(const std::array<double, 3>& a) { return json::array({a[0], a[1], a[2]}); }

// The axes' names and display units: SPINDLE's three motors in degrees, the
// ULRR's two drives in degrees and its lift in millimetres (SI stays beside).
json axes_json(contract::DeviceModel m) {
  if (m == contract::DeviceModel::kUlrr)
    return json::array({{{"name", "drive 1"}, {"unit", "deg"}}, {{"name", "drive 2"}, {"unit", "deg"}},
                        {{"name", "lift"}, {"unit", "mm"}}});
  return json::array({{{"name", "motor 1"}, {"unit", "deg"}}, {{"name", "motor 2"}, {"unit", "deg"}},
                      {{"name", "motor 3"}, {"unit", "deg"}}});
}
json shown(const std::array<double, 3>& si, contract::DeviceModel m) {
  json a = json::array();
  for (std::size_t k = 0; k < 3; ++k) {
    const bool lift = m == contract::DeviceModel::kUlrr && k == 2;
    const double v = si[k] * (lift ? 1000.0 : kRadToDeg);
    a.push_back(std::isfinite(v) ? json(v) : json(nullptr));
  }
  return a;
}

json job_json(const CalibrationJob& j) {
  json o = {{"device_id", j.device_id},
            {"model", std::string(rx::to_string(j.model))},
            {"request_id", j.request_id},
            {"state", std::string(to_string(j.state))},
            {"running", running(j.state)},
            {"requested_by", j.requested_by},
            {"requested_utc", rx::format_utc(j.requested_utc_ns)},
            {"capture_duration_s", j.params.capture_duration_s},
            {"run_excitation", j.params.run_excitation},
            {"fit_time_offset", j.params.fit_time_offset},
            {"axes", axes_json(j.model)},
            {"reason", j.reason},
            {"decided_by", j.decided_by},
            {"decided_utc", j.decided_utc_ns ? json(rx::format_utc(j.decided_utc_ns)) : json(nullptr)},
            {"updated_utc", rx::format_utc(j.updated_utc_ns)}};
  if (j.progress) {
    const auto& p = *j.progress;
    o["progress"] = {{"phase", phase_name(p.phase)},
                     {"seconds_captured", p.seconds_captured},
                     {"seconds_needed", p.seconds_needed},
                     {"excitation_running", p.excitation_running},
                     {"device_samples", p.device_samples},
                     {"mocap_samples", p.mocap_samples}};
  } else {
    o["progress"] = nullptr;
  }
  if (j.result) {
    const auto& r = *j.result;
    o["result"] = {{"version", r.version},
                   {"status", status_name(r.status)},
                   {"message", r.message},
                   {"offsets_si", triple(r.offsets_si)},
                   {"offsets_stddev_si", triple(r.offsets_stddev_si)},
                   {"rms_before_si", triple(r.rms_before_si)},
                   {"rms_after_si", triple(r.rms_after_si)},
                   {"offsets", shown(r.offsets_si, j.model)},
                   {"offsets_stddev", shown(r.offsets_stddev_si, j.model)},
                   {"rms_before", shown(r.rms_before_si, j.model)},
                   {"rms_after", shown(r.rms_after_si, j.model)},
                   {"samples", r.samples},
                   {"outliers", r.outliers},
                   {"iterations", r.iterations},
                   {"termination", r.termination}};
  } else {
    o["result"] = nullptr;
  }
  return o;
}

HttpResponse start_calibration(const RouteCall& c) {
  Body b(c.body);
  b.only({"capture_duration_s", "run_excitation", "fit_time_offset"});
  CalibrationParams p;
  if (auto it = c.body.find("capture_duration_s"); it != c.body.end() && !it->is_null()) {
    if (!it->is_number()) return bad_request("invalid request: capture_duration_s: must be a number of seconds");
    p.capture_duration_s = it->get<double>();
  }
  if (auto v = b.boolean("run_excitation")) p.run_excitation = *v;
  if (auto v = b.boolean("fit_time_offset")) p.fit_time_offset = *v;
  if (!b.ok()) return bad_request(b.message());
  auto j = c.core.calibrations().start(c.who, c.seg[2], p);
  if (!j) return from_error(j.error());
  return ok(job_json(*j), 201);
}

HttpResponse get_calibration(const RouteCall& c) {
  auto j = c.core.calibrations().latest(c.who, c.seg[2]);
  if (!j) return from_error(j.error());
  return ok(job_json(*j));
}

HttpResponse accept_calibration(const RouteCall& c) {
  Body b(c.body);
  b.only({});
  if (!b.ok()) return bad_request(b.message());
  auto j = c.core.calibrations().accept(c.who, c.seg[2], c.seg[4]);
  if (!j) return from_error(j.error());
  return ok(job_json(*j));
}

HttpResponse reject_calibration(const RouteCall& c) {
  Body b(c.body);
  b.only({"reason"});
  auto reason = b.str("reason");
  if (!b.ok()) return bad_request(b.message());
  auto j = c.core.calibrations().reject(c.who, c.seg[2], c.seg[4], reason.value_or(""));
  if (!j) return from_error(j.error());
  return ok(job_json(*j));
}

}  // namespace

std::vector<Route> routes::calibration() {
  using enum RouteAuth;
  return {
      {"GET", {"api", "devices", "*", "calibration"}, kTherapist, get_calibration},
      {"POST", {"api", "devices", "*", "calibration"}, kTherapist, start_calibration},
      {"POST", {"api", "devices", "*", "calibration", "*", "accept"}, kTherapist, accept_calibration},
      {"POST", {"api", "devices", "*", "calibration", "*", "reject"}, kTherapist, reject_calibration},
  };
}

}  // namespace rehab::clinic
