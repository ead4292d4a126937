#include "device/calibration/recording.hpp"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <iomanip>
#include <limits>
#include <optional>
#include <sstream>

#include "device/calibration/csv.hpp"
#include "device/core/units.hpp"

namespace rehab::calib {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Layout {
  std::vector<std::string_view> encoder;  // deg, deg, deg|mm
  std::vector<std::string_view> mocap;    // required mocap group
  std::string_view optional_mocap;        // "" or pz_mm
};

Layout layout(DeviceKind d) {
  if (d == DeviceKind::kSpindle) return {{"enc1_deg", "enc2_deg", "enc3_deg"}, {"x", "y", "phi_deg"}, ""};
  return {{"enc1_deg", "enc2_deg", "z_mm"}, {"px_mm", "py_mm"}, "pz_mm"};
}

// Reads one group: nullopt when every cell is empty; an error when only some are.
Result<std::optional<Eigen::Vector3d>> read_group(const csv::Reader& r, const std::vector<std::size_t>& cols,
                                                  const std::vector<std::string_view>& names) {
  std::size_t filled = 0;
  for (auto c : cols) filled += r.empty(c) ? 0 : 1;
  if (filled == 0) return std::optional<Eigen::Vector3d>{};
  if (filled != cols.size()) {
    std::string list;
    for (const auto n : names) list += (list.empty() ? "" : ",") + std::string(n);
    return error(r.where() + ": cells " + list + " must be all filled or all empty");
  }
  Eigen::Vector3d v = Eigen::Vector3d::Constant(kNaN);
  for (std::size_t i = 0; i < cols.size(); ++i) {
    auto x = r.number(cols[i]);
    if (!x) return tl::unexpected(x.error());
    v[static_cast<Eigen::Index>(i)] = *x;
  }
  return std::optional<Eigen::Vector3d>{v};
}

std::string fmt(double v) {
  std::ostringstream s;
  s << std::setprecision(17) << v;
  return s.str();
}

}  // namespace

std::string_view device_name(DeviceKind d) { return d == DeviceKind::kSpindle ? "spindle" : "ulrr"; }

Result<DeviceKind> parse_device(std::string_view name) {
  if (name == "spindle" || name == "SPINDLE") return DeviceKind::kSpindle;
  if (name == "ulrr" || name == "ULRR") return DeviceKind::kUlrr;
  return error("unknown device '" + std::string(name) + "' (expected spindle or ulrr)");
}

Result<Recording> read_pose_csv(std::istream& in, DeviceKind device, const std::string& source) {
  csv::Reader r(in, source);
  if (auto ok = r.read_header(); !ok) return tl::unexpected(ok.error());
  const Layout lay = layout(device);
  std::vector<std::string_view> all{"t_s"};
  all.insert(all.end(), lay.encoder.begin(), lay.encoder.end());
  all.insert(all.end(), lay.mocap.begin(), lay.mocap.end());
  auto cols = r.require(all);
  if (!cols) return tl::unexpected(cols.error());
  const std::size_t t_col = (*cols)[0];
  const std::vector<std::size_t> enc_cols(cols->begin() + 1, cols->begin() + 4);
  const std::vector<std::size_t> mocap_cols(cols->begin() + 4, cols->end());
  // SIZE_MAX: no pz_mm column (a plain value keeps -Wmaybe-uninitialized quiet).
  std::size_t pz_col = SIZE_MAX;
  if (!lay.optional_mocap.empty())
    if (auto c = r.column(lay.optional_mocap)) pz_col = *c;

  Recording rec;
  rec.device = device;
  while (r.next()) {
    auto t = r.number(t_col);
    if (!t) return tl::unexpected(t.error());
    auto enc = read_group(r, enc_cols, lay.encoder);
    if (!enc) return tl::unexpected(enc.error());
    auto mo = read_group(r, mocap_cols, lay.mocap);
    if (!mo) return tl::unexpected(mo.error());
    const bool has_pz = pz_col != SIZE_MAX && !r.empty(pz_col);
    if (has_pz && !*mo) return error(r.where() + ": pz_mm given without px_mm,py_mm");
    if (!*enc && !*mo) return error(r.where() + ": row has neither encoder nor motion-capture values");

    if (*enc) {
      if (!rec.encoders.empty() && !(*t > rec.encoders.back().t_s))
        return error(r.where() + ": encoder time " + fmt(*t) + " s does not increase (previous " +
                     fmt(rec.encoders.back().t_s) + " s at line " + std::to_string(rec.encoders.back().line) + ")");
      const Eigen::Vector3d& e = **enc;
      Eigen::Vector3d q(deg_to_rad(e[0]), deg_to_rad(e[1]),
                        device == DeviceKind::kSpindle ? deg_to_rad(e[2]) : mm_to_m(e[2]));
      rec.encoders.push_back({*t, q, r.line()});
    }
    if (*mo) {
      if (!rec.mocap.empty() && !(*t > rec.mocap.back().t_s))
        return error(r.where() + ": motion-capture time " + fmt(*t) + " s does not increase (previous " +
                     fmt(rec.mocap.back().t_s) + " s at line " + std::to_string(rec.mocap.back().line) + ")");
      const Eigen::Vector3d& m = **mo;
      Eigen::Vector3d v;
      if (device == DeviceKind::kSpindle) {
        const double r2 = m[0] * m[0] + m[1] * m[1];
        if (r2 > 1.0 + 1e-12)
          return error(r.where() + ": pose outside the workspace hemisphere: x^2 + y^2 = " + fmt(r2) +
                       " > 1 (x, y are the components of the unit handle axis)");
        if (std::abs(m[2]) > 180.0)
          return error(r.where() + ": phi_deg = " + fmt(m[2]) + " outside [-180, 180]");
        v = Eigen::Vector3d(m[0], m[1], deg_to_rad(m[2]));
      } else {
        double z = kNaN;
        if (has_pz) {
          auto pz = r.number(pz_col);
          if (!pz) return tl::unexpected(pz.error());
          z = mm_to_m(*pz);
        }
        v = Eigen::Vector3d(mm_to_m(m[0]), mm_to_m(m[1]), z);
      }
      rec.mocap.push_back({*t, v, r.line()});
    }
  }
  if (r.failure()) return tl::unexpected(*r.failure());
  return rec;
}

Result<Recording> read_pose_csv_file(const std::string& path, DeviceKind device) {
  if (auto s = csv::check_file_size(path); !s) return tl::unexpected(s.error());
  std::ifstream f(path);
  if (!f) return error("cannot open '" + path + "'");
  return read_pose_csv(f, device, path);
}

void write_pose_csv(std::ostream& out, const Recording& rec) {
  const bool sp = rec.device == DeviceKind::kSpindle;
  bool any_z = false;
  for (const auto& m : rec.mocap) any_z = any_z || std::isfinite(m.value[2]);
  out << (sp ? "t_s,enc1_deg,enc2_deg,enc3_deg,x,y,phi_deg\n"
             : (any_z ? "t_s,enc1_deg,enc2_deg,z_mm,px_mm,py_mm,pz_mm\n" : "t_s,enc1_deg,enc2_deg,z_mm,px_mm,py_mm\n"));
  std::size_t i = 0, j = 0;
  const auto& E = rec.encoders;
  const auto& M = rec.mocap;
  std::string row;
  while (i < E.size() || j < M.size()) {
    const double te = i < E.size() ? E[i].t_s : std::numeric_limits<double>::infinity();
    const double tm = j < M.size() ? M[j].t_s : std::numeric_limits<double>::infinity();
    const double t = std::min(te, tm);
    row = fmt(t);
    if (te == t) {
      const auto& q = E[i++].joint_si;
      row += "," + fmt(rad_to_deg(q[0])) + "," + fmt(rad_to_deg(q[1])) + "," +
             fmt(sp ? rad_to_deg(q[2]) : m_to_mm(q[2]));
    } else {
      row += ",,,";
    }
    if (tm == t) {
      const auto& v = M[j++].value;
      if (sp) {
        row += "," + fmt(v[0]) + "," + fmt(v[1]) + "," + fmt(rad_to_deg(v[2]));
      } else {
        row += "," + fmt(m_to_mm(v[0])) + "," + fmt(m_to_mm(v[1]));
        if (any_z) row += "," + (std::isfinite(v[2]) ? fmt(m_to_mm(v[2])) : std::string());
      }
    } else {
      row += sp ? ",,," : (any_z ? ",,," : ",,");
    }
    out << row << '\n';
  }
}

Status write_pose_csv_file(const std::string& path, const Recording& rec) {
  std::ofstream f(path);
  if (!f) return error("cannot write '" + path + "'");
  write_pose_csv(f, rec);
  f.flush();
  if (!f) return error("write to '" + path + "' failed");
  return {};
}

}  // namespace rehab::calib
