// Plan documents, converting: an SI plan as its document (human units,
// every parameter explicit) and as its lossless storage form ("si-plan/1").
#include <string>

#include "clinic/prescription/plan_fields.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {

using nlohmann::json;
using namespace plan_detail;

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

}  // namespace rehab::prescription
