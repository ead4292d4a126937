// SPINDLE kinematics benchmarks (foundation issue).
//
// Baseline, measured in the same run: the same FK equations in the same
// (x, y, phi) parameterisation, solved by Eigen's HybridNonLinearSolver::hybrd1
// (MINPACK hybrd with a finite-difference Jacobian, the family of MATLAB's
// fsolve the paper used), seeded with the previous pose, to the same residual
// tolerance (1e-12). After the Google Benchmark table, the program prints
// each target against its baseline.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <string>
#include <vector>

#include <unsupported/Eigen/NonLinearOptimization>

#include "device/kinematics/spindle.hpp"
#include "device/kinematics/workspace.hpp"

namespace {

using namespace rehab::kin;
constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr int kPoses = 10000;

// With --benchmark_repetitions: the least disturbed repetition, beside
// Google Benchmark's mean, median and stddev.
double min_of(const std::vector<double>& v) { return v.empty() ? 0.0 : *std::min_element(v.begin(), v.end()); }

// A 10 s ADL-like motion sampled at 1 kHz: tilt up to 40 deg while the
// handle axis circles twice and the handle turns +-60 deg.
struct TrajectoryData {
  std::vector<SpindlePose> poses;
  std::vector<JointAngles> theta;
  TrajectoryData() {
    const SpindleKinematics k;
    JointAngles seed = JointAngles::Zero();
    for (int i = 0; i < kPoses; ++i) {
      const double t = i / static_cast<double>(kPoses);
      const double tilt = 40.0 * kDeg * std::sin(3.14159265358979323846 * t);
      const double az = 4.0 * 3.14159265358979323846 * t;
      const SpindlePose p{std::sin(tilt) * std::cos(az), std::sin(tilt) * std::sin(az),
                          60.0 * kDeg * std::sin(6.0 * 3.14159265358979323846 * t)};
      const auto th = k.inverse(p, seed);
      if (!th) std::abort();
      seed = *th;
      poses.push_back(p);
      theta.push_back(*th);
    }
  }
};
const TrajectoryData& traj() {
  static const TrajectoryData d;
  return d;
}

void BM_SpindleIK(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  std::size_t i = 0;
  JointAngles seed = d.theta[0];
  for (auto _ : st) {
    auto th = k.inverse(d.poses[i], seed);
    benchmark::DoNotOptimize(th);
    seed = *th;
    i = (i + 1) % d.poses.size();
  }
}
BENCHMARK(BM_SpindleIK);

// The control loop's FK: SpindleFkTracker along the 10,000-pose trajectory.
void BM_SpindleFkWarmTracker(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  SpindleFkTracker tr(k);
  std::size_t i = 0;
  int iters = 0;
  tr.reset(rotation_from_pose(d.poses[0]));
  for (auto _ : st) {
    auto fk = tr.update(d.theta[i]);
    if (!fk) st.SkipWithError("tracker failed");
    iters += fk->iterations;
    benchmark::DoNotOptimize(fk);
    if (++i == d.theta.size()) {
      i = 0;
      tr.reset(rotation_from_pose(d.poses[0]));
    }
  }
  st.counters["newton_steps"] = benchmark::Counter(iters, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_SpindleFkWarmTracker)->ComputeStatistics("min", min_of);

// Plain Newton: forward() seeded with the previous rotation, no predictor.
void BM_SpindleFkPlainNewton(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  Mat3 R = rotation_from_pose(d.poses[0]);
  std::size_t i = 0;
  for (auto _ : st) {
    auto fk = k.forward(d.theta[i], R);
    if (!fk) st.SkipWithError("newton failed");
    R = fk->rotation;
    benchmark::DoNotOptimize(fk);
    if (++i == d.theta.size()) {
      i = 0;
      R = rotation_from_pose(d.poses[0]);
    }
  }
}
BENCHMARK(BM_SpindleFkPlainNewton)->ComputeStatistics("min", min_of);

// Baseline: hybrd1 on f(x, y, phi) = w_i . v_i - cos(alpha2).
struct PoseFunctor {
  using Scalar = double;
  using InputType = Eigen::VectorXd;
  using ValueType = Eigen::VectorXd;
  using JacobianType = Eigen::MatrixXd;
  enum { InputsAtCompileTime = Eigen::Dynamic, ValuesAtCompileTime = Eigen::Dynamic };
  const SpindleKinematics* k;
  JointAngles theta;
  int inputs() const { return 3; }
  int values() const { return 3; }
  int operator()(const Eigen::VectorXd& x, Eigen::VectorXd& f) const {
    const Vec3 r = k->residuals(theta, rotation_from_pose({x[0], x[1], x[2]}));
    f = r;
    return 0;
  }
};

void BM_SpindleFkHybrd1Baseline(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  Eigen::VectorXd x(3);
  x << d.poses[0].x, d.poses[0].y, d.poses[0].phi_rad;
  std::size_t i = 0;
  int worse = 0;
  for (auto _ : st) {
    PoseFunctor f{&k, d.theta[i]};
    Eigen::HybridNonLinearSolver<PoseFunctor> solver(f);
    // hybrd1's tolerance is on the step; restart until the residual meets
    // the same 1e-12 the tracker must meet (rarely more than one call).
    Eigen::VectorXd r(3);
    for (int restart = 0; restart < 4; ++restart) {
      solver.hybrd1(x, 1e-12);
      f(x, r);
      if (r.cwiseAbs().maxCoeff() <= 1e-12) break;
      if (restart == 0) ++worse;
    }
    benchmark::DoNotOptimize(x);
    if (++i == d.theta.size()) {
      i = 0;
      x << d.poses[0].x, d.poses[0].y, d.poses[0].phi_rad;
    }
  }
  st.counters["restarted"] = benchmark::Counter(worse, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_SpindleFkHybrd1Baseline)->ComputeStatistics("min", min_of);

// The same two solvers paired in time: the tracker and the baseline (the
// body of BM_SpindleFkHybrd1Baseline, unchanged) take turns over the same
// 500-pose blocks of the path, each block's thread CPU time booked to its
// solver. On a machine shared with builds the load changes within seconds;
// two benchmarks run one after the other see different loads, a pair of
// blocks 2 ms apart sees the same. Counter "speedup": baseline time over
// tracker time, summed over the run.
double thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e9 + static_cast<double>(ts.tv_nsec);
}

void BM_SpindleFkPairedSpeedup(benchmark::State& st) {
  constexpr std::size_t kBlock = 500;
  const SpindleKinematics k;
  const auto& d = traj();
  SpindleFkTracker tr(k);
  tr.reset(rotation_from_pose(d.poses[0]));
  Eigen::VectorXd x(3);
  x << d.poses[0].x, d.poses[0].y, d.poses[0].phi_rad;
  double ns_tracker = 0.0, ns_hybrd1 = 0.0;
  std::size_t start = 0;
  for (auto _ : st) {
    const double t0 = thread_cpu_ns();
    for (std::size_t i = start; i < start + kBlock; ++i) {
      auto fk = tr.update(d.theta[i]);
      if (!fk) st.SkipWithError("tracker failed");
      benchmark::DoNotOptimize(fk);
    }
    const double t1 = thread_cpu_ns();
    for (std::size_t i = start; i < start + kBlock; ++i) {
      PoseFunctor f{&k, d.theta[i]};
      Eigen::HybridNonLinearSolver<PoseFunctor> solver(f);
      Eigen::VectorXd r(3);
      for (int restart = 0; restart < 4; ++restart) {
        solver.hybrd1(x, 1e-12);
        f(x, r);
        if (r.cwiseAbs().maxCoeff() <= 1e-12) break;
      }
      benchmark::DoNotOptimize(x);
    }
    const double t2 = thread_cpu_ns();
    ns_tracker += t1 - t0;
    ns_hybrd1 += t2 - t1;
    start += kBlock;
    if (start + kBlock > d.theta.size()) {
      start = 0;
      tr.reset(rotation_from_pose(d.poses[0]));
      x << d.poses[0].x, d.poses[0].y, d.poses[0].phi_rad;
    }
  }
  const double n = static_cast<double>(st.iterations()) * static_cast<double>(kBlock);
  st.counters["tracker_ns"] = ns_tracker / n;
  st.counters["hybrd1_ns"] = ns_hybrd1 / n;
  st.counters["speedup"] = ns_tracker > 0.0 ? ns_hybrd1 / ns_tracker : 0.0;
}
BENCHMARK(BM_SpindleFkPairedSpeedup)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);

void BM_SpindleFkColdStart(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  std::size_t i = 0;
  for (auto _ : st) {
    auto fk = k.forward_cold(d.theta[i], SpindlePose{});
    benchmark::DoNotOptimize(fk);
    i = (i + 997) % d.theta.size();
  }
}
BENCHMARK(BM_SpindleFkColdStart);

void BM_SpindleJacobianKappa(benchmark::State& st) {
  const SpindleKinematics k;
  const auto& d = traj();
  std::vector<Mat3> R;
  for (const auto& p : d.poses) R.push_back(rotation_from_pose(p));
  std::size_t i = 0;
  for (auto _ : st) {
    auto J = k.jacobian(d.theta[i], R[i]);
    benchmark::DoNotOptimize(J);
    i = (i + 1) % d.theta.size();
  }
}
BENCHMARK(BM_SpindleJacobianKappa);

void BM_SpindleWorkspace6840(benchmark::State& st) {
  const SpindleKinematics k;
  for (auto _ : st) {
    auto r = evaluate_workspace(k);
    benchmark::DoNotOptimize(r);
  }
  st.SetLabel("GCI+GMEL over the default grid");
}
BENCHMARK(BM_SpindleWorkspace6840)->Unit(benchmark::kMillisecond);

// Keeps every run's CPU time per iteration for the comparison table, under
// its full name (with --benchmark_repetitions: "BM_x_median", "BM_x_min", ...).
class Collector : public benchmark::ConsoleReporter {
 public:
  std::map<std::string, double> ns;
  std::map<std::string, double> speedup;  // BM_SpindleFkPairedSpeedup's counter
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (r.aggregate_unit == benchmark::StatisticUnit::kPercentage) continue;  // cv
      const double mult = r.time_unit == benchmark::kMillisecond ? 1e6
                          : r.time_unit == benchmark::kMicrosecond ? 1e3 : 1.0;
      // CPU time: on a shared machine wall time includes preemption.
      ns[r.benchmark_name()] = r.GetAdjustedCPUTime() * mult;
      if (const auto it = r.counters.find("speedup"); it != r.counters.end())
        speedup[r.benchmark_name()] = it->second.value;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  Collector rep;
  benchmark::RunSpecifiedBenchmarks(&rep);
  // One run: the plain names; with repetitions: the median (and the min,
  // the least disturbed repetition on a shared machine) of each.
  const auto get = [&](const std::string& n, const char* stat) {
    if (const auto it = rep.ns.find(n + "_" + stat); it != rep.ns.end()) return it->second;
    const auto it = rep.ns.find(n);
    return it != rep.ns.end() ? it->second : 0.0;
  };
  const bool repeated = rep.ns.count("BM_SpindleFkHybrd1Baseline_median") > 0;
  std::printf("\n== targets against the baseline of this run (CPU time%s) ==\n",
              repeated ? "; median of the repetitions, [min]" : "");
  for (const char* stat : {"median", "min"}) {
    if (std::string(stat) == "min" && !repeated) break;
    const double hy = get("BM_SpindleFkHybrd1Baseline", stat);
    const double tr = get("BM_SpindleFkWarmTracker", stat);
    const double nw = get("BM_SpindleFkPlainNewton", stat);
    const char* tag = std::string(stat) == "min" ? " [min]" : "";
    if (hy > 0 && tr > 0)
      std::printf("FK warm (tracker)   %8.1f ns  vs hybrd1 %8.1f ns: %5.1fx faster (target 50x)%s\n", tr, hy,
                  hy / tr, tag);
    if (hy > 0 && nw > 0)
      std::printf("FK plain Newton     %8.1f ns  vs hybrd1 %8.1f ns: %5.1fx faster%s\n", nw, hy, hy / nw, tag);
  }
  for (const char* stat : {"median", "min"}) {
    const std::string n = "BM_SpindleFkPairedSpeedup";
    auto it = rep.speedup.find(n + "_" + stat);
    if (it == rep.speedup.end() && std::string(stat) == "median") it = rep.speedup.find(n);
    if (it != rep.speedup.end())
      std::printf("FK warm, paired     tracker and hybrd1 in alternate 500-pose blocks: %5.1fx faster (target 50x)%s\n",
                  it->second, std::string(stat) == "min" ? " [worst repetition]" : "");
  }
  if (get("BM_SpindleIK", "median") > 0)
    std::printf("IK, all three legs  %8.1f ns  (target < 500 ns)\n", get("BM_SpindleIK", "median"));
  if (get("BM_SpindleWorkspace6840", "median") > 0)
    std::printf("workspace 6840 pts  %8.2f ms  (target < 20 ms)\n", get("BM_SpindleWorkspace6840", "median") / 1e6);
  benchmark::Shutdown();
  return 0;
}
