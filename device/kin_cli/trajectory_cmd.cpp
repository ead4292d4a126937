// rehab-kin trajectory ulrr <exercise>: the sampled exercise path as CSV.
#include <memory>
#include <ostream>

#include <CLI/CLI.hpp>

#include "device/core/units.hpp"
#include "device/kinematics/trajectory.hpp"
#include "device/kinematics/ulrr.hpp"
#include "device/kin_cli/cli.hpp"

namespace rehab::kincli {

namespace {

struct TrajectoryArgs {
  std::string exercise;
  double rate_hz = 100.0;  // the paper's 100 Hz
  double speed_mm_s = 100.0;
  double accel_mm_s2 = m_to_mm(kin::TrajectoryOptions{}.accel_max_m_s2);
  double jerk_mm_s3 = m_to_mm(kin::TrajectoryOptions{}.jerk_max_m_s3);
  int laps = 1;
  bool joints = false;
};

int run_trajectory(Io& io, const TrajectoryArgs& a) {
  const auto exercise = kin::parse_ulrr_exercise(a.exercise);
  if (!exercise) return report(io, CliError{kExitUsage, "unknown exercise '" + a.exercise + "'"});
  kin::TrajectoryOptions opt;
  opt.speed_m_s = mm_to_m(a.speed_mm_s);
  opt.accel_max_m_s2 = mm_to_m(a.accel_mm_s2);
  opt.jerk_max_m_s3 = mm_to_m(a.jerk_mm_s3);
  opt.laps = a.laps;
  // Options first, so that a bad value is named before any sampling.
  if (auto s = opt.validate(); !s) return report(io, CliError{kExitUsage, s.error().message});
  auto traj = kin::make_ulrr_trajectory(*exercise, opt);
  if (!traj) return report(io, CliError{kExitUsage, traj.error().message});
  auto samples = traj->sample_at_rate(a.rate_hz);
  if (!samples) return report(io, CliError{kExitUsage, "--rate-hz: " + samples.error().message});

  const kin::UlrrKinematics ulrr;
  io.out << "t_s,x_mm,y_mm,vx_mm_s,vy_mm_s" << (a.joints ? ",t1_deg,t2_deg" : "") << '\n';
  for (const kin::TrajectorySample& s : *samples) {
    io.out << num(s.t_s) << ',' << num(m_to_mm(s.p_m.x())) << ',' << num(m_to_mm(s.p_m.y())) << ','
           << num(m_to_mm(s.v_m_s.x())) << ',' << num(m_to_mm(s.v_m_s.y()));
    if (a.joints) {
      const auto th = ulrr.inverse(s.p_m);
      if (!th) {
        io.out.flush();
        return report(io, CliError{kExitUnreachable, "trajectory point unreachable: " + kin::describe(th.error())});
      }
      io.out << ',' << num(rad_to_deg((*th)[0])) << ',' << num(rad_to_deg((*th)[1]));
    }
    io.out << '\n';
  }
  io.out.flush();
  return kExitOk;
}

}  // namespace

void add_trajectory_commands(CLI::App& parent, std::vector<Command>& commands) {
  CLI::App* tr = parent.add_subcommand("trajectory", "sampled exercise trajectories (CSV)");
  tr->require_subcommand(1);
  auto a = std::make_shared<TrajectoryArgs>();
  CLI::App* ur = tr->add_subcommand(
      "ulrr",
      "ULRR exercises of section 4.1, all from (0, 220) mm, counter-clockwise: square, circle "
      "(passive), arc, eight (lemniscate of Bernoulli), coop-circle (cooperative)");
  ur->add_option("exercise", a->exercise, "square | circle | arc | eight | coop-circle")
      ->required()
      ->check(CLI::IsMember({"square", "circle", "arc", "eight", "coop-circle"}));
  ur->add_option("--rate-hz", a->rate_hz, "sample rate (0, 100000] Hz")->capture_default_str();
  ur->add_option("--speed-mm-s", a->speed_mm_s, "path speed (0, 1000] mm/s; straight lines cruise at it")
      ->capture_default_str();
  ur->add_option("--accel-mm-s2", a->accel_mm_s2, "bound on |acceleration| [mm/s^2]")->capture_default_str();
  ur->add_option("--jerk-mm-s3", a->jerk_mm_s3, "bound on the tangential jerk [mm/s^3]")->capture_default_str();
  ur->add_option("--laps", a->laps, "repetitions of the loop 1..1000")->capture_default_str();
  ur->add_flag("--joints", a->joints, "append the drive angles t1_deg,t2_deg (ULRR inverse solution)");
  commands.push_back({ur, [a](Io& io) { return run_trajectory(io, *a); }});
}

}  // namespace rehab::kincli
