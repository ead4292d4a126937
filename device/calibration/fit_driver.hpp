#pragma once
// Internal to rehab::calibration: the part of a FitModel that does not
// depend on the device. spindle_fit.cpp and ulrr_fit.cpp each define only
// their residual, a cost functor template Cost<kTime, kGeo> over their
// Epoch (one aligned epoch) and Shared (data every epoch reads), with
//   static constexpr int kSize;                         // parameters
//   Cost(const Epoch*, const Shared*);
//   template <class T> bool operator()(const T* x, T* r) const;  // 3 residuals
// and the driver below does the rest the two files used to repeat: the
// encoder interpolator for the time offset, the run-time choice among the
// four (time offset, geometry) instantiations, one residual block per
// stride-th epoch, the time offset's bounds, and the residual evaluation
// outside Ceres. Why one parameter block and these four variants: see
// fit_model.hpp (one covariance block), and a cost without the optional
// parameters has smaller Jets.
//
// Header-only; not thread-safe (one driver per fit).
#include <cstddef>
#include <memory>
#include <type_traits>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>

#include "device/calibration/align.hpp"

namespace rehab::calib::detail {

using EncoderInterp = ceres::CubicInterpolator<ceres::Grid1D<double, 3>>;

// The encoders on their uniform grid as a cubic interpolator (u = (t - t0) / dt).
struct EncoderGrid {
  std::vector<double> values;
  std::unique_ptr<ceres::Grid1D<double, 3>> grid;
  std::unique_ptr<EncoderInterp> interp;
  double t0_s = 0.0, dt_s = 1.0;

  void load(const UniformEncoders& g) {
    values = g.values;
    grid = std::make_unique<ceres::Grid1D<double, 3>>(values.data(), 0, static_cast<int>(g.size()));
    interp = std::make_unique<EncoderInterp>(*grid);
    t0_s = g.t0_s;
    dt_s = g.dt_s;
  }
};

template <template <bool, bool> class Cost, class Epoch, class Shared>
class FitDriver {
 public:
  // kTauAt: index of the time offset in the parameter block (when fitted).
  FitDriver(bool fit_time, bool fit_geometry, int tau_at, double max_tau_s)
      : time_(fit_time), geo_(fit_geometry), tau_at_(tau_at), max_tau_s_(max_tau_s) {}

  bool time() const { return time_; }
  bool geometry() const { return geo_; }

  // f(std::type_identity<Cost<kTime, kGeo>>{}) for the variant of this fit.
  template <class F>
  decltype(auto) with_cost(F&& f) const {
    if (time_ && geo_) return f(std::type_identity<Cost<true, true>>{});
    if (time_) return f(std::type_identity<Cost<true, false>>{});
    if (geo_) return f(std::type_identity<Cost<false, true>>{});
    return f(std::type_identity<Cost<false, false>>{});
  }

  // One residual block (3 residuals) per stride-th epoch on the block x.
  void build(ceres::Problem& problem, ceres::LossFunction* loss, std::size_t stride, const std::vector<Epoch>& epochs,
             const Shared* shared, double* x) const {
    with_cost([&](auto tag) {
      using C = typename decltype(tag)::type;
      for (std::size_t k = 0; k < epochs.size(); k += stride)
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<C, 3, C::kSize>(new C(&epochs[k], shared)), loss, x);
    });
    if (time_) {
      problem.SetParameterLowerBound(x, tau_at_, -max_tau_s_);
      problem.SetParameterUpperBound(x, tau_at_, max_tau_s_);
    }
  }

  // The cost of one epoch at x, without the loss.
  bool residual(const Epoch& e, const Shared* shared, const double* x, double r[3]) const {
    return with_cost([&](auto tag) {
      using C = typename decltype(tag)::type;
      return C(&e, shared)(x, r);
    });
  }

 private:
  bool time_;
  bool geo_;
  int tau_at_;
  double max_tau_s_;
};

}  // namespace rehab::calib::detail
