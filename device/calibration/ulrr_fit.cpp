// ULRR half of the calibration fit (see calibration.hpp for the model).
//
// The residual is the handle-point error in metres, where the motion
// capture's noise lives (the forward kinematics is closed form, so this
// costs nothing over a joint-space residual and weights every epoch by what
// was actually measured). Joint-space errors for the per-motor RMS are
// obtained by solving FK(theta) = P exactly (Newton, 2 x 2).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <ceres/ceres.h>

#include "device/calibration/fit_driver.hpp"
#include "device/calibration/fit_model.hpp"
#include "device/calibration/models.hpp"
#include "device/core/units.hpp"

namespace rehab::calib::detail {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Epoch {
  double p[3];      // motion capture, motion-capture frame; p[2] NaN without height
  double theta[3];  // encoders at t_s: drive 1, drive 2 [rad], lift [m]
  double t_s;
  bool height;
};

struct Shared {
  UlrrLinks nominal;
  const EncoderInterp* interp = nullptr;
  double t0 = 0.0, dt = 1.0;
};

// Layout: [delta1, delta2, delta_lift, frame_x, frame_y, frame_yaw, (tau), (dl1, dl2, dl3, dl4)].
template <bool kTime, bool kGeo>
class UlrrCost {
 public:
  static constexpr int kTau = 6;
  static constexpr int kGeoAt = kTime ? 7 : 6;
  static constexpr int kSize = 6 + (kTime ? 1 : 0) + (kGeo ? 4 : 0);

  UlrrCost(const Epoch* e, const Shared* s) : e_(e), s_(s) {}

  template <class T>
  bool operator()(const T* x, T* r) const {
    using std::cos;
    using std::sin;
    T q[3];
    if constexpr (kTime) {
      const T u = (e_->t_s + x[kTau] - s_->t0) / s_->dt;
      s_->interp->Evaluate(u, q);
    } else {
      for (int i = 0; i < 3; ++i) q[i] = T(e_->theta[i]);
    }
    T l[4] = {T(s_->nominal.l1_m), T(s_->nominal.l2_m), T(s_->nominal.l3_m), T(s_->nominal.l4_m)};
    if constexpr (kGeo)
      for (int i = 0; i < 4; ++i) l[i] += x[kGeoAt + i];
    T p[2];
    if (!model::ulrr_forward(T(q[0] + x[0]), T(q[1] + x[1]), l[0], l[1], l[2], l[3], p)) return false;
    const T c = cos(x[5]), s = sin(x[5]);
    r[0] = p[0] - (c * e_->p[0] - s * e_->p[1] + x[3]);
    r[1] = p[1] - (s * e_->p[0] + c * e_->p[1] + x[4]);
    r[2] = e_->height ? T(q[2] + x[2] - e_->p[2]) : T(0.0);
    return true;
  }

 private:
  const Epoch* e_;
  const Shared* s_;
};

class UlrrModel final : public FitModel {
 public:
  UlrrModel(const AlignedData& data, const CalibrationOptions& o)
      : time_(o.fit_time_offset),
        geo_(o.fit_geometry),
        drv_(o.fit_time_offset, o.fit_geometry, UlrrCost<true, false>::kTau, o.max_time_offset_s) {
    shared_.nominal = o.ulrr;
    for (const AlignedSample& s : data.samples) {
      Epoch e{};
      for (int i = 0; i < 3; ++i) {
        e.p[i] = s.mocap[i];
        e.theta[i] = s.joint_si[i];
      }
      e.height = std::isfinite(s.mocap[2]);
      e.t_s = s.t_s;
      any_height_ = any_height_ || e.height;
      epochs_.push_back(e);
      lines_.push_back(s.line);
    }
    if (time_) {
      grid_.load(data.grid);
      shared_.interp = grid_.interp.get();
      shared_.t0 = grid_.t0_s;
      shared_.dt = grid_.dt_s;
    }
    const double deg = 180.0 / kPi;
    params.push_back({"offset1", "deg", deg, 0.0, o.max_offset_stddev_rad, ParamKind::kOffset, true, false, {}});
    params.push_back({"offset2", "deg", deg, 0.0, o.max_offset_stddev_rad, ParamKind::kOffset, true, false, {}});
    params.push_back({"offset_lift", "mm", 1e3, 0.0, o.max_lift_offset_stddev_m, ParamKind::kOffset, true, false, {}});
    if (!any_height_) {
      params.back().refused = true;
      params.back().reason = "the motion capture measured no handle height (no pz_mm)";
    }
    params.push_back({"frame_x", "mm", 1e3, 0.0, o.max_frame_stddev_m, ParamKind::kFrame, true, false, {}});
    params.push_back({"frame_y", "mm", 1e3, 0.0, o.max_frame_stddev_m, ParamKind::kFrame, true, false, {}});
    params.push_back({"frame_yaw", "deg", deg, o.ulrr_frame_yaw_rad, o.max_frame_stddev_rad, ParamKind::kFrame,
                      o.fit_frame_yaw, false, {}});
    if (time_)
      params.push_back({"time_offset", "ms", 1e3, 0.0, o.max_time_offset_stddev_s, ParamKind::kTime, true, false, {}});
    if (geo_) {
      const char* n[4] = {"l1", "l2", "l3", "l4"};
      for (const char* s : n)
        params.push_back({s, "mm", 1e3, 0.0, o.max_geometry_stddev_m, ParamKind::kGeometry, true, false, {}});
    }
    x.resize(params.size());
    for (std::size_t i = 0; i < params.size(); ++i) x[i] = params[i].nominal;
    yaw_guess_ = o.ulrr_frame_yaw_rad;
  }

  Status check(const AlignedData&) const override {
    const UlrrLinks& L = shared_.nominal;
    for (std::size_t k = 0; k < epochs_.size(); ++k) {
      double p[2];
      if (!model::ulrr_forward(epochs_[k].theta[0], epochs_[k].theta[1], L.l1_m, L.l2_m, L.l3_m, L.l4_m, p))
        return error("line " + std::to_string(lines_[k]) + ": encoder angles (" +
                     std::to_string(rad_to_deg(epochs_[k].theta[0])) + ", " +
                     std::to_string(rad_to_deg(epochs_[k].theta[1])) +
                     ") deg outside the workspace: the distal links cannot close the linkage");
    }
    return {};
  }

  void build(ceres::Problem& problem, ceres::LossFunction* loss, std::size_t stride) override {
    drv_.build(problem, loss, stride, epochs_, &shared_, x.data());
  }

  int residual_dim(std::size_t k) const override { return epochs_[k].height ? 3 : 2; }

  bool residual(std::size_t k, double r[3]) const override { return eval(epochs_[k], x.data(), r); }

  Eigen::Vector3d joint_error(std::size_t k) const override {
    const Epoch& e = epochs_[k];
    double r[3];
    if (!eval(e, x.data(), r)) return Eigen::Vector3d::Constant(kNaN);
    // Model joint values and the handle target in the device frame.
    double q[3];
    encoders(e, q);
    double l[4];
    lengths(l);
    const double t1 = q[0] + x[0], t2 = q[1] + x[1];
    const double c = std::cos(x[5]), s = std::sin(x[5]);
    const Eigen::Vector2d target(c * e.p[0] - s * e.p[1] + x[3], s * e.p[0] + c * e.p[1] + x[4]);
    // Newton on FK(theta) = target from the model angles.
    Eigen::Vector2d th(t1, t2);
    for (int it = 0; it < 20; ++it) {
      using J2 = ceres::Jet<double, 2>;
      J2 a(th[0], 0), b(th[1], 1), p[2];
      if (!model::ulrr_forward(a, b, J2(l[0]), J2(l[1]), J2(l[2]), J2(l[3]), p))
        return Eigen::Vector3d::Constant(kNaN);
      Eigen::Matrix2d J;
      J << p[0].v[0], p[0].v[1], p[1].v[0], p[1].v[1];
      const Eigen::Vector2d f(p[0].a - target[0], p[1].a - target[1]);
      if (f.norm() < 1e-13) break;
      if (!(std::abs(J.determinant()) > 1e-12)) return Eigen::Vector3d::Constant(kNaN);
      th -= J.inverse() * f;
    }
    return {wrap(t1 - th[0]), wrap(t2 - th[1]), e.height ? r[2] : kNaN};
  }

  Eigen::Vector3d excitation(std::array<std::string, 3>* names) const override {
    std::vector<double> px, py, z;
    const double c = std::cos(yaw_guess_), s = std::sin(yaw_guess_);
    for (const Epoch& e : epochs_) {
      px.push_back(c * e.p[0] - s * e.p[1]);
      py.push_back(s * e.p[0] + c * e.p[1]);
      z.push_back(e.theta[2]);
    }
    if (names) *names = {"handle x", "handle y", "lift"};
    return {central_range(px), central_range(py), central_range(z)};
  }

  Eigen::Vector3d min_motion(const CalibrationOptions& o) const override {
    // The lift offset is a mean height difference: it needs no lift motion.
    return {o.min_motion_m, o.min_motion_m, 0.0};
  }

  void fill(CalibrationSummary& s) const override {
    for (int i = 0; i < 3; ++i) s.offsets_si[i] = x[static_cast<std::size_t>(i)];
    s.frame_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(x[5], Eigen::Vector3d::UnitZ()));
    s.frame_translation_m = Eigen::Vector3d(x[3], x[4], 0.0);
    s.time_offset_s = time_ ? x[6] : 0.0;
  }

  std::size_t epochs() const override { return epochs_.size(); }

 private:
  static double wrap(double a) { return std::remainder(a, 2.0 * kPi); }

  void encoders(const Epoch& e, double q[3]) const {
    if (time_) {
      shared_.interp->Evaluate((e.t_s + x[6] - shared_.t0) / shared_.dt, q);
    } else {
      for (int i = 0; i < 3; ++i) q[i] = e.theta[i];
    }
  }
  void lengths(double l[4]) const {
    l[0] = shared_.nominal.l1_m;
    l[1] = shared_.nominal.l2_m;
    l[2] = shared_.nominal.l3_m;
    l[3] = shared_.nominal.l4_m;
    if (geo_) {
      const std::size_t at = time_ ? 7 : 6;
      for (std::size_t i = 0; i < 4; ++i) l[i] += x[at + i];
    }
  }
  bool eval(const Epoch& e, const double* xp, double r[3]) const { return drv_.residual(e, &shared_, xp, r); }

  bool time_;
  bool geo_;
  FitDriver<UlrrCost, Epoch, Shared> drv_;
  bool any_height_ = false;
  Shared shared_;
  std::vector<Epoch> epochs_;
  std::vector<std::size_t> lines_;
  EncoderGrid grid_;
  double yaw_guess_ = 0.0;
};

}  // namespace

std::unique_ptr<FitModel> make_ulrr_model(const AlignedData& data, const CalibrationOptions& o) {
  return std::make_unique<UlrrModel>(data, o);
}

}  // namespace rehab::calib::detail
