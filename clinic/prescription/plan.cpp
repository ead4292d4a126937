#include "clinic/prescription/plan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>
#include <utility>

#include <toml++/toml.h>

#include "clinic/prescription/timefmt.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/units.hpp"

namespace rehab::prescription {

using nlohmann::json;

namespace {

constexpr double kDeg = kPi / 180.0;

// A human unit: value_si = value * si_per.
struct Unit {
  std::string_view label;
  double si_per;
};
constexpr Unit kUnitMm{"mm", 1e-3};
constexpr Unit kUnitMmS{"mm/s", 1e-3};
constexpr Unit kUnitDeg{"deg", kDeg};
constexpr Unit kUnitDegS{"deg/s", kDeg};
constexpr Unit kUnitNmm{"N/mm", 1e3};
constexpr Unit kUnitNsmm{"N s/mm", 1e3};
constexpr Unit kUnitNmDeg{"Nm/deg", 1.0 / kDeg};
constexpr Unit kUnitNmsDeg{"Nm s/deg", 1.0 / kDeg};
constexpr Unit kUnitKg{"kg", 1.0};
constexpr Unit kUnitKgm2{"kg m^2", 1.0};
constexpr Unit kUnitN{"N", 1.0};
constexpr Unit kUnitNm{"Nm", 1.0};
constexpr Unit kUnitS{"s", 1.0};
constexpr Unit kUnitOne{"", 1.0};

std::string fmt(double v) {
  if (v == 0.0) v = 0.0;  // no "-0"
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}
std::string with_unit(double human, const Unit& u) {
  return u.label.empty() ? fmt(human) : fmt(human) + " " + std::string(u.label);
}
std::string range_text(double lo_si, double hi_si, const Unit& u) {
  std::string s = "[" + fmt(lo_si / u.si_per) + ", " + fmt(hi_si / u.si_per) + "]";
  if (!u.label.empty()) s += " " + std::string(u.label);
  return s;
}
double round9(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return std::strtod(buf, nullptr);
}
double to_human(double si, const Unit& u) { return round9(si / u.si_per); }

bool le(double a, double b) noexcept { return a <= b + 1e-9 * std::max(1.0, std::fabs(b)); }

std::string join(const std::vector<std::string>& v, std::string_view sep = ", ") {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) s += sep;
    s += v[i];
  }
  return s;
}
template <class E>
std::string names(const std::vector<E>& v) {
  std::vector<std::string> n;
  for (E e : v) n.emplace_back(to_string(e));
  return join(n);
}

// A bound on a value and where it comes from ("the device maximum", ...).
struct Bound {
  double si;
  std::string what;
};

class Checker {
 public:
  explicit Checker(FieldErrors& e) : errors_(e) {}
  void error(std::string path, std::string message, std::string allowed = {}) {
    errors_.push_back({std::move(path), std::move(message), std::move(allowed)});
  }
  std::size_t count() const noexcept { return errors_.size(); }
  // Checks lo <= v <= hi against every bound; names the binding one.
  // subject replaces the value in the message ("the preset 90 deg") when a
  // default was checked rather than a value the document gave.
  bool range(const std::string& path, double v_si, const Unit& u, const std::vector<Bound>& lows,
             const std::vector<Bound>& highs, const std::string& subject = {}) {
    const Bound* lo = nullptr;
    const Bound* hi = nullptr;
    for (const auto& b : lows)
      if (lo == nullptr || b.si > lo->si) lo = &b;
    for (const auto& b : highs)
      if (hi == nullptr || b.si < hi->si) hi = &b;
    const double lo_si = lo ? lo->si : -std::numeric_limits<double>::infinity();
    const double hi_si = hi ? hi->si : std::numeric_limits<double>::infinity();
    std::string allowed;
    if (lo && hi) {
      allowed = lo_si <= hi_si ? range_text(lo_si, hi_si, u) : "none (the bounds contradict each other)";
    } else if (lo) {
      allowed = ">= " + with_unit(lo_si / u.si_per, u);
    } else if (hi) {
      allowed = "<= " + with_unit(hi_si / u.si_per, u);
    }
    const std::string shown = subject.empty() ? with_unit(v_si / u.si_per, u) : subject;
    if (lo && !le(lo_si, v_si)) {
      error(path, shown + " is below " + lo->what + " (" + with_unit(lo_si / u.si_per, u) + ")", allowed);
      return false;
    }
    if (hi && !le(v_si, hi_si)) {
      error(path, shown + " exceeds " + hi->what + " (" + with_unit(hi_si / u.si_per, u) + ")", allowed);
      return false;
    }
    return true;
  }

 private:
  FieldErrors& errors_;
};

const char* type_name(const json& v) {
  switch (v.type()) {
    case json::value_t::null: return "null";
    case json::value_t::object: return "a table";
    case json::value_t::array: return "an array";
    case json::value_t::string: return "a string";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "an integer";
    case json::value_t::number_float: return "a number";
    default: return "an unsupported value";
  }
}

// One JSON object being read: typed getters report type errors; finish()
// reports every key nobody asked for.
class Obj {
 public:
  Obj(const json& j, std::string path, Checker& c) : j_(j), path_(std::move(path)), c_(c) {}

  std::string at(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  bool has(std::string_view key) const { return j_.contains(std::string(key)); }
  const json* raw(std::string_view key) {
    used_.insert(std::string(key));
    auto it = j_.find(std::string(key));
    return it == j_.end() ? nullptr : &*it;
  }
  std::optional<double> number(std::string_view key, const Unit& u, bool required) {
    const json* v = raw(key);
    if (v == nullptr) {
      if (required) c_.error(at(key), "required", unit_hint(u));
      return std::nullopt;
    }
    if (!v->is_number()) {
      c_.error(at(key), "must be a number, got " + std::string(type_name(*v)), unit_hint(u));
      return std::nullopt;
    }
    const double d = v->get<double>();
    if (!std::isfinite(d)) {
      c_.error(at(key), "must be a finite number", unit_hint(u));
      return std::nullopt;
    }
    return d;
  }
  std::optional<std::int64_t> whole(std::string_view key, bool required) {
    const json* v = raw(key);
    if (v == nullptr) {
      if (required) c_.error(at(key), "required", "a whole number");
      return std::nullopt;
    }
    if (v->is_number_integer() || v->is_number_unsigned()) {
      if (v->is_number_unsigned() && v->get<std::uint64_t>() > static_cast<std::uint64_t>(1) << 40) {
        c_.error(at(key), "is too large", "a whole number");
        return std::nullopt;
      }
      return v->get<std::int64_t>();
    }
    if (v->is_number_float()) {
      const double d = v->get<double>();
      if (std::isfinite(d) && std::fabs(d) < 1e12 && std::floor(d) == d) return static_cast<std::int64_t>(d);
      c_.error(at(key), "must be a whole number, got " + fmt(d), "a whole number");
      return std::nullopt;
    }
    c_.error(at(key), "must be a whole number, got " + std::string(type_name(*v)), "a whole number");
    return std::nullopt;
  }
  std::optional<std::string> str(std::string_view key, bool required, const std::string& allowed = {}) {
    const json* v = raw(key);
    if (v == nullptr) {
      if (required) c_.error(at(key), "required", allowed);
      return std::nullopt;
    }
    if (!v->is_string()) {
      c_.error(at(key), "must be a string, got " + std::string(type_name(*v)), allowed);
      return std::nullopt;
    }
    return v->get<std::string>();
  }
  // [lower, upper] of two numbers.
  std::optional<std::array<double, 2>> pair(std::string_view key, const Unit& u, bool required) {
    const json* v = raw(key);
    const std::string hint = "[lower, upper] in " + std::string(u.label);
    if (v == nullptr) {
      if (required) c_.error(at(key), "required", hint);
      return std::nullopt;
    }
    if (!v->is_array() || v->size() != 2) {
      c_.error(at(key), "must be an array of two numbers, got " + std::string(type_name(*v)), hint);
      return std::nullopt;
    }
    std::array<double, 2> out{};
    bool ok = true;
    for (std::size_t i = 0; i < 2; ++i) {
      const json& e = (*v)[i];
      if (!e.is_number() || !std::isfinite(e.get<double>())) {
        c_.error(at(key) + "[" + std::to_string(i) + "]", "must be a number, got " + std::string(type_name(e)), hint);
        ok = false;
      } else {
        out[i] = e.get<double>();
      }
    }
    if (!ok) return std::nullopt;
    return out;
  }
  // Marks key as handled and reports it when present.
  void reject(std::string_view key, const std::string& why, const std::string& allowed = {}) {
    if (raw(key) != nullptr) c_.error(at(key), why, allowed);
  }
  void mark(std::string_view key) { used_.insert(std::string(key)); }
  // Unknown keys. other_fields: key -> explanation for keys that exist elsewhere.
  void finish(const std::vector<std::string>& known, const std::vector<std::pair<std::string, std::string>>& other = {}) {
    for (auto it = j_.begin(); it != j_.end(); ++it) {
      if (used_.count(it.key()) != 0u) continue;
      std::string why = "unknown field";
      for (const auto& [k, explanation] : other)
        if (k == it.key()) why = explanation;
      c_.error(at(it.key()), why, known.empty() ? "" : "fields here: " + join(known));
    }
  }

 private:
  static std::string unit_hint(const Unit& u) {
    return u.label.empty() ? "a number" : "a number in " + std::string(u.label);
  }
  const json& j_;
  std::string path_;
  Checker& c_;
  std::set<std::string> used_;
};

// The patient limits, as far as they are valid (block checks use them).
struct LimitsView {
  std::array<std::optional<AxisRange>, 3> rom;
  std::optional<double> max_speed_si;
  std::optional<double> max_force_N;
  std::optional<double> max_torque_Nm;
};

// ------------------------------------------------------------ field names

struct ModelNames {
  Unit len, speed, stiffness, damping, mass, deadband;
  std::array<const char*, 3> rom_keys;
  const char* max_speed_key;
  const char* size_key;       // ULRR size_mm / SPINDLE amplitude_deg
  const char* speed_key;      // speed_mm_s / speed_deg_s
  const char* k_key;          // k_n_mm / k_nm_deg
  const char* mass_key;       // mass_kg / inertia_kg_m2
  const char* damping_key;    // damping_n_s_mm / damping_nm_s_deg
  const char* deadband_key;   // deadband_mm / deadband_deg
};
const ModelNames kUlrrNames{kUnitMm,  kUnitMmS, kUnitNmm, kUnitNsmm, kUnitKg, kUnitMm,
                            {"rom_x_mm", "rom_y_mm", "rom_z_mm"}, "max_speed_mm_s", "size_mm", "speed_mm_s",
                            "k_n_mm", "mass_kg", "damping_n_s_mm", "deadband_mm"};
const ModelNames kSpindleNames{kUnitDeg, kUnitDegS, kUnitNmDeg, kUnitNmsDeg, kUnitKgm2, kUnitDeg,
                               {"rom_x_deg", "rom_y_deg", "rom_z_deg"}, "max_speed_deg_s", "amplitude_deg",
                               "speed_deg_s", "k_nm_deg", "inertia_kg_m2", "damping_nm_s_deg", "deadband_deg"};
const ModelNames& names_of(DeviceModel m) { return m == DeviceModel::kSpindle ? kSpindleNames : kUlrrNames; }

const std::vector<std::string> kUlrrBlockKeys = {"mode", "trajectory", "size_mm", "speed_mm_s", "k_n_mm",
                                                 "mass_kg", "damping_n_s_mm", "gain", "deadband_mm",
                                                 "repetitions", "duration_s", "rest_s"};
const std::vector<std::string> kSpindleBlockKeys = {"mode", "trajectory", "adl_task", "amplitude_deg",
                                                    "speed_deg_s", "k_nm_deg", "inertia_kg_m2",
                                                    "damping_nm_s_deg", "gain", "deadband_deg",
                                                    "repetitions", "duration_s", "rest_s"};

// Fields of one mode of one model (in document order).
std::vector<std::string> mode_keys(DeviceModel model, Mode mode) {
  const bool ulrr = model == DeviceModel::kUlrr;
  std::vector<std::string> k = {"mode"};
  switch (mode) {
    case Mode::kPassiveTrajectory:
    case Mode::kAssistAsNeeded:
      if (ulrr) {
        k.insert(k.end(), {"trajectory", "size_mm", "speed_mm_s"});
      } else {
        k.insert(k.end(), {"trajectory", "adl_task", "amplitude_deg", "speed_deg_s"});
      }
      if (mode == Mode::kAssistAsNeeded) k.insert(k.end(), {"gain", ulrr ? "deadband_mm" : "deadband_deg"});
      break;
    case Mode::kCooperativeSpring:
      if (ulrr) {
        k.insert(k.end(), {"trajectory", "size_mm", "k_n_mm"});
      } else {
        k.insert(k.end(), {"trajectory", "k_nm_deg"});
      }
      break;
    case Mode::kAdmittance:
      if (ulrr) {
        k.insert(k.end(), {"mass_kg", "damping_n_s_mm", "k_n_mm"});
      } else {
        k.insert(k.end(), {"adl_task", "inertia_kg_m2", "damping_nm_s_deg", "k_nm_deg"});
      }
      break;
    default: break;
  }
  k.insert(k.end(), {"repetitions", "duration_s", "rest_s"});
  return k;
}

// ------------------------------------------------------------ ULRR fit

// The largest path size (m) within [0, upper] whose box fits the predicate.
template <class Fits>
double largest_fitting_size(Trajectory t, double upper, Fits fits) {
  if (!fits(*ulrr_path_box(t, 0.0))) return 0.0;
  if (fits(*ulrr_path_box(t, upper))) return upper;
  double lo = 0.0, hi = upper;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (fits(*ulrr_path_box(t, mid)) ? lo : hi) = mid;
  }
  return lo;
}

bool box_in(const PathBox& b, const std::optional<AxisRange>& x, const std::optional<AxisRange>& y) {
  if (x && (!le(x->lower_si, b.x_min) || !le(b.x_max, x->upper_si))) return false;
  if (y && (!le(y->lower_si, b.y_min) || !le(b.y_max, y->upper_si))) return false;
  return true;
}
bool box_reachable(const PathBox& b, const Range& reach) {
  double far = 0.0;
  for (double x : {b.x_min, b.x_max})
    for (double y : {b.y_min, b.y_max}) far = std::max(far, std::hypot(x, y));
  const double cx = std::clamp(0.0, b.x_min, b.x_max), cy = std::clamp(0.0, b.y_min, b.y_max);
  const double near = std::hypot(cx, cy);
  return le(far, reach.max) && le(reach.min, near);
}

// ------------------------------------------------------------ the checker

class PlanChecker {
 public:
  PlanChecker(const DeviceCaps& caps, Checker& c) : caps_(caps), c_(c), n_(names_of(caps.model)) {}

  LimitsView limits(Obj& o, SafetyLimits& out) {
    LimitsView v;
    const bool ulrr = caps_.model == DeviceModel::kUlrr;
    const Unit& len = n_.len;
    static const char* kAxis[3] = {"x", "y", "z"};
    for (std::size_t a = 0; a < 3; ++a) {
      const std::string key = n_.rom_keys[a];
      auto p = o.pair(key, len, true);
      if (!p) continue;
      const double lo = (*p)[0] * len.si_per, hi = (*p)[1] * len.si_per;
      const AxisRange& dev = caps_.rom_si[a];
      bool ok = true;
      if (!(lo < hi)) {
        c_.error(o.at(key), "lower bound " + with_unit((*p)[0], len) + " must be below upper bound " +
                                with_unit((*p)[1], len),
                 range_text(dev.lower_si, dev.upper_si, len));
        ok = false;
      }
      const std::string what = std::string("the device's range about/along ") + kAxis[a];
      ok &= c_.range(o.at(key) + "[0]", lo, len, {{dev.lower_si, what}}, {{dev.upper_si, what}});
      ok &= c_.range(o.at(key) + "[1]", hi, len, {{dev.lower_si, what}}, {{dev.upper_si, what}});
      if (!ulrr && ok && !(lo <= 0.0 && hi >= 0.0)) {
        c_.error(o.at(key), "must include the home posture (0 deg)", "lower <= 0 <= upper");
        ok = false;
      }
      out.rom_si[a] = {lo, hi};
      if (ok) v.rom[a] = AxisRange{lo, hi};
    }
    const Range speed_range = ulrr ? caps_.path_speed_m_s : caps_.rotation_speed_rad_s;
    if (auto s = o.number(n_.max_speed_key, n_.speed, true)) {
      const double si = *s * n_.speed.si_per;
      if (c_.range(o.at(n_.max_speed_key), si, n_.speed, {{speed_range.min, "the device minimum"}},
                   {{caps_.max_speed_si, "the device maximum"}}))
        v.max_speed_si = si;
      (ulrr ? out.max_linear_speed_m_s : out.max_angular_speed_rad_s) = si;
    }
    if (auto f = o.number("max_force_n", kUnitN, true)) {
      if (c_.range(o.at("max_force_n"), *f, kUnitN, {{1.0, "the minimum force limit"}},
                   {{caps_.max_force_N, "the device maximum"}}))
        v.max_force_N = *f;
      out.max_force_N = *f;
    }
    std::vector<std::string> known(n_.rom_keys.begin(), n_.rom_keys.end());
    known.insert(known.end(), {n_.max_speed_key, "max_force_n"});
    if (!ulrr) {
      known.push_back("max_torque_nm");
      if (auto t = o.number("max_torque_nm", kUnitNm, true)) {
        if (c_.range(o.at("max_torque_nm"), *t, kUnitNm, {{0.1, "the minimum torque limit"}},
                     {{caps_.max_torque_Nm, "the device maximum"}}))
          v.max_torque_Nm = *t;
        out.max_torque_Nm = *t;
      }
      o.finish(known, {{"rom_x_mm", "is a ULRR field; SPINDLE limits are in degrees"},
                       {"rom_y_mm", "is a ULRR field; SPINDLE limits are in degrees"},
                       {"rom_z_mm", "is a ULRR field; SPINDLE limits are in degrees"},
                       {"max_speed_mm_s", "is a ULRR field; SPINDLE uses max_speed_deg_s"}});
    } else {
      o.finish(known, {{"rom_x_deg", "is a SPINDLE field; ULRR limits are in millimetres"},
                       {"rom_y_deg", "is a SPINDLE field; ULRR limits are in millimetres"},
                       {"rom_z_deg", "is a SPINDLE field; ULRR limits are in millimetres"},
                       {"max_speed_deg_s", "is a SPINDLE field; ULRR uses max_speed_mm_s"},
                       {"max_torque_nm", "does not apply to the ULRR (no handle torque limit)"}});
    }
    return v;
  }

  void schedule(Obj& o, Schedule& out, std::int64_t now_utc_ns) {
    auto per_day = o.whole("sessions_per_day", true);
    auto per_week = o.whole("sessions_per_week", true);
    if (per_day && c_.range(o.at("sessions_per_day"), static_cast<double>(*per_day), kUnitOne,
                            {{caps_.sessions_per_day.min, "the minimum"}},
                            {{caps_.sessions_per_day.max, "the maximum"}}))
      out.sessions_per_day = static_cast<std::uint32_t>(*per_day);
    if (per_week) {
      std::vector<Bound> lows{{caps_.sessions_per_week.min, "the minimum"}};
      std::vector<Bound> highs{{caps_.sessions_per_week.max, "the maximum"}};
      if (out.sessions_per_day > 0) {
        lows.push_back({static_cast<double>(out.sessions_per_day), "sessions_per_day"});
        highs.push_back({7.0 * out.sessions_per_day, "7 x sessions_per_day"});
      }
      if (c_.range(o.at("sessions_per_week"), static_cast<double>(*per_week), kUnitOne, lows, highs))
        out.sessions_per_week = static_cast<std::uint32_t>(*per_week);
    }
    out.start_utc_ns = day_start(now_utc_ns);
    if (auto s = o.str("start_date", false, "YYYY-MM-DD")) {
      if (auto d = parse_date(*s)) {
        out.start_utc_ns = *d;
      } else {
        c_.error(o.at("start_date"), "'" + *s + "' is not a calendar date", "YYYY-MM-DD");
      }
    }
    if (auto e = o.str("end_date", false, "YYYY-MM-DD")) {
      if (auto d = parse_date(*e)) {
        if (*d < out.start_utc_ns) {
          c_.error(o.at("end_date"), *e + " is before the start date " + format_date(out.start_utc_ns),
                   ">= " + format_date(out.start_utc_ns));
        } else {
          out.end_utc_ns = *d + kNsPerDay;  // the end of the last day
        }
      } else {
        c_.error(o.at("end_date"), "'" + *e + "' is not a calendar date", "YYYY-MM-DD");
      }
    }
    o.finish({"sessions_per_day", "sessions_per_week", "start_date", "end_date"});
  }

  void block(Obj& o, const LimitsView& lim, Block& b) {
    const bool ulrr = caps_.model == DeviceModel::kUlrr;
    const auto& all_keys = ulrr ? kUlrrBlockKeys : kSpindleBlockKeys;
    auto mode_name = o.str("mode", true, names(caps_.modes));
    std::optional<Mode> mode;
    if (mode_name) {
      mode = parse_mode(*mode_name);
      if (!mode) {
        c_.error(o.at("mode"), "unknown mode '" + *mode_name + "'", names(caps_.modes));
      } else if (!caps_.supports(*mode)) {
        c_.error(o.at("mode"), std::string(to_string(caps_.model)) + " does not support mode " + *mode_name,
                 names(caps_.modes));
        mode.reset();
      }
    }
    if (!mode) {
      // Without a mode the other fields cannot be judged; mark them seen
      // except unknown ones.
      for (const auto& k : all_keys) o.mark(k);
      o.finish(all_keys, other_model_fields());
      return;
    }
    b.mode = *mode;
    const std::vector<std::string> keys = mode_keys(caps_.model, *mode);
    switch (*mode) {
      case Mode::kPassiveTrajectory:
      case Mode::kAssistAsNeeded:
        if (ulrr) {
          ulrr_path(o, lim, b, /*required=*/true, caps_.passive_trajectories);
          ulrr_speed(o, lim, b);
        } else {
          spindle_profile(o, lim, b);
        }
        if (*mode == Mode::kAssistAsNeeded) assist(o, b);
        break;
      case Mode::kCooperativeSpring:
        if (ulrr) {
          ulrr_path(o, lim, b, /*required=*/false, caps_.spring_trajectories);
        } else {
          spindle_no_trajectory(o);
        }
        if (auto k = o.number(n_.k_key, n_.stiffness, true)) {
          const double si = *k * n_.stiffness.si_per;
          if (c_.range(o.at(n_.k_key), si, n_.stiffness, {{caps_.spring_stiffness.min, "the device minimum"}},
                       {{caps_.spring_stiffness.max, "the device maximum"}}))
            (ulrr ? b.spring_stiffness_N_m : b.spring_stiffness_Nm_rad) = si;
        }
        break;
      case Mode::kAdmittance: admittance(o, b); break;
      case Mode::kRomAssessment:
      default: break;
    }
    dose(o, b);
    std::vector<std::pair<std::string, std::string>> other = other_model_fields();
    for (const auto& k : all_keys)
      if (std::find(keys.begin(), keys.end(), k) == keys.end())
        other.emplace_back(k, "not used by mode " + std::string(to_string(*mode)));
    // Every field of the mode was judged above (or skipped for a reason
    // already reported); the rest are unknown or belong to another mode.
    for (const auto& k : keys) o.mark(k);
    o.finish(keys, other);
  }

 private:
  std::vector<std::pair<std::string, std::string>> other_model_fields() const {
    std::vector<std::pair<std::string, std::string>> v;
    const bool ulrr = caps_.model == DeviceModel::kUlrr;
    const auto& mine = ulrr ? kUlrrBlockKeys : kSpindleBlockKeys;
    const auto& theirs = ulrr ? kSpindleBlockKeys : kUlrrBlockKeys;
    for (const auto& k : theirs)
      if (std::find(mine.begin(), mine.end(), k) == mine.end())
        v.emplace_back(k, std::string("is a ") + (ulrr ? "SPINDLE" : "ULRR") + " field, not used on the " +
                              (ulrr ? "ULRR" : "SPINDLE"));
    return v;
  }

  std::optional<Trajectory> trajectory_field(Obj& o, bool required, const std::vector<Trajectory>& allowed,
                                             Trajectory fallback) {
    auto name = o.str("trajectory", required, names(allowed));
    if (!name) return required ? std::nullopt : std::optional<Trajectory>(fallback);
    auto t = parse_trajectory(*name);
    if (!t || std::find(allowed.begin(), allowed.end(), *t) == allowed.end()) {
      c_.error(o.at("trajectory"),
               t ? "trajectory " + *name + " is not available in this mode on the " +
                       std::string(to_string(caps_.model))
                 : "unknown trajectory '" + *name + "'",
               names(allowed));
      return std::nullopt;
    }
    return t;
  }

  void ulrr_path(Obj& o, const LimitsView& lim, Block& b, bool required, const std::vector<Trajectory>& allowed) {
    auto t = trajectory_field(o, required, allowed, Trajectory::kNone);
    if (!t) {
      o.mark("size_mm");
      return;
    }
    b.trajectory = *t;
    if (*t == Trajectory::kNone) {
      o.reject("size_mm", "only used with a trajectory", "set trajectory = \"coop_circle\" or remove size_mm");
      return;
    }
    const double paper = ulrr_paper_size_m(*t);
    auto size = o.number("size_mm", kUnitMm, false);
    const double size_si = size ? *size * 1e-3 : paper;
    // The start point must lie in the patient's and the device's range.
    const PathBox start = *ulrr_path_box(*t, 0.0);
    const std::optional<AxisRange> dev_x = caps_.rom_si[0], dev_y = caps_.rom_si[1];
    if (!box_in(start, lim.rom[0], lim.rom[1])) {
      c_.error(o.at("trajectory"), "the exercise starts at (0, 220) mm, outside the patient's limits.rom_x_mm / rom_y_mm",
               "limits that include (0, 220) mm");
      return;
    }
    std::vector<Bound> highs{{caps_.path_size_m.max, "the device maximum"}};
    const std::string shape(to_string(*t));
    if (lim.rom[0] || lim.rom[1]) {
      const double fit = largest_fitting_size(*t, caps_.path_size_m.max,
                                              [&](const PathBox& bx) { return box_in(bx, lim.rom[0], lim.rom[1]); });
      highs.push_back({fit, "the largest " + shape + " inside the patient's limits.rom_x_mm / rom_y_mm"});
    }
    const double reach_fit = largest_fitting_size(*t, caps_.path_size_m.max, [&](const PathBox& bx) {
      return box_in(bx, dev_x, dev_y) && box_reachable(bx, caps_.reach_m);
    });
    highs.push_back({reach_fit, "the largest " + shape + " the device can reach"});
    const std::string subject = size ? "" : "the paper's size " + with_unit(paper * 1e3, kUnitMm);
    if (c_.range(o.at("size_mm"), size_si, kUnitMm, {{caps_.path_size_m.min, "the device minimum"}}, highs, subject))
      b.path_size_m = size_si;
  }

  void ulrr_speed(Obj& o, const LimitsView& lim, Block& b) {
    auto v = o.number("speed_mm_s", kUnitMmS, false);
    const double si = v ? *v * 1e-3 : 0.1;  // the paper's 100 mm/s
    std::vector<Bound> highs{{caps_.path_speed_m_s.max, "the device maximum"},
                             {caps_.max_speed_si, "the device's handle speed limit"}};
    if (lim.max_speed_si) highs.push_back({*lim.max_speed_si, "the patient's limits.max_speed_mm_s"});
    const std::string subject = v ? "" : "the default 100 mm/s";
    if (c_.range(o.at("speed_mm_s"), si, kUnitMmS, {{caps_.path_speed_m_s.min, "the device minimum"}}, highs, subject))
      b.path_speed_m_s = si;
  }

  std::optional<AdlPreset> adl_field(Obj& o) {
    auto name = o.str("adl_task", true, names(caps_.adl_tasks));
    if (!name) return std::nullopt;
    auto t = parse_adl_task(*name);
    if (!t || *t == AdlTask::kNone || !caps_.supports(*t)) {
      c_.error(o.at("adl_task"), "unknown ADL task '" + *name + "'", names(caps_.adl_tasks));
      return std::nullopt;
    }
    return adl_preset(*t);
  }

  void spindle_no_trajectory(Obj& o) { (void)trajectory_field(o, false, caps_.spring_trajectories, Trajectory::kNone); }

  void spindle_profile(Obj& o, const LimitsView& lim, Block& b) {
    auto t = trajectory_field(o, false, caps_.passive_trajectories, Trajectory::kAdlProfile);
    if (t) b.trajectory = *t;
    auto preset = adl_field(o);
    auto amp = o.number("amplitude_deg", kUnitDeg, false);
    auto speed = o.number("speed_deg_s", kUnitDegS, false);
    if (!preset) return;
    b.adl_task = preset->task;
    const double amp_si = amp ? *amp * kDeg : preset->amplitude_rad;
    std::vector<Bound> highs{{caps_.amplitude_rad.max, "the device maximum"}};
    static const char* kAxisName[3] = {"X (limits.rom_x_deg)", "Y (limits.rom_y_deg)", "Z' (limits.rom_z_deg)"};
    for (std::size_t a = 0; a < 3; ++a) {
      if (!preset->axes[a]) continue;
      const AxisRange dev = caps_.rom_si[a];
      highs.push_back({std::min(-dev.lower_si, dev.upper_si), std::string("the device's range about ") + kAxisName[a]});
      if (lim.rom[a])
        highs.push_back({std::min(-lim.rom[a]->lower_si, lim.rom[a]->upper_si),
                         std::string("the patient's range of motion about ") + kAxisName[a]});
    }
    const std::string asubject = amp ? "" : "the preset " + with_unit(preset->amplitude_rad / kDeg, kUnitDeg);
    if (c_.range(o.at("amplitude_deg"), amp_si, kUnitDeg, {{caps_.amplitude_rad.min, "the device minimum"}}, highs,
                 asubject))
      b.rotation_amplitude_rad = amp_si;
    const double speed_si = speed ? *speed * kDeg : preset->speed_rad_s;
    std::vector<Bound> shighs{{caps_.rotation_speed_rad_s.max, "the device maximum"},
                              {caps_.max_speed_si, "the device's handle speed limit"}};
    if (lim.max_speed_si) shighs.push_back({*lim.max_speed_si, "the patient's limits.max_speed_deg_s"});
    const std::string ssubject = speed ? "" : "the preset " + with_unit(preset->speed_rad_s / kDeg, kUnitDegS);
    if (c_.range(o.at("speed_deg_s"), speed_si, kUnitDegS, {{caps_.rotation_speed_rad_s.min, "the device minimum"}},
                 shighs, ssubject))
      b.rotation_speed_rad_s = speed_si;
  }

  void assist(Obj& o, Block& b) {
    if (auto g = o.number("gain", kUnitOne, true)) {
      if (c_.range(o.at("gain"), *g, kUnitOne, {{caps_.assist_gain.min, "the minimum"}},
                   {{caps_.assist_gain.max, "the maximum"}})) {
        if (*g <= 0.0) {
          c_.error(o.at("gain"), "must be above 0 (0 gives no assistance)", "(0, 1]");
        } else {
          b.assist_gain = *g;
        }
      }
    }
    const auto& u = n_.deadband;
    if (auto d = o.number(n_.deadband_key, u, false)) {
      const double si = *d * u.si_per;
      if (c_.range(o.at(n_.deadband_key), si, u, {{caps_.assist_deadband_si.min, "the minimum"}},
                   {{caps_.assist_deadband_si.max, "the device maximum"}}))
        b.assist_deadband_si = si;
    }
  }

  void admittance(Obj& o, Block& b) {
    const bool ulrr = caps_.model == DeviceModel::kUlrr;
    std::optional<AdlPreset> preset;
    if (!ulrr) {
      preset = adl_field(o);
      if (preset) b.adl_task = preset->task;
    }
    struct P {
      const char* key;
      const Unit& unit;
      const Range& range;
      double preset_si;
      double& out;
      bool required;
    };
    const double pm = preset ? preset->inertia_kgm2 : 0.0;
    const double pb = preset ? preset->damping_Nms_rad : 0.0;
    const double pk = preset ? preset->stiffness_Nm_rad : 0.0;
    P params[] = {
        {n_.mass_key, n_.mass, caps_.admittance_mass, pm, ulrr ? b.admittance_mass_kg : b.admittance_inertia_kgm2, ulrr},
        {n_.damping_key, n_.damping, caps_.admittance_damping, pb,
         ulrr ? b.admittance_damping_Ns_m : b.admittance_damping_Nms_rad, ulrr},
        {n_.k_key, n_.stiffness, caps_.admittance_stiffness, pk,
         ulrr ? b.admittance_stiffness_N_m : b.admittance_stiffness_Nm_rad, false},
    };
    for (auto& p : params) {
      auto v = o.number(p.key, p.unit, p.required);
      if (!v && p.required) continue;
      if (!v && !ulrr && !preset) continue;  // judged once the ADL task is fixed
      const double si = v ? *v * p.unit.si_per : p.preset_si;
      const std::string subject = v ? "" : "the preset " + with_unit(si / p.unit.si_per, p.unit);
      if (c_.range(o.at(p.key), si, p.unit, {{p.range.min, "the device minimum"}}, {{p.range.max, "the device maximum"}},
                   subject))
        p.out = si;
    }
  }

  void dose(Obj& o, Block& b) {
    const bool has_reps = o.has("repetitions"), has_dur = o.has("duration_s");
    auto reps = o.whole("repetitions", false);
    auto dur = o.number("duration_s", kUnitS, false);
    if (has_reps && has_dur) {
      c_.error(o.at("duration_s"), "give repetitions or duration_s, not both", "one of repetitions, duration_s");
    } else if (!has_reps && !has_dur) {
      c_.error(o.at("repetitions"), "required: repetitions or duration_s",
               range_text(caps_.repetitions.min, caps_.repetitions.max, kUnitOne) + " repetitions or " +
                   range_text(caps_.duration_s.min, caps_.duration_s.max, kUnitS));
    } else if (reps) {
      if (c_.range(o.at("repetitions"), static_cast<double>(*reps), kUnitOne, {{caps_.repetitions.min, "the minimum"}},
                   {{caps_.repetitions.max, "the maximum"}}))
        b.repetitions = static_cast<std::uint32_t>(*reps);
    } else if (dur) {
      if (c_.range(o.at("duration_s"), *dur, kUnitS, {{caps_.duration_s.min, "the minimum"}},
                   {{caps_.duration_s.max, "the maximum"}}))
        b.duration_s = *dur;
    }
    if (auto r = o.number("rest_s", kUnitS, false)) {
      if (c_.range(o.at("rest_s"), *r, kUnitS, {{caps_.rest_s.min, "the minimum"}}, {{caps_.rest_s.max, "the maximum"}}))
        b.rest_s = *r;
    }
  }

  const DeviceCaps& caps_;
  Checker& c_;
  const ModelNames& n_;
};

// Duplicate keys make a JSON document ambiguous: refuse them.
struct DupFinder {
  std::vector<std::set<std::string>> stack;
  std::vector<std::string> path;
  std::optional<std::string> duplicate;
};

json toml_to_json(const toml::node& n) {
  if (const auto* t = n.as_table()) {
    json o = json::object();
    for (const auto& [k, v] : *t) o[std::string(k.str())] = toml_to_json(v);
    return o;
  }
  if (const auto* a = n.as_array()) {
    json arr = json::array();
    for (const auto& v : *a) arr.push_back(toml_to_json(v));
    return arr;
  }
  if (const auto* s = n.as_string()) return s->get();
  if (const auto* i = n.as_integer()) return i->get();
  if (const auto* f = n.as_floating_point()) return f->get();
  if (const auto* b = n.as_boolean()) return b->get();
  if (const auto* d = n.as_date()) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(d->get().year), static_cast<unsigned>(d->get().month),
                  static_cast<unsigned>(d->get().day));
    return std::string(buf);
  }
  // Times and date-times are not used by plans; keep them as text so the
  // checker reports them as the wrong type rather than silently dropping them.
  std::ostringstream os;
  if (const auto* t = n.as_time()) {
    os << *t;
  } else if (const auto* dt = n.as_date_time()) {
    os << *dt;
  }
  return os.str();
}

}  // namespace

// ------------------------------------------------------------ public API

std::string describe(const FieldErrors& errors) {
  std::string s;
  for (const auto& e : errors) {
    if (!s.empty()) s += "\n";
    s += (e.path.empty() ? std::string("plan") : e.path) + ": " + e.message;
    if (!e.allowed.empty()) s += " (allowed: " + e.allowed + ")";
  }
  return s;
}

json to_json(const FieldErrors& errors) {
  json a = json::array();
  for (const auto& e : errors) a.push_back({{"path", e.path}, {"message", e.message}, {"allowed", e.allowed}});
  return a;
}

std::string_view to_string(PlanFormat f) noexcept { return f == PlanFormat::kToml ? "toml" : "json"; }
std::optional<PlanFormat> parse_plan_format(std::string_view s) noexcept {
  if (s == "toml") return PlanFormat::kToml;
  if (s == "json") return PlanFormat::kJson;
  return std::nullopt;
}
std::optional<PlanFormat> plan_format_from_path(std::string_view path) noexcept {
  auto ends = [&](std::string_view suffix) {
    return path.size() >= suffix.size() && path.substr(path.size() - suffix.size()) == suffix;
  };
  if (ends(".toml")) return PlanFormat::kToml;
  if (ends(".json")) return PlanFormat::kJson;
  return std::nullopt;
}

namespace {
// A limit's Problem as the plan's FieldError: its path, and where in the text.
FieldErrors limit_error(const doc::Problem& p) {
  std::string where;
  if (p.line > 0) where = "line " + std::to_string(p.line) + ", column " + std::to_string(p.column) + ": ";
  return FieldErrors{{p.path, where + p.message, ""}};
}
}  // namespace

Expected<json, FieldErrors> read_plan_document(std::string_view text, PlanFormat format) {
  if (text.size() > kMaxPlanBytes)
    return tl::unexpected(FieldErrors{{"", "the plan document is " + std::to_string(text.size()) + " bytes",
                                       "at most " + std::to_string(kMaxPlanBytes) + " bytes"}});
  // Limits first: the parsers and the trees they build recurse (copies,
  // dumps, destructors), and their error messages quote bytes that may not be
  // UTF-8; the checks do neither and name the line, column and field.
  if (auto lim = format == PlanFormat::kToml ? doc::check_toml(text, doc::kPlanDocument)
                                             : doc::check_json(text, doc::kPlanDocument);
      !lim)
    return tl::unexpected(limit_error(lim.error()));
  json doc;
  if (format == PlanFormat::kToml) {
    try {
      toml::table t = toml::parse(text);
      doc = toml_to_json(t);
    } catch (const toml::parse_error& e) {
      const auto& b = e.source().begin;
      return tl::unexpected(FieldErrors{{"", "TOML syntax error at line " + std::to_string(b.line) + ", column " +
                                                 std::to_string(b.column) + ": " + doc::utf8_safe(e.description()),
                                         ""}});
    }
  } else {
    DupFinder dups;
    json::parser_callback_t cb = [&dups](int /*depth*/, json::parse_event_t ev, json& parsed) {
      switch (ev) {
        case json::parse_event_t::object_start: dups.stack.emplace_back(); break;
        case json::parse_event_t::object_end:
          if (!dups.stack.empty()) dups.stack.pop_back();
          break;
        case json::parse_event_t::key:
          if (!dups.stack.empty() && parsed.is_string()) {
            const auto k = parsed.get<std::string>();
            if (!dups.stack.back().insert(k).second && !dups.duplicate) dups.duplicate = k;
          }
          break;
        default: break;
      }
      return true;
    };
    try {
      doc = json::parse(text.begin(), text.end(), cb, /*allow_exceptions=*/true, /*ignore_comments=*/false);
    } catch (const json::parse_error& e) {
      std::string what = e.what();
      // "[json.exception.parse_error.101] parse error at line 3, column 5: ..." -> "JSON syntax error at line ..."
      if (auto p = what.find("parse error"); p != std::string::npos) what = what.substr(p + 11);
      if (!what.empty() && what[0] == ' ') what.erase(0, 1);
      // The message quotes what was read, which may end inside a character.
      return tl::unexpected(FieldErrors{{"", "JSON syntax error " + doc::utf8_safe(what), ""}});
    } catch (const json::exception& e) {
      // Not expected after the checks above (e.g. out_of_range 406, a number
      // beyond double range): refused all the same, never thrown at the caller.
      return tl::unexpected(FieldErrors{{"", "JSON error: " + doc::utf8_safe(e.what()), ""}});
    }
    if (dups.duplicate)
      return tl::unexpected(FieldErrors{{"", "JSON key \"" + *dups.duplicate + "\" appears twice in one object", ""}});
  }
  if (!doc.is_object())
    return tl::unexpected(FieldErrors{{"", "the plan must be a table/object, got " + std::string(type_name(doc)), ""}});
  return doc;
}

PlanCheck check_plan(const json& document, const DeviceCaps& caps, std::int64_t now_utc_ns) {
  PlanCheck out;
  Checker c(out.errors);
  // A document built by the caller (the web editor's JSON in a request) gets
  // the same limits as a plan text, before any field is looked at.
  if (auto lim = doc::check_tree(document, doc::kPlanDocument); !lim) {
    out.errors = limit_error(lim.error());
    return out;
  }
  if (!document.is_object()) {
    c.error("", "the plan must be a table/object, got " + std::string(type_name(document)));
    return out;
  }
  if (caps.model == DeviceModel::kUnknown || caps.modes.empty()) {
    c.error("", "the target device's model is unknown: register it with a model or let it report its DeviceInfo",
            "spindle, ulrr");
    return out;
  }
  Plan plan;
  plan.model = caps.model;
  Obj top(document, "", c);
  if (auto f = top.whole("plan_format", false); f && *f != 1)
    c.error("plan_format", "plan format " + std::to_string(*f) + " is not known to this build", "1");
  if (auto m = top.str("model", false, "spindle, ulrr")) {
    auto model = parse_device_model(*m);
    if (!model) {
      c.error("model", "unknown device model '" + *m + "'", "spindle, ulrr");
      return out;
    }
    if (*model != caps.model) {
      c.error("model",
              "the plan is written for " + *m + " but the device is a " + std::string(to_string(caps.model)),
              std::string(to_string(caps.model)));
      return out;
    }
  }
  if (auto n = top.str("notes", false, "text up to 512 bytes")) {
    if (n->size() > 512) {
      c.error("notes", "is " + std::to_string(n->size()) + " bytes long", "at most 512 bytes");
    } else {
      plan.notes = *n;
    }
  }
  PlanChecker pc(caps, c);
  LimitsView lim;
  if (const json* l = top.raw("limits")) {
    if (l->is_object()) {
      Obj lo(*l, "limits", c);
      lim = pc.limits(lo, plan.limits);
    } else {
      c.error("limits", "must be a table, got " + std::string(type_name(*l)));
    }
  } else {
    c.error("limits", "required: the patient's safety limits (range of motion per axis, max speed, max force)");
  }
  if (const json* s = top.raw("schedule")) {
    if (s->is_object()) {
      Obj so(*s, "schedule", c);
      pc.schedule(so, plan.schedule, now_utc_ns);
    } else {
      c.error("schedule", "must be a table, got " + std::string(type_name(*s)));
    }
  } else {
    c.error("schedule", "required: sessions_per_day and sessions_per_week");
  }
  if (const json* bl = top.raw("blocks")) {
    if (!bl->is_array()) {
      c.error("blocks", "must be an array of tables ([[blocks]] in TOML), got " + std::string(type_name(*bl)));
    } else if (bl->empty()) {
      c.error("blocks", "the plan has no exercise block", "1 to " + std::to_string(caps.max_blocks) + " blocks");
    } else if (bl->size() > caps.max_blocks) {
      c.error("blocks", "the plan has " + std::to_string(bl->size()) + " blocks",
              "at most " + std::to_string(caps.max_blocks) + " blocks");
    } else {
      for (std::size_t i = 0; i < bl->size(); ++i) {
        const std::string path = "blocks[" + std::to_string(i) + "]";
        const json& bj = (*bl)[i];
        if (!bj.is_object()) {
          c.error(path, "must be a table, got " + std::string(type_name(bj)));
          continue;
        }
        Obj bo(bj, path, c);
        Block b;
        pc.block(bo, lim, b);
        plan.blocks.push_back(b);
      }
    }
  } else {
    c.error("blocks", "required: at least one exercise block", "1 to " + std::to_string(caps.max_blocks) + " blocks");
  }
  top.finish({"plan_format", "model", "notes", "limits", "schedule", "blocks"});
  if (out.errors.empty()) out.plan = std::move(plan);
  return out;
}

json plan_to_document(const Plan& plan) {
  const bool ulrr = plan.model == DeviceModel::kUlrr;
  const ModelNames& n = names_of(plan.model);
  json doc = json::object();
  doc["plan_format"] = 1;
  doc["model"] = std::string(to_string(plan.model));
  if (!plan.notes.empty()) doc["notes"] = plan.notes;
  json lim = json::object();
  for (std::size_t a = 0; a < 3; ++a)
    lim[n.rom_keys[a]] = json::array(
        {to_human(plan.limits.rom_si[a].lower_si, n.len), to_human(plan.limits.rom_si[a].upper_si, n.len)});
  lim[n.max_speed_key] =
      to_human(ulrr ? plan.limits.max_linear_speed_m_s : plan.limits.max_angular_speed_rad_s, n.speed);
  lim["max_force_n"] = round9(plan.limits.max_force_N);
  if (!ulrr) lim["max_torque_nm"] = round9(plan.limits.max_torque_Nm);
  doc["limits"] = lim;
  json sch = json::object();
  sch["sessions_per_day"] = plan.schedule.sessions_per_day;
  sch["sessions_per_week"] = plan.schedule.sessions_per_week;
  if (plan.schedule.start_utc_ns != 0) sch["start_date"] = format_date(plan.schedule.start_utc_ns);
  if (plan.schedule.end_utc_ns != 0) sch["end_date"] = format_date(plan.schedule.end_utc_ns - kNsPerDay);
  doc["schedule"] = sch;
  json blocks = json::array();
  for (const Block& b : plan.blocks) {
    json j = json::object();
    j["mode"] = std::string(to_string(b.mode));
    switch (b.mode) {
      case Mode::kPassiveTrajectory:
      case Mode::kAssistAsNeeded:
        j["trajectory"] = std::string(to_string(b.trajectory));
        if (ulrr) {
          j["size_mm"] = to_human(b.path_size_m, kUnitMm);
          j["speed_mm_s"] = to_human(b.path_speed_m_s, kUnitMmS);
        } else {
          j["adl_task"] = std::string(to_string(b.adl_task));
          j["amplitude_deg"] = to_human(b.rotation_amplitude_rad, kUnitDeg);
          j["speed_deg_s"] = to_human(b.rotation_speed_rad_s, kUnitDegS);
        }
        if (b.mode == Mode::kAssistAsNeeded) {
          j["gain"] = round9(b.assist_gain);
          j[n.deadband_key] = to_human(b.assist_deadband_si, n.deadband);
        }
        break;
      case Mode::kCooperativeSpring:
        if (ulrr) {
          j["trajectory"] = std::string(to_string(b.trajectory));
          if (b.trajectory != Trajectory::kNone) j["size_mm"] = to_human(b.path_size_m, kUnitMm);
          j["k_n_mm"] = to_human(b.spring_stiffness_N_m, kUnitNmm);
        } else {
          j["trajectory"] = "none";
          j["k_nm_deg"] = to_human(b.spring_stiffness_Nm_rad, kUnitNmDeg);
        }
        break;
      case Mode::kAdmittance:
        if (ulrr) {
          j["mass_kg"] = round9(b.admittance_mass_kg);
          j["damping_n_s_mm"] = to_human(b.admittance_damping_Ns_m, kUnitNsmm);
          j["k_n_mm"] = to_human(b.admittance_stiffness_N_m, kUnitNmm);
        } else {
          j["adl_task"] = std::string(to_string(b.adl_task));
          j["inertia_kg_m2"] = round9(b.admittance_inertia_kgm2);
          j["damping_nm_s_deg"] = to_human(b.admittance_damping_Nms_rad, kUnitNmsDeg);
          j["k_nm_deg"] = to_human(b.admittance_stiffness_Nm_rad, kUnitNmDeg);
        }
        break;
      default: break;
    }
    if (b.repetitions > 0) {
      j["repetitions"] = b.repetitions;
    } else {
      j["duration_s"] = round9(b.duration_s);
    }
    j["rest_s"] = round9(b.rest_s);
    blocks.push_back(j);
  }
  doc["blocks"] = blocks;
  return doc;
}

PlanCheck recheck_plan(const Plan& plan, const DeviceCaps& caps) {
  return check_plan(plan_to_document(plan), caps, plan.schedule.start_utc_ns);
}

// ------------------------------------------------------------ storage form

json plan_to_storage(const Plan& p) {
  json j;
  j["format"] = "si-plan/1";
  j["model"] = static_cast<int>(p.model);
  j["notes"] = p.notes;
  json rom = json::array();
  for (const auto& r : p.limits.rom_si) rom.push_back(json::array({r.lower_si, r.upper_si}));
  j["limits"] = {{"rom_si", rom},
                 {"max_angular_speed_rad_s", p.limits.max_angular_speed_rad_s},
                 {"max_linear_speed_m_s", p.limits.max_linear_speed_m_s},
                 {"max_force_N", p.limits.max_force_N},
                 {"max_torque_Nm", p.limits.max_torque_Nm}};
  j["schedule"] = {{"sessions_per_day", p.schedule.sessions_per_day},
                   {"sessions_per_week", p.schedule.sessions_per_week},
                   {"start_utc_ns", p.schedule.start_utc_ns},
                   {"end_utc_ns", p.schedule.end_utc_ns}};
  json blocks = json::array();
  for (const Block& b : p.blocks) {
    blocks.push_back({{"mode", static_cast<int>(b.mode)},
                      {"trajectory", static_cast<int>(b.trajectory)},
                      {"adl_task", static_cast<int>(b.adl_task)},
                      {"path_size_m", b.path_size_m},
                      {"path_speed_m_s", b.path_speed_m_s},
                      {"rotation_amplitude_rad", b.rotation_amplitude_rad},
                      {"rotation_speed_rad_s", b.rotation_speed_rad_s},
                      {"spring_stiffness_N_m", b.spring_stiffness_N_m},
                      {"spring_stiffness_Nm_rad", b.spring_stiffness_Nm_rad},
                      {"admittance_mass_kg", b.admittance_mass_kg},
                      {"admittance_damping_Ns_m", b.admittance_damping_Ns_m},
                      {"admittance_stiffness_N_m", b.admittance_stiffness_N_m},
                      {"admittance_inertia_kgm2", b.admittance_inertia_kgm2},
                      {"admittance_damping_Nms_rad", b.admittance_damping_Nms_rad},
                      {"admittance_stiffness_Nm_rad", b.admittance_stiffness_Nm_rad},
                      {"assist_gain", b.assist_gain},
                      {"assist_deadband_si", b.assist_deadband_si},
                      {"repetitions", b.repetitions},
                      {"duration_s", b.duration_s},
                      {"rest_s", b.rest_s}});
  }
  j["blocks"] = blocks;
  return j;
}

Result<Plan> plan_from_storage(const json& j) {
  try {
    if (!j.is_object() || j.value("format", "") != "si-plan/1")
      return error("stored plan has an unknown format (expected si-plan/1)");
    Plan p;
    const int model = j.at("model").get<int>();
    if (model < 0 || model > 2) return error("stored plan has an unknown device model " + std::to_string(model));
    p.model = static_cast<DeviceModel>(model);
    p.notes = j.at("notes").get<std::string>();
    const json& l = j.at("limits");
    const json& rom = l.at("rom_si");
    if (!rom.is_array() || rom.size() != 3) return error("stored plan: limits.rom_si must hold 3 axes");
    for (std::size_t a = 0; a < 3; ++a) p.limits.rom_si[a] = {rom[a].at(0).get<double>(), rom[a].at(1).get<double>()};
    p.limits.max_angular_speed_rad_s = l.at("max_angular_speed_rad_s").get<double>();
    p.limits.max_linear_speed_m_s = l.at("max_linear_speed_m_s").get<double>();
    p.limits.max_force_N = l.at("max_force_N").get<double>();
    p.limits.max_torque_Nm = l.at("max_torque_Nm").get<double>();
    const json& s = j.at("schedule");
    p.schedule.sessions_per_day = s.at("sessions_per_day").get<std::uint32_t>();
    p.schedule.sessions_per_week = s.at("sessions_per_week").get<std::uint32_t>();
    p.schedule.start_utc_ns = s.at("start_utc_ns").get<std::int64_t>();
    p.schedule.end_utc_ns = s.at("end_utc_ns").get<std::int64_t>();
    for (const json& bj : j.at("blocks")) {
      Block b;
      const int mode = bj.at("mode").get<int>(), traj = bj.at("trajectory").get<int>(), adl = bj.at("adl_task").get<int>();
      if (mode < 0 || mode > 7 || traj < 0 || traj > 6 || adl < 0 || adl > 6)
        return error("stored plan has a block with an unknown mode, trajectory or ADL task");
      b.mode = static_cast<Mode>(mode);
      b.trajectory = static_cast<Trajectory>(traj);
      b.adl_task = static_cast<AdlTask>(adl);
      b.path_size_m = bj.at("path_size_m").get<double>();
      b.path_speed_m_s = bj.at("path_speed_m_s").get<double>();
      b.rotation_amplitude_rad = bj.at("rotation_amplitude_rad").get<double>();
      b.rotation_speed_rad_s = bj.at("rotation_speed_rad_s").get<double>();
      b.spring_stiffness_N_m = bj.at("spring_stiffness_N_m").get<double>();
      b.spring_stiffness_Nm_rad = bj.at("spring_stiffness_Nm_rad").get<double>();
      b.admittance_mass_kg = bj.at("admittance_mass_kg").get<double>();
      b.admittance_damping_Ns_m = bj.at("admittance_damping_Ns_m").get<double>();
      b.admittance_stiffness_N_m = bj.at("admittance_stiffness_N_m").get<double>();
      b.admittance_inertia_kgm2 = bj.at("admittance_inertia_kgm2").get<double>();
      b.admittance_damping_Nms_rad = bj.at("admittance_damping_Nms_rad").get<double>();
      b.admittance_stiffness_Nm_rad = bj.at("admittance_stiffness_Nm_rad").get<double>();
      b.assist_gain = bj.at("assist_gain").get<double>();
      b.assist_deadband_si = bj.at("assist_deadband_si").get<double>();
      b.repetitions = bj.at("repetitions").get<std::uint32_t>();
      b.duration_s = bj.at("duration_s").get<double>();
      b.rest_s = bj.at("rest_s").get<double>();
      p.blocks.push_back(b);
    }
    return p;
  } catch (const json::exception& e) {
    return error(std::string("stored plan is damaged: ") + e.what());
  }
}

// ------------------------------------------------------------ schema

json plan_schema(const DeviceCaps& caps) {
  json s;
  s["model"] = std::string(to_string(caps.model));
  s["source"] = caps.source;
  if (caps.model == DeviceModel::kUnknown) return s;
  const bool ulrr = caps.model == DeviceModel::kUlrr;
  const ModelNames& n = names_of(caps.model);
  auto field = [](std::string key, const Unit& u, double lo_si, double hi_si, bool required, json dflt = nullptr) {
    json f = {{"key", std::move(key)}, {"unit", std::string(u.label)}, {"required", required},
              {"min", to_human(lo_si, u)}, {"max", to_human(hi_si, u)}};
    if (!dflt.is_null()) f["default"] = dflt;
    return f;
  };
  auto choice = [](std::string key, std::vector<std::string> choices, bool required, json dflt = nullptr) {
    json f = {{"key", std::move(key)}, {"choices", std::move(choices)}, {"required", required}};
    if (!dflt.is_null()) f["default"] = dflt;
    return f;
  };
  auto str_names = [](const auto& v) {
    std::vector<std::string> out;
    for (auto e : v) out.emplace_back(to_string(e));
    return out;
  };
  json limits = json::array();
  static const char* kAxis[3] = {"x", "y", "z"};
  for (std::size_t a = 0; a < 3; ++a) {
    json f = field(n.rom_keys[a], n.len, caps.rom_si[a].lower_si, caps.rom_si[a].upper_si, true);
    f["pair"] = true;
    f["axis"] = kAxis[a];
    limits.push_back(f);
  }
  const Range sr = ulrr ? caps.path_speed_m_s : caps.rotation_speed_rad_s;
  limits.push_back(field(n.max_speed_key, n.speed, sr.min, caps.max_speed_si, true));
  limits.push_back(field("max_force_n", kUnitN, 1.0, caps.max_force_N, true));
  if (!ulrr) limits.push_back(field("max_torque_nm", kUnitNm, 0.1, caps.max_torque_Nm, true));
  s["limits"] = limits;
  s["schedule"] = json::array(
      {field("sessions_per_day", kUnitOne, caps.sessions_per_day.min, caps.sessions_per_day.max, true),
       field("sessions_per_week", kUnitOne, caps.sessions_per_week.min, caps.sessions_per_week.max, true),
       {{"key", "start_date"}, {"date", true}, {"required", false}},
       {{"key", "end_date"}, {"date", true}, {"required", false}}});
  json modes = json::array();
  for (Mode m : caps.modes) {
    json fields = json::array();
    for (const std::string& k : mode_keys(caps.model, m)) {
      if (k == "mode") continue;
      if (k == "trajectory") {
        const bool passive = m == Mode::kPassiveTrajectory || m == Mode::kAssistAsNeeded;
        const auto& list = passive ? caps.passive_trajectories : caps.spring_trajectories;
        fields.push_back(choice(k, str_names(list), passive && ulrr, passive && !ulrr ? json("adl_profile") : json("none")));
      } else if (k == "adl_task") {
        fields.push_back(choice(k, str_names(caps.adl_tasks), true));
      } else if (k == "size_mm") {
        fields.push_back(field(k, kUnitMm, caps.path_size_m.min, caps.path_size_m.max, false, "paper size"));
      } else if (k == "speed_mm_s") {
        fields.push_back(field(k, kUnitMmS, caps.path_speed_m_s.min, caps.path_speed_m_s.max, false, 100));
      } else if (k == "amplitude_deg") {
        fields.push_back(field(k, kUnitDeg, caps.amplitude_rad.min, caps.amplitude_rad.max, false, "preset"));
      } else if (k == "speed_deg_s") {
        fields.push_back(field(k, kUnitDegS, caps.rotation_speed_rad_s.min, caps.rotation_speed_rad_s.max, false, "preset"));
      } else if (k == n.k_key) {
        const Range& r = m == Mode::kAdmittance ? caps.admittance_stiffness : caps.spring_stiffness;
        fields.push_back(field(k, n.stiffness, r.min, r.max, m == Mode::kCooperativeSpring,
                               m == Mode::kAdmittance ? (ulrr ? json(0) : json("preset")) : json()));
      } else if (k == n.mass_key) {
        fields.push_back(field(k, n.mass, caps.admittance_mass.min, caps.admittance_mass.max, ulrr,
                               ulrr ? json() : json("preset")));
      } else if (k == n.damping_key) {
        fields.push_back(field(k, n.damping, caps.admittance_damping.min, caps.admittance_damping.max, ulrr,
                               ulrr ? json() : json("preset")));
      } else if (k == "gain") {
        fields.push_back(field(k, kUnitOne, caps.assist_gain.min, caps.assist_gain.max, true));
      } else if (k == n.deadband_key) {
        fields.push_back(field(k, n.deadband, caps.assist_deadband_si.min, caps.assist_deadband_si.max, false, 0));
      } else if (k == "repetitions") {
        json f = field(k, kUnitOne, caps.repetitions.min, caps.repetitions.max, false);
        f["one_of"] = "dose";
        fields.push_back(f);
      } else if (k == "duration_s") {
        json f = field(k, kUnitS, caps.duration_s.min, caps.duration_s.max, false);
        f["one_of"] = "dose";
        fields.push_back(f);
      } else if (k == "rest_s") {
        fields.push_back(field(k, kUnitS, caps.rest_s.min, caps.rest_s.max, false, 0));
      }
    }
    modes.push_back({{"mode", std::string(to_string(m))}, {"fields", fields}});
  }
  s["modes"] = modes;
  s["max_blocks"] = caps.max_blocks;
  return s;
}

}  // namespace rehab::prescription
