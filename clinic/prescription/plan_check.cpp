// Plan documents, checking: every field of a document against the device's
// capabilities and the plan's own (patient) limits, converted to SI
// (check_plan, recheck_plan).
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "clinic/prescription/plan_fields.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {

using nlohmann::json;
using namespace plan_detail;

namespace {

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

}  // namespace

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

PlanCheck recheck_plan(const Plan& plan, const DeviceCaps& caps) {
  return check_plan(plan_to_document(plan), caps, plan.schedule.start_utc_ns);
}

}  // namespace rehab::prescription
