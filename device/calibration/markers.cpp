#include "device/calibration/markers.hpp"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <random>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "device/calibration/csv.hpp"
#include "device/core/units.hpp"
#include "device/kinematics/spindle.hpp"

namespace rehab::calib {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string fmt(double v) {
  std::ostringstream s;
  s << std::setprecision(17) << v;
  return s.str();
}

// "handle3" -> 3 when the name is prefix + one digit in 1..n; 0 otherwise.
int marker_index(std::string_view name, std::string_view prefix, int n) {
  if (name.size() != prefix.size() + 1 || name.substr(0, prefix.size()) != prefix) return 0;
  const int k = name.back() - '0';
  return k >= 1 && k <= n ? k : 0;
}

int needed_markers(DeviceKind d) { return d == DeviceKind::kSpindle ? 7 : 2; }

int visible_needed(DeviceKind d, const std::vector<MarkerObservation>& m) {
  int n = 0;
  for (const auto& o : m) {
    if (d == DeviceKind::kSpindle)
      n += (marker_index(o.name, "handle", 4) != 0 || marker_index(o.name, "top", 3) != 0) ? 1 : 0;
    else
      n += marker_index(o.name, "handle", 2) != 0 ? 1 : 0;
  }
  return n;
}

}  // namespace

Expected<Eigen::Vector3d, MarkerIssue> pose_from_markers(DeviceKind device,
                                                         const std::vector<MarkerObservation>& markers,
                                                         const MarkerLayout& L) {
  if (device == DeviceKind::kUlrr) {
    const Eigen::Vector3d* h[2] = {nullptr, nullptr};
    for (const auto& o : markers)
      if (const int k = marker_index(o.name, "handle", 2)) h[k - 1] = &o.p_m;
    if (!h[0] && !h[1]) return fail(MarkerIssue::kMissingMarkers);
    if (h[0] && h[1]) {
      const Eigen::Vector3d c = 0.5 * (*h[0] + *h[1]);
      return Eigen::Vector3d(c[0], c[1], c[2]);
    }
    // One marker: the plane position is still known, the height is not.
    const Eigen::Vector3d& p = h[0] ? *h[0] : *h[1];
    return Eigen::Vector3d(p[0], p[1], kNaN);
  }

  // Handle axis Z': principal direction of the visible handle markers,
  // oriented from handle1 towards handle4.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double dbar = 0.0;
  int nh = 0;
  for (const auto& o : markers)
    if (const int k = marker_index(o.name, "handle", 4)) {
      c += o.p_m;
      dbar += L.spindle_handle_m[static_cast<std::size_t>(k - 1)];
      ++nh;
    }
  const Eigen::Vector3d* top[3] = {nullptr, nullptr, nullptr};
  int nt = 0;
  for (const auto& o : markers)
    if (const int k = marker_index(o.name, "top", 3)) {
      top[k - 1] = &o.p_m;
      ++nt;
    }
  if (nh < 2 || nt < 2) return fail(MarkerIssue::kMissingMarkers);
  c /= static_cast<double>(nh);
  dbar /= static_cast<double>(nh);
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const auto& o : markers)
    if (marker_index(o.name, "handle", 4)) S += (o.p_m - c) * (o.p_m - c).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  Eigen::Vector3d z = es.eigenvectors().col(2).normalized();
  double orient = 0.0;
  for (const auto& o : markers)
    if (const int k = marker_index(o.name, "handle", 4))
      orient += (L.spindle_handle_m[static_cast<std::size_t>(k - 1)] - dbar) * (o.p_m - c).dot(z);
  if (orient < 0.0) z = -z;
  if (z[2] < 0.0) return fail(MarkerIssue::kHandleBelow);

  // phi: R = Q2 Q1 = Q1 Rz(phi), so Q1^T (m_j - m_k) = Rz(phi) (r_j - r_k);
  // the least-squares rotation about z over the visible pairs.
  const Eigen::Matrix3d Q1 = kin::rotation_from_pose(kin::SpindlePose{z[0], z[1], 0.0});
  double sc = 0.0, sd = 0.0;
  for (int j = 0; j < 3; ++j)
    for (int k = j + 1; k < 3; ++k) {
      if (!top[j] || !top[k]) continue;
      const Eigen::Vector3d a = L.spindle_top[static_cast<std::size_t>(j)] - L.spindle_top[static_cast<std::size_t>(k)];
      const Eigen::Vector3d b = Q1.transpose() * (*top[j] - *top[k]);
      sc += a[0] * b[1] - a[1] * b[0];
      sd += a[0] * b[0] + a[1] * b[1];
    }
  return Eigen::Vector3d(z[0], z[1], std::atan2(sc, sd));
}

std::vector<MarkerObservation> markers_from_pose(DeviceKind device, const Eigen::Vector3d& pose,
                                                 const MarkerLayout& L) {
  std::vector<MarkerObservation> out;
  if (device == DeviceKind::kUlrr) {
    // Height not measured: one marker only, so the reader sees no height either.
    const double z = std::isfinite(pose[2]) ? pose[2] : 0.0;
    out.push_back({"handle1", Eigen::Vector3d(pose[0], pose[1], z - L.ulrr_handle_half_m)});
    if (std::isfinite(pose[2])) out.push_back({"handle2", Eigen::Vector3d(pose[0], pose[1], z + L.ulrr_handle_half_m)});
    return out;
  }
  const Eigen::Matrix3d R = kin::rotation_from_pose(kin::SpindlePose{pose[0], pose[1], pose[2]});
  const Eigen::Vector3d& O = L.mocap_origin_m;
  for (std::size_t k = 0; k < 4; ++k)
    out.push_back({"handle" + std::to_string(k + 1), O + R * Eigen::Vector3d(0.0, 0.0, L.spindle_handle_m[k])});
  for (std::size_t k = 0; k < 3; ++k) out.push_back({"top" + std::to_string(k + 1), O + R * L.spindle_top[k]});
  for (std::size_t k = 0; k < 4; ++k) out.push_back({"base" + std::to_string(k + 1), O + L.spindle_base[k]});
  return out;
}

Result<MarkerRecording> read_marker_csv(std::istream& in, DeviceKind device, const std::string& source,
                                        const MarkerLayout& layout) {
  csv::Reader r(in, source);
  if (auto ok = r.read_header(); !ok) return tl::unexpected(ok.error());
  auto cols = r.require({"frame", "t_s", "marker", "x_mm", "y_mm", "z_mm"});
  if (!cols) return tl::unexpected(cols.error());
  const std::size_t c_frame = (*cols)[0], c_t = (*cols)[1], c_name = (*cols)[2];
  const std::size_t c_xyz[3] = {(*cols)[3], (*cols)[4], (*cols)[5]};

  MarkerRecording out;
  std::vector<MarkerObservation> cur;
  bool have = false;
  double cur_frame = 0.0, cur_t = 0.0, prev_t = 0.0;
  std::size_t cur_line = 0;
  bool have_prev = false;

  auto finish = [&]() -> Status {
    ++out.stats.frames;
    out.stats.missing_markers += static_cast<std::size_t>(needed_markers(device) - visible_needed(device, cur));
    auto pose = pose_from_markers(device, cur, layout);
    if (!pose) {
      if (pose.error() == MarkerIssue::kHandleBelow)
        return error(source + ":" + std::to_string(cur_line) + ": frame " + fmt(cur_frame) +
                     ": the handle axis points below the motion-capture X-Y plane (Z' z < 0)");
      ++out.stats.skipped;
      if (out.stats.first_skipped_line == 0) out.stats.first_skipped_line = cur_line;
    } else {
      out.mocap.push_back({cur_t, *pose, cur_line});
    }
    cur.clear();
    return {};
  };

  while (r.next()) {
    auto f = r.number(c_frame);
    if (!f) return tl::unexpected(f.error());
    if (*f < 0.0 || *f != std::floor(*f))
      return error(r.where() + ": column frame: '" + csv::shown(r.cell(c_frame)) + "' is not a frame number (integer >= 0)");
    auto t = r.number(c_t);
    if (!t) return tl::unexpected(t.error());
    if (!have || *f != cur_frame) {
      if (have) {
        if (!(*f > cur_frame))
          return error(r.where() + ": frame " + fmt(*f) + " after frame " + fmt(cur_frame) +
                       " (frames must increase and their rows be contiguous)");
        if (auto s = finish(); !s) return tl::unexpected(s.error());
        prev_t = cur_t;
        have_prev = true;
      }
      if (have_prev && !(*t > prev_t))
        return error(r.where() + ": frame time " + fmt(*t) + " s does not increase (previous frame at " + fmt(prev_t) +
                     " s)");
      have = true;
      cur_frame = *f;
      cur_t = *t;
      cur_line = r.line();
    } else if (*t != cur_t) {
      return error(r.where() + ": t_s " + fmt(*t) + " differs from " + fmt(cur_t) + " s of frame " + fmt(cur_frame) +
                   " (line " + std::to_string(cur_line) + ")");
    }
    const std::string name(r.cell(c_name));
    if (name.empty()) return error(r.where() + ": column marker is empty");
    int filled = 0;
    for (auto c : c_xyz) filled += r.empty(c) ? 0 : 1;
    if (filled == 0) continue;  // occluded
    if (filled != 3) return error(r.where() + ": marker " + csv::shown(name) + ": cells x_mm,y_mm,z_mm must be all filled or all empty");
    Eigen::Vector3d p;
    for (int i = 0; i < 3; ++i) {
      auto v = r.number(c_xyz[i]);
      if (!v) return tl::unexpected(v.error());
      p[i] = mm_to_m(*v);
    }
    for (const auto& o : cur)
      if (o.name == name) return error(r.where() + ": marker " + csv::shown(name) + " appears twice in frame " + fmt(cur_frame));
    cur.push_back({name, p});
  }
  if (r.failure()) return tl::unexpected(*r.failure());
  if (have)
    if (auto s = finish(); !s) return tl::unexpected(s.error());
  if (out.stats.frames == 0) return error(source + ": no marker rows");
  return out;
}

Result<std::vector<EncoderSample>> read_encoder_csv(std::istream& in, DeviceKind device, const std::string& source) {
  csv::Reader r(in, source);
  if (auto ok = r.read_header(); !ok) return tl::unexpected(ok.error());
  const bool sp = device == DeviceKind::kSpindle;
  auto cols = r.require({"t_s", "enc1_deg", "enc2_deg", sp ? "enc3_deg" : "z_mm"});
  if (!cols) return tl::unexpected(cols.error());
  std::vector<EncoderSample> out;
  while (r.next()) {
    double v[4];
    for (std::size_t i = 0; i < 4; ++i) {
      auto x = r.number((*cols)[i]);
      if (!x) return tl::unexpected(x.error());
      v[i] = *x;
    }
    if (!out.empty() && !(v[0] > out.back().t_s))
      return error(r.where() + ": encoder time " + fmt(v[0]) + " s does not increase (previous " + fmt(out.back().t_s) +
                   " s at line " + std::to_string(out.back().line) + ")");
    out.push_back({v[0], Eigen::Vector3d(deg_to_rad(v[1]), deg_to_rad(v[2]), sp ? deg_to_rad(v[3]) : mm_to_m(v[3])),
                   r.line()});
  }
  if (r.failure()) return tl::unexpected(*r.failure());
  if (out.empty()) return error(source + ": no encoder rows");
  return out;
}

std::string default_encoder_path(const std::string& marker_path) {
  const std::string ext = ".csv";
  if (marker_path.size() > ext.size() && marker_path.compare(marker_path.size() - ext.size(), ext.size(), ext) == 0)
    return marker_path.substr(0, marker_path.size() - ext.size()) + ".encoders.csv";
  return marker_path + ".encoders.csv";
}

Result<Recording> read_marker_recording(const std::string& marker_path, const std::string& encoder_path,
                                        DeviceKind device, MarkerStats* stats, const MarkerLayout& layout) {
  for (const auto* p : {&marker_path, &encoder_path})
    if (auto s = csv::check_file_size(*p); !s) return tl::unexpected(s.error());
  std::ifstream mf(marker_path);
  if (!mf) return error("cannot open '" + marker_path + "'");
  std::ifstream ef(encoder_path);
  if (!ef) return error("cannot open the encoder file '" + encoder_path + "' (give it with --encoders)");
  auto m = read_marker_csv(mf, device, marker_path, layout);
  if (!m) return tl::unexpected(m.error());
  auto e = read_encoder_csv(ef, device, encoder_path);
  if (!e) return tl::unexpected(e.error());
  if (stats) *stats = m->stats;
  Recording rec;
  rec.device = device;
  rec.encoders = std::move(*e);
  rec.mocap = std::move(m->mocap);
  return rec;
}

Status write_marker_files(const std::string& marker_path, const std::string& encoder_path, const Recording& rec,
                          double dropout, std::uint64_t seed, const MarkerLayout& layout) {
  if (!(dropout >= 0.0 && dropout <= 1.0)) return error("marker dropout must lie in [0, 1]");
  std::mt19937_64 g(seed ^ 0x9e3779b97f4a7c15ULL);
  auto uniform = [&] { return (static_cast<double>(g() >> 11) + 0.5) * (1.0 / 9007199254740992.0); };
  {
    std::ofstream f(marker_path);
    if (!f) return error("cannot write '" + marker_path + "'");
    f << "frame,t_s,marker,x_mm,y_mm,z_mm\n";
    std::size_t frame = 0;
    for (const auto& s : rec.mocap) {
      ++frame;
      for (const auto& o : markers_from_pose(rec.device, s.value, layout)) {
        const bool needed = o.name.rfind("base", 0) != 0;
        if (needed && uniform() < dropout) {
          // Exports differ: some leave an occluded marker out, some leave its cells empty.
          if (frame % 2 == 0) f << frame << ',' << fmt(s.t_s) << ',' << o.name << ",,,\n";
          continue;
        }
        f << frame << ',' << fmt(s.t_s) << ',' << o.name << ',' << fmt(m_to_mm(o.p_m[0])) << ','
          << fmt(m_to_mm(o.p_m[1])) << ',' << fmt(m_to_mm(o.p_m[2])) << '\n';
      }
    }
    f.flush();
    if (!f) return error("write to '" + marker_path + "' failed");
  }
  std::ofstream f(encoder_path);
  if (!f) return error("cannot write '" + encoder_path + "'");
  const bool sp = rec.device == DeviceKind::kSpindle;
  f << (sp ? "t_s,enc1_deg,enc2_deg,enc3_deg\n" : "t_s,enc1_deg,enc2_deg,z_mm\n");
  for (const auto& e : rec.encoders)
    f << fmt(e.t_s) << ',' << fmt(rad_to_deg(e.joint_si[0])) << ',' << fmt(rad_to_deg(e.joint_si[1])) << ','
      << fmt(sp ? rad_to_deg(e.joint_si[2]) : m_to_mm(e.joint_si[2])) << '\n';
  f.flush();
  if (!f) return error("write to '" + encoder_path + "' failed");
  return {};
}

}  // namespace rehab::calib
