#include "device/control/adl_profiles.hpp"

#include <algorithm>
#include <cmath>

#include "device/core/units.hpp"

namespace rehab::control {
namespace {

constexpr double kTwoPi = 2.0 * kPi;
constexpr double kAltNorm = 1.299038105676658;  // 3 sqrt(3) / 4: max of sin x - sin(2x)/2

// Shape function f(s) and its derivatives with respect to s.
struct Shape {
  double f, df, ddf;
};

Shape out_and_back(double s) {
  const double x = kTwoPi * s;
  return {0.5 * (1.0 - std::cos(x)), 0.5 * kTwoPi * std::sin(x), 0.5 * kTwoPi * kTwoPi * std::cos(x)};
}

Shape alternating(double s) {
  const double x = kTwoPi * s;
  const double f = std::sin(x) - 0.5 * std::sin(2.0 * x);
  const double df = kTwoPi * (std::cos(x) - std::cos(2.0 * x));
  const double ddf = kTwoPi * kTwoPi * (-std::sin(x) + 2.0 * std::sin(2.0 * x));
  return {f / kAltNorm, df / kAltNorm, ddf / kAltNorm};
}

}  // namespace

double smoothstep5(double u) noexcept {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
}

std::string_view to_string(AdlTask t) noexcept {
  switch (t) {
    case AdlTask::kNone: return "none";
    case AdlTask::kJar: return "jar";
    case AdlTask::kLadle: return "ladle";
    case AdlTask::kPitcher: return "pitcher";
    case AdlTask::kBook: return "book";
    case AdlTask::kCup: return "cup";
    case AdlTask::kScrewdriver: return "screwdriver";
  }
  return "none";
}

std::optional<AdlTask> parse_adl_task(std::string_view name) noexcept {
  for (std::uint8_t i = 0; i < kAdlTaskCount; ++i) {
    const auto t = static_cast<AdlTask>(i);
    if (to_string(t) == name) return t;
  }
  return std::nullopt;
}

AdlProfile adl_preset(AdlTask t) noexcept {
  const contract::AdlMotion m = contract::adl_motion(t);
  AdlProfile p;
  p.task = t;
  p.shape = m.shape;
  p.amplitude_rad = m.amplitude_rad;
  p.period_s = m.period_s;
  return p;
}

double AdlProfile::main_amplitude_rad() const noexcept {
  return contract::main_amplitude_rad({shape, amplitude_rad, period_s});
}

double AdlProfile::peak_speed_rad_s() const noexcept {
  return contract::peak_speed_rad_s({shape, amplitude_rad, period_s});
}

AdlProfile adl_scaled(AdlTask t, double amplitude_rad, double peak_speed_rad_s,
                      std::uint32_t repetitions) noexcept {
  AdlProfile p = adl_preset(t);
  const double a0 = p.main_amplitude_rad();
  if (amplitude_rad > 0.0 && a0 > 0.0) {
    const double k = amplitude_rad / a0;
    for (double& a : p.amplitude_rad) a *= k;
  }
  if (peak_speed_rad_s > 0.0) {
    const double v0 = p.peak_speed_rad_s();
    if (v0 > 0.0) p.period_s *= v0 / peak_speed_rad_s;
  }
  p.repetitions = repetitions;
  return p;
}

ReferenceSample sample(const AdlProfile& p, double t_s) noexcept {
  ReferenceSample r;
  if (p.period_s <= 0.0) return r;
  double t = std::max(0.0, t_s);
  bool ended = false;
  if (p.repetitions > 0 && t >= p.duration_s()) {
    t = p.duration_s();
    ended = true;
  }
  const double T = p.period_s;
  const double w = 1.0 / T;  // ds/dt
  const double s = t / T - std::floor(t / T);
  switch (p.shape) {
    case AdlShape::kOutAndBack:
    case AdlShape::kAlternating: {
      // At the end of the last repetition s wraps to 0: f(0) = 0 = f(1), at rest.
      const Shape f = p.shape == AdlShape::kOutAndBack ? out_and_back(s) : alternating(s);
      for (std::size_t i = 0; i < 3; ++i) {
        r.q[i] = p.amplitude_rad[i] * f.f;
        r.qd[i] = ended ? 0.0 : p.amplitude_rad[i] * f.df * w;
        r.qdd[i] = ended ? 0.0 : p.amplitude_rad[i] * f.ddf * w * w;
      }
      break;
    }
    case AdlShape::kCircular: {
      // Envelope e(t): 0 -> 1 over the first period, 1 -> 0 over the last.
      double e = smoothstep5(t / T), de = 0.0, dde = 0.0;
      {
        const double u = t / T;
        if (u < 1.0) {
          de = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T;
          dde = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T);
        }
      }
      if (p.repetitions > 0) {
        const double u = (p.duration_s() - t) / T;
        if (u < 1.0) {
          // Product with the falling edge (only differs from 1 in the last period).
          const double e2 = smoothstep5(u);
          const double de2 = -30.0 * u * u * (1.0 - u) * (1.0 - u) / T;
          const double dde2 = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T);
          const double ne = e * e2, nde = de * e2 + e * de2, ndde = dde * e2 + 2.0 * de * de2 + e * dde2;
          e = ne;
          de = nde;
          dde = ndde;
        }
      }
      const double A = p.amplitude_rad[0];
      const double x = kTwoPi * t / T;
      const double om = kTwoPi / T;
      const double c = std::cos(x), sn = std::sin(x);
      // a = A e (c, s): product rule.
      r.q[0] = A * e * c;
      r.q[1] = A * e * sn;
      r.qd[0] = A * (de * c - e * om * sn);
      r.qd[1] = A * (de * sn + e * om * c);
      r.qdd[0] = A * (dde * c - 2.0 * de * om * sn - e * om * om * c);
      r.qdd[1] = A * (dde * sn + 2.0 * de * om * c - e * om * om * sn);
      if (ended) r.qd = r.qdd = Axes{};
      break;
    }
  }
  return r;
}

AdmittanceParams adl_object_preset(AdlTask t) noexcept {
  const contract::AdlObject o = contract::adl_object(t);
  AdmittanceParams a;
  a.inertia = o.inertia_kgm2;
  a.damping = o.damping_Nms_rad;
  a.stiffness = o.stiffness_Nm_rad;
  a.object_axis = o.object_axis;
  return a;
}

QuinticMove QuinticMove::make(const Axes& q0, const Axes& v0, const Axes& a0, const Axes& q1,
                              double T) noexcept {
  QuinticMove m;
  m.duration_s = T;
  if (T <= 0.0) {
    m.c0 = q1;
    return m;
  }
  const double T2 = T * T, T3 = T2 * T, T4 = T3 * T, T5 = T4 * T;
  for (std::size_t i = 0; i < 3; ++i) {
    const double h = q1[i] - q0[i];
    m.c0[i] = q0[i];
    m.c1[i] = v0[i];
    m.c2[i] = 0.5 * a0[i];
    m.c3[i] = (20.0 * h - (12.0 * v0[i]) * T - (3.0 * a0[i]) * T2) / (2.0 * T3);
    m.c4[i] = (-30.0 * h + (16.0 * v0[i]) * T + (3.0 * a0[i]) * T2) / (2.0 * T4);
    m.c5[i] = (12.0 * h - (6.0 * v0[i]) * T - (a0[i]) * T2) / (2.0 * T5);
  }
  return m;
}

double QuinticMove::duration_for(double d, double v_max, double a_max, double t_min) noexcept {
  d = std::abs(d);
  double T = t_min;
  if (v_max > 0.0) T = std::max(T, 1.875 * d / v_max);
  if (a_max > 0.0) T = std::max(T, std::sqrt(5.7735 * d / a_max));
  return T;
}

ReferenceSample QuinticMove::at(double t_s) const noexcept {
  ReferenceSample r;
  const double t = std::clamp(t_s, 0.0, duration_s);
  const bool done = t_s >= duration_s;
  for (std::size_t i = 0; i < 3; ++i) {
    r.q[i] = c0[i] + t * (c1[i] + t * (c2[i] + t * (c3[i] + t * (c4[i] + t * c5[i]))));
    if (!done) {
      r.qd[i] = c1[i] + t * (2.0 * c2[i] + t * (3.0 * c3[i] + t * (4.0 * c4[i] + t * 5.0 * c5[i])));
      r.qdd[i] = 2.0 * c2[i] + t * (6.0 * c3[i] + t * (12.0 * c4[i] + t * 20.0 * c5[i]));
    }
  }
  return r;
}

}  // namespace rehab::control
