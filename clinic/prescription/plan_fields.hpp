#pragma once
// Internal to the plan files (plan.cpp, plan_check.cpp, plan_convert.cpp,
// plan_schema.cpp): the human units of plan documents and their text, the
// field reader that reports every type error and unknown key (Obj, Checker),
// and the field names of each model and mode. Included by .cpp files only.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/prescription/plan.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/units.hpp"

namespace rehab::prescription::plan_detail {

using nlohmann::json;

inline constexpr double kDeg = kPi / 180.0;

// A human unit: value_si = value * si_per.
struct Unit {
  std::string_view label;
  double si_per;
};
inline constexpr Unit kUnitMm{"mm", 1e-3};
inline constexpr Unit kUnitMmS{"mm/s", 1e-3};
inline constexpr Unit kUnitDeg{"deg", kDeg};
inline constexpr Unit kUnitDegS{"deg/s", kDeg};
inline constexpr Unit kUnitNmm{"N/mm", 1e3};
inline constexpr Unit kUnitNsmm{"N s/mm", 1e3};
inline constexpr Unit kUnitNmDeg{"Nm/deg", 1.0 / kDeg};
inline constexpr Unit kUnitNmsDeg{"Nm s/deg", 1.0 / kDeg};
inline constexpr Unit kUnitKg{"kg", 1.0};
inline constexpr Unit kUnitKgm2{"kg m^2", 1.0};
inline constexpr Unit kUnitN{"N", 1.0};
inline constexpr Unit kUnitNm{"Nm", 1.0};
inline constexpr Unit kUnitS{"s", 1.0};
inline constexpr Unit kUnitOne{"", 1.0};

inline std::string fmt(double v) {
  if (v == 0.0) v = 0.0;  // no "-0"
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}
inline std::string with_unit(double human, const Unit& u) {
  return u.label.empty() ? fmt(human) : fmt(human) + " " + std::string(u.label);
}
inline std::string range_text(double lo_si, double hi_si, const Unit& u) {
  std::string s = "[" + fmt(lo_si / u.si_per) + ", " + fmt(hi_si / u.si_per) + "]";
  if (!u.label.empty()) s += " " + std::string(u.label);
  return s;
}
inline double round9(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return std::strtod(buf, nullptr);
}
inline double to_human(double si, const Unit& u) { return round9(si / u.si_per); }

inline bool le(double a, double b) noexcept { return a <= b + 1e-9 * std::max(1.0, std::fabs(b)); }

inline std::string join(const std::vector<std::string>& v, std::string_view sep = ", ") {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) s += sep;
    s += v[i];
  }
  return s;
}
template <class E>
inline std::string names(const std::vector<E>& v) {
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

inline const char* type_name(const json& v) {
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
inline const ModelNames kUlrrNames{kUnitMm,  kUnitMmS, kUnitNmm, kUnitNsmm, kUnitKg, kUnitMm,
                            {"rom_x_mm", "rom_y_mm", "rom_z_mm"}, "max_speed_mm_s", "size_mm", "speed_mm_s",
                            "k_n_mm", "mass_kg", "damping_n_s_mm", "deadband_mm"};
inline const ModelNames kSpindleNames{kUnitDeg, kUnitDegS, kUnitNmDeg, kUnitNmsDeg, kUnitKgm2, kUnitDeg,
                               {"rom_x_deg", "rom_y_deg", "rom_z_deg"}, "max_speed_deg_s", "amplitude_deg",
                               "speed_deg_s", "k_nm_deg", "inertia_kg_m2", "damping_nm_s_deg", "deadband_deg"};
inline const ModelNames& names_of(DeviceModel m) { return m == DeviceModel::kSpindle ? kSpindleNames : kUlrrNames; }

inline const std::vector<std::string> kUlrrBlockKeys = {"mode", "trajectory", "size_mm", "speed_mm_s", "k_n_mm",
                                                 "mass_kg", "damping_n_s_mm", "gain", "deadband_mm",
                                                 "repetitions", "duration_s", "rest_s"};
inline const std::vector<std::string> kSpindleBlockKeys = {"mode", "trajectory", "adl_task", "amplitude_deg",
                                                    "speed_deg_s", "k_nm_deg", "inertia_kg_m2",
                                                    "damping_nm_s_deg", "gain", "deadband_deg",
                                                    "repetitions", "duration_s", "rest_s"};

// Fields of one mode of one model (in document order).
inline std::vector<std::string> mode_keys(DeviceModel model, Mode mode) {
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

// A limit's Problem as the plan's FieldError: its path, and where in the text.
inline FieldErrors limit_error(const doc::Problem& p) {
  std::string where;
  if (p.line > 0) where = "line " + std::to_string(p.line) + ", column " + std::to_string(p.column) + ": ";
  return FieldErrors{{p.path, where + p.message, ""}};
}

}  // namespace rehab::prescription::plan_detail
