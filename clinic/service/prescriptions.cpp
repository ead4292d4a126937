#include "clinic/service/prescriptions.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "clinic/service/checks.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {
Failure failure(Error e) { return Failure{std::move(e), {}}; }
// Sevenths of a session (sessions_per_week x days) as the whole sessions a
// therapist counts: the nearest (2.14 -> 2, 2.86 -> 3; sevenths are never
// halfway between two whole numbers).
std::int64_t whole_sessions(std::int64_t sevenths) { return (2 * sevenths + 7) / 14; }
tl::unexpected<Failure> fail_outcome(Errc c, std::string m, rx::FieldErrors f = {}) {
  return tl::unexpected<Failure>(Failure{Error{rx::make_error_code(c), std::move(m)}, std::move(f)});
}
}  // namespace

namespace {
struct Validation {
  rx::Plan plan;
  rx::DeviceCaps caps;
  rx::Device device;
};

// With the store lock held.
Outcome<Validation> validate_locked(const ServiceContext& c, rx::ClinicStore& store, const PrescribeRequest& r,
                                    std::int64_t now) {
  if (auto ok = check_id(r.patient_id, contract::kEntityIdMaxLength, "patient id"); !ok) return tl::unexpected(failure(ok.error()));
  if (auto ok = check_id(r.device_id, contract::kDeviceIdMaxLength, "device id"); !ok) return tl::unexpected(failure(ok.error()));
  auto patient = store.patient(r.patient_id);
  if (!patient) return tl::unexpected(failure(patient.error()));
  auto device = store.device(r.device_id);
  if (!device) return tl::unexpected(failure(device.error()));
  if (!device->assigned_patient_id.empty() && device->assigned_patient_id != r.patient_id)
    return fail_outcome(Errc::kConflict, "device " + r.device_id + " is assigned to patient " +
                                             device->assigned_patient_id + ", not " + r.patient_id);
  json doc;
  if (!r.plan_text.empty()) {
    if (r.plan) return fail_outcome(Errc::kInvalid, "give either a plan document or a plan file's text, not both");
    auto fmt = rx::parse_plan_format(r.plan_format);
    if (!fmt)
      return fail_outcome(Errc::kInvalid, "plan_format must be \"toml\" or \"json\", got \"" + r.plan_format + "\"");
    auto d = rx::read_plan_document(r.plan_text, *fmt);
    if (!d)
      return fail_outcome(Errc::kValidation, "the plan file is malformed: " + d.error().front().message, d.error());
    doc = std::move(*d);
  } else if (r.plan) {
    doc = *r.plan;
  } else {
    return fail_outcome(Errc::kInvalid, "a plan is required (plan, or plan_text with plan_format)");
  }
  rx::DeviceCaps caps = rx::device_caps(*device);
  // A plan without start_date starts on the patient's local today (in
  // Los Angeles at 20:00 the UTC date is already tomorrow's).
  const auto today = c.zone_of(*patient).local_day_of(now);
  const std::int64_t today_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(today.time_since_epoch()).count();
  auto check = rx::check_plan(doc, caps, today_ns);
  if (!check.ok()) {
    const auto n = check.errors.size();
    // The message is built before the errors are moved into the failure.
    std::string message = "the prescription for device " + r.device_id + " (" +
                          std::string(rx::to_string(caps.model)) + ", limits: " + caps.source + ") fails validation: " +
                          std::to_string(n) + (n == 1 ? " problem: " : " problems; first: ") +
                          rx::describe({check.errors.front()});
    return fail_outcome(Errc::kValidation, std::move(message), std::move(check.errors));
  }
  return Validation{std::move(*check.plan), std::move(caps), std::move(*device)};
}
}  // namespace

Outcome<ValidatedPlan> Prescriptions::validate(const Principal& p, const PrescribeRequest& r) {
  auto lock = c_.lock();
  if (auto ok = access::prescribe(c_, p, r, "prescription.validate"); !ok) return tl::unexpected(failure(ok.error()));
  auto v = validate_locked(c_, c_.store(), r, c_.now());
  if (!v) return tl::unexpected(v.error());
  return ValidatedPlan{std::move(v->plan), std::move(v->caps)};
}

Outcome<rx::PrescriptionVersion> Prescriptions::prescribe(const Principal& p, const PrescribeRequest& r) {
  if (!r.prescription_id.empty())
    if (auto ok = check_id(r.prescription_id, contract::kEntityIdMaxLength, "prescription id"); !ok) return tl::unexpected(failure(ok.error()));
  if (r.plan_text.size() > rx::kMaxPlanBytes)
    return fail_outcome(Errc::kInvalid, "the plan file is larger than " + std::to_string(rx::kMaxPlanBytes) + " bytes");
  auto lock = c_.lock();
  if (auto ok = access::prescribe(c_, p, r, "prescription.issue"); !ok) return tl::unexpected(failure(ok.error()));
  // Validation and storing happen under one lock: nothing in this process
  // changes the device's capabilities in between.
  auto v = validate_locked(c_, c_.store(), r, c_.now());
  if (!v) return tl::unexpected(v.error());
  rx::NewVersion nv;
  nv.prescription_id = r.prescription_id;
  nv.base_version = r.base_version;
  if (nv.prescription_id.empty()) {
    // A plan for a patient and device that already have a prescription in
    // force continues it as a new version.
    auto existing = c_.store().prescriptions({r.patient_id, r.device_id});
    if (!existing) return tl::unexpected(failure(existing.error()));
    for (const auto& e : *existing)
      if (e.active) {
        nv.prescription_id = e.id;
        break;
      }
    if (nv.prescription_id.empty() && r.base_version)
      return fail_outcome(Errc::kConflict, "base_version " + std::to_string(*r.base_version) + " given, but patient " +
                                               r.patient_id + " has no prescription in force on device " + r.device_id);
  }
  nv.new_id = "RX-" + random_code(10);
  nv.patient_id = r.patient_id;
  nv.device_id = r.device_id;
  nv.therapist_id = p.issuer();
  nv.plan = std::move(v->plan);
  if (!r.plan_text.empty()) {
    nv.source_format = r.plan_format;
    nv.source_text = r.plan_text;
  } else {
    nv.source_format = "json";
    nv.source_text = r.plan->dump(2);
  }
  auto out = c_.store().issue(nv, c_.ctx(p));
  if (!out) return tl::unexpected(failure(out.error()));
  // The new version is the newest of its device: its target, handed to the
  // link under the store lock (so the queue keeps the store's order).
  deliveries_.changed(*out);
  return std::move(*out);
}

Result<rx::PrescriptionVersion> Prescriptions::revoke(const Principal& p, const std::string& id,
                                                   std::optional<std::uint32_t> base_version, const std::string& reason) {
  if (auto ok = check_text(reason, 255, "reason"); !ok) return tl::unexpected(ok.error());
  auto lock = c_.lock();
  if (auto v = access::prescription(c_, p, id, std::nullopt, "prescription.revoke"); !v) return v;
  auto out = c_.store().revoke(id, base_version, p.issuer(), reason, c_.ctx(p));
  if (out) deliveries_.changed(*out);  // the revocation is a new version: the device's target
  return out;
}

Result<rx::PrescriptionVersion> Prescriptions::prescription(const Principal& p, const std::string& id,
                                                         std::optional<std::uint32_t> version) {
  auto lock = c_.lock();
  return access::prescription(c_, p, id, version, "prescription.read");
}

Result<std::vector<rx::PrescriptionVersion>> Prescriptions::history(const Principal& p, const std::string& id) {
  auto lock = c_.lock();
  if (auto v = access::prescription(c_, p, id, std::nullopt, "prescription.read"); !v) return tl::unexpected(v.error());
  return c_.store().history(id);
}

Result<std::vector<rx::PrescriptionVersion>> Prescriptions::prescriptions(const Principal& p,
                                                                       const rx::PrescriptionFilter& f) {
  auto lock = c_.lock();
  auto mine = access::treated(c_, p);
  if (!mine) return tl::unexpected(mine.error());
  if (*mine && f.patient_id && (*mine)->count(*f.patient_id) == 0) {
    // Listing another therapist's patient's prescriptions: nothing, as for a
    // patient that does not exist, and the attempt is audited.
    if (check_id(*f.patient_id, contract::kEntityIdMaxLength, "patient id"))
      (void)access::deny(c_, p, "patient", *f.patient_id, "prescription.list", Errc::kNotFound, "");
    return std::vector<rx::PrescriptionVersion>{};
  }
  auto all = c_.store().prescriptions(f);
  if (!all || !*mine) return all;
  std::vector<rx::PrescriptionVersion> out;
  for (auto& v : *all)
    if ((*mine)->count(v.patient_id) > 0) out.push_back(std::move(v));
  return out;
}

Result<json> Prescriptions::adherence(const Principal& p, const std::string& patient_id, int days) {
  if (days < 1 || days > 366) return rx::fail(Errc::kInvalid, "days must lie in 1..366, got " + std::to_string(days));
  namespace ch = std::chrono;
  const std::int64_t now = c_.now();
  std::vector<rx::PrescriptionVersion> in_force;
  std::vector<rx::SessionReport> sessions;
  TimeZone zone;
  ch::sys_days today{}, first_day{}, monday{};
  std::int64_t from = 0, to = 0;
  {
    auto lock = c_.lock();
    auto pt = access::patient(c_, p, patient_id, "patient.adherence");
    if (!pt) return tl::unexpected(pt.error());
    // The patient's local days (23 or 25 hours across a DST change): a
    // morning session east of Greenwich counts on its own day, not the
    // previous UTC one.
    zone = c_.zone_of(*pt);
    today = zone.local_day_of(now);
    first_day = today - ch::days{days - 1};
    // The current week (Monday to today) may begin before a short window.
    monday = today - (ch::weekday{today} - ch::Monday);
    from = zone.day_start_utc_ns(std::min(first_day, monday));
    to = zone.day_start_utc_ns(today + ch::days{1});
    auto rxs = c_.store().prescriptions({patient_id, std::nullopt});
    if (!rxs) return tl::unexpected(rxs.error());
    for (auto& v : *rxs)
      if (v.active) in_force.push_back(std::move(v));
    auto s = c_.store().sessions(patient_id, from, to);
    if (!s) return tl::unexpected(s.error());
    sessions = std::move(*s);
  }
  // A plan's start_date and end_date are calendar dates (stored as 00:00
  // UTC of the date): compared with the patient's local days as dates.
  const auto active_on = [](const rx::Schedule& sc, ch::sys_days d) {
    return d >= utc_day_of(sc.start_utc_ns) && (sc.end_utc_ns == 0 || d < utc_day_of(sc.end_utc_ns));
  };
  // Expected sessions are kept in sevenths (sessions_per_week x active
  // days), exact integers, so a whole count is rounded once from the sum.
  std::int64_t expected7 = 0;
  // Expected on the window's days that have ended (all but today): today's
  // sessions may still come, so a plan on its first day is not behind.
  std::int64_t expected_ended7 = 0;
  // The current week: Monday to today (so far) and Monday to Sunday (all).
  std::int64_t week_so_far7 = 0, week_all7 = 0;
  const int week_days_so_far = static_cast<int>((today - monday).count()) + 1;
  json per_rx = json::array();
  std::vector<std::uint32_t> per_day_limit(static_cast<std::size_t>(days), 0);
  for (const auto& v : in_force) {
    const auto& sc = v.plan.schedule;
    int active_days = 0, active_ended = 0;
    for (int d = 0; d < days; ++d)
      if (active_on(sc, first_day + ch::days{d})) {
        ++active_days;
        if (d < days - 1) ++active_ended;
        per_day_limit[static_cast<std::size_t>(d)] += sc.sessions_per_day;
      }
    int week_active = 0, week_active_so_far = 0;
    for (int d = 0; d < 7; ++d)
      if (active_on(sc, monday + ch::days{d})) {
        ++week_active;
        if (d < week_days_so_far) ++week_active_so_far;
      }
    const std::int64_t per_week = sc.sessions_per_week;
    expected7 += per_week * active_days;
    expected_ended7 += per_week * active_ended;
    week_so_far7 += per_week * week_active_so_far;
    week_all7 += per_week * week_active;
    const double exp = static_cast<double>(per_week * active_days) / 7.0;
    per_rx.push_back({{"prescription_id", v.id},
                      {"version", v.version},
                      {"device_id", v.device_id},
                      {"sessions_per_day", sc.sessions_per_day},
                      {"sessions_per_week", sc.sessions_per_week},
                      {"start_date", rx::format_date(sc.start_utc_ns)},
                      {"expected_sessions", std::round(exp * 10) / 10}});
  }
  const double expected = static_cast<double>(expected7) / 7.0;
  const double expected_ended = static_cast<double>(expected_ended7) / 7.0;
  int completed = 0, partial = 0, completed_ended = 0;
  json day_rows = json::array();
  for (int d = 0; d < days; ++d) {
    const ch::sys_days day = first_day + ch::days{d};
    const std::int64_t begin = zone.day_start_utc_ns(day), end = zone.day_start_utc_ns(day + ch::days{1});
    int c = 0, pa = 0;
    for (const auto& s : sessions)
      if (s.started_utc_ns >= begin && s.started_utc_ns < end) (s.completed ? c : pa)++;
    completed += c;
    if (d < days - 1) completed_ended += c;
    partial += pa;
    const auto limit = per_day_limit[static_cast<std::size_t>(d)];
    day_rows.push_back({{"date", civil_date_text(day)},
                        {"starts", zone.format_local(begin)},
                        {"completed", c},
                        {"partial", pa},
                        {"sessions_per_day", limit},
                        {"over_daily_limit", limit > 0 && static_cast<std::uint32_t>(c + pa) > limit}});
  }
  json out = {{"patient_id", patient_id},
              {"days", days},
              {"time_zone", zone.name()},
              {"from_date", civil_date_text(first_day)},
              {"to_date", civil_date_text(first_day + ch::days{days - 1})},
              {"prescriptions", per_rx},
              {"expected_sessions", std::round(expected * 10) / 10},
              {"completed_sessions", completed},
              {"partial_sessions", partial},
              {"per_day", day_rows}};
  const auto percent = [](int done, double exp) {
    return exp > 0 ? json(std::min(100.0, std::round(1000.0 * done / exp) / 10.0)) : json(nullptr);
  };
  out["adherence_percent"] = percent(completed, expected);
  out["expected_whole_sessions"] = whole_sessions(expected7);
  out["ended_days"] = {{"expected_sessions", std::round(expected_ended * 10) / 10},
                       {"completed_sessions", completed_ended},
                       {"adherence_percent", percent(completed_ended, expected_ended)}};
  // This week as a therapist counts it: whole sessions due from Monday to
  // today (today included: its sessions count once done) against those
  // completed; the percent is of the whole count shown, null while none is
  // due yet (one session a week is not behind on a Monday).
  {
    const std::int64_t week_begin = zone.day_start_utc_ns(monday);
    const std::int64_t week_end = zone.day_start_utc_ns(today + ch::days{1});
    int wc = 0, wp = 0;
    for (const auto& s : sessions)
      if (s.started_utc_ns >= week_begin && s.started_utc_ns < week_end) (s.completed ? wc : wp)++;
    const std::int64_t due = whole_sessions(week_so_far7);
    out["week"] = {{"start_date", civil_date_text(monday)},
                   {"end_date", civil_date_text(monday + ch::days{6})},
                   {"to_date", civil_date_text(today)},
                   {"days_so_far", week_days_so_far},
                   {"expected_sessions", std::round(static_cast<double>(week_so_far7) / 7.0 * 10) / 10},
                   {"expected_whole_sessions", due},
                   {"week_whole_sessions", whole_sessions(week_all7)},
                   {"completed_sessions", wc},
                   {"partial_sessions", wp},
                   {"adherence_percent", percent(wc, static_cast<double>(due))}};
  }
  json ss = json::array();
  const std::int64_t window_begin = zone.day_start_utc_ns(first_day);
  for (const auto& s : sessions) {
    if (s.started_utc_ns < window_begin) continue;  // read for the week only
    json j = rx::to_json(s);
    // UTC stays the record; the local times with their offset are for people.
    j["started_local"] = zone.format_local(s.started_utc_ns, true);
    j["ended_local"] = zone.format_local(s.ended_utc_ns, true);
    j["date"] = zone.format_local_date(s.started_utc_ns);
    ss.push_back(std::move(j));
  }
  out["sessions"] = ss;
  return out;
}


void Prescriptions::on_session(const rx::SessionReport& s) {
  auto lock = c_.lock();
  auto r = c_.store().record_session(s);
  if (!r) c_.log("cannot store session " + s.session.session_id + " of " + s.session.device_id + ": " + r.error().message, rehab::log::Level::kError);
}


}  // namespace rehab::clinic
