#include "clinic/service/context.hpp"

#include <algorithm>
#include <cstdio>

#include "clinic/prescription/timefmt.hpp"
#include "clinic/service/checks.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

ServiceContext::ServiceContext(std::unique_ptr<rx::ClinicStore> store, CoreOptions options, Clock clock)
    : store_(std::move(store)), options_(options), clock_(std::move(clock)) {}

void ServiceContext::log(const std::string& line, rehab::log::Level level) const { rehab::log::write(level, line); }

Status require_admin(const Principal& p) {
  if (!p.is_admin()) return rx::fail(Errc::kForbidden, "only an admin may do this (you are " + p.actor() + ")");
  return {};
}

namespace access {

bool treats(const Principal& p, const rx::Patient& pt) {
  if (p.is_admin()) return true;
  if (p.therapist_id.empty()) return false;
  return pt.therapist_id == p.therapist_id ||
         std::find(pt.care_team.begin(), pt.care_team.end(), p.therapist_id) != pt.care_team.end();
}

Error deny(ServiceContext& c, const Principal& p, const std::string& type, const std::string& id,
                              const std::string& action, Errc code, const std::string& message) {
  (void)c.store().append_audit({0, c.now(), p.actor(), "access.denied", type, id,
                              json({{"action", action}, {"status", code == Errc::kNotFound ? 404 : 403}}).dump()});
  return Error{rx::make_error_code(code), message};
}

Result<rx::Patient> patient(ServiceContext& c, const Principal& p, const std::string& id, const std::string& action) {
  auto pt = c.store().patient(id);
  if (p.is_admin()) return pt;
  if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return pt;
  if (pt && treats(p, *pt)) return pt;
  const std::string message = "patient " + id + " does not exist or is not in your care";
  // Nothing can exist under a malformed id: not worth an audit entry.
  if (!check_id(id, contract::kEntityIdMaxLength, "patient id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny(c, p, "patient", id, action, Errc::kNotFound, message));
}

Result<rx::Device> device(ServiceContext& c, const Principal& p, const std::string& id, const std::string& action) {
  auto d = c.store().device(id);
  if (p.is_admin()) return d;
  if (!d && rx::kind(d.error()) != Errc::kNotFound) return d;
  if (d && d->assigned_patient_id.empty()) return d;
  if (d) {
    auto pt = c.store().patient(d->assigned_patient_id);
    if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return tl::unexpected(pt.error());
    if (pt && treats(p, *pt)) return d;
  }
  const std::string message = "device " + id + " does not exist or is assigned to a patient not in your care";
  if (!check_id(id, contract::kDeviceIdMaxLength, "device id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny(c, p, "device", id, action, Errc::kNotFound, message));
}

Result<rx::PrescriptionVersion> prescription(ServiceContext& c, const Principal& p, const std::string& id,
                                                                std::optional<std::uint32_t> version,
                                                                const std::string& action) {
  if (p.is_admin()) return c.store().prescription(id, version);
  const std::string message = "prescription " + id + " does not exist or is not for a patient in your care";
  auto latest = c.store().prescription(id, std::nullopt);
  if (!latest && rx::kind(latest.error()) != Errc::kNotFound) return latest;
  if (latest) {
    auto pt = c.store().patient(latest->patient_id);
    if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return tl::unexpected(pt.error());
    if (pt && treats(p, *pt)) return version ? c.store().prescription(id, version) : latest;
  }
  if (!check_id(id, contract::kEntityIdMaxLength, "prescription id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny(c, p, "prescription", id, action, Errc::kNotFound, message));
}

Result<std::optional<std::set<std::string>>> treated(ServiceContext& c, const Principal& p) {
  if (p.is_admin()) return std::optional<std::set<std::string>>();
  auto all = c.store().patients();
  if (!all) return tl::unexpected(all.error());
  std::set<std::string> mine;
  for (const auto& pt : *all)
    if (treats(p, pt)) mine.insert(pt.id);
  return std::optional<std::set<std::string>>(std::move(mine));
}

Status prescribe(ServiceContext& c, const Principal& p, const PrescribeRequest& r, const std::string& action) {
  if (p.is_admin()) return {};
  if (auto ok = check_id(r.patient_id, contract::kEntityIdMaxLength, "patient id"); !ok) return ok;
  if (auto ok = check_id(r.device_id, contract::kDeviceIdMaxLength, "device id"); !ok) return ok;
  if (auto pt = patient(c, p, r.patient_id, action); !pt) return tl::unexpected(pt.error());
  if (auto d = device(c, p, r.device_id, action); !d) return tl::unexpected(d.error());
  if (!r.prescription_id.empty())
    if (auto v = prescription(c, p, r.prescription_id, std::nullopt, action); !v) return tl::unexpected(v.error());
  return {};
}


}  // namespace access

}  // namespace rehab::clinic
