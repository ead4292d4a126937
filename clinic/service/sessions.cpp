#include "clinic/service/sessions.hpp"

#include <utility>
#include <vector>

#include "clinic/review/review.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {

// The review library's error kinds as the service's.
Error from_review(const review::ReviewError& e) {
  Errc code = Errc::kStorage;
  switch (e.kind) {
    case review::ErrorKind::kUsage: code = Errc::kInvalid; break;
    case review::ErrorKind::kNotFound: code = Errc::kNotFound; break;
    case review::ErrorKind::kDatabase: code = Errc::kStorage; break;
    case review::ErrorKind::kOutput: code = Errc::kStorage; break;
  }
  return Error{rx::make_error_code(code), e.message};
}

// Ids as the recorder stores them (idl EntityId): 1..64 bytes, no control
// characters and no '/', which would make the path ambiguous.
Status check_entity_id(const std::string& id, const std::string& what) {
  if (id.empty() || id.size() > 64)
    return rx::fail(Errc::kInvalid, what + " must have 1..64 characters, got " + std::to_string(id.size()));
  for (char ch : id)
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f || ch == '/')
      return rx::fail(Errc::kInvalid, what + " must not contain control characters or '/'");
  return {};
}

// Beside every UTC instant the review JSON gives (`started_utc_ns`, or a
// "YYYY-MM-DDTHH:MM:SSZ" string under `*_utc` / `utc`), the local time with
// its offset (`started_local`, `after_local`, `local`) and, for a start,
// its local `date`; the UTC fields stay as they are. Walked iteratively.
// A plain date (00:00 UTC of it) as the first instant of that local day.
void localise(std::optional<std::int64_t>& t, bool is_date, const TimeZone& zone) {
  if (t && is_date) t = zone.day_start_utc_ns(utc_day_of(*t));
}

void add_local_times(json& root, const TimeZone& zone) {
  namespace ch = std::chrono;
  std::vector<json*> todo{&root};
  while (!todo.empty()) {
    json* j = todo.back();
    todo.pop_back();
    if (j->is_object()) {
      std::vector<std::pair<std::string, std::string>> add;
      for (auto it = j->begin(); it != j->end(); ++it) {
        const std::string& k = it.key();
        std::optional<std::int64_t> t;
        std::string prefix;
        if (k.size() > 7 && k.compare(k.size() - 7, 7, "_utc_ns") == 0 && it->is_number_integer()) {
          prefix = k.substr(0, k.size() - 7);
          t = it->get<std::int64_t>();
        } else if ((k == "utc" || (k.size() > 4 && k.compare(k.size() - 4, 4, "_utc") == 0)) && it->is_string() &&
                   j->find(k + "_ns") == j->end()) {
          prefix = k == "utc" ? "" : k.substr(0, k.size() - 4);
          if (const auto s = parse_utc_seconds(it->get<std::string>()))
            t = ch::duration_cast<ch::nanoseconds>(s->time_since_epoch()).count();
        }
        if (!t || *t == 0) continue;
        add.emplace_back(prefix.empty() ? "local" : prefix + "_local", zone.format_local(*t, k.find("_ns") != k.npos));
        if (prefix == "started") add.emplace_back("date", zone.format_local_date(*t));
      }
      for (auto& [k, v] : add) (*j)[k] = std::move(v);
    }
    if (j->is_structured())
      for (auto& v : *j)
        if (v.is_structured()) todo.push_back(&v);
  }
}

}  // namespace

void Sessions::attach(SiteStoreOpener open) {
  std::lock_guard<std::mutex> lock(m_);
  open_ = std::move(open);
}

bool Sessions::attached() const {
  std::lock_guard<std::mutex> lock(m_);
  return static_cast<bool>(open_);
}

Result<std::unique_ptr<recording::SessionStore>> Sessions::open() const {
  SiteStoreOpener open;
  {
    std::lock_guard<std::mutex> lock(m_);
    open = open_;
  }
  if (!open)
    return rx::fail(Errc::kUnavailable,
                    "no site database is configured (rehab-clinic --site-db: the database the recorder writes)");
  auto s = open();
  if (!s) return rx::fail(Errc::kUnavailable, "the site database cannot be read: " + s.error().message);
  return s;
}

Result<TimeZone> Sessions::patient(const Principal& p, const std::string& patient_id, const std::string& action) {
  auto lock = c_.lock();
  auto pt = access::patient(c_, p, patient_id, action);
  if (!pt) return tl::unexpected(pt.error());
  return c_.zone_of(*pt);
}

TimeZone Sessions::zone_of(const std::string& patient_id) {
  auto lock = c_.lock();
  auto pt = c_.store().patient(patient_id);
  return pt ? c_.zone_of(*pt) : c_.options().time_zone;
}

void Sessions::audit_read(const Principal& p, const std::string& type, const std::string& id,
                          const std::string& action) {
  const std::int64_t now = c_.now();
  {
    std::lock_guard<std::mutex> g(m_);
    if (read_audited_.size() > 4096) std::erase_if(read_audited_, [&](const auto& e) { return now - e.second >= kReadAuditWindowNs; });
    auto [it, fresh] = read_audited_.try_emplace(p.actor() + "|" + action + "|" + id, now);
    if (!fresh && now - it->second < kReadAuditWindowNs) return;
    it->second = now;
  }
  auto lock = c_.lock();
  // An audit entry that cannot be written does not fail the read (as for denials).
  (void)c_.store().append_audit({0, now, p.actor(), "record.read", type, id, json({{"action", action}}).dump()});
}

Result<Sessions::ReportSlot> Sessions::report_slot() {
  if (reports_.fetch_add(1) >= kMaxConcurrentReports) {
    reports_.fetch_sub(1);
    return rx::fail(Errc::kUnavailable, std::to_string(kMaxConcurrentReports) +
                                            " reports are being made: try again in a few seconds");
  }
  return ReportSlot(reports_);
}

Result<recording::SessionInfo> Sessions::session(const Principal& p, recording::SessionStore& store,
                                                 const std::string& device_id, const std::string& session_id,
                                                 const std::string& action) {
  if (auto ok = check_entity_id(device_id, "device id"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_entity_id(session_id, "session id"); !ok) return tl::unexpected(ok.error());
  const std::string message =
      "session " + device_id + "/" + session_id + " does not exist or is not of a patient in your care";
  auto s = store.session({device_id, session_id});
  if (!s) return rx::fail(Errc::kStorage, "cannot read the site database: " + s.error().message);
  if (p.is_admin()) {
    if (!*s) return rx::fail(Errc::kNotFound, message);
    return **s;
  }
  auto lock = c_.lock();
  if (*s && !(*s)->record.patient_id.empty()) {
    auto pt = c_.store().patient((*s)->record.patient_id);
    if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return tl::unexpected(pt.error());
    if (pt && access::treats(p, *pt)) return **s;
  }
  // Missing, of no patient, or of another's: one answer, audited alike.
  return tl::unexpected(
      access::deny(c_, p, "session", device_id + "/" + session_id, action, Errc::kNotFound, message));
}

Result<json> Sessions::list(const Principal& p, const SessionQuery& q) {
  if (q.limit < 1 || q.limit > kMaxSessionPage)
    return rx::fail(Errc::kInvalid, "limit must lie in 1.." + std::to_string(kMaxSessionPage));
  if (q.device_id)
    if (auto ok = check_entity_id(*q.device_id, "device id"); !ok) return tl::unexpected(ok.error());
  auto zone = patient(p, q.patient_id, "sessions.list");
  if (!zone) return tl::unexpected(zone.error());
  auto store = open();
  if (!store) return tl::unexpected(store.error());
  recording::SessionFilter f;
  f.patient_id = q.patient_id;
  f.device_id = q.device_id;
  f.from_utc_ns = q.from_utc_ns;
  f.to_utc_ns = q.to_utc_ns;
  localise(f.from_utc_ns, q.from_is_date, *zone);
  localise(f.to_utc_ns, q.to_is_date, *zone);
  auto j = review::session_page(**store, f, {q.offset, q.limit});
  if (!j) return tl::unexpected(from_review(j.error()));
  (*j)["patient_id"] = q.patient_id;
  (*j)["time_zone"] = zone->name();
  add_local_times(*j, *zone);
  audit_read(p, "patient", q.patient_id, "sessions.list");
  return std::move(*j);
}

Result<json> Sessions::show(const Principal& p, const std::string& device_id, const std::string& session_id) {
  auto store = open();
  if (!store) return tl::unexpected(store.error());
  auto s = session(p, **store, device_id, session_id, "session.read");
  if (!s) return tl::unexpected(s.error());
  auto j = review::show_session(**store, *s);
  if (!j) return tl::unexpected(from_review(j.error()));
  const TimeZone zone = zone_of(s->record.patient_id);
  (*j)["time_zone"] = zone.name();
  add_local_times(*j, zone);
  audit_read(p, "session", device_id + "/" + session_id, "session.read");
  return std::move(*j);
}

Result<std::string> Sessions::report(const Principal& p, const std::string& device_id, const std::string& session_id) {
  auto slot = report_slot();
  if (!slot) return tl::unexpected(slot.error());
  auto store = open();
  if (!store) return tl::unexpected(store.error());
  auto s = session(p, **store, device_id, session_id, "session.report");
  if (!s) return tl::unexpected(s.error());
  auto html = review::session_report_html(**store, *s, zone_of(s->record.patient_id));
  if (!html) return tl::unexpected(from_review(html.error()));
  audit_read(p, "session", device_id + "/" + session_id, "session.report");
  return std::move(*html);
}

namespace {
review::TrendOptions trend_options(const TrendQuery& q, const TimeZone& zone) {
  review::TrendOptions o;
  o.from_utc_ns = q.from_utc_ns;
  o.to_utc_ns = q.to_utc_ns;
  localise(o.from_utc_ns, q.from_is_date, zone);
  localise(o.to_utc_ns, q.to_is_date, zone);
  o.max_sessions = q.limit;
  return o;
}
Status check_trend(const TrendQuery& q) {
  if (q.limit < 1 || q.limit > kMaxTrendSessions)
    return rx::fail(Errc::kInvalid, "limit must lie in 1.." + std::to_string(kMaxTrendSessions));
  return {};
}
}  // namespace

Result<json> Sessions::trend(const Principal& p, const std::string& patient_id, const TrendQuery& q) {
  if (auto ok = check_trend(q); !ok) return tl::unexpected(ok.error());
  auto zone = patient(p, patient_id, "patient.trend");
  if (!zone) return tl::unexpected(zone.error());
  auto store = open();
  if (!store) return tl::unexpected(store.error());
  auto j = review::patient_trend(**store, patient_id, trend_options(q, *zone));
  if (!j && j.error().kind == review::ErrorKind::kNotFound)
    return json{{"patient_id", patient_id}, {"total", 0}, {"time_zone", zone->name()}, {"sessions", json::array()}};
  if (!j) return tl::unexpected(from_review(j.error()));
  (*j)["time_zone"] = zone->name();
  add_local_times(*j, *zone);
  audit_read(p, "patient", patient_id, "patient.trend");
  return std::move(*j);
}

Result<std::string> Sessions::trend_report(const Principal& p, const std::string& patient_id, const TrendQuery& q) {
  if (auto ok = check_trend(q); !ok) return tl::unexpected(ok.error());
  auto slot = report_slot();
  if (!slot) return tl::unexpected(slot.error());
  auto zone = patient(p, patient_id, "patient.trend");
  if (!zone) return tl::unexpected(zone.error());
  auto store = open();
  if (!store) return tl::unexpected(store.error());
  auto html = review::patient_report_html(**store, patient_id, trend_options(q, *zone), *zone);
  if (!html) return tl::unexpected(from_review(html.error()));
  audit_read(p, "patient", patient_id, "patient.trend_report");
  return std::move(*html);
}

}  // namespace rehab::clinic
