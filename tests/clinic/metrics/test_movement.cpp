// Batch movement metrics against signals with known values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include "clinic/metrics/fft.hpp"
#include "clinic/metrics/movement.hpp"

namespace rm = rehab::metrics;
using std::numbers::pi;

namespace {

// Minimum-jerk reach of distance d over duration T along x (Flash & Hogan):
// x = d (10 tau^3 - 15 tau^4 + 6 tau^5), v = d/T (30 tau^2 - 60 tau^3 + 30 tau^4).
std::vector<double> min_jerk_speed(double d, double T, double fs) {
  const int n = static_cast<int>(std::lround(T * fs)) + 1;
  std::vector<double> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double tau = (i / fs) / T;
    v[static_cast<std::size_t>(i)] = d / T * (30 * tau * tau - 60 * tau * tau * tau + 30 * tau * tau * tau * tau);
  }
  return v;
}

std::vector<rm::MotionSample> min_jerk_reach(double d, double T, double fs) {
  std::vector<rm::MotionSample> s;
  const int n = static_cast<int>(std::lround(T * fs)) + 1;
  for (int i = 0; i < n; ++i) {
    const double t = i / fs, tau = t / T;
    rm::MotionSample m;
    m.t_s = t;
    m.actual_si = {d * (10 * std::pow(tau, 3) - 15 * std::pow(tau, 4) + 6 * std::pow(tau, 5)), 0.22, 0.0};
    m.reference_si = m.actual_si;
    m.velocity_si = {d / T * (30 * tau * tau - 60 * std::pow(tau, 3) + 30 * std::pow(tau, 4)), 0, 0};
    s.push_back(m);
  }
  return s;
}

// Independent SPARC: direct DFT of the needed bins, written from the paper's
// definition rather than from the library code.
double sparc_direct(const std::vector<double>& v, double fs) {
  const std::size_t n = v.size();
  std::size_t nfft = 1;
  while (nfft < n) nfft <<= 1;
  nfft <<= 4;
  const double df = fs / static_cast<double>(nfft);
  const auto kmax = static_cast<std::size_t>(10.0 / df);
  std::vector<double> mag(kmax + 1);
  for (std::size_t k = 0; k <= kmax; ++k) {
    std::complex<double> acc = 0;
    for (std::size_t i = 0; i < n; ++i) {
      acc += v[i] * std::polar(1.0, -2 * pi * static_cast<double>(k * i % nfft) / static_cast<double>(nfft));
    }
    mag[k] = std::abs(acc);
  }
  const double dc = mag[0];
  for (double& m : mag) m /= dc;
  std::size_t cut = 0;
  for (std::size_t k = 0; k <= kmax; ++k) {
    if (mag[k] >= 0.05) cut = k;
  }
  double arc = 0;
  for (std::size_t k = 1; k <= cut; ++k) {
    arc += std::hypot(1.0 / static_cast<double>(cut), mag[k] - mag[k - 1]);
  }
  return -arc;
}

}  // namespace

TEST(Fft, MatchesDirectDftAndRejectsNonPowerOfTwo) {
  std::vector<std::complex<double>> x(64);
  std::mt19937 rng(1);
  std::normal_distribution<double> g;
  for (auto& c : x) c = {g(rng), g(rng)};
  auto y = x;
  ASSERT_TRUE(rm::fft(y));
  for (std::size_t k = 0; k < x.size(); ++k) {
    std::complex<double> acc = 0;
    for (std::size_t n = 0; n < x.size(); ++n) acc += x[n] * std::polar(1.0, -2 * pi * double(k * n) / 64.0);
    EXPECT_NEAR(std::abs(acc - y[k]), 0.0, 1e-12) << k;
  }
  std::vector<std::complex<double>> bad(48, 1.0);
  EXPECT_FALSE(rm::fft(bad));
  EXPECT_EQ(bad[0], std::complex<double>(1.0));
}

// 4096 points: stages whose twiddles span several of fft()'s chunks of 64.
TEST(Fft, MatchesDirectDftOverSeveralTwiddleChunks) {
  constexpr std::size_t n = 4096;
  std::vector<std::complex<double>> x(n);
  std::mt19937 rng(2);
  std::normal_distribution<double> g;
  for (auto& c : x) c = {g(rng), g(rng)};
  auto y = x;
  ASSERT_TRUE(rm::fft(y));
  double worst = 0;
  for (std::size_t k = 0; k < n; k += 7) {
    std::complex<double> acc = 0;
    for (std::size_t i = 0; i < n; ++i)
      acc += x[i] * std::polar(1.0, -2 * pi * static_cast<double>(k * i % n) / static_cast<double>(n));
    worst = std::max(worst, std::abs(acc - y[k]));
  }
  EXPECT_LT(worst, 1e-9);
}

// Closed form: for a minimum-jerk speed profile, T^3/v_peak^2 * int (d2v/dt2)^2 dt
// = 720 / 1.875^2 = 204.8, independent of d and T, so LDLJ = -ln(204.8) = -5.3220.
TEST(Ldlj, MinimumJerkMatchesClosedForm) {
  const double expected = -std::log(720.0 / (1.875 * 1.875));
  EXPECT_NEAR(expected, -5.32203, 1e-5);
  for (double T : {0.8, 1.0, 2.5}) {
    for (double d : {0.05, 0.3}) {
      const auto v = min_jerk_speed(d, T, 1000.0);
      EXPECT_NEAR(rm::log_dimensionless_jerk(v, 1000.0), expected, 2e-4) << T << " " << d;
    }
  }
  // Coarse sampling (100 Hz, the ULRR force rate) still within 1e-2.
  EXPECT_NEAR(rm::log_dimensionless_jerk(min_jerk_speed(0.2, 1.0, 100.0), 100.0), expected, 1e-2);
}

TEST(Ldlj, UndefinedInputsGiveNaN) {
  EXPECT_TRUE(std::isnan(rm::log_dimensionless_jerk(std::vector<double>{1, 2}, 100)));
  EXPECT_TRUE(std::isnan(rm::log_dimensionless_jerk(std::vector<double>(50, 0.0), 100)));
}

// SPARC of a single minimum-jerk reach. Our careful computation (direct DFT,
// threshold 0.05, fc_max 10 Hz, pad level 4) gives -1.402; the value is the
// same for any duration and amplitude (the paper's invariance property).
TEST(Sparc, MinimumJerkReach) {
  const auto v = min_jerk_speed(0.2, 1.0, 1000.0);
  const double s = rm::sparc(v, 1000.0);
  EXPECT_NEAR(s, sparc_direct(v, 1000.0), 1e-9);
  EXPECT_NEAR(s, -1.402, 0.005);
  // Amplitude and duration invariance (within the frequency-grid quantisation).
  EXPECT_NEAR(rm::sparc(min_jerk_speed(0.05, 1.0, 1000.0), 1000.0), s, 1e-9);
  EXPECT_NEAR(rm::sparc(min_jerk_speed(0.2, 2.0, 1000.0), 1000.0), s, 0.01);
  EXPECT_NEAR(rm::sparc(min_jerk_speed(0.2, 0.6, 500.0), 500.0), s, 0.01);
}

TEST(Sparc, TwoSubmovementsAreLessSmoothThanOne) {
  // Two overlapping minimum-jerk submovements: more negative SPARC.
  const auto a = min_jerk_speed(0.1, 1.0, 1000.0);
  std::vector<double> v(1601, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i) {
    v[i] += a[i];
    v[i + 600] += a[i];
  }
  EXPECT_LT(rm::sparc(v, 1000.0), rm::sparc(a, 1000.0) - 0.3);
}

TEST(Sparc, UndefinedInputs) {
  EXPECT_TRUE(std::isnan(rm::sparc(std::vector<double>(100, 0.0), 1000.0)));  // no movement
  EXPECT_TRUE(std::isnan(rm::sparc(std::vector<double>{1.0}, 1000.0)));
  EXPECT_TRUE(std::isnan(rm::sparc(std::vector<double>{1.0, NAN, 1.0}, 1000.0)));
}

TEST(Sparc, LongProfilesStayBoundedAndConsistent) {
  // 200 s at 1 kHz with a 2^16 FFT budget: padding is dropped and the profile
  // decimated; a periodic profile keeps a finite, negative SPARC.
  std::vector<double> v(200000);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = 0.1 + 0.05 * std::sin(2 * pi * 0.2 * double(i) / 1000.0);
  rm::MetricOptions o;
  o.sparc_max_fft = std::size_t{1} << 16;
  const double s = rm::sparc(v, 1000.0, o);
  EXPECT_TRUE(std::isfinite(s));
  EXPECT_LT(s, 0.0);
}

TEST(VelocityPeaks, SineSpeedHasTwoPeaksPerPeriod) {
  // x = A (1 - cos wt): speed A w |sin wt| has two peaks per period.
  std::vector<double> v;
  for (int i = 0; i <= 5000; ++i) v.push_back(std::fabs(std::sin(2 * pi * i / 1000.0)));
  EXPECT_EQ(rm::count_velocity_peaks(v, 0.05), 10u);
  EXPECT_EQ(rm::count_velocity_peaks(std::vector<double>(100, 0.0), 0.0), 0u);
  EXPECT_EQ(rm::count_velocity_peaks(min_jerk_speed(0.2, 1, 1000), 0.01), 1u);
}

namespace {
std::vector<rm::MotionSample> sine_motion(double amp, double freq, double periods, double fs, double noise,
                                          double offset) {
  std::mt19937 rng(42);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<rm::MotionSample> s;
  const double w = 2 * pi * freq;
  const int n = static_cast<int>(std::lround(periods / freq * fs)) + 1;
  double nv = 0.0;
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    rm::MotionSample m;
    m.t_s = t;
    m.reference_si = {amp * (1 - std::cos(w * t)), 0.3, 0.0};
    m.actual_si = {m.reference_si[0] + offset, 0.3, 0.0};
    // Low-pass noise (first order, ~20 Hz) on the velocity, as a shaky hand.
    nv += 0.12 * (g(rng) - nv);
    // Tremor-like disturbance: a 6 Hz oscillation plus band-limited noise.
    m.velocity_si = {amp * w * (std::sin(w * t) + noise * (0.25 * std::sin(2 * pi * 6.0 * t) + nv)), 0, 0};
    m.force_N = {3.0, 4.0, 0.0};  // |F| = 5 N
    m.torque_Nm = {0.0, 0.0, -0.5};
    s.push_back(m);
  }
  return s;
}
}  // namespace

TEST(ComputeMetrics, SineWithOffsetHasAnalyticValues) {
  const double amp = 0.05, f = 0.5, fs = 1000.0, offset = 0.002;
  const auto s = sine_motion(amp, f, 4, fs, 0.0, offset);
  const auto m = rm::compute_metrics(s, 4);
  EXPECT_EQ(m.samples, s.size());
  EXPECT_EQ(m.repetitions_completed, 4u);
  // Constant offset between reference and actual: MD = RMSD = offset.
  EXPECT_NEAR(m.tracking_md_si[0], offset, 1e-12);
  EXPECT_NEAR(m.tracking_rmsd_si[0], offset, 1e-12);
  EXPECT_EQ(m.tracking_md_si[1], 0.0);
  // ROM = 2 A on x; y constant.
  EXPECT_NEAR(m.rom_si[0], 2 * amp, 1e-9);
  EXPECT_NEAR(m.min_si[0], offset, 1e-9);
  EXPECT_NEAR(m.max_si[0], 2 * amp + offset, 1e-9);
  EXPECT_NEAR(m.rom_si[1], 0.0, 1e-15);
  // Path length: 4 periods of 4 A each; mean speed = 4 A f.
  EXPECT_NEAR(m.path_length_si, 16 * amp, 1e-6);
  EXPECT_NEAR(m.peak_speed_si, amp * 2 * pi * f, 1e-6);
  EXPECT_EQ(m.velocity_peaks, 8u);
  EXPECT_NEAR(m.force_mean_N, 5.0, 1e-12);
  EXPECT_NEAR(m.force_peak_N, 5.0, 1e-12);
  EXPECT_NEAR(m.force_rms_N, 5.0, 1e-12);
  EXPECT_NEAR(m.torque_peak_Nm, 0.5, 1e-12);
  // The speed dips below 5 % of peak only near t = 0 and the end.
  const double cut_t = std::asin(0.05) / (2 * pi * f);
  EXPECT_NEAR(m.movement_time_s, 8.0 - 2 * cut_t, 2e-3);
  // Path inside the window misses A (1 - cos(w t_c)) at each end.
  const double w = 2 * pi * f;
  const double path_w = 16 * amp - 2 * amp * (1 - std::cos(w * cut_t));
  EXPECT_NEAR(m.mean_speed_si, path_w / (8.0 - 2 * cut_t), 5e-5);
  EXPECT_TRUE(std::isfinite(m.sparc));
  EXPECT_TRUE(std::isfinite(m.log_dimensionless_jerk));
}

TEST(ComputeMetrics, NoiseMakesSparcMoreNegativeAndAddsPeaks) {
  // Half a period of x = A (1 - cos wt): one smooth bell-shaped reach.
  const auto clean = rm::compute_metrics(sine_motion(0.05, 0.5, 0.5, 1000, 0.0, 0.0), 1);
  const auto noisy = rm::compute_metrics(sine_motion(0.05, 0.5, 0.5, 1000, 0.6, 0.0), 1);
  std::printf("half-sine reach: SPARC clean %.4f noisy %.4f, peaks %u -> %u, LDLJ %.3f -> %.3f\n", clean.sparc,
              noisy.sparc, clean.velocity_peaks, noisy.velocity_peaks, clean.log_dimensionless_jerk,
              noisy.log_dimensionless_jerk);
  EXPECT_EQ(clean.velocity_peaks, 1u);
  EXPECT_LT(noisy.sparc, clean.sparc - 0.2);
  EXPECT_GT(noisy.velocity_peaks, clean.velocity_peaks);
  EXPECT_LT(noisy.log_dimensionless_jerk, clean.log_dimensionless_jerk);
}

TEST(ComputeMetrics, MinimumJerkReach) {
  const auto s = min_jerk_reach(0.2, 1.0, 1000.0);
  const auto m = rm::compute_metrics(s, 1);
  EXPECT_NEAR(m.path_length_si, 0.2, 1e-6);
  EXPECT_NEAR(m.peak_speed_si, 1.875 * 0.2, 1e-6);
  EXPECT_NEAR(m.rom_si[0], 0.2, 1e-9);
  EXPECT_EQ(m.velocity_peaks, 1u);
  EXPECT_NEAR(m.sparc, -1.402, 0.01);
  // LDLJ over the 5 %-onset window [tau_a, 1 - tau_a] of the analytic profile,
  // where 30 tau^2 (1 - tau)^2 = 0.05 * 1.875.
  const double q = std::sqrt(0.05 * 1.875 / 30.0);
  const double ta = (1 - std::sqrt(1 - 4 * q)) / 2, tb = 1 - ta;
  double integral = 0;  // int (60 - 360 tau + 360 tau^2)^2 dtau, Simpson
  const int n = 20000;
  for (int i = 0; i <= n; ++i) {
    const double tau = ta + (tb - ta) * i / n;
    const double g = 60 - 360 * tau + 360 * tau * tau;
    integral += (i == 0 || i == n ? 1 : (i % 2 ? 4 : 2)) * g * g;
  }
  integral *= (tb - ta) / n / 3;
  const double expected = -std::log(std::pow(tb - ta, 3) / (1.875 * 1.875) * integral);
  EXPECT_NEAR(m.log_dimensionless_jerk, expected, 0.02);
  EXPECT_EQ(m.tracking_md_si[0], 0.0);
}

TEST(ComputeMetrics, PauseIsNotIntegratedAcross) {
  auto s = sine_motion(0.05, 0.5, 2, 1000, 0.0, 0.0);
  const auto full = rm::compute_metrics(s, 0);
  // Shift the second half by 30 s, as a pause with no samples would.
  for (std::size_t i = s.size() / 2; i < s.size(); ++i) s[i].t_s += 30.0;
  const auto paused = rm::compute_metrics(s, 0);
  EXPECT_NEAR(paused.path_length_si, full.path_length_si, 1e-3 * full.path_length_si + 1e-6);
}

TEST(ComputeMetrics, EmptyAndSingleSampleAreUndefined) {
  const auto e = rm::compute_metrics({}, 0);
  EXPECT_EQ(e.samples, 0u);
  EXPECT_TRUE(std::isnan(e.tracking_md_si[0]));
  EXPECT_TRUE(std::isnan(e.sparc));
  EXPECT_TRUE(std::isnan(e.force_mean_N));
  std::vector<rm::MotionSample> one(1);
  const auto o = rm::compute_metrics(one, 0);
  EXPECT_EQ(o.samples, 1u);
  EXPECT_TRUE(std::isnan(o.path_length_si));
  EXPECT_TRUE(std::isnan(o.sparc));
}
