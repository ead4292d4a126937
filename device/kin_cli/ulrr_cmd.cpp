// rehab-kin ulrr ik|fk.
#include <memory>
#include <ostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "device/core/units.hpp"
#include "device/kinematics/ulrr.hpp"
#include "device/kin_cli/cli.hpp"

namespace rehab::kincli {

namespace {

using kin::UlrrAngles;
using kin::UlrrKinematics;
using nlohmann::json;

struct UlrrArgs {
  double l1_mm = 315.0, l2_mm = 315.0, l3_mm = 385.0, l4_mm = 385.0;
  double lift_min_mm = m_to_mm(kin::UlrrLimits{}.lift_min_m);
  double lift_max_mm = m_to_mm(kin::UlrrLimits{}.lift_max_m);
  std::string assembly = "physical";

  void add(CLI::App& app, bool with_assembly) {
    app.add_option("--l1", l1_mm, "drive link of unit #1 [mm]")->capture_default_str();
    app.add_option("--l2", l2_mm, "drive link of unit #2 [mm]")->capture_default_str();
    app.add_option("--l3", l3_mm, "distal link of chain 2 [mm]")->capture_default_str();
    app.add_option("--l4", l4_mm, "distal link of chain 1 [mm]")->capture_default_str();
    app.add_option("--lift-min", lift_min_mm, "lowest lift position [mm]")->capture_default_str();
    app.add_option("--lift-max", lift_max_mm, "highest lift position [mm]")->capture_default_str();
    if (with_assembly) {
      app.add_option("--assembly", assembly, "assembly mode: physical | mirrored")
          ->check(CLI::IsMember({"physical", "mirrored"}))
          ->capture_default_str();
    }
  }
  CliResult<UlrrKinematics> kinematics() const {
    kin::UlrrGeometry g{mm_to_m(l1_mm), mm_to_m(l2_mm), mm_to_m(l3_mm), mm_to_m(l4_mm)};
    kin::UlrrLimits lim;
    lim.lift_min_m = mm_to_m(lift_min_mm);
    lim.lift_max_m = mm_to_m(lift_max_mm);
    auto k = UlrrKinematics::create(g, lim);
    if (!k) return usage_error(k.error().message);
    return *k;
  }
  kin::UlrrAssembly mode() const {
    return assembly == "mirrored" ? kin::UlrrAssembly::kMirrored : kin::UlrrAssembly::kPhysical;
  }
};

CliError ulrr_error(const kin::UlrrError& e) {
  const int code = e.reason == kin::UlrrFailure::kNotFinite ? kExitUsage : kExitUnreachable;
  return CliError{code, kin::describe(e)};
}

void print_json(Io& io, const json& j) { io.out << (io.pretty ? j.dump(2) : j.dump()) << '\n'; }

// Inverse for x_mm, y_mm[, z_mm].
CliResult<kin::UlrrJoints> solve_ik(const UlrrKinematics& k, const std::vector<double>& v) {
  if (v.size() == 3) {
    auto q = k.inverse(Eigen::Vector3d(mm_to_m(v[0]), mm_to_m(v[1]), mm_to_m(v[2])));
    if (!q) return tl::unexpected(ulrr_error(q.error()));
    return *q;
  }
  auto t = k.inverse(kin::Vec2(mm_to_m(v[0]), mm_to_m(v[1])));
  if (!t) return tl::unexpected(ulrr_error(t.error()));
  return kin::UlrrJoints{*t, 0.0};
}

// Forward for t1_deg, t2_deg[, z_mm].
CliResult<Eigen::Vector3d> solve_fk(const UlrrKinematics& k, const std::vector<double>& v, kin::UlrrAssembly m) {
  const UlrrAngles th(deg_to_rad(v[0]), deg_to_rad(v[1]));
  if (v.size() == 3) {
    auto p = k.forward(kin::UlrrJoints{th, mm_to_m(v[2])}, m);
    if (!p) return tl::unexpected(ulrr_error(p.error()));
    return *p;
  }
  auto p = k.forward(th, m);
  if (!p) return tl::unexpected(ulrr_error(p.error()));
  return Eigen::Vector3d(p->x(), p->y(), 0.0);
}

struct IkArgs {
  UlrrArgs geo;
  std::string pos;
  bool batch = false;
};

int run_ik(Io& io, const IkArgs& a) {
  auto kin = a.geo.kinematics();
  if (!kin) return report(io, kin.error());
  const UlrrKinematics& k = *kin;
  if (a.batch) {
    return run_batch(io, [&](std::string_view line, std::size_t) -> CliResult<std::string> {
      auto v = parse_numbers(line, "", {2, 3}, "x_mm,y_mm[,z_mm]");
      if (!v) return tl::unexpected(v.error());
      auto q = solve_ik(k, *v);
      if (!q) return tl::unexpected(q.error());
      std::string out = num(rad_to_deg(q->theta_rad[0])) + "," + num(rad_to_deg(q->theta_rad[1]));
      if (v->size() == 3) out += "," + num(m_to_mm(q->lift_m));
      return out;
    });
  }
  auto v = parse_numbers(a.pos, "--pos", {2, 3}, "X_MM,Y_MM[,Z_MM]");
  if (!v) return report(io, v.error());
  auto q = solve_ik(k, *v);
  if (!q) return report(io, q.error());
  json j{{"robot", "ulrr"},
         {"x_mm", (*v)[0]},
         {"y_mm", (*v)[1]},
         {"theta_deg", {rad_to_deg(q->theta_rad[0]), rad_to_deg(q->theta_rad[1])}}};
  if (v->size() == 3) j["z_mm"] = m_to_mm(q->lift_m);
  if (auto jac = k.jacobian(q->theta_rad)) {
    j["condition"] = jac->condition;
    j["singularity_margin"] = jac->singularity.margin();
  }
  print_json(io, j);
  return kExitOk;
}

struct FkArgs {
  UlrrArgs geo;
  std::string theta;
  bool batch = false;
};

int run_fk(Io& io, const FkArgs& a) {
  auto kin = a.geo.kinematics();
  if (!kin) return report(io, kin.error());
  const UlrrKinematics& k = *kin;
  if (a.batch) {
    return run_batch(io, [&](std::string_view line, std::size_t) -> CliResult<std::string> {
      auto v = parse_numbers(line, "", {2, 3}, "t1_deg,t2_deg[,z_mm]");
      if (!v) return tl::unexpected(v.error());
      auto p = solve_fk(k, *v, a.geo.mode());
      if (!p) return tl::unexpected(p.error());
      std::string out = num(m_to_mm(p->x())) + "," + num(m_to_mm(p->y()));
      if (v->size() == 3) out += "," + num(m_to_mm(p->z()));
      return out;
    });
  }
  auto v = parse_numbers(a.theta, "--theta", {2, 3}, "T1,T2[,Z_MM]");
  if (!v) return report(io, v.error());
  auto p = solve_fk(k, *v, a.geo.mode());
  if (!p) return report(io, p.error());
  json j{{"robot", "ulrr"},
         {"theta_deg", {(*v)[0], (*v)[1]}},
         {"x_mm", m_to_mm(p->x())},
         {"y_mm", m_to_mm(p->y())},
         {"assembly", a.geo.assembly}};
  if (v->size() == 3) j["z_mm"] = m_to_mm(p->z());
  print_json(io, j);
  return kExitOk;
}

}  // namespace

void add_ulrr_commands(CLI::App& parent, std::vector<Command>& commands) {
  CLI::App* ur = parent.add_subcommand("ulrr", "ULRR planar five-bar with lift");
  ur->require_subcommand(1);

  auto ik = std::make_shared<IkArgs>();
  CLI::App* ikc = ur->add_subcommand("ik", "inverse solution of positions: handle [mm] -> drive angles [deg]");
  auto* pos = ikc->add_option("--pos", ik->pos, "X_MM,Y_MM[,Z_MM]: handle position; Z is the lift");
  auto* batch = ikc->add_flag("--batch", ik->batch,
                              "read x_mm,y_mm[,z_mm] lines on stdin, print t1_deg,t2_deg[,z_mm]");
  pos->excludes(batch);
  ik->geo.add(*ikc, false);
  commands.push_back({ikc, [ik, pos, batch](Io& io) {
                        if (pos->count() == 0 && batch->count() == 0) {
                          return report(io, CliError{kExitUsage, "ulrr ik: give --pos X_MM,Y_MM[,Z_MM] or --batch"});
                        }
                        return run_ik(io, *ik);
                      }});

  auto fk = std::make_shared<FkArgs>();
  CLI::App* fkc = ur->add_subcommand("fk", "forward kinematics: drive angles [deg] -> handle [mm]");
  auto* theta = fkc->add_option("--theta", fk->theta, "T1,T2[,Z_MM]: drive angles [deg] and lift [mm]");
  auto* fbatch = fkc->add_flag("--batch", fk->batch,
                               "read t1_deg,t2_deg[,z_mm] lines on stdin, print x_mm,y_mm[,z_mm]");
  theta->excludes(fbatch);
  fk->geo.add(*fkc, true);
  commands.push_back({fkc, [fk, theta, fbatch](Io& io) {
                        if (theta->count() == 0 && fbatch->count() == 0) {
                          return report(io, CliError{kExitUsage, "ulrr fk: give --theta T1,T2[,Z_MM] or --batch"});
                        }
                        return run_fk(io, *fk);
                      }});
}

}  // namespace rehab::kincli
