// rehab-kin spindle ik|fk|workspace|sweep.
#include <cmath>
#include <memory>
#include <optional>
#include <ostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "device/core/units.hpp"
#include "device/kinematics/spindle.hpp"
#include "device/kinematics/workspace.hpp"
#include "device/kin_cli/cli.hpp"

namespace rehab::kincli {

namespace {

using kin::JointAngles;
using kin::SpindleGeometry;
using kin::SpindleKinematics;
using kin::SpindlePose;
using nlohmann::json;

struct GeometryArgs {
  double gamma1_deg = 90.0;
  double gamma2_deg = 72.0;
  double alpha1_deg = 90.0;
  double alpha2_deg = 90.0;

  void add(CLI::App& app, bool with_gamma = true) {
    if (with_gamma) {
      app.add_option("--gamma1", gamma1_deg, "angle between the base axes u_i [deg]")->capture_default_str();
      app.add_option("--gamma2", gamma2_deg, "angle between the platform axes v_i [deg]")->capture_default_str();
    }
    app.add_option("--alpha1", alpha1_deg, "proximal link arc [deg]")->capture_default_str();
    app.add_option("--alpha2", alpha2_deg, "distal link arc [deg]")->capture_default_str();
  }
  SpindleGeometry geometry() const {
    SpindleGeometry g;
    g.gamma1_rad = deg_to_rad(gamma1_deg);
    g.gamma2_rad = deg_to_rad(gamma2_deg);
    g.alpha1_rad = deg_to_rad(alpha1_deg);
    g.alpha2_rad = deg_to_rad(alpha2_deg);
    return g;
  }
  CliResult<std::unique_ptr<SpindleKinematics>> kinematics() const {
    const SpindleGeometry g = geometry();
    if (auto s = g.validate(); !s) return usage_error("SPINDLE geometry: " + s.error().message);
    return std::make_unique<SpindleKinematics>(g);
  }
};

json geometry_json(const SpindleGeometry& g) {
  return json{{"gamma1_deg", rad_to_deg(g.gamma1_rad)},
              {"gamma2_deg", rad_to_deg(g.gamma2_rad)},
              {"alpha1_deg", rad_to_deg(g.alpha1_rad)},
              {"alpha2_deg", rad_to_deg(g.alpha2_rad)}};
}

void print_json(Io& io, const json& j) { io.out << (io.pretty ? j.dump(2) : j.dump()) << '\n'; }

SpindlePose to_pose(const std::vector<double>& v) { return SpindlePose{v[0], v[1], deg_to_rad(v[2])}; }

JointAngles to_theta(const std::vector<double>& v) {
  return JointAngles(deg_to_rad(v[0]), deg_to_rad(v[1]), deg_to_rad(v[2]));
}

CliError ik_error(const kin::IkError& e) {
  // x^2 + y^2 > 1 is not a pose at all (usage); a leg out of range is unreachable.
  const int code = e.reason == kin::IkFailure::kLegUnreachable ? kExitUnreachable : kExitUsage;
  return CliError{code, "inverse kinematics: " + kin::describe(e)};
}

CliError fk_error(const kin::FkError& e) {
  const int code = e.reason == kin::FkFailure::kNotFinite ? kExitUsage : kExitUnreachable;
  return CliError{code, "forward kinematics: " + kin::describe(e)};
}

// ---- ik ------------------------------------------------------------------

struct IkArgs {
  GeometryArgs geo;
  std::string pose;
  std::string seed;
  int mode = -1;
  bool batch = false;
};

CliResult<JointAngles> solve_ik(const SpindleKinematics& k, const SpindlePose& pose, const JointAngles& seed,
                                int mode) {
  if (mode >= 0) {
    if (pose.x * pose.x + pose.y * pose.y > 1.0) {
      return tl::unexpected(ik_error(kin::IkError{kin::IkFailure::kOutsideHemisphere}));
    }
    auto r = k.inverse_mode(kin::rotation_from_pose(pose), static_cast<unsigned>(mode));
    if (!r) return tl::unexpected(ik_error(r.error()));
    return *r;
  }
  auto r = k.inverse(pose, seed);
  if (!r) return tl::unexpected(ik_error(r.error()));
  return *r;
}

int run_ik(Io& io, const IkArgs& a) {
  auto kin = a.geo.kinematics();
  if (!kin) return report(io, kin.error());
  const SpindleKinematics& k = **kin;
  JointAngles seed = JointAngles::Zero();
  if (!a.seed.empty()) {
    auto s = parse_numbers(a.seed, "--seed", {3}, "T1,T2,T3 (deg)");
    if (!s) return report(io, s.error());
    seed = to_theta(*s);
  }
  if (a.batch) {
    return run_batch(io, [&](std::string_view line, std::size_t) -> CliResult<std::string> {
      auto v = parse_numbers(line, "", {3}, "x,y,phi_deg");
      if (!v) return tl::unexpected(v.error());
      const SpindlePose pose = to_pose(*v);
      auto th = solve_ik(k, pose, seed, a.mode);
      if (!th) return tl::unexpected(th.error());
      seed = *th;  // the trajectory's next solution starts from this one
      return num(rad_to_deg((*th)[0])) + "," + num(rad_to_deg((*th)[1])) + "," + num(rad_to_deg((*th)[2]));
    });
  }
  auto v = parse_numbers(a.pose, "--pose", {3}, "X,Y,PHI_DEG");
  if (!v) return report(io, v.error());
  const SpindlePose pose = to_pose(*v);
  auto th = solve_ik(k, pose, seed, a.mode);
  if (!th) return report(io, th.error());
  const kin::Mat3 R = kin::rotation_from_pose(pose);
  json j{{"robot", "spindle"},
         {"x", (*v)[0]},
         {"y", (*v)[1]},
         {"phi_deg", (*v)[2]},
         {"theta_deg", {rad_to_deg((*th)[0]), rad_to_deg((*th)[1]), rad_to_deg((*th)[2])}},
         {"working_mode", k.working_mode(R, *th)},
         {"singularity_margin", k.singularity_margin(*th, R)},
         {"geometry", geometry_json(k.geometry())}};
  print_json(io, j);
  return kExitOk;
}

// ---- fk ------------------------------------------------------------------

struct FkArgs {
  GeometryArgs geo;
  std::string theta;
  std::string seed;
  bool batch = false;
};

json pose_json(const kin::FkSolution& s) {
  return json{{"x", s.pose.x}, {"y", s.pose.y}, {"phi_deg", rad_to_deg(s.pose.phi_rad)}};
}

int run_fk(Io& io, const FkArgs& a) {
  auto kin = a.geo.kinematics();
  if (!kin) return report(io, kin.error());
  const SpindleKinematics& k = **kin;
  SpindlePose seed;
  if (!a.seed.empty()) {
    auto s = parse_numbers(a.seed, "--seed", {3}, "X,Y,PHI_DEG");
    if (!s) return report(io, s.error());
    if ((*s)[0] * (*s)[0] + (*s)[1] * (*s)[1] > 1.0) {
      return report(io, CliError{kExitUsage, "--seed: x^2 + y^2 > 1 is not a unit handle axis"});
    }
    seed = to_pose(*s);
  }
  if (a.batch) {
    // First line (and any line after a failure of the warm start) cold,
    // seeded by the last good pose; then the control loop's tracker.
    kin::SpindleFkTracker tracker(k);
    bool warm = false;
    return run_batch(io, [&](std::string_view line, std::size_t) -> CliResult<std::string> {
      auto v = parse_numbers(line, "", {3}, "t1_deg,t2_deg,t3_deg");
      if (!v) return tl::unexpected(v.error());
      const JointAngles th = to_theta(*v);
      Expected<kin::FkSolution, kin::FkError> sol = kin::FkSolution{};
      if (warm) sol = tracker.update(th);
      if (!warm || !sol) {
        sol = k.forward_cold(th, seed);
        if (!sol) return tl::unexpected(fk_error(sol.error()));
        tracker.reset(sol->rotation);
        warm = true;
      }
      seed = sol->pose;
      return num(sol->pose.x) + "," + num(sol->pose.y) + "," + num(rad_to_deg(sol->pose.phi_rad));
    });
  }
  auto v = parse_numbers(a.theta, "--theta", {3}, "T1,T2,T3 (deg)");
  if (!v) return report(io, v.error());
  const JointAngles th = to_theta(*v);
  auto sol = k.forward_cold(th, seed);
  if (!sol) return report(io, fk_error(sol.error()));
  json j = pose_json(*sol);
  j["robot"] = "spindle";
  j["theta_deg"] = {(*v)[0], (*v)[1], (*v)[2]};
  j["residual"] = sol->residual;
  j["iterations"] = sol->iterations;
  j["geometry"] = geometry_json(k.geometry());
  print_json(io, j);
  return kExitOk;
}

// ---- workspace / sweep -------------------------------------------------------

struct WorkspaceArgs {
  double step_deg = 10.0;
  double tilt_max_deg = 90.0;
  double phi_max_deg = 90.0;
  std::string weighting = "uniform";
  std::string set = "reachable";
  std::string reading = "sigma-min";
  double margin = kin::kDefaultSingularityMargin;

  void add(CLI::App& app) {
    app.add_option("--step", step_deg, "grid step of tilt, azimuth and phi [deg]")->capture_default_str();
    app.add_option("--tilt-max", tilt_max_deg, "largest tilt Psi of the handle axis [deg]")->capture_default_str();
    app.add_option("--phi-max", phi_max_deg, "phi runs over [-phi-max, phi-max] [deg]")->capture_default_str();
    app.add_option("--weighting", weighting, "grid weights: uniform | solid-angle")
        ->check(CLI::IsMember({"uniform", "solid-angle"}))
        ->capture_default_str();
    app.add_option("--set", set, "workspace points: reachable | whole-grid | regular")
        ->check(CLI::IsMember({"reachable", "whole-grid", "regular"}))
        ->capture_default_str();
    app.add_option("--reading", reading, "equation 20: sigma-min | inverse-sigma-max | infinity-norm")
        ->check(CLI::IsMember({"sigma-min", "inverse-sigma-max", "infinity-norm"}))
        ->capture_default_str();
    app.add_option("--margin", margin, "singularity margin on 1/kappa")->capture_default_str();
  }
  kin::WorkspaceOptions options() const {
    kin::WorkspaceOptions o;
    o.step_deg = step_deg;
    o.tilt_max_deg = tilt_max_deg;
    o.phi_max_deg = phi_max_deg;
    o.weighting = weighting == "solid-angle" ? kin::WorkspaceWeighting::kSolidAngle
                                             : kin::WorkspaceWeighting::kUniform;
    o.set = set == "whole-grid" ? kin::WorkspaceSet::kWholeGrid
            : set == "regular"  ? kin::WorkspaceSet::kRegular
                                : kin::WorkspaceSet::kReachable;
    o.reading = reading == "inverse-sigma-max" ? kin::EffectiveLoadReading::kInverseSigmaMax
                : reading == "infinity-norm"   ? kin::EffectiveLoadReading::kInfinityNorm
                                               : kin::EffectiveLoadReading::kSigmaMinJ;
    o.singularity_margin = margin;
    return o;
  }
  json json_of() const {
    return json{{"step_deg", step_deg}, {"tilt_max_deg", tilt_max_deg}, {"phi_max_deg", phi_max_deg},
                {"weighting", weighting}, {"set", set}, {"reading", reading}, {"margin", margin}};
  }
};

int run_workspace(Io& io, const GeometryArgs& geo, const WorkspaceArgs& w) {
  auto kin = geo.kinematics();
  if (!kin) return report(io, kin.error());
  const kin::WorkspaceOptions opt = w.options();
  if (auto s = opt.validate(); !s) return report(io, CliError{kExitUsage, "workspace: " + s.error().message});
  auto r = kin::evaluate_workspace(**kin, opt);
  if (!r) return report(io, CliError{kExitUsage, "workspace: " + r.error().message});
  json j{{"robot", "spindle"},
         {"gci", r->gci},
         {"gmel", r->gmel},
         {"points", r->points},
         {"reachable", r->reachable},
         {"singular", r->singular},
         {"min_inverse_kappa", r->min_inverse_kappa},
         {"gmel_pose",
          {{"x", r->gmel_pose.x}, {"y", r->gmel_pose.y}, {"phi_deg", rad_to_deg(r->gmel_pose.phi_rad)}}},
         {"geometry", geometry_json((*kin)->geometry())},
         {"options", w.json_of()}};
  print_json(io, j);
  return kExitOk;
}

struct SweepArgs {
  GeometryArgs geo;
  WorkspaceArgs ws;
  kin::SweepOptions sweep;
};

int run_sweep(Io& io, const SweepArgs& a) {
  kin::SweepOptions opt = a.sweep;
  opt.workspace = a.ws.options();
  if (auto s = opt.validate(); !s) return report(io, CliError{kExitUsage, "sweep: " + s.error().message});
  SpindleGeometry base = a.geo.geometry();
  if (auto s = base.validate(); !s) return report(io, CliError{kExitUsage, "SPINDLE geometry: " + s.error().message});
  auto rows = kin::design_sweep(base, opt);
  if (!rows) return report(io, CliError{kExitUsage, "sweep: " + rows.error().message});
  io.out << "gamma1_deg,gamma2_deg,gci,gmel,points,reachable,singular\n";
  for (const kin::SweepRow& row : *rows) {
    io.out << num(row.gamma1_deg) << ',' << num(row.gamma2_deg) << ',' << num(row.result.gci) << ','
           << num(row.result.gmel) << ',' << row.result.points << ',' << row.result.reachable << ','
           << row.result.singular << '\n';
  }
  return kExitOk;
}

}  // namespace

void add_spindle_commands(CLI::App& parent, std::vector<Command>& commands) {
  CLI::App* sp = parent.add_subcommand("spindle", "SPINDLE 3-RRR spherical parallel manipulator");
  sp->require_subcommand(1);

  auto ik = std::make_shared<IkArgs>();
  CLI::App* ikc = sp->add_subcommand("ik", "inverse kinematics: pose -> motor angles (deg)");
  auto* pose = ikc->add_option("--pose", ik->pose, "X,Y,PHI_DEG: handle axis components x, y and phi [deg]");
  ikc->add_option("--seed", ik->seed, "T1,T2,T3: previous motor angles [deg]; per leg the nearest root (default home)");
  ikc->add_option("--mode", ik->mode, "working mode 0..7 instead of the root nearest the seed")
      ->check(CLI::Range(0, 7));
  auto* batch = ikc->add_flag("--batch", ik->batch, "read x,y,phi_deg lines on stdin, print t1_deg,t2_deg,t3_deg");
  pose->excludes(batch);
  ik->geo.add(*ikc);
  commands.push_back({ikc, [ik, pose, batch](Io& io) {
                        if (pose->count() == 0 && batch->count() == 0) {
                          return report(io, CliError{kExitUsage, "spindle ik: give --pose X,Y,PHI_DEG or --batch"});
                        }
                        return run_ik(io, *ik);
                      }});

  auto fk = std::make_shared<FkArgs>();
  CLI::App* fkc = sp->add_subcommand("fk", "forward kinematics: motor angles (deg) -> pose");
  auto* theta = fkc->add_option("--theta", fk->theta, "T1,T2,T3: motor angles [deg]");
  fkc->add_option("--seed", fk->seed, "X,Y,PHI_DEG: the assembly mode nearest this pose (default home)");
  auto* fbatch = fkc->add_flag("--batch", fk->batch,
                               "read t1_deg,t2_deg,t3_deg lines on stdin, print x,y,phi_deg: the first "
                               "line cold (nearest --seed), then warm-started from the previous pose "
                               "(cold again from it if the warm start fails)");
  theta->excludes(fbatch);
  fk->geo.add(*fkc);
  commands.push_back({fkc, [fk, theta, fbatch](Io& io) {
                        if (theta->count() == 0 && fbatch->count() == 0) {
                          return report(io, CliError{kExitUsage, "spindle fk: give --theta T1,T2,T3 or --batch"});
                        }
                        return run_fk(io, *fk);
                      }});

  auto geo = std::make_shared<GeometryArgs>();
  auto ws = std::make_shared<WorkspaceArgs>();
  CLI::App* wsc = sp->add_subcommand("workspace", "GCI and GMEL over the workspace grid (JSON)");
  geo->add(*wsc);
  ws->add(*wsc);
  commands.push_back({wsc, [geo, ws](Io& io) { return run_workspace(io, *geo, *ws); }});

  auto sw = std::make_shared<SweepArgs>();
  CLI::App* swc = sp->add_subcommand("sweep", "design sweep over gamma1 and gamma2 (Figure 4) as CSV");
  sw->geo.add(*swc, false);
  sw->ws.add(*swc);
  swc->add_option("--gamma1-min", sw->sweep.gamma1_min_deg, "[deg]")->capture_default_str();
  swc->add_option("--gamma1-max", sw->sweep.gamma1_max_deg, "[deg]")->capture_default_str();
  swc->add_option("--gamma1-step", sw->sweep.gamma1_step_deg, "[deg]")->capture_default_str();
  swc->add_option("--gamma2-min", sw->sweep.gamma2_min_deg, "[deg]")->capture_default_str();
  swc->add_option("--gamma2-max", sw->sweep.gamma2_max_deg, "[deg]")->capture_default_str();
  swc->add_option("--gamma2-step", sw->sweep.gamma2_step_deg, "[deg]")->capture_default_str();
  commands.push_back({swc, [sw](Io& io) { return run_sweep(io, *sw); }});
}

}  // namespace rehab::kincli
