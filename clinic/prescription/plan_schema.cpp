// Plan documents, the schema: the fields a plan document may hold for a
// model, with their units, ranges and defaults (the web editor's form).
#include <string>
#include <vector>

#include "clinic/prescription/plan_fields.hpp"

namespace rehab::prescription {

using nlohmann::json;
using namespace plan_detail;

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
