#include "clinic/service/directory.hpp"

#include <algorithm>
#include <utility>

#include "clinic/prescription/timefmt.hpp"
#include "clinic/service/checks.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {
constexpr std::size_t kMaxCareTeam = 32;
}  // namespace

// ---------------------------------------------------------------- therapists

Result<rx::Therapist> Directory::add_therapist(const Principal& p, const std::string& id, const std::string& name,
                                                rx::Role role, const std::string& password) {
  if (auto ok = require_admin(p); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_id(id, contract::kEntityIdMaxLength, "therapist id"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_text(name, 128, "name"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_password_rules(password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  auto h = hash_password(password, c_.options().hash_cost);
  if (!h) return tl::unexpected(h.error());
  auto lock = c_.lock();
  return c_.store().add_therapist({id, name.empty() ? id : name, role, *h}, c_.ctx(p));
}

Result<std::vector<rx::Therapist>> Directory::therapists(const Principal&) {
  auto lock = c_.lock();
  return c_.store().therapists();
}

Result<rx::Therapist> Directory::therapist(const Principal&, const std::string& id) {
  auto lock = c_.lock();
  return c_.store().therapist(id);
}

Result<rx::Therapist> Directory::update_therapist(const Principal& p, const rx::TherapistUpdate& u,
                                                   std::int64_t revision) {
  const bool self = !p.is_local() && p.therapist_id == u.id;
  if (!p.is_admin() && !(self && !u.role && !u.active && !u.password_hash))
    return rx::fail(Errc::kForbidden, "only an admin may change another therapist's account, role or status");
  if (u.name)
    if (auto ok = check_text(*u.name, 128, "name"); !ok) return tl::unexpected(ok.error());
  auto lock = c_.lock();
  auto cur = c_.store().therapist(u.id);
  if (!cur) return cur;
  const bool loses_admin = cur->role == rx::Role::kAdmin && cur->active &&
                           ((u.role && *u.role != rx::Role::kAdmin) || (u.active && !*u.active));
  if (loses_admin) {
    auto all = c_.store().therapists();
    if (!all) return tl::unexpected(all.error());
    const auto admins = std::count_if(all->begin(), all->end(), [](const rx::Therapist& t) {
      return t.active && t.role == rx::Role::kAdmin;
    });
    if (admins <= 1) return rx::fail(Errc::kConflict, "at least one active admin must remain");
  }
  return c_.store().update_therapist(u, revision, c_.ctx(p));
}


// ---------------------------------------------------------------- patients

Result<rx::Patient> Directory::add_patient(const Principal& p, const NewPatientRequest& r) {
  if (!r.id.empty())
    if (auto ok = check_id(r.id, contract::kEntityIdMaxLength, "patient id"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_text(r.alias, 128, "alias"); !ok) return tl::unexpected(ok.error());
  if (!r.therapist_id.empty())
    if (auto ok = check_id(r.therapist_id, contract::kEntityIdMaxLength, "therapist id"); !ok) return tl::unexpected(ok.error());
  if (r.identity) {
    const auto& i = *r.identity;
    for (const auto& [v, what] : {std::pair{&i.full_name, "full_name"}, std::pair{&i.record_number, "record_number"},
                                  std::pair{&i.contact, "contact"}})
      if (auto ok = check_text(*v, 256, what); !ok) return tl::unexpected(ok.error());
    if (!i.birth_date.empty())
      if (auto problem = rx::birth_date_problem(i.birth_date, c_.now())) return rx::fail(Errc::kInvalid, *problem);
  }
  rx::Patient pt;
  pt.alias = r.alias;
  pt.therapist_id = r.therapist_id;
  pt.time_zone = r.time_zone;
  pt.language = r.language;
  auto lock = c_.lock();
  // A therapist registers patients into their own care.
  if (!p.is_admin()) {
    if (pt.therapist_id.empty()) pt.therapist_id = p.therapist_id;
    if (pt.therapist_id != p.therapist_id)
      return tl::unexpected(access::deny(c_, p, "therapist", pt.therapist_id, "patient.create", Errc::kForbidden,
                                        "a therapist registers patients into their own care: therapist_id must be " +
                                            p.therapist_id + " (or left out); an admin may name another therapist"));
  }
  for (int attempt = 0;; ++attempt) {
    pt.id = r.id.empty() ? "P-" + random_code(8) : r.id;
    auto out = c_.store().add_patient(pt, r.identity, c_.ctx(p));
    if (out || !r.id.empty() || rx::kind(out.error()) != Errc::kConflict || attempt >= 4) return out;
  }
}

Result<std::vector<rx::Patient>> Directory::patients(const Principal& p) {
  auto lock = c_.lock();
  auto all = c_.store().patients();
  if (!all || p.is_admin()) return all;
  std::vector<rx::Patient> mine;
  for (auto& pt : *all)
    if (access::treats(p, pt)) mine.push_back(std::move(pt));
  return mine;
}

Result<rx::Patient> Directory::patient(const Principal& p, const std::string& id) {
  auto lock = c_.lock();
  return access::patient(c_, p, id, "patient.read");
}

Result<rx::Patient> Directory::update_patient(const Principal& p, const rx::PatientUpdate& u, std::int64_t revision) {
  if (u.alias)
    if (auto ok = check_text(*u.alias, 128, "alias"); !ok) return tl::unexpected(ok.error());
  if (u.therapist_id && !u.therapist_id->empty())
    if (auto ok = check_id(*u.therapist_id, contract::kEntityIdMaxLength, "therapist id"); !ok) return tl::unexpected(ok.error());
  std::optional<std::vector<std::string>> team;
  if (u.care_team) {
    if (u.care_team->size() > kMaxCareTeam)
      return rx::fail(Errc::kInvalid, "a care team has at most " + std::to_string(kMaxCareTeam) + " therapists");
    for (const auto& t : *u.care_team)
      if (auto ok = check_id(t, contract::kEntityIdMaxLength, "care_team therapist id"); !ok) return tl::unexpected(ok.error());
    team = *u.care_team;
    std::sort(team->begin(), team->end());
    team->erase(std::unique(team->begin(), team->end()), team->end());
  }
  auto lock = c_.lock();
  auto cur = access::patient(c_, p, u.id, "patient.update");
  if (!cur) return cur;
  // Who treats the patient is changed by the responsible therapist or an admin.
  const bool hands_over = u.therapist_id && *u.therapist_id != cur->therapist_id;
  const bool changes_team = team && *team != cur->care_team;
  if (!p.is_admin() && (hands_over || changes_team) && cur->therapist_id != p.therapist_id)
    return tl::unexpected(access::deny(c_, p, "patient", u.id, hands_over ? "patient.handover" : "patient.care_team",
                                      Errc::kForbidden,
                                      "only patient " + u.id + "'s responsible therapist (" +
                                          (cur->therapist_id.empty() ? std::string("none") : cur->therapist_id) +
                                          ") or an admin may change who treats the patient"));
  return c_.store().update_patient(u, revision, c_.ctx(p));
}

Result<std::optional<rx::PatientIdentity>> Directory::identity(const Principal& p, const std::string& patient_id) {
  auto lock = c_.lock();
  if (auto pt = access::patient(c_, p, patient_id, "patient.identity.read"); !pt) return tl::unexpected(pt.error());
  return c_.store().read_identity(patient_id, c_.ctx(p));  // audited by the store
}

Status Directory::set_identity(const Principal& p, const std::string& patient_id, const rx::PatientIdentity& i) {
  for (const auto& [v, what] : {std::pair{&i.full_name, "full_name"}, std::pair{&i.record_number, "record_number"},
                                std::pair{&i.contact, "contact"}})
    if (auto ok = check_text(*v, 256, what); !ok) return ok;
  if (!i.birth_date.empty())
    if (auto problem = rx::birth_date_problem(i.birth_date, c_.now())) return rx::fail(Errc::kInvalid, *problem);
  auto lock = c_.lock();
  if (auto pt = access::patient(c_, p, patient_id, "patient.identity.set"); !pt) return tl::unexpected(pt.error());
  return c_.store().set_identity(patient_id, i, c_.ctx(p));
}

// ---------------------------------------------------------------- devices

Result<rx::Device> Directory::register_device(const Principal& p, const std::string& id, rx::DeviceModel model,
                                               const std::string& serial) {
  if (auto ok = check_id(id, contract::kDeviceIdMaxLength, "device id"); !ok) return tl::unexpected(ok.error());
  if (model == rx::DeviceModel::kUnknown) return rx::fail(Errc::kInvalid, "device model is required (spindle or ulrr)");
  if (auto ok = check_text(serial, 64, "serial"); !ok) return tl::unexpected(ok.error());
  auto lock = c_.lock();
  return c_.store().register_device({id, model, serial}, c_.ctx(p));
}


Result<rx::Device> Directory::assign_device(const Principal& p, const std::string& device_id,
                                             const std::string& patient_id, std::optional<std::int64_t> revision) {
  auto lock = c_.lock();
  if (!p.is_admin()) {
    if (auto d = access::device(c_, p, device_id, "device.assign"); !d) return d;
    if (!patient_id.empty())
      if (auto pt = access::patient(c_, p, patient_id, "device.assign"); !pt) return tl::unexpected(pt.error());
  }
  return c_.store().assign_device(device_id, patient_id, revision, c_.ctx(p));
}

Result<rx::DeviceCaps> Directory::device_caps(const Principal& p, const std::string& device_id) {
  auto lock = c_.lock();
  auto d = access::device(c_, p, device_id, "device.schema");
  if (!d) return tl::unexpected(d.error());
  return rx::device_caps(*d);
}


Result<std::vector<rx::AuditEntry>> Directory::audit(const Principal& p, const rx::AuditFilter& f) {
  auto lock = c_.lock();
  if (p.is_admin()) return c_.store().audit(f);
  // A therapist reads their own actions, what happened to their own account,
  // and the entries of the patients in their care and of those patients'
  // prescriptions. Device entries are admins' (a device's history names the
  // patients it served before).
  auto mine = access::treated(c_, p);
  if (!mine) return tl::unexpected(mine.error());
  rx::AuditScope scope;
  scope.actors.push_back(p.actor());
  scope.entities.emplace_back("therapist", p.therapist_id);
  for (const auto& id : **mine) scope.entities.emplace_back("patient", id);
  auto rxs = c_.store().prescriptions({});
  if (!rxs) return tl::unexpected(rxs.error());
  for (const auto& v : *rxs)
    if ((*mine)->count(v.patient_id) > 0) scope.entities.emplace_back("prescription", v.id);
  rx::AuditFilter scoped = f;
  scoped.scope = std::move(scope);
  return c_.store().audit(scoped);
}


}  // namespace rehab::clinic
