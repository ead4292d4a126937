// SPINDLE half of the calibration fit (see calibration.hpp for the model).
//
// The residual per leg is sin(eps), eps = theta_encoder + delta - theta_IK,
// the closed-form IK root nearest the measured angle (the working mode the
// device is in); see models.hpp. Why the IK error and not the raw leg
// constraint w_i . v_i - cos(alpha2): eps is the quantity the paper reports
// (1.877, 1.446, 3.066 deg) and the one the offsets enter additively, so the
// loss scale, the outlier threshold and the before/after RMS are all in
// encoder radians; the raw constraint's sensitivity to theta_i,
// K_i = (w_i x u_i) . v_i, varies over the workspace and vanishes at serial
// singularities, so weighting it equally would over-weight well-conditioned
// poses, and its scale has no unit. sin(eps) is that constraint normalised
// exactly; it equals eps to 0.02 % at 2 deg and needs no atan2/acos in the
// autodiff path. Closed form (no iteration inside the cost): automatic
// differentiation gives exact derivatives.
#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "device/calibration/fit_driver.hpp"
#include "device/calibration/fit_model.hpp"
#include "device/calibration/models.hpp"
#include "device/core/units.hpp"

namespace rehab::calib::detail {
namespace {

struct Epoch {
  double d[9];      // R0 R_mocap v_i0, leg i at d + 3 i (device frame, before the increment)
  double R[9];      // R0 R_mocap, row-major (geometry fit)
  double theta[3];  // encoders interpolated to t_s
  double s[3], c[3];  // their sines and cosines
  double t_s;
};

// Work shared by every epoch at one evaluation point, computed once per
// point (EvaluationCallback) rather than once per epoch:
//  - the frame increment R(w) = exp([w]x) and its derivative;
//  - per leg, the projections P = [sa1 R^T e2; sa1 R^T e1; ca1 R^T u], so
//    that an epoch's A, B, D are three dot products with d = R0 R_mocap v_i0
//    (A = P0 . d, B = P1 . d, D = ca2 - P2 . d), also as Jets for the
//    fast variant's layout (frame slots 3..5 of 6);
//  - cos and sin of the offsets (the measured angle's sine and cosine then
//    follow from angle sums).
using Jet6 = ceres::Jet<double, 6>;
struct FrameCache {
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major
  double dR[3][9] = {};                       // dR / dw_k, row-major
  double P[3][3][3] = {};                     // leg, row (e2, e1, u), component
  double dP[3][3][3][3] = {};                 // d P / d w_k at [leg][row][comp][k]
  Jet6 P6[3][3][3];
  double cd[3] = {1, 1, 1}, sd[3] = {};       // cos, sin of the offsets

  void update(const double w[3], const double delta[3], const model::SpindleLeg<double> legs[3]) {
    using J3 = ceres::Jet<double, 3>;
    const J3 wj[3] = {J3(w[0], 0), J3(w[1], 1), J3(w[2], 2)};
    J3 Rj[9];
    ceres::AngleAxisToRotationMatrix(wj, ceres::RowMajorAdapter3x3(Rj));
    for (int i = 0; i < 9; ++i) {
      R[i] = Rj[i].a;
      for (int k = 0; k < 3; ++k) dR[k][i] = Rj[i].v[k];
    }
    for (int l = 0; l < 3; ++l) {
      const model::SpindleLeg<double>& L = legs[l];
      const Eigen::Vector3d rows[3] = {L.sa1 * L.e2, L.sa1 * L.e1, L.ca1 * L.u};
      for (int q = 0; q < 3; ++q)
        for (int c = 0; c < 3; ++c) {
          // (R^T e)_c = sum_a R(a, c) e_a
          J3 p = J3(0.0);
          for (int a = 0; a < 3; ++a) p += Rj[3 * a + c] * rows[q][a];
          P[l][q][c] = p.a;
          Jet6 j(p.a);
          for (int k = 0; k < 3; ++k) {
            dP[l][q][c][k] = p.v[k];
            j.v[3 + k] = p.v[k];
          }
          P6[l][q][c] = j;
        }
    }
    for (int i = 0; i < 3; ++i) {
      cd[i] = std::cos(delta[i]);
      sd[i] = std::sin(delta[i]);
    }
  }

  // A, B, D of leg l for an epoch's d, in the evaluation's scalar type
  // (frame parameters at Jet slots kSlot..kSlot + 2).
  template <class T, int kSlot>
  void abd(int l, const double d[3], double ca2, T* A, T* B, T* D) const {
    T out[3];
    if constexpr (std::is_same_v<T, double>) {
      for (int q = 0; q < 3; ++q) out[q] = P[l][q][0] * d[0] + P[l][q][1] * d[1] + P[l][q][2] * d[2];
    } else if constexpr (std::is_same_v<T, Jet6> && kSlot == 3) {
      for (int q = 0; q < 3; ++q) out[q] = P6[l][q][0] * d[0] + P6[l][q][1] * d[1] + P6[l][q][2] * d[2];
    } else {
      for (int q = 0; q < 3; ++q) {
        out[q] = T(P[l][q][0] * d[0] + P[l][q][1] * d[1] + P[l][q][2] * d[2]);
        for (int k = 0; k < 3; ++k)
          out[q].v[kSlot + k] = dP[l][q][0][k] * d[0] + dP[l][q][1][k] * d[1] + dP[l][q][2][k] * d[2];
      }
    }
    *A = out[0];
    *B = out[1];
    *D = ca2 - out[2];
  }
};

struct Shared {
  model::SpindleLeg<double> legs[3];  // nominal geometry
  kin::SpindleGeometry nominal;
  const EncoderInterp* interp = nullptr;
  double t0 = 0.0, dt = 1.0;
  FrameCache frame;
};

// sin and cos of theta_encoder + delta_i from the cached sin/cos of delta_i
// (angle sums: no trigonometry per epoch), derivative at the offset's slot.
template <class T>
void measured_trig(const FrameCache& c, int i, double s_enc, double c_enc, T* st, T* ct) {
  T cd, sd;
  if constexpr (std::is_same_v<T, double>) {
    cd = c.cd[i];
    sd = c.sd[i];
  } else {
    cd = T(c.cd[i]);
    cd.v[i] = -c.sd[i];
    sd = T(c.sd[i]);
    sd.v[i] = c.cd[i];
  }
  *st = s_enc * cd + c_enc * sd;
  *ct = c_enc * cd - s_enc * sd;
}

// R(w) in the scalar type of the evaluation: values, plus the derivative
// placed at the frame parameters' slots of the Jet.
template <class T, int kFrameSlot>
void load_frame(const FrameCache& c, T R[9]) {
  if constexpr (std::is_same_v<T, double>) {
    for (int i = 0; i < 9; ++i) R[i] = c.R[i];
  } else {
    for (int i = 0; i < 9; ++i) {
      R[i] = T(c.R[i]);
      for (int k = 0; k < 3; ++k) R[i].v[kFrameSlot + k] = c.dR[k][i];
    }
  }
}

// Parameter layout: [delta1..3, w_x, w_y, w_z, (tau), (d_alpha1, d_alpha2, d_gamma1, d_gamma2)].
constexpr int kOffsetsAt = 0;
constexpr int kFrameAt = 3;

template <bool kTime, bool kGeo>
class SpindleCost {
 public:
  static constexpr int kTau = 6;
  static constexpr int kGeoAt = kTime ? 7 : 6;
  static constexpr int kSize = 6 + (kTime ? 1 : 0) + (kGeo ? 4 : 0);

  SpindleCost(const Epoch* e, const Shared* s) : e_(e), s_(s) {}

  // The cost: sin of the joint-angle error per leg.
  template <class T>
  bool operator()(const T* x, T* r) const {
    return eval<T, false>(x, r);
  }
  // The joint-angle error itself.
  bool exact(const double* x, double* r) const { return eval<double, true>(x, r); }

 private:
  template <class T, bool kExact>
  bool eval(const T* x, T* r) const {
    using std::cos;
    using std::sin;
    T st[3], ct[3];  // sin, cos of theta_encoder + delta
    if constexpr (kTime) {
      T theta[3];
      const T u = (e_->t_s + x[kTau] - s_->t0) / s_->dt;
      s_->interp->Evaluate(u, theta);
      for (int i = 0; i < 3; ++i) {
        st[i] = sin(theta[i] + x[kOffsetsAt + i]);
        ct[i] = cos(theta[i] + x[kOffsetsAt + i]);
      }
    } else {
      for (int i = 0; i < 3; ++i) measured_trig(s_->frame, i, e_->s[i], e_->c[i], &st[i], &ct[i]);
    }
    if constexpr (kGeo) {
      T Rw[9];
      load_frame<T, kFrameAt>(s_->frame, Rw);
      const T* g = x + kGeoAt;
      model::SpindleLeg<T> legs[3];
      model::spindle_legs(T(s_->nominal.alpha1_rad) + g[0], T(s_->nominal.alpha2_rad) + g[1],
                          T(s_->nominal.gamma1_rad) + g[2], T(s_->nominal.gamma2_rad) + g[3], legs);
      for (int i = 0; i < 3; ++i) {
        T c[3];
        for (int a = 0; a < 3; ++a)
          c[a] = e_->R[3 * a] * legs[i].v0[0] + e_->R[3 * a + 1] * legs[i].v0[1] + e_->R[3 * a + 2] * legs[i].v0[2];
        const T v[3] = {Rw[0] * c[0] + Rw[1] * c[1] + Rw[2] * c[2], Rw[3] * c[0] + Rw[4] * c[1] + Rw[5] * c[2],
                        Rw[6] * c[0] + Rw[7] * c[1] + Rw[8] * c[2]};
        if (!leg<kExact>(legs[i], v, st[i], ct[i], &r[i])) return false;
      }
    } else {
      for (int i = 0; i < 3; ++i) {
        T A, B, D;
        s_->frame.abd<T, kFrameAt>(i, e_->d + 3 * i, s_->legs[i].ca2, &A, &B, &D);
        T num, den, rho2;
        if (!model::spindle_leg_terms_abd(A, B, D, st[i], ct[i], &num, &den, &rho2)) return false;
        if constexpr (kExact) {
          using std::atan2;
          r[i] = atan2(num, den);
        } else {
          r[i] = num / rho2;
        }
      }
    }
    return true;
  }

  template <bool kExact, class L, class V, class T>
  static bool leg(const L& l, const V& v, const T& st, const T& ct, T* err) {
    if constexpr (kExact) {
      return model::spindle_leg_error(l, v, st, ct, err);
    } else {
      return model::spindle_leg_sin_error(l, v, st, ct, err);
    }
  }

  const Epoch* e_;
  const Shared* s_;
};

class SpindleModel final : public FitModel, public ceres::EvaluationCallback {
 public:
  SpindleModel(const AlignedData& data, const CalibrationOptions& o)
      : time_(o.fit_time_offset),
        geo_(o.fit_geometry),
        drv_(o.fit_time_offset, o.fit_geometry, SpindleCost<true, false>::kTau, o.max_time_offset_s) {
    shared_.nominal = o.spindle;
    model::spindle_legs(o.spindle.alpha1_rad, o.spindle.alpha2_rad, o.spindle.gamma1_rad, o.spindle.gamma2_rad,
                        shared_.legs);
    const Eigen::Matrix3d R0 = o.spindle_frame_guess.normalized().toRotationMatrix();
    epochs_.reserve(data.samples.size());
    lines_.reserve(data.samples.size());
    for (const AlignedSample& s : data.samples) {
      Epoch e{};
      const Eigen::Matrix3d R = R0 * kin::rotation_from_pose({s.mocap[0], s.mocap[1], s.mocap[2]});
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d d = R * Eigen::Map<const Eigen::Vector3d>(shared_.legs[i].v0.data());
        for (int a = 0; a < 3; ++a) e.d[3 * i + a] = d[a];
      }
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) e.R[3 * a + b] = R(a, b);
      for (int i = 0; i < 3; ++i) {
        e.theta[i] = s.joint_si[i];
        e.s[i] = std::sin(e.theta[i]);
        e.c[i] = std::cos(e.theta[i]);
      }
      e.t_s = s.t_s;
      epochs_.push_back(e);
      lines_.push_back(s.line);
      poses_.push_back(s.mocap);
    }
    if (time_) {
      grid_.load(data.grid);
      shared_.interp = grid_.interp.get();
      shared_.t0 = grid_.t0_s;
      shared_.dt = grid_.dt_s;
    }

    const double deg = 180.0 / kPi;
    for (int i = 0; i < 3; ++i)
      params.push_back({"offset" + std::to_string(i + 1), "deg", deg, 0.0, o.max_offset_stddev_rad,
                        ParamKind::kOffset, true, false, {}});
    const char* axes[3] = {"frame_rx", "frame_ry", "frame_rz"};
    for (const char* a : axes)
      params.push_back({a, "deg", deg, 0.0, o.max_frame_stddev_rad, ParamKind::kFrame, true, false, {}});
    if (time_)
      params.push_back({"time_offset", "ms", 1e3, 0.0, o.max_time_offset_stddev_s, ParamKind::kTime, true, false, {}});
    if (geo_) {
      const char* g[4] = {"alpha1", "alpha2", "gamma1", "gamma2"};
      for (const char* n : g)
        params.push_back({n, "deg", deg, 0.0, o.max_geometry_stddev_rad, ParamKind::kGeometry, true, false, {}});
    }
    x.assign(params.size(), 0.0);
    frame_guess_ = o.spindle_frame_guess.normalized();
  }

  Status check(const AlignedData&) const override {
    for (std::size_t k = 0; k < epochs_.size(); ++k) {
      for (int i = 0; i < 3; ++i) {
        const double* d = epochs_[k].d + 3 * i;
        double err = 0.0;
        if (!model::spindle_leg_error(shared_.legs[i], d, epochs_[k].s[i], epochs_[k].c[i], &err))
          return error("line " + std::to_string(lines_[k]) + ": pose (x " + std::to_string(poses_[k][0]) + ", y " +
                       std::to_string(poses_[k][1]) + ", phi " + std::to_string(rad_to_deg(poses_[k][2])) +
                       " deg) outside the workspace: leg " + std::to_string(i + 1) + " cannot reach it");
      }
    }
    return {};
  }

  void build(ceres::Problem& problem, ceres::LossFunction* loss, std::size_t stride) override {
    drv_.build(problem, loss, stride, epochs_, &shared_, x.data());
  }

  int residual_dim(std::size_t) const override { return 3; }

  bool residual(std::size_t k, double r[3]) const override { return drv_.residual(epochs_[k], &shared_, x.data(), r); }

  // The joint-angle error whose sine the residual is.
  Eigen::Vector3d joint_error(std::size_t k) const override {
    double r[3];
    const bool ok = drv_.with_cost([&](auto tag) {
      using C = typename decltype(tag)::type;
      return C(&epochs_[k], &shared_).exact(x.data(), r);
    });
    if (!ok) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    return {r[0], r[1], r[2]};
  }

  Eigen::Vector3d excitation(std::array<std::string, 3>* names) const override {
    std::vector<double> ax, ay, az;
    ax.reserve(poses_.size());
    ay.reserve(poses_.size());
    az.reserve(poses_.size());
    for (const Eigen::Vector3d& p : poses_) {
      const double z = std::sqrt(std::max(0.0, 1.0 - p[0] * p[0] - p[1] * p[1]));
      ax.push_back(std::atan2(-p[1], z));  // tilt of Z' about base X
      ay.push_back(std::atan2(p[0], z));   // about base Y
      az.push_back(p[2]);                  // phi, about Z'
    }
    if (names) *names = {"rotation about base X", "rotation about base Y", "rotation about the handle axis (phi)"};
    return {central_range(ax), central_range(ay), central_range(az)};
  }

  Eigen::Vector3d min_motion(const CalibrationOptions& o) const override {
    return Eigen::Vector3d::Constant(o.min_motion_rad);
  }

  void fill(CalibrationSummary& s) const override {
    for (int i = 0; i < 3; ++i) s.offsets_si[i] = x[static_cast<std::size_t>(i)];
    const Eigen::Vector3d w(x[3], x[4], x[5]);
    const double a = w.norm();
    const Eigen::Quaterniond inc =
        a > 0.0 ? Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a)) : Eigen::Quaterniond::Identity();
    s.frame_rotation = (inc * frame_guess_).normalized();
    s.frame_translation_m.setZero();
    s.time_offset_s = time_ ? x[6] : 0.0;
  }

  std::size_t epochs() const override { return epochs_.size(); }

  ceres::EvaluationCallback* callback() override { return this; }
  void prepare() override { shared_.frame.update(x.data() + kFrameAt, x.data() + kOffsetsAt, shared_.legs); }
  // Ceres has written the evaluation point into x.
  void PrepareForEvaluation(bool, bool new_point) override {
    if (new_point) prepare();
  }

 private:
  bool time_;
  bool geo_;
  FitDriver<SpindleCost, Epoch, Shared> drv_;
  Shared shared_;
  std::vector<Epoch> epochs_;
  std::vector<std::size_t> lines_;
  std::vector<Eigen::Vector3d> poses_;
  EncoderGrid grid_;
  Eigen::Quaterniond frame_guess_ = Eigen::Quaterniond::Identity();
};

}  // namespace

std::unique_ptr<FitModel> make_spindle_model(const AlignedData& data, const CalibrationOptions& o) {
  return std::make_unique<SpindleModel>(data, o);
}

}  // namespace rehab::calib::detail
