#include "clinic/prescription/rules.hpp"

#include <algorithm>
#include <exception>
#include <nlohmann/json.hpp>
#include <unordered_map>
#include <utility>

#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "idl/contract/language.hpp"
#include "device/core/civil_zone.hpp"

namespace rehab::prescription {

using nlohmann::json;
using Access = ClinicRows::Access;

// Returns the error of a failed Result or Status from the enclosing function.
#define REHAB_TRY(expr)                                                                                     \
  do {                                                                                                      \
    if (auto rehab_try_ = (expr); !rehab_try_) return tl::unexpected<Error>(std::move(rehab_try_).error()); \
  } while (false)

// Declares `var`, the Result of `expr`, returning its error when it failed.
#define REHAB_LET(var, expr) \
  auto var = (expr);         \
  if (!var) return tl::unexpected<Error>(std::move(var).error())

std::pair<std::string, std::string> audit_scope_arrays(const AuditScope& scope) {
  const auto h = json::error_handler_t::replace;
  json keys = json::array();
  for (const auto& [type, id] : scope.entities) keys.push_back(type + '\x1f' + id);
  return {json(scope.actors).dump(-1, ' ', false, h), keys.dump(-1, ' ', false, h)};
}

namespace {

json change(const std::string& from, const std::string& to) { return {{"from", from}, {"to", to}}; }

// A care team as given: sorted (byte order), without duplicates.
std::vector<std::string> normalised(std::vector<std::string> team) {
  std::sort(team.begin(), team.end());
  team.erase(std::unique(team.begin(), team.end()), team.end());
  return team;
}

Status audit_row(ClinicRows& rows, const ChangeContext& ctx, const std::string& action, const std::string& type,
                 const std::string& id, const json& detail) {
  return rows.insert_audit({0, ctx.t_utc_ns, ctx.actor, action, type, id, detail.dump()});
}

// "therapist:alice at 2024-05-01T10:00:00.000Z": the last change of an entity.
std::string last_change(ClinicRows& rows, const std::string& type, const std::string& id) {
  AuditFilter f;
  f.entity_type = type;
  f.entity_id = id;
  f.limit = 1;
  auto log = rows.audit(f);
  if (!log || log->empty()) return "someone else";
  return log->front().actor + " at " + format_utc(log->front().t_utc_ns);
}

// The conflict of an edit based on an old revision of a therapist, patient or device.
tl::unexpected<Error> stale_revision(ClinicRows& rows, const std::string& type, const std::string& id,
                                     std::int64_t current, std::int64_t based_on, const char* advice = "") {
  return fail(Errc::kConflict, type + " " + id + " was changed by " + last_change(rows, type, id) + " (now revision " +
                                   std::to_string(current) + "); your change was based on revision " +
                                   std::to_string(based_on) + advice);
}

// ------------------------------------------------------------ records from rows

Result<Therapist> find_therapist(ClinicRows& rows, const std::string& id) {
  REHAB_LET(t, rows.therapist(id));
  if (!*t) return fail(Errc::kNotFound, "therapist " + id + " does not exist");
  return std::move(**t);
}

Result<bool> therapist_exists(ClinicRows& rows, const std::string& id) {
  REHAB_LET(t, rows.therapist(id));
  return t->has_value();
}

Result<bool> patient_exists(ClinicRows& rows, const std::string& id) {
  REHAB_LET(p, rows.patient(id));
  return p->has_value();
}

Result<Patient> find_patient(ClinicRows& rows, const std::string& id) {
  REHAB_LET(p, rows.patient(id));
  if (!*p) return fail(Errc::kNotFound, "patient " + id + " does not exist");
  REHAB_LET(team, rows.care_team(id));
  Patient out = std::move(**p);
  for (auto& m : *team) out.care_team.push_back(std::move(m.therapist_id));
  std::sort(out.care_team.begin(), out.care_team.end());  // byte order, whatever the database's collation
  return out;
}

// Replaces a patient's care team (inside the caller's transaction).
// "" (the clinic's zone) or an IANA name this host's tzdata knows.
std::optional<std::string> zone_problem(const std::string& name) {
  if (name.empty()) return std::nullopt;
  auto z = TimeZone::named(name, "time_zone");
  if (z) return std::nullopt;
  return z.error().message;
}

// "" (the display's own language) or a well-formed BCP 47 tag.
std::optional<std::string> language_problem(const std::string& tag) {
  if (tag.empty()) return std::nullopt;
  if (auto problem = contract::language_tag_problem(tag)) return "language: " + *problem;
  return std::nullopt;
}

Status store_care_team(ClinicRows& rows, const std::string& patient_id, const std::vector<std::string>& team,
                       std::int64_t t_utc_ns) {
  REHAB_TRY(rows.delete_care_team(patient_id));
  for (const auto& t : team) {
    REHAB_LET(known, therapist_exists(rows, t));
    if (!*known)
      return fail(Errc::kInvalid, "care team of patient " + patient_id + ": therapist " + t + " does not exist");
    REHAB_TRY(rows.insert_care_team({patient_id, t, t_utc_ns}));
  }
  return {};
}

Result<Device> to_device(const DeviceRow& r) {
  Device d;
  d.id = r.id;
  d.model = r.model;
  d.serial = r.serial;
  if (r.report_json) {
    json j = json::parse(*r.report_json, nullptr, false);
    if (j.is_discarded()) return fail(Errc::kStorage, "device " + d.id + ": stored report is not JSON");
    auto rep = device_report_from_json(j);
    if (!rep) return fail(Errc::kStorage, "device " + d.id + ": " + rep.error().message);
    d.report = std::move(*rep);
  }
  d.report_utc_ns = r.report_utc_ns;
  d.last_seen_utc_ns = r.last_seen_utc_ns;
  d.assigned_patient_id = r.assigned_patient_id;
  d.created_utc_ns = r.created_utc_ns;
  d.updated_utc_ns = r.updated_utc_ns;
  d.revision = r.revision;
  return d;
}

Result<DeviceRow> find_device_row(ClinicRows& rows, const std::string& id) {
  REHAB_LET(d, rows.device(id));
  if (!*d) return fail(Errc::kNotFound, "device " + id + " does not exist");
  return std::move(**d);
}

Result<Device> find_device(ClinicRows& rows, const std::string& id) {
  REHAB_LET(d, find_device_row(rows, id));
  return to_device(*d);
}

Result<PrescriptionVersion> to_version(IssuedRow r) {
  PrescriptionVersion v;
  v.id = std::move(r.version.prescription_id);
  v.version = r.version.version;
  v.issue_seq = r.version.issue_seq;
  v.patient_id = std::move(r.patient_id);
  v.device_id = std::move(r.device_id);
  v.therapist_id = std::move(r.version.therapist_id);
  v.issued_utc_ns = r.version.issued_utc_ns;
  v.active = r.version.active;
  v.revoke_reason = std::move(r.version.revoke_reason);
  const std::string what = "prescription " + v.id + " v" + std::to_string(v.version);
  json pj = json::parse(r.version.plan_json, nullptr, false);
  if (pj.is_discarded()) return fail(Errc::kStorage, what + ": stored plan is not JSON");
  auto plan = plan_from_storage(pj);
  if (!plan) return fail(Errc::kStorage, what + ": " + plan.error().message);
  v.plan = std::move(*plan);
  v.source_format = std::move(r.version.source_format);
  v.source_text = std::move(r.version.source_text);
  v.delivery = parse_delivery(r.delivery.state).value_or(Delivery::kPending);
  v.delivery_reason = std::move(r.delivery.reason);
  v.published_utc_ns = r.delivery.published_utc_ns;
  v.acked_utc_ns = r.delivery.acked_utc_ns;
  return v;
}

Result<std::vector<PrescriptionVersion>> to_versions(Result<std::vector<IssuedRow>> rows) {
  if (!rows) return tl::unexpected<Error>(std::move(rows).error());
  std::vector<PrescriptionVersion> out;
  out.reserve(rows->size());
  for (auto& r : *rows) {
    REHAB_LET(v, to_version(std::move(r)));
    out.push_back(std::move(*v));
  }
  return out;
}

Result<PrescriptionVersion> find_version(ClinicRows& rows, const std::string& id,
                                         std::optional<std::uint32_t> version) {
  REHAB_LET(r, rows.version(id, version));
  if (*r) return to_version(std::move(**r));
  if (version) {
    REHAB_LET(p, rows.prescription(id));
    if (*p) return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(*version));
  }
  return fail(Errc::kNotFound, "prescription " + id + " does not exist");
}

// The conflict of a request based on an old version of a prescription.
tl::unexpected<Error> stale_version(const PrescriptionVersion& latest, std::uint32_t based_on, const char* request,
                                    const char* advice) {
  return fail(Errc::kConflict, "prescription " + latest.id + " is at version " + std::to_string(latest.version) +
                                   " (issued by " + latest.therapist_id + " at " + format_utc(latest.issued_utc_ns) +
                                   "); your " + request + " was based on version " + std::to_string(based_on) + advice);
}

// The prescription in force on a device: the newest whose latest version is active.
struct InForce {
  std::string id;
  std::string patient_id;
  std::uint32_t version = 0;
};
Result<std::optional<InForce>> in_force(ClinicRows& rows, const std::string& device_id) {
  REHAB_LET(latest, rows.latest_versions(std::nullopt, device_id));
  for (const auto& r : *latest)
    if (r.version.active)
      return std::optional<InForce>(InForce{r.version.prescription_id, r.patient_id, r.version.version});
  return std::optional<InForce>();
}

// A new version's rows: the version (the next issue number) and its pending delivery.
Status insert_version(ClinicRows& rows, VersionRow v, const ChangeContext& ctx) {
  REHAB_LET(seq, rows.max_issue_seq());
  v.issue_seq = *seq + 1;
  v.issued_utc_ns = ctx.t_utc_ns;
  REHAB_TRY(rows.insert_version(v));
  return rows.insert_delivery(
      {v.prescription_id, v.version, std::string(to_string(Delivery::kPending)), "", 0, 0, ctx.t_utc_ns});
}

}  // namespace

// ------------------------------------------------------------ transactions

ClinicRules::ClinicRules(std::unique_ptr<ClinicRows> rows) : rows_(std::move(rows)) {}
ClinicRules::~ClinicRules() = default;

int ClinicRules::schema_version() const { return rows_->schema_version(); }

template <class Body>
auto ClinicRules::transaction(Access access, Body&& body) -> decltype(body()) {
  if (auto begun = rows_->begin(access); !begun) return tl::unexpected<Error>(std::move(begun).error());
  try {
    auto out = body();
    if (!out) {
      rows_->rollback();
      return out;
    }
    if (auto committed = rows_->commit(); !committed) {
      rows_->rollback();
      return tl::unexpected<Error>(std::move(committed).error());
    }
    return out;
  } catch (const std::exception& e) {
    rows_->rollback();
    return fail(Errc::kStorage, std::string("clinic store: internal error: ") + e.what());
  } catch (...) {
    rows_->rollback();
    return fail(Errc::kStorage, "clinic store: internal error");
  }
}

// ------------------------------------------------------------ therapists

Result<Therapist> ClinicRules::add_therapist(const NewTherapist& t, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Therapist> {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, therapist_exists(rows, t.id));
    if (*known) return fail(Errc::kConflict, "therapist " + t.id + " already exists");
    REHAB_TRY(rows.insert_therapist({t.id, t.name, t.role, true, ctx.t_utc_ns, ctx.t_utc_ns, 1}, t.password_hash));
    REHAB_TRY(audit_row(rows, ctx, "therapist.create", "therapist", t.id,
                        {{"name", t.name}, {"role", std::string(to_string(t.role))}}));
    return find_therapist(rows, t.id);
  });
}

Result<Therapist> ClinicRules::update_therapist(const TherapistUpdate& u, std::int64_t expected_revision,
                                                const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Therapist> {
    ClinicRows& rows = *rows_;
    REHAB_LET(cur, find_therapist(rows, u.id));
    if (cur->revision != expected_revision)
      return stale_revision(rows, "therapist", u.id, cur->revision, expected_revision);
    json changed = json::object();
    Therapist next = *cur;
    if (u.name && *u.name != cur->name) {
      changed["name"] = change(cur->name, *u.name);
      next.name = *u.name;
    }
    if (u.role && *u.role != cur->role) {
      changed["role"] = change(std::string(to_string(cur->role)), std::string(to_string(*u.role)));
      next.role = *u.role;
    }
    if (u.active && *u.active != cur->active) {
      changed["active"] = {{"from", cur->active}, {"to", *u.active}};
      next.active = *u.active;
    }
    if (u.password_hash) changed["password"] = "changed";
    if (changed.empty()) return cur;
    next.updated_utc_ns = ctx.t_utc_ns;
    next.revision = cur->revision + 1;
    REHAB_TRY(rows.update_therapist(next, u.password_hash, expected_revision));
    // A deactivated therapist or a new password ends every login session.
    if (!next.active || u.password_hash) REHAB_TRY(rows.delete_auth_sessions_of(u.id));
    REHAB_TRY(audit_row(rows, ctx, "therapist.update", "therapist", u.id, {{"changed", changed}}));
    return find_therapist(rows, u.id);
  });
}

Result<Therapist> ClinicRules::therapist(const std::string& id) {
  return transaction(Access::kRead, [&] { return find_therapist(*rows_, id); });
}

Result<std::string> ClinicRules::password_hash(const std::string& therapist_id) {
  return transaction(Access::kRead, [&]() -> Result<std::string> {
    REHAB_LET(h, rows_->password_hash(therapist_id));
    if (!*h) return fail(Errc::kNotFound, "therapist " + therapist_id + " does not exist");
    return std::move(**h);
  });
}

Result<std::vector<Therapist>> ClinicRules::therapists() {
  return transaction(Access::kRead, [&] { return rows_->therapists(); });
}

Result<std::size_t> ClinicRules::therapist_count() {
  return transaction(Access::kRead, [&] { return rows_->therapist_count(); });
}

// ------------------------------------------------------------ patients

Result<Patient> ClinicRules::add_patient(const Patient& p, const std::optional<PatientIdentity>& identity,
                                         const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Patient> {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, patient_exists(rows, p.id));
    if (*known) return fail(Errc::kConflict, "patient " + p.id + " already exists");
    if (!p.therapist_id.empty()) {
      REHAB_LET(treating, therapist_exists(rows, p.therapist_id));
      if (!*treating) return fail(Errc::kInvalid, "therapist " + p.therapist_id + " does not exist");
    }
    if (auto z = zone_problem(p.time_zone)) return fail(Errc::kInvalid, *z);
    if (auto l = language_problem(p.language)) return fail(Errc::kInvalid, *l);
    const std::string language = p.language.empty() ? "" : contract::canonical_language_tag(p.language);
    REHAB_TRY(rows.insert_patient(
        {p.id, p.alias, p.therapist_id, ctx.t_utc_ns, ctx.t_utc_ns, 1, {}, p.time_zone, language}));
    const auto team = normalised(p.care_team);
    REHAB_TRY(store_care_team(rows, p.id, team, ctx.t_utc_ns));
    if (identity) {
      PatientIdentity i = *identity;
      i.updated_utc_ns = ctx.t_utc_ns;
      REHAB_TRY(rows.upsert_identity(p.id, i));
    }
    REHAB_TRY(audit_row(rows, ctx, "patient.create", "patient", p.id,
                        {{"alias", p.alias},
                         {"therapist_id", p.therapist_id},
                         {"care_team", team},
                         {"identity", identity.has_value()},
                         {"time_zone", p.time_zone},
                         {"language", language}}));
    return find_patient(rows, p.id);
  });
}

Result<Patient> ClinicRules::update_patient(const PatientUpdate& u, std::int64_t expected_revision,
                                            const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Patient> {
    ClinicRows& rows = *rows_;
    REHAB_LET(cur, find_patient(rows, u.id));
    if (cur->revision != expected_revision)
      return stale_revision(rows, "patient", u.id, cur->revision, expected_revision, ": reload and apply it again");
    json changed = json::object();
    Patient next = *cur;
    if (u.alias && *u.alias != cur->alias) {
      changed["alias"] = change(cur->alias, *u.alias);
      next.alias = *u.alias;
    }
    if (u.therapist_id && *u.therapist_id != cur->therapist_id) {
      if (!u.therapist_id->empty()) {
        REHAB_LET(treating, therapist_exists(rows, *u.therapist_id));
        if (!*treating) return fail(Errc::kInvalid, "therapist " + *u.therapist_id + " does not exist");
      }
      changed["therapist_id"] = change(cur->therapist_id, *u.therapist_id);
      next.therapist_id = *u.therapist_id;
    }
    if (u.time_zone && *u.time_zone != cur->time_zone) {
      if (auto z = zone_problem(*u.time_zone)) return fail(Errc::kInvalid, *z);
      changed["time_zone"] = change(cur->time_zone, *u.time_zone);
      next.time_zone = *u.time_zone;
    }
    if (u.language) {
      if (auto l = language_problem(*u.language)) return fail(Errc::kInvalid, *l);
      const std::string language = u.language->empty() ? "" : contract::canonical_language_tag(*u.language);
      if (language != cur->language) {
        changed["language"] = change(cur->language, language);
        next.language = language;
      }
    }
    std::optional<std::vector<std::string>> team;
    if (u.care_team && normalised(*u.care_team) != cur->care_team) {
      team = normalised(*u.care_team);
      changed["care_team"] = {{"from", cur->care_team}, {"to", *team}};
    }
    if (changed.empty()) return cur;
    next.updated_utc_ns = ctx.t_utc_ns;
    next.revision = cur->revision + 1;
    REHAB_TRY(rows.update_patient(next, expected_revision));
    if (team) REHAB_TRY(store_care_team(rows, u.id, *team, ctx.t_utc_ns));
    REHAB_TRY(audit_row(rows, ctx, "patient.update", "patient", u.id, {{"changed", changed}}));
    return find_patient(rows, u.id);
  });
}

Result<Patient> ClinicRules::patient(const std::string& id) {
  return transaction(Access::kRead, [&] { return find_patient(*rows_, id); });
}

Result<std::vector<Patient>> ClinicRules::patients() {
  return transaction(Access::kRead, [&]() -> Result<std::vector<Patient>> {
    REHAB_LET(out, rows_->patients());
    // Care teams in one query.
    REHAB_LET(teams, rows_->care_team(std::nullopt));
    std::unordered_map<std::string, std::size_t> at;
    for (std::size_t i = 0; i < out->size(); ++i) at.emplace((*out)[i].id, i);
    for (auto& m : *teams)
      if (auto it = at.find(m.patient_id); it != at.end())
        (*out)[it->second].care_team.push_back(std::move(m.therapist_id));
    for (auto& p : *out) std::sort(p.care_team.begin(), p.care_team.end());
    return out;
  });
}

Result<std::optional<PatientIdentity>> ClinicRules::read_identity(const std::string& patient_id,
                                                                  const ChangeContext& ctx) {
  // The read is audited: a write.
  return transaction(Access::kExclusive, [&]() -> Result<std::optional<PatientIdentity>> {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, patient_exists(rows, patient_id));
    if (!*known) return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    REHAB_LET(out, rows.identity(patient_id));
    REHAB_TRY(audit_row(rows, ctx, "patient.identity.read", "patient", patient_id, {{"present", out->has_value()}}));
    return out;
  });
}

Status ClinicRules::set_identity(const std::string& patient_id, const PatientIdentity& identity,
                                 const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Status {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, patient_exists(rows, patient_id));
    if (!*known) return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    PatientIdentity i = identity;
    i.updated_utc_ns = ctx.t_utc_ns;
    REHAB_TRY(rows.upsert_identity(patient_id, i));
    // The audit names which fields are set, never their values.
    json fields = json::array();
    if (!identity.full_name.empty()) fields.push_back("full_name");
    if (!identity.birth_date.empty()) fields.push_back("birth_date");
    if (!identity.record_number.empty()) fields.push_back("record_number");
    if (!identity.contact.empty()) fields.push_back("contact");
    return audit_row(rows, ctx, "patient.identity.set", "patient", patient_id, {{"fields", fields}});
  });
}

// ------------------------------------------------------------ devices

Result<Device> ClinicRules::register_device(const DeviceRegistration& r, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Device> {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, rows.device(r.id));
    if (*known) return fail(Errc::kConflict, "device " + r.id + " already exists");
    DeviceRow d;
    d.id = r.id;
    d.model = r.model;
    d.serial = r.serial;
    d.created_utc_ns = d.updated_utc_ns = ctx.t_utc_ns;
    d.revision = 1;
    REHAB_TRY(rows.insert_device(d));
    REHAB_TRY(audit_row(rows, ctx, "device.register", "device", r.id,
                        {{"model", std::string(to_string(r.model))}, {"serial", r.serial}}));
    return find_device(rows, r.id);
  });
}

Result<Device> ClinicRules::apply_device_info(const DeviceInfoUpdate& u, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Device> {
    ClinicRows& rows = *rows_;
    const std::string report = to_json(u.report).dump();
    REHAB_LET(row, rows.device(u.id));
    if (!*row) {
      DeviceRow d;
      d.id = u.id;
      d.model = u.model;
      d.serial = u.serial;
      d.report_json = report;
      d.report_utc_ns = d.last_seen_utc_ns = u.received_utc_ns;
      d.created_utc_ns = d.updated_utc_ns = ctx.t_utc_ns;
      d.revision = 1;
      REHAB_TRY(rows.insert_device(d));
      REHAB_TRY(audit_row(rows, ctx, "device.discover", "device", u.id,
                          {{"model", std::string(to_string(u.model))},
                           {"serial", u.serial},
                           {"calibration_version", u.report.calibration_version}}));
      return find_device(rows, u.id);
    }
    REHAB_LET(cur, to_device(**row));
    json changed = json::object();
    if (cur->model != u.model)
      changed["model"] = change(std::string(to_string(cur->model)), std::string(to_string(u.model)));
    if (cur->serial != u.serial) changed["serial"] = change(cur->serial, u.serial);
    const std::string old_report = cur->report ? to_json(*cur->report).dump() : "";
    if (old_report != report) {
      json rc = json::object();
      if (!cur->report || cur->report->calibration_version != u.report.calibration_version)
        rc["calibration_version"] = {{"from", cur->report ? cur->report->calibration_version : 0},
                                     {"to", u.report.calibration_version}};
      if (!cur->report || cur->report->software_version != u.report.software_version)
        rc["software_version"] = change(cur->report ? cur->report->software_version : "", u.report.software_version);
      changed["report"] = rc.empty() ? json("limits or geometry changed") : rc;
    }
    // Unchanged: only the reception time moves (not audited, same revision).
    DeviceRow next = **row;
    next.report_utc_ns = u.received_utc_ns;
    next.last_seen_utc_ns = u.received_utc_ns;
    if (!changed.empty()) {
      next.model = u.model;
      next.serial = u.serial;
      next.report_json = report;
      next.updated_utc_ns = ctx.t_utc_ns;
      next.revision = cur->revision + 1;
    }
    REHAB_TRY(rows.update_device(next, cur->revision));
    if (!changed.empty()) REHAB_TRY(audit_row(rows, ctx, "device.info", "device", u.id, {{"changed", changed}}));
    return find_device(rows, u.id);
  });
}

Status ClinicRules::record_device_seen(const std::string& device_id, std::int64_t t_utc_ns) {
  // Liveliness is high-rate: one unserialised statement.
  return transaction(Access::kWrite, [&] { return rows_->raise_last_seen(device_id, t_utc_ns); });
}

Result<Device> ClinicRules::assign_device(const std::string& device_id, const std::string& patient_id,
                                          std::optional<std::int64_t> expected_revision, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<Device> {
    ClinicRows& rows = *rows_;
    REHAB_LET(row, find_device_row(rows, device_id));
    REHAB_LET(cur, to_device(*row));
    if (!patient_id.empty()) {
      REHAB_LET(known, patient_exists(rows, patient_id));
      if (!*known) return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    }
    if (expected_revision && *expected_revision != cur->revision)
      return stale_revision(rows, "device", device_id, cur->revision, *expected_revision);
    if (cur->assigned_patient_id == patient_id) return cur;
    REHAB_LET(force, in_force(rows, device_id));
    if (*force && (*force)->patient_id != patient_id)
      return fail(Errc::kConflict, "device " + device_id + " runs prescription " + (*force)->id + " (version " +
                                       std::to_string((*force)->version) + ") of patient " + (*force)->patient_id +
                                       ": revoke it before assigning the device to " +
                                       (patient_id.empty() ? std::string("nobody") : "patient " + patient_id));
    DeviceRow next = *row;
    next.assigned_patient_id = patient_id;
    next.updated_utc_ns = ctx.t_utc_ns;
    next.revision = row->revision + 1;
    REHAB_TRY(rows.update_device(next, row->revision));
    REHAB_TRY(audit_row(rows, ctx, patient_id.empty() ? "device.unassign" : "device.assign", "device", device_id,
                        {{"patient_id", change(cur->assigned_patient_id, patient_id)}}));
    return find_device(rows, device_id);
  });
}

Result<Device> ClinicRules::device(const std::string& id) {
  return transaction(Access::kRead, [&] { return find_device(*rows_, id); });
}

Result<std::vector<Device>> ClinicRules::devices() {
  return transaction(Access::kRead, [&]() -> Result<std::vector<Device>> {
    REHAB_LET(rows, rows_->devices());
    std::vector<Device> out;
    out.reserve(rows->size());
    for (const auto& r : *rows) {
      REHAB_LET(d, to_device(r));
      out.push_back(std::move(*d));
    }
    return out;
  });
}

// ------------------------------------------------------------ prescriptions

Result<PrescriptionVersion> ClinicRules::issue(const NewVersion& v, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<PrescriptionVersion> {
    ClinicRows& rows = *rows_;
    REHAB_LET(known, patient_exists(rows, v.patient_id));
    if (!*known) return fail(Errc::kNotFound, "patient " + v.patient_id + " does not exist");
    REHAB_LET(row, find_device_row(rows, v.device_id));
    REHAB_LET(dev, to_device(*row));
    if (!dev->assigned_patient_id.empty() && dev->assigned_patient_id != v.patient_id)
      return fail(Errc::kConflict, "device " + v.device_id + " is assigned to patient " + dev->assigned_patient_id +
                                       ", not " + v.patient_id);
    if (dev->model != v.plan.model)
      return fail(Errc::kInvalid, "the plan is for a " + std::string(to_string(v.plan.model)) + " but device " +
                                      v.device_id + " is a " + std::string(to_string(dev->model)));
    std::string id = v.prescription_id;
    std::uint32_t version = 1;
    if (id.empty()) {
      id = v.new_id;
      if (id.empty()) return fail(Errc::kInvalid, "a new prescription needs an id");
      REHAB_LET(taken, rows.prescription(id));
      if (*taken) return fail(Errc::kConflict, "prescription " + id + " already exists");
      REHAB_LET(force, in_force(rows, v.device_id));
      if (*force)
        return fail(Errc::kConflict, "device " + v.device_id + " already runs prescription " + (*force)->id +
                                         " (version " + std::to_string((*force)->version) +
                                         "): issue a new version of it or revoke it first");
      REHAB_TRY(rows.insert_prescription({id, v.patient_id, v.device_id, 1, ctx.t_utc_ns}));
    } else {
      REHAB_LET(latest, find_version(rows, id, std::nullopt));
      if (latest->patient_id != v.patient_id || latest->device_id != v.device_id)
        return fail(Errc::kInvalid, "prescription " + id + " belongs to patient " + latest->patient_id + " on device " +
                                        latest->device_id + ", not patient " + v.patient_id + " on device " +
                                        v.device_id);
      if (v.base_version && *v.base_version != latest->version)
        return stale_version(*latest, *v.base_version, "edit", ": reload it and apply your changes again");
      if (!latest->active)
        return fail(Errc::kConflict, "prescription " + id + " was revoked at version " +
                                         std::to_string(latest->version) + "; issue a new prescription instead");
      version = latest->version + 1;
      REHAB_TRY(rows.update_latest_version(id, version, latest->version));
    }
    if (dev->assigned_patient_id.empty()) {
      // A free device goes to the patient it is prescribed for.
      DeviceRow next = *row;
      next.assigned_patient_id = v.patient_id;
      next.updated_utc_ns = ctx.t_utc_ns;
      next.revision = row->revision + 1;
      REHAB_TRY(rows.update_device(next, row->revision));
      REHAB_TRY(audit_row(rows, ctx, "device.assign", "device", v.device_id,
                          {{"patient_id", change("", v.patient_id)}, {"by", "prescription " + id}}));
    }
    VersionRow row_v;
    row_v.prescription_id = id;
    row_v.version = version;
    row_v.therapist_id = v.therapist_id;
    row_v.active = true;
    row_v.plan_json = plan_to_storage(v.plan).dump();
    row_v.source_format = v.source_format;
    row_v.source_text = v.source_text;
    REHAB_TRY(insert_version(rows, std::move(row_v), ctx));
    json detail = {{"version", version},
                   {"patient_id", v.patient_id},
                   {"device_id", v.device_id},
                   {"blocks", v.plan.blocks.size()},
                   {"source_format", v.source_format}};
    if (v.base_version) detail["base_version"] = *v.base_version;
    REHAB_TRY(audit_row(rows, ctx, "prescription.issue", "prescription", id, detail));
    return find_version(rows, id, version);
  });
}

Result<PrescriptionVersion> ClinicRules::revoke(const std::string& prescription_id,
                                                std::optional<std::uint32_t> base_version,
                                                const std::string& therapist_id, const std::string& reason,
                                                const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Result<PrescriptionVersion> {
    ClinicRows& rows = *rows_;
    REHAB_LET(latest, find_version(rows, prescription_id, std::nullopt));
    if (base_version && *base_version != latest->version) return stale_version(*latest, *base_version, "request", "");
    if (!latest->active)
      return fail(Errc::kConflict, "prescription " + prescription_id + " is already revoked (version " +
                                       std::to_string(latest->version) + ")");
    const std::uint32_t version = latest->version + 1;
    REHAB_TRY(rows.update_latest_version(prescription_id, version, latest->version));
    // A revocation is a version of its own, inactive, with the plan it ends.
    VersionRow row_v;
    row_v.prescription_id = prescription_id;
    row_v.version = version;
    row_v.therapist_id = therapist_id;
    row_v.active = false;
    row_v.revoke_reason = reason;
    row_v.plan_json = plan_to_storage(latest->plan).dump();
    REHAB_TRY(insert_version(rows, std::move(row_v), ctx));
    REHAB_TRY(audit_row(rows, ctx, "prescription.revoke", "prescription", prescription_id,
                        {{"version", version}, {"reason", reason}}));
    return find_version(rows, prescription_id, version);
  });
}

Result<PrescriptionVersion> ClinicRules::prescription(const std::string& id, std::optional<std::uint32_t> version) {
  return transaction(Access::kRead, [&] { return find_version(*rows_, id, version); });
}

Result<std::vector<PrescriptionVersion>> ClinicRules::history(const std::string& id) {
  return transaction(Access::kRead, [&]() -> Result<std::vector<PrescriptionVersion>> {
    REHAB_LET(out, to_versions(rows_->history(id)));
    if (out->empty()) return fail(Errc::kNotFound, "prescription " + id + " does not exist");
    return out;
  });
}

Result<std::vector<PrescriptionVersion>> ClinicRules::prescriptions(const PrescriptionFilter& f) {
  return transaction(Access::kRead, [&] { return to_versions(rows_->latest_versions(f.patient_id, f.device_id)); });
}

Result<std::vector<PrescriptionVersion>> ClinicRules::device_versions(const std::string& device_id) {
  return transaction(Access::kRead, [&] { return to_versions(rows_->device_versions(device_id)); });
}

Status ClinicRules::set_delivery(const std::string& id, std::uint32_t version, Delivery state,
                                 const std::string& reason, std::int64_t published_utc_ns, std::int64_t acked_utc_ns,
                                 const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Status {
    ClinicRows& rows = *rows_;
    REHAB_LET(cur, rows.delivery(id, version));
    if (!*cur) return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(version));
    DeliveryRow next = **cur;
    next.state = std::string(to_string(state));
    next.reason = reason;
    if (published_utc_ns != 0) next.published_utc_ns = published_utc_ns;
    if (acked_utc_ns != 0) next.acked_utc_ns = acked_utc_ns;
    next.updated_utc_ns = ctx.t_utc_ns;
    REHAB_TRY(rows.update_delivery(next));
    const DeliveryRow& from = **cur;
    if (from.state == next.state && from.reason == reason) return {};
    json detail = {{"version", version}, {"from", from.state}, {"to", next.state}};
    if (!reason.empty()) detail["reason"] = reason;
    return audit_row(rows, ctx, "prescription.delivery", "prescription", id, detail);
  });
}

// ------------------------------------------------------------ login sessions

Status ClinicRules::create_auth_session(const AuthSession& s, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Status {
    REHAB_TRY(rows_->insert_auth_session(s));
    // The token hash's prefix lets an administrator match log lines to sessions.
    return audit_row(*rows_, ctx, "login", "therapist", s.therapist_id,
                     {{"session", s.token_hash.substr(0, 8)}, {"expires_utc", format_utc(s.expires_utc_ns)}});
  });
}

Result<std::optional<AuthSession>> ClinicRules::auth_session(const std::string& token_hash) {
  return transaction(Access::kRead, [&] { return rows_->auth_session(token_hash); });
}

Status ClinicRules::touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) {
  return transaction(Access::kWrite, [&] { return rows_->touch_auth_session(token_hash, t_utc_ns); });
}

Status ClinicRules::delete_auth_session(const std::string& token_hash, const ChangeContext& ctx) {
  return transaction(Access::kExclusive, [&]() -> Status {
    REHAB_LET(cur, rows_->auth_session(token_hash));
    if (!*cur) return {};  // already gone
    REHAB_TRY(rows_->delete_auth_session(token_hash));
    return audit_row(*rows_, ctx, "logout", "therapist", (*cur)->therapist_id, {{"session", token_hash.substr(0, 8)}});
  });
}

Result<std::size_t> ClinicRules::purge_auth_sessions(std::int64_t t_utc_ns) {
  return transaction(Access::kWrite, [&] { return rows_->delete_expired_auth_sessions(t_utc_ns); });
}

// ------------------------------------------------------------ exercise sessions

Result<bool> ClinicRules::record_session(const SessionReport& s) {
  return transaction(Access::kWrite, [&] { return rows_->upsert_session(s); });
}

Result<std::vector<SessionReport>> ClinicRules::sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                         std::int64_t to_utc_ns) {
  return transaction(Access::kRead, [&] { return rows_->sessions(patient_id, from_utc_ns, to_utc_ns); });
}

// ------------------------------------------------------------ audit

Status ClinicRules::append_audit(const AuditEntry& e) {
  json detail = json::parse(e.detail.empty() ? std::string("{}") : e.detail, nullptr, false);
  if (detail.is_discarded()) detail = {{"text", e.detail}};
  return transaction(Access::kWrite, [&] {
    return audit_row(*rows_, {e.actor, e.t_utc_ns}, e.action, e.entity_type, e.entity_id, detail);
  });
}

Result<std::vector<AuditEntry>> ClinicRules::audit(const AuditFilter& f) {
  AuditFilter bounded = f;
  bounded.limit = std::min<std::size_t>(f.limit, 10000);
  return transaction(Access::kRead, [&] { return rows_->audit(bounded); });
}

}  // namespace rehab::prescription
