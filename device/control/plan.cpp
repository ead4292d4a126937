#include "device/control/plan.hpp"

#include <cmath>
#include <sstream>

#include <Eigen/LU>

#include "idl/contract/catalogue.hpp"
#include "idl/contract/ids.hpp"
#include "device/control/modes/registry.hpp"
#include "device/core/units.hpp"

namespace rehab::control {
namespace {

bool finite_nonneg(double v) { return std::isfinite(v) && v >= 0.0; }

std::string fmt(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

std::optional<kin::UlrrExercise> exercise_of(TrajectoryKind k) {
  switch (k) {
    case TrajectoryKind::kSquare: return kin::UlrrExercise::kSquare;
    case TrajectoryKind::kCircle: return kin::UlrrExercise::kCircle;
    case TrajectoryKind::kArc: return kin::UlrrExercise::kArc;
    case TrajectoryKind::kEight: return kin::UlrrExercise::kEight;
    case TrajectoryKind::kCooperativeCircle: return kin::UlrrExercise::kCooperativeCircle;
    default: return std::nullopt;
  }
}

kin::TrajVec2 scale_about(const kin::TrajVec2& p, const kin::TrajVec2& c, double k) { return c + k * (p - c); }

}  // namespace

Result<kin::Trajectory> ulrr_block_path(const BlockSpec& b) {
  const auto ex = exercise_of(b.trajectory);
  if (!ex) return error("no ULRR trajectory");
  auto path = kin::ulrr_exercise_path(*ex, 1);
  if (b.path_size_m > 0.0) {
    // The paper's size of the exercise (square side, circle diameter, eight
    // length, arc radius), the same the clinic validates against.
    const double k = b.path_size_m / contract::ulrr_paper_size_m(b.trajectory);
    const kin::TrajVec2 S = kin::ulrr_exercise_start_m();
    for (auto& seg : path) {
      std::visit(
          [&](auto& s) {
            using T = std::decay_t<decltype(s)>;
            if constexpr (std::is_same_v<T, kin::PathLine>) {
              s.from_m = scale_about(s.from_m, S, k);
              s.to_m = scale_about(s.to_m, S, k);
            } else if constexpr (std::is_same_v<T, kin::PathArc>) {
              s.centre_m = scale_about(s.centre_m, S, k);
              s.radius_m *= k;
            } else {
              s.centre_m = scale_about(s.centre_m, S, k);
              s.half_length_m *= k;
            }
          },
          seg);
    }
  }
  kin::TrajectoryOptions opt;
  if (b.path_speed_m_s > 0.0) opt.speed_m_s = b.path_speed_m_s;
  return kin::Trajectory::from_path(path, opt);
}

Result<std::unique_ptr<Plan>> build_plan(const PlanRequest& req, const ControlConfig& cfg, TaskModel& model,
                                         std::uint64_t id) {
  const bool spindle = cfg.model == DeviceModel::kSpindle;
  auto plan = std::make_unique<Plan>();
  plan->id = id;
  plan->limits = req.limits;
  const auto& L = req.limits;
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& r = L.rom[i];
    if (!std::isfinite(r.lower_si) || !std::isfinite(r.upper_si))
      return error("limits: rom axis " + std::to_string(i) + " is not finite");
    if ((r.lower_si != 0.0 || r.upper_si != 0.0) && !(r.lower_si < r.upper_si))
      return error("limits: rom axis " + std::to_string(i) + " lower (" + fmt(r.lower_si) + ") must be below upper (" +
                   fmt(r.upper_si) + ")");
  }
  if (!finite_nonneg(L.max_angular_speed_rad_s) || !finite_nonneg(L.max_linear_speed_m_s) ||
      !finite_nonneg(L.max_force_N) || !finite_nonneg(L.max_torque_Nm))
    return error("limits: speeds, force and torque must be finite and >= 0");
  if (req.blocks.empty()) return error("the plan has no blocks");
  if (req.blocks.size() > contract::kMaxPlanBlocks)
    return error("the plan has more than " + std::to_string(contract::kMaxPlanBlocks) + " blocks");

  // The effective ROM the supervisor will enforce.
  SafetySupervisor sup;
  sup.configure(cfg.safety);
  sup.set_patient_limits(L);

  for (std::size_t bi = 0; bi < req.blocks.size(); ++bi) {
    const BlockSpec& s = req.blocks[bi];
    const std::string where = "block " + std::to_string(bi) + " (" + std::string(to_string(s.mode)) + "): ";
    const ModeTraits* traits = find_mode(s.mode);
    if (traits == nullptr) return error(where + "unknown mode");
    if (traits->make == nullptr) return error(where + std::string(traits->name) + " is not an exercise mode");
    const double nums[] = {s.path_size_m, s.path_speed_m_s, s.rotation_amplitude_rad, s.rotation_speed_rad_s,
                           s.spring_stiffness_N_m, s.spring_stiffness_Nm_rad, s.admittance_mass_kg,
                           s.admittance_damping_Ns_m, s.admittance_stiffness_N_m, s.admittance_inertia_kgm2,
                           s.admittance_damping_Nms_rad, s.admittance_stiffness_Nm_rad, s.assist_gain,
                           s.assist_deadband_si, s.duration_s, s.rest_s};
    for (double v : nums)
      if (!finite_nonneg(v)) return error(where + "every parameter must be finite and >= 0");
    if (req.prescription && s.repetitions == 0 && s.duration_s <= 0.0)
      return error(where + "needs repetitions > 0 or duration_s > 0");
    if (s.assist_gain > 1.0) return error(where + "assist_gain " + fmt(s.assist_gain) + " is outside [0, 1]");
    if (s.path_speed_m_s > 0.3) return error(where + "path_speed_m_s " + fmt(s.path_speed_m_s) + " exceeds 0.3 m/s");
    if (s.path_size_m > 0.4) return error(where + "path_size_m " + fmt(s.path_size_m) + " exceeds 0.4 m");
    if (s.rotation_amplitude_rad > deg_to_rad(90.0))
      return error(where + "rotation_amplitude_rad exceeds 90 deg");
    if (s.rest_s > 3600.0 || s.duration_s > 4.0 * 3600.0) return error(where + "duration or rest is too long");
    if (static_cast<unsigned>(s.adl_task) >= kAdlTaskCount) return error(where + "unknown ADL task");

    PreparedBlock pb;
    pb.spec = s;
    const bool needs_ref = traits->needs_reference;
    if (spindle) {
      if (exercise_of(s.trajectory))
        return error(where + "the ULRR trajectories do not apply to SPINDLE (use an ADL profile)");
      if (needs_ref && s.adl_task == AdlTask::kNone) return error(where + "needs an ADL task on SPINDLE");
      // The cooperative modes show the ADL as a guide the patient imitates.
      if (needs_ref || s.adl_task != AdlTask::kNone) {
        std::uint32_t reps = s.repetitions;
        const AdlProfile p0 = adl_scaled(s.adl_task, s.rotation_amplitude_rad, s.rotation_speed_rad_s, 0);
        if (reps == 0) reps = static_cast<std::uint32_t>(std::ceil(s.duration_s / p0.period_s));
        pb.adl = adl_scaled(s.adl_task, s.rotation_amplitude_rad, s.rotation_speed_rad_s, reps);
        pb.repetition_s = pb.adl.period_s;
      }
      pb.expected_excursion_si =
          s.adl_task != AdlTask::kNone ? adl_preset(s.adl_task).main_amplitude_rad() : deg_to_rad(20.0);
      if (s.rotation_amplitude_rad > 0.0) pb.expected_excursion_si = s.rotation_amplitude_rad;
    } else {
      if (s.trajectory == TrajectoryKind::kAdlProfile || s.adl_task != AdlTask::kNone) {
        if (needs_ref) return error(where + "ADL profiles are SPINDLE rotations; the ULRR needs a trajectory");
      }
      if (needs_ref && !exercise_of(s.trajectory))
        return error(where + "needs a trajectory (square, circle, arc, eight or cooperative circle)");
      if (exercise_of(s.trajectory)) {
        auto t = ulrr_block_path(s);
        if (!t) return error(where + t.error().message);
        auto owned = std::make_unique<kin::Trajectory>(std::move(*t));
        pb.path = owned.get();
        pb.repetition_s = owned->duration_s();
        plan->storage.push_back(std::move(owned));
      }
      pb.expected_excursion_si = s.path_size_m > 0.0 ? 0.5 * s.path_size_m : 0.1;
    }

    // Sample the reference: reachable, inside the ROM, away from singularities.
    if (needs_ref) {
      const double T = pb.repetition_s * (spindle ? std::max<std::uint32_t>(1, pb.adl.repetitions) : 1.0);
      Axes seed = model.home_joints();
      Axes prev{};
      bool have_prev = false;
      const double h = 0.01;
      for (double t = 0.0; t <= T + 1e-9; t += h) {
        Axes q = model.home_task();
        Axes qd{};
        if (spindle) {
          const auto r = sample(pb.adl, t);
          for (std::size_t i = 0; i < 3; ++i) q[i] += r.q[i];
          qd = r.qd;
        } else {
          const auto r = pb.path->sample(t);
          q[0] = r.p_m[0];
          q[1] = r.p_m[1];
          qd = Axes{r.v_m_s[0], r.v_m_s[1], 0.0};
        }
        for (std::size_t i = 0; i < 3; ++i) {
          const AxisRange r = sup.rom(i);
          if (r.set() && (q[i] < r.lower_si || q[i] > r.upper_si))
            return error(where + "the reference leaves the range of motion on axis " + std::to_string(i) + " (" +
                         fmt(q[i]) + " outside [" + fmt(r.lower_si) + ", " + fmt(r.upper_si) + "])");
        }
        auto th = model.inverse(q, seed);
        if (!th) return error(where + "the reference is not reachable at t = " + fmt(t) + " s");
        TaskState ts;
        if (spindle && !have_prev) (void)model.reset(*th);
        if (auto f = model.forward(*th, Axes{}, ts); !f || ts.singularity_margin < 2.0 * cfg.safety.singularity_margin)
          return error(where + "the reference comes too close to a singularity at t = " + fmt(t) + " s");
        // Task speed: SPINDLE |omega| = |G^-1 qd|, ULRR |v|.
        double speed = to_vec(qd).norm();
        if (spindle) {
          const Eigen::FullPivLU<Mat3> lu(ts.G);
          if (lu.isInvertible()) speed = lu.solve(to_vec(qd)).norm();
        }
        if (have_prev) {
          // Task speed against the prescription's limit.
          const double lim = spindle ? L.max_angular_speed_rad_s : L.max_linear_speed_m_s;
          if (lim > 0.0 && speed > lim)
            return error(where + "the reference moves at " + fmt(speed) + " (" + (spindle ? "rad/s" : "m/s") +
                         "), above the prescription's speed limit " + fmt(lim));
          for (std::size_t i = 0; i < 3; ++i) {
            const double v = std::abs((*th)[i] - prev[i]) / h;
            if (v > 0.8 * cfg.safety.joints[i].max_velocity_si)
              return error(where + "the reference needs joint " + std::to_string(i) + " at " + fmt(v) +
                           " (limit " + fmt(cfg.safety.joints[i].max_velocity_si) + "); slow it down");
          }
        }
        prev = *th;
        have_prev = true;
        seed = *th;
      }
    }
    plan->blocks.push_back(pb);
  }
  return plan;
}

}  // namespace rehab::control
