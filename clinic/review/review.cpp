#include "clinic/review/review.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "clinic/recording/summaries.hpp"
#include "clinic/review/units.hpp"
#include "device/core/civil_time.hpp"
#include "device/core/version.hpp"
#include "idl/names.hpp"

namespace rehab::review {

using nlohmann::json;
using recording::DeviceModel;
using recording::SessionInfo;
using recording::SessionStore;

namespace {

tl::unexpected<ReviewError> fail(ErrorKind k, std::string m) { return tl::unexpected<ReviewError>({k, std::move(m)}); }

json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json arr(const metrics::Axes& a) { return json::array({num(a[0]), num(a[1]), num(a[2])}); }

std::string mode_name(std::int32_t m) { return std::string(msg::name(static_cast<msg::ExerciseMode>(m))); }

std::string fmt(double v, int prec = 3) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

std::string pad(std::string s, std::size_t w) {
  if (s.size() < w) s.append(w - s.size(), ' ');
  return s;
}

double jnum(const json& j) { return j.is_number() ? j.get<double>() : std::nan(""); }

}  // namespace

ReviewResult<SessionInfo> resolve_session(SessionStore& store, const std::string& spec,
                                          const std::optional<std::string>& device) {
  std::string id = spec;
  std::optional<std::string> dev = device;
  if (const auto slash = spec.find('/'); slash != std::string::npos && !device) {
    dev = spec.substr(0, slash);
    id = spec.substr(slash + 1);
  }
  if (id.empty()) return fail(ErrorKind::kUsage, "empty session id");
  if (dev) {
    auto s = store.session({*dev, id});
    if (!s) return fail(ErrorKind::kDatabase, s.error().message);
    if (!*s) return fail(ErrorKind::kNotFound, "unknown session: " + *dev + "/" + id);
    return **s;
  }
  auto all = store.sessions_with_id(id);
  if (!all) return fail(ErrorKind::kDatabase, all.error().message);
  if (all->empty()) return fail(ErrorKind::kNotFound, "unknown session: " + id);
  if (all->size() > 1) {
    std::string devices;
    for (const auto& s : *all) devices += (devices.empty() ? "" : ", ") + s.record.key.device_id;
    return fail(ErrorKind::kUsage, "session id " + id + " exists on several devices (" + devices +
                                       "); name one as DEVICE/" + id);
  }
  return all->front();
}

ReviewResult<std::int64_t> parse_date(const std::string& text, bool end_of_day) {
  std::optional<std::int64_t> ns;
  if (const auto day = parse_civil_date(text)) {
    ns = utc_ns_of(*day);
    if (ns && end_of_day) ns = utc_ns_of(std::chrono::year_month_day{std::chrono::sys_days{*day} + std::chrono::days{1}});
  } else if (const auto t = parse_utc_seconds(text)) {
    ns = utc_ns_of(*t);
  } else {
    return fail(ErrorKind::kUsage, "bad date '" + text +
                                       "': use YYYY-MM-DD or YYYY-MM-DDTHH:MM:SSZ (UTC), a day that exists, "
                                       "hours 00-23, minutes and seconds 00-59");
  }
  if (!ns) return fail(ErrorKind::kUsage, "bad date '" + text + "': out of range (years 1678 to 2261)");
  return *ns;
}

std::string format_utc(std::int64_t utc_ns) {
  if (utc_ns == 0) return "";
  namespace ch = std::chrono;
  const auto day = utc_day_of(utc_ns);
  const ch::year_month_day ymd{day};
  const ch::hh_mm_ss<ch::seconds> tod{
      ch::floor<ch::seconds>(ch::sys_time<ch::nanoseconds>{ch::nanoseconds{utc_ns}} - day)};
  char b[32];
  std::snprintf(b, sizeof b, "%04d-%02u-%02uT%02d:%02d:%02dZ", static_cast<int>(ymd.year()),
                static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day()),
                static_cast<int>(tod.hours().count()), static_cast<int>(tod.minutes().count()),
                static_cast<int>(tod.seconds().count()));
  return b;
}

std::string format_day(std::int64_t utc_ns, const TimeZone& zone) { return zone.format_local_date(utc_ns); }

std::string format_shown(std::int64_t utc_ns, const TimeZone& zone) {
  return zone == TimeZone{} ? format_utc(utc_ns) : zone.format_local(utc_ns);
}

const char* software_version() noexcept { return rehab::version::project(); }

json metrics_json(const metrics::MovementMetrics& m, DeviceModel model) {
  const auto u = units_for(model);
  json j;
  j["block_index"] = m.block_index == metrics::kWholeSession ? json("session") : json(m.block_index);
  j["mode"] = mode_name(m.mode);
  j["samples"] = m.samples;
  j["axes"] = {u.axis[0], u.axis[1], u.axis[2]};
  j["unit"] = u.si;
  j["tracking_md"] = arr(m.tracking_md_si);
  j["tracking_rmsd"] = arr(m.tracking_rmsd_si);
  j["min"] = arr(m.min_si);
  j["max"] = arr(m.max_si);
  j["rom"] = arr(m.rom_si);
  j["movement_time_s"] = num(m.movement_time_s);
  j["path_length"] = num(m.path_length_si);
  j["mean_speed"] = num(m.mean_speed_si);
  j["peak_speed"] = num(m.peak_speed_si);
  j["sparc"] = num(m.sparc);
  j["ldlj"] = num(m.log_dimensionless_jerk);
  j["velocity_peaks"] = m.velocity_peaks;
  j["force_mean_N"] = num(m.force_mean_N);
  j["force_peak_N"] = num(m.force_peak_N);
  j["force_rms_N"] = num(m.force_rms_N);
  j["torque_mean_Nm"] = num(m.torque_mean_Nm);
  j["torque_peak_Nm"] = num(m.torque_peak_Nm);
  j["repetitions"] = m.repetitions_completed;
  return j;
}

json session_json(const SessionInfo& s) {
  const auto& r = s.record;
  json j;
  j["device_id"] = r.key.device_id;
  j["session_id"] = r.key.session_id;
  j["model"] = units_for(s.model).model;
  j["patient_id"] = r.patient_id;
  j["prescription_id"] = r.prescription_id;
  j["prescription_version"] = r.prescription_version;
  j["started_utc"] = format_utc(r.started_utc_ns);
  j["started_utc_ns"] = r.started_utc_ns;
  j["ended_utc"] = r.ended_utc_ns ? json(format_utc(r.ended_utc_ns)) : json(nullptr);
  j["ended_utc_ns"] = r.ended_utc_ns ? json(r.ended_utc_ns) : json(nullptr);
  j["duration_s"] = r.ended_utc_ns ? json(static_cast<double>(r.ended_utc_ns - r.started_utc_ns) * 1e-9) : json(nullptr);
  j["status"] = recording::to_string(r.end_reason);
  j["blocks_completed"] = r.blocks_completed;
  j["samples_recorded"] = r.samples_recorded;
  j["samples_lost"] = r.samples_lost;
  j["gaps"] = r.gaps;
  return j;
}

ReviewResult<json> list_sessions(SessionStore& store, const recording::SessionFilter& filter) {
  auto all = store.sessions(filter);
  if (!all) return fail(ErrorKind::kDatabase, all.error().message);
  json j = json::array();
  for (const auto& s : *all) j.push_back(session_json(s));
  return json{{"sessions", j}};
}

ReviewResult<json> show_session(SessionStore& store, const SessionInfo& s) {
  const auto& key = s.record.key;
  auto m = recording::session_metrics(store, s);
  if (!m) return fail(ErrorKind::kDatabase, m.error().message);
  auto blocks = store.blocks(key);
  auto faults = store.faults(key);
  auto gaps = store.gaps(key);
  auto events = store.events(key);
  if (!blocks || !faults || !gaps || !events) return fail(ErrorKind::kDatabase, "cannot read session " + key.session_id);
  json j;
  j["session"] = session_json(s);
  json jb = json::array();
  for (const auto& b : *blocks) {
    jb.push_back({{"block_index", b.block_index},
                  {"mode", mode_name(b.mode)},
                  {"started_utc", format_utc(b.started_utc_ns)},
                  {"ended_utc", b.ended_utc_ns ? json(format_utc(b.ended_utc_ns)) : json(nullptr)},
                  {"repetitions", b.repetitions}});
  }
  j["blocks"] = jb;
  j["metrics_source"] = m->computed_now ? "computed" : "stored";
  j["metrics"]["session"] = metrics_json(m->session, s.model);
  j["metrics"]["blocks"] = json::array();
  for (const auto& bm : m->blocks) j["metrics"]["blocks"].push_back(metrics_json(bm, s.model));
  j["faults"] = json::array();
  for (const auto& f : *faults) {
    j["faults"].push_back({{"utc", format_utc(f.t_utc_ns)},
                           {"code", f.code},
                           {"severity", f.severity},
                           {"active", f.active},
                           {"message", f.message}});
  }
  j["gaps"] = json::array();
  for (const auto& g : *gaps) {
    j["gaps"].push_back({{"first_missing", g.first_missing}, {"count", g.count}, {"after_utc", format_utc(g.after_utc_ns)}});
  }
  j["events"] = events->size();
  return j;
}

namespace {
// Session-level scalar metrics to compare and trend: name, json path, axis, unit kind.
struct Row {
  std::string name;
  std::string key;
  int axis;  // -1: scalar
};
const std::vector<Row>& compare_rows() {
  static const std::vector<Row> rows = {
      {"MD", "tracking_md", 0},      {"MD", "tracking_md", 1},      {"MD", "tracking_md", 2},
      {"RMSD", "tracking_rmsd", 0},  {"RMSD", "tracking_rmsd", 1},  {"RMSD", "tracking_rmsd", 2},
      {"ROM", "rom", 0},             {"ROM", "rom", 1},             {"ROM", "rom", 2},
      {"path length", "path_length", -1}, {"mean speed", "mean_speed", -1}, {"peak speed", "peak_speed", -1},
      {"movement time s", "movement_time_s", -1}, {"SPARC", "sparc", -1}, {"LDLJ", "ldlj", -1},
      {"velocity peaks", "velocity_peaks", -1}, {"force mean N", "force_mean_N", -1},
      {"force peak N", "force_peak_N", -1}, {"force RMS N", "force_rms_N", -1}, {"repetitions", "repetitions", -1}};
  return rows;
}
double pick(const json& m, const Row& r) { return r.axis < 0 ? jnum(m[r.key]) : jnum(m[r.key][static_cast<std::size_t>(r.axis)]); }
}  // namespace

ReviewResult<json> compare_sessions(SessionStore& store, const SessionInfo& a, const SessionInfo& b) {
  auto ma = recording::session_metrics(store, a);
  auto mb = recording::session_metrics(store, b);
  if (!ma || !mb) return fail(ErrorKind::kDatabase, (!ma ? ma.error() : mb.error()).message);
  json j;
  j["a"] = session_json(a);
  j["b"] = session_json(b);
  const json ja = metrics_json(ma->session, a.model), jb = metrics_json(mb->session, b.model);
  j["metrics_a"] = ja;
  j["metrics_b"] = jb;
  if (a.model != b.model) j["warning"] = "sessions are from different device models; per-axis values differ in meaning";
  json rows = json::array();
  for (const auto& r : compare_rows()) {
    const double va = pick(ja, r), vb = pick(jb, r);
    std::string name = r.name + (r.axis >= 0 ? " " + ja["axes"][static_cast<std::size_t>(r.axis)].get<std::string>() : "");
    rows.push_back({{"metric", name}, {"a", num(va)}, {"b", num(vb)}, {"delta", num(vb - va)}});
  }
  j["rows"] = rows;
  return j;
}

ReviewResult<json> session_page(SessionStore& store, const recording::SessionFilter& filter, const Page& page) {
  if (page.limit < 1 || page.limit > kMaxPageLimit)
    return fail(ErrorKind::kUsage, "limit must lie in 1.." + std::to_string(kMaxPageLimit));
  auto all = store.sessions(filter);
  if (!all) return fail(ErrorKind::kDatabase, all.error().message);
  json j = json::array();
  // The store lists oldest first; a page is counted from the newest.
  const std::size_t n = all->size();
  for (std::size_t i = page.offset; i < n && i < page.offset + page.limit; ++i) {
    const SessionInfo& s = (*all)[n - 1 - i];
    auto m = recording::session_metrics(store, s);
    if (!m) return fail(ErrorKind::kDatabase, m.error().message);
    json e = session_json(s);
    e["metrics_source"] = m->computed_now ? "computed" : "stored";
    e["metrics"] = metrics_json(m->session, s.model);
    j.push_back(std::move(e));
  }
  return json{{"sessions", j}, {"total", n}, {"offset", page.offset}, {"limit", page.limit}};
}

ReviewResult<TrendSelection> select_trend(SessionStore& store, const std::string& patient_id,
                                          const TrendOptions& options) {
  recording::SessionFilter f;
  f.patient_id = patient_id;
  f.from_utc_ns = options.from_utc_ns;
  f.to_utc_ns = options.to_utc_ns;
  auto all = store.sessions(f);
  if (!all) return fail(ErrorKind::kDatabase, all.error().message);
  if (all->empty()) return fail(ErrorKind::kNotFound, "no sessions for patient " + patient_id);
  TrendSelection out;
  out.total = all->size();
  const std::size_t skip =
      options.max_sessions > 0 && all->size() > options.max_sessions ? all->size() - options.max_sessions : 0;
  out.sessions.assign(all->begin() + static_cast<std::ptrdiff_t>(skip), all->end());
  return out;
}

ReviewResult<json> patient_trend(SessionStore& store, const std::string& patient_id, const TrendOptions& options) {
  auto sel = select_trend(store, patient_id, options);
  if (!sel) return tl::unexpected(sel.error());
  json j;
  j["patient_id"] = patient_id;
  j["total"] = sel->total;
  j["sessions"] = json::array();
  for (const auto& s : sel->sessions) {
    auto m = recording::session_metrics(store, s);
    if (!m) return fail(ErrorKind::kDatabase, m.error().message);
    json e = session_json(s);
    e["metrics"] = metrics_json(m->session, s.model);
    j["sessions"].push_back(e);
  }
  return j;
}

// ---- text ----

std::string sessions_text(const json& j) {
  std::ostringstream o;
  o << pad("SESSION", 20) << pad("DEVICE", 14) << pad("PATIENT", 12) << pad("STARTED (UTC)", 22) << pad("STATUS", 9)
    << pad("SAMPLES", 10) << "LOST\n";
  for (const auto& s : j["sessions"]) {
    o << pad(s["session_id"].get<std::string>(), 20) << pad(s["device_id"].get<std::string>(), 14)
      << pad(s["patient_id"].get<std::string>(), 12) << pad(s["started_utc"].get<std::string>(), 22)
      << pad(s["status"].get<std::string>(), 9) << pad(std::to_string(s["samples_recorded"].get<std::uint64_t>()), 10)
      << s["samples_lost"].get<std::uint64_t>() << "\n";
  }
  o << j["sessions"].size() << " session(s)\n";
  return o.str();
}

namespace {
void metrics_lines(std::ostringstream& o, const json& m) {
  const auto u = units_for_name(m["unit"].get<std::string>());
  auto axes3 = [&](const char* label, const char* key) {
    o << "  " << pad(std::string(label) + " (" + u.display + ")", 22);
    for (std::size_t i = 0; i < 3; ++i) {
      o << pad(m["axes"][i].get<std::string>() + " " + fmt(jnum(m[key][i]) * u.scale, u.precision), 18);
    }
    o << "\n";
  };
  o << "  samples " << m["samples"] << ", mode " << m["mode"].get<std::string>() << ", repetitions "
    << m["repetitions"] << ", movement time " << fmt(jnum(m["movement_time_s"]), 1) << " s\n";
  axes3("MD", "tracking_md");
  axes3("RMSD", "tracking_rmsd");
  axes3("min", "min");
  axes3("max", "max");
  axes3("ROM", "rom");
  o << "  path length " << fmt(jnum(m["path_length"]) * u.scale, 1) << " " << u.display << ", mean speed "
    << fmt(jnum(m["mean_speed"]) * u.scale, 1) << " " << u.display << "/s, peak speed "
    << fmt(jnum(m["peak_speed"]) * u.scale, 1) << " " << u.display << "/s\n";
  o << "  SPARC " << fmt(jnum(m["sparc"]), 3) << ", LDLJ " << fmt(jnum(m["ldlj"]), 3) << ", velocity peaks "
    << m["velocity_peaks"] << "\n";
  o << "  force |F| mean " << fmt(jnum(m["force_mean_N"]), 2) << " N, RMS " << fmt(jnum(m["force_rms_N"]), 2)
    << " N, peak " << fmt(jnum(m["force_peak_N"]), 2) << " N; torque peak " << fmt(jnum(m["torque_peak_Nm"]), 3)
    << " Nm\n";
}
}  // namespace

std::string show_text(const json& j) {
  std::ostringstream o;
  const auto& s = j["session"];
  o << "session " << s["device_id"].get<std::string>() << "/" << s["session_id"].get<std::string>() << " ("
    << s["model"].get<std::string>() << "), patient " << s["patient_id"].get<std::string>() << ", prescription "
    << s["prescription_id"].get<std::string>() << " v" << s["prescription_version"] << "\n";
  o << "started " << s["started_utc"].get<std::string>() << ", "
    << (s["ended_utc"].is_null() ? std::string("not ended") : "ended " + s["ended_utc"].get<std::string>()) << " ("
    << s["status"].get<std::string>() << ")\n";
  o << "samples recorded " << s["samples_recorded"] << ", lost " << s["samples_lost"] << " in " << s["gaps"]
    << " gap(s); " << j["events"] << " events, " << j["faults"].size() << " fault record(s)\n";
  o << "session metrics (" << j["metrics_source"].get<std::string>() << "):\n";
  metrics_lines(o, j["metrics"]["session"]);
  for (const auto& b : j["metrics"]["blocks"]) {
    o << "block " << b["block_index"] << ":\n";
    metrics_lines(o, b);
  }
  for (const auto& f : j["faults"]) {
    o << "fault " << f["utc"].get<std::string>() << " code " << f["code"] << (f["active"].get<bool>() ? " raised: " : " cleared: ")
      << f["message"].get<std::string>() << "\n";
  }
  for (const auto& g : j["gaps"]) {
    o << "gap: " << g["count"] << " sample(s) lost from sequence " << g["first_missing"] << " ("
      << g["after_utc"].get<std::string>() << ")\n";
  }
  return o.str();
}

std::string compare_text(const json& j) {
  std::ostringstream o;
  const auto u = units_for_name(j["metrics_a"]["unit"].get<std::string>());
  o << "A: " << j["a"]["device_id"].get<std::string>() << "/" << j["a"]["session_id"].get<std::string>() << " "
    << j["a"]["started_utc"].get<std::string>() << "\n";
  o << "B: " << j["b"]["device_id"].get<std::string>() << "/" << j["b"]["session_id"].get<std::string>() << " "
    << j["b"]["started_utc"].get<std::string>() << "\n";
  if (j.contains("warning")) o << "warning: " << j["warning"].get<std::string>() << "\n";
  o << pad("METRIC", 22) << pad("A", 14) << pad("B", 14) << "B - A\n";
  for (const auto& r : j["rows"]) {
    const std::string name = r["metric"].get<std::string>();
    const bool axis = name.rfind("MD", 0) == 0 || name.rfind("RMSD", 0) == 0 || name.rfind("ROM", 0) == 0 ||
                      name.rfind("path", 0) == 0 || name.find("speed") != std::string::npos;
    const double scale = axis ? u.scale : 1.0;
    const int prec = axis ? u.precision : 3;
    o << pad(name + (axis ? std::string(" (") + u.display + (name.find("speed") != std::string::npos ? "/s" : "") + ")" : ""), 22)
      << pad(fmt(jnum(r["a"]) * scale, prec), 14) << pad(fmt(jnum(r["b"]) * scale, prec), 14)
      << fmt(jnum(r["delta"]) * scale, prec) << "\n";
  }
  return o.str();
}

std::string trend_text(const json& j) {
  std::ostringstream o;
  o << "patient " << j["patient_id"].get<std::string>() << ": " << j["sessions"].size() << " session(s)\n";
  o << pad("STARTED (UTC)", 22) << pad("SESSION", 18) << pad("DEVICE", 12) << pad("MD x", 10) << pad("MD y", 10)
    << pad("RMSD x", 10) << pad("ROM x", 10) << pad("SPARC", 9) << pad("LDLJ", 9) << "REPS\n";
  for (const auto& s : j["sessions"]) {
    const auto& m = s["metrics"];
    const auto u = units_for_name(m["unit"].get<std::string>());
    o << pad(s["started_utc"].get<std::string>(), 22) << pad(s["session_id"].get<std::string>(), 18)
      << pad(s["device_id"].get<std::string>(), 12) << pad(fmt(jnum(m["tracking_md"][0]) * u.scale, 2), 10)
      << pad(fmt(jnum(m["tracking_md"][1]) * u.scale, 2), 10)
      << pad(fmt(jnum(m["tracking_rmsd"][0]) * u.scale, 2), 10) << pad(fmt(jnum(m["rom"][0]) * u.scale, 1), 10)
      << pad(fmt(jnum(m["sparc"]), 2), 9) << pad(fmt(jnum(m["ldlj"]), 2), 9) << m["repetitions"] << "\n";
  }
  o << "(lengths in " << (j["sessions"].empty() ? "mm" : units_for_name(j["sessions"][0]["metrics"]["unit"].get<std::string>()).display)
    << ")\n";
  return o.str();
}

}  // namespace rehab::review
