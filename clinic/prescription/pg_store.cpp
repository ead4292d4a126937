#include "clinic/prescription/pg_store.hpp"

#include <algorithm>
#include <unordered_map>
#include <utility>

#include <nlohmann/json.hpp>

#include "clinic/pgsql/pg.hpp"
#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {

using nlohmann::json;

namespace {

using Opt = std::optional<std::string>;
using Tx = pqxx::transaction_base;

constexpr const char* kSchema = "rehab_clinic";

// ------------------------------------------------------------ schema

// The SQLite schema's versions, in PostgreSQL, with a site id in every key.
// Never edit a released migration: add a new one.
constexpr pgsql::Migration kMigrations[] = {
    {1, "patients, therapists, devices, prescriptions, audit log", R"sql(
CREATE TABLE therapists (
  site_id TEXT NOT NULL,
  id TEXT NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  name TEXT NOT NULL,
  role TEXT NOT NULL CHECK (role IN ('therapist', 'admin')),
  password_hash TEXT NOT NULL,
  active BOOLEAN NOT NULL DEFAULT true,
  created_utc_ns BIGINT NOT NULL,
  updated_utc_ns BIGINT NOT NULL,
  revision BIGINT NOT NULL DEFAULT 1,
  PRIMARY KEY (site_id, id)
);
CREATE TABLE patients (
  site_id TEXT NOT NULL,
  id TEXT NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  alias TEXT NOT NULL DEFAULT '',
  therapist_id TEXT,
  created_utc_ns BIGINT NOT NULL,
  updated_utc_ns BIGINT NOT NULL,
  revision BIGINT NOT NULL DEFAULT 1,
  PRIMARY KEY (site_id, id),
  FOREIGN KEY (site_id, therapist_id) REFERENCES therapists (site_id, id)
);
-- Identifying details live apart from the pseudonymous record.
CREATE TABLE patient_identity (
  site_id TEXT NOT NULL,
  patient_id TEXT NOT NULL,
  full_name TEXT NOT NULL DEFAULT '',
  birth_date TEXT NOT NULL DEFAULT '',
  record_number TEXT NOT NULL DEFAULT '',
  contact TEXT NOT NULL DEFAULT '',
  updated_utc_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, patient_id),
  FOREIGN KEY (site_id, patient_id) REFERENCES patients (site_id, id)
);
CREATE TABLE devices (
  site_id TEXT NOT NULL,
  id TEXT NOT NULL CHECK (length(id) BETWEEN 1 AND 32),
  model INTEGER NOT NULL CHECK (model IN (0, 1, 2)),
  serial TEXT NOT NULL DEFAULT '',
  report_json TEXT,
  report_utc_ns BIGINT NOT NULL DEFAULT 0,
  last_seen_utc_ns BIGINT NOT NULL DEFAULT 0,
  assigned_patient_id TEXT,
  created_utc_ns BIGINT NOT NULL,
  updated_utc_ns BIGINT NOT NULL,
  revision BIGINT NOT NULL DEFAULT 1,
  PRIMARY KEY (site_id, id),
  FOREIGN KEY (site_id, assigned_patient_id) REFERENCES patients (site_id, id)
);
CREATE INDEX devices_patient ON devices (site_id, assigned_patient_id);
CREATE TABLE prescriptions (
  site_id TEXT NOT NULL,
  id TEXT NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  patient_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  latest_version BIGINT NOT NULL CHECK (latest_version >= 1),
  created_utc_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, id),
  FOREIGN KEY (site_id, patient_id) REFERENCES patients (site_id, id),
  FOREIGN KEY (site_id, device_id) REFERENCES devices (site_id, id)
);
CREATE INDEX prescriptions_device ON prescriptions (site_id, device_id);
CREATE INDEX prescriptions_patient ON prescriptions (site_id, patient_id);
CREATE TABLE prescription_versions (
  site_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  version BIGINT NOT NULL CHECK (version >= 1),
  issue_seq BIGINT NOT NULL,
  therapist_id TEXT NOT NULL,
  issued_utc_ns BIGINT NOT NULL,
  active BOOLEAN NOT NULL,
  revoke_reason TEXT NOT NULL DEFAULT '',
  plan_json TEXT NOT NULL,
  source_format TEXT NOT NULL DEFAULT '',
  source_text TEXT NOT NULL DEFAULT '',
  PRIMARY KEY (site_id, prescription_id, version),
  UNIQUE (site_id, issue_seq),
  FOREIGN KEY (site_id, prescription_id) REFERENCES prescriptions (site_id, id)
);
CREATE FUNCTION refuse_change() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  RAISE EXCEPTION '%', TG_ARGV[0];
END
$$;
CREATE TRIGGER prescription_versions_immutable BEFORE UPDATE OR DELETE ON prescription_versions
  FOR EACH ROW EXECUTE FUNCTION refuse_change('issued prescription versions are immutable');
CREATE TRIGGER prescription_versions_kept BEFORE TRUNCATE ON prescription_versions
  FOR EACH STATEMENT EXECUTE FUNCTION refuse_change('issued prescription versions are never deleted');
CREATE TABLE audit_log (
  seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  t_utc_ns BIGINT NOT NULL,
  actor TEXT NOT NULL,
  action TEXT NOT NULL,
  entity_type TEXT NOT NULL,
  entity_id TEXT NOT NULL,
  detail TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX audit_entity ON audit_log (site_id, entity_type, entity_id, seq);
CREATE INDEX audit_site ON audit_log (site_id, seq);
CREATE INDEX audit_time ON audit_log (site_id, t_utc_ns);
CREATE TRIGGER audit_log_append_only BEFORE UPDATE OR DELETE ON audit_log
  FOR EACH ROW EXECUTE FUNCTION refuse_change('the audit log is append-only');
CREATE TRIGGER audit_log_kept BEFORE TRUNCATE ON audit_log
  FOR EACH STATEMENT EXECUTE FUNCTION refuse_change('the audit log is append-only');
)sql"},
    {2, "delivery state per prescription version, login sessions", R"sql(
CREATE TABLE delivery (
  site_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  version BIGINT NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('pending', 'published', 'accepted', 'rejected', 'superseded')),
  reason TEXT NOT NULL DEFAULT '',
  published_utc_ns BIGINT NOT NULL DEFAULT 0,
  acked_utc_ns BIGINT NOT NULL DEFAULT 0,
  updated_utc_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, prescription_id, version),
  FOREIGN KEY (site_id, prescription_id, version) REFERENCES prescription_versions (site_id, prescription_id, version)
);
-- Versions issued before delivery was tracked: not known to be delivered.
INSERT INTO delivery (site_id, prescription_id, version, state, updated_utc_ns)
  SELECT site_id, prescription_id, version, 'pending', issued_utc_ns FROM prescription_versions;
CREATE TABLE auth_sessions (
  site_id TEXT NOT NULL,
  token_hash TEXT NOT NULL,
  therapist_id TEXT NOT NULL,
  created_utc_ns BIGINT NOT NULL,
  expires_utc_ns BIGINT NOT NULL,
  last_used_utc_ns BIGINT NOT NULL,
  idle_timeout_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, token_hash),
  FOREIGN KEY (site_id, therapist_id) REFERENCES therapists (site_id, id)
);
)sql"},
    {3, "exercise sessions from the recorder (adherence)", R"sql(
CREATE TABLE exercise_sessions (
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_id TEXT NOT NULL,
  patient_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  prescription_version BIGINT NOT NULL,
  started_utc_ns BIGINT NOT NULL,
  ended_utc_ns BIGINT NOT NULL,
  completed BOOLEAN NOT NULL,
  blocks_completed BIGINT NOT NULL,
  blocks_prescribed BIGINT NOT NULL,
  received_utc_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, device_id, session_id)
);
CREATE INDEX exercise_sessions_patient ON exercise_sessions (site_id, patient_id, started_utc_ns);
)sql"},
    {4, "care teams: further therapists treating a patient", R"sql(
CREATE TABLE patient_care_team (
  site_id TEXT NOT NULL,
  patient_id TEXT NOT NULL,
  therapist_id TEXT NOT NULL,
  added_utc_ns BIGINT NOT NULL,
  PRIMARY KEY (site_id, patient_id, therapist_id),
  FOREIGN KEY (site_id, patient_id) REFERENCES patients (site_id, id),
  FOREIGN KEY (site_id, therapist_id) REFERENCES therapists (site_id, id)
);
CREATE INDEX patient_care_team_therapist ON patient_care_team (site_id, therapist_id);
)sql"},
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kPgClinicSchemaVersion));

// ------------------------------------------------------------ statements ($1 is the site id)

constexpr const char* kTherapistCols = "id, name, role, active, created_utc_ns, updated_utc_ns, revision";
constexpr const char* kPatientCols = "id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision";
constexpr const char* kDeviceCols =
    "id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, assigned_patient_id, created_utc_ns, "
    "updated_utc_ns, revision";
constexpr const char* kVersionSelect =
    "SELECT v.prescription_id, v.version, v.issue_seq, p.patient_id, p.device_id, v.therapist_id, v.issued_utc_ns, "
    "v.active, v.revoke_reason, v.plan_json, v.source_format, v.source_text, d.state, d.reason, d.published_utc_ns, "
    "d.acked_utc_ns FROM prescription_versions v JOIN prescriptions p ON p.site_id = v.site_id AND "
    "p.id = v.prescription_id JOIN delivery d ON d.site_id = v.site_id AND d.prescription_id = v.prescription_id "
    "AND d.version = v.version WHERE v.site_id = $1 ";

struct Statement {
  const char* name;
  std::string sql;
};

const std::vector<Statement>& statements() {
  static const std::vector<Statement> s = {
      {"lock", "SELECT pg_advisory_xact_lock(hashtext('rehablink-clinic:' || $1))"},
      {"audit_insert",
       "INSERT INTO audit_log (site_id, t_utc_ns, actor, action, entity_type, entity_id, detail) "
       "VALUES ($1,$2,$3,$4,$5,$6,$7)"},
      {"last_change",
       "SELECT actor, t_utc_ns FROM audit_log WHERE site_id = $1 AND entity_type = $2 AND entity_id = $3 "
       "ORDER BY seq DESC LIMIT 1"},
      {"therapist_exists", "SELECT 1 FROM therapists WHERE site_id = $1 AND id = $2"},
      {"patient_exists", "SELECT 1 FROM patients WHERE site_id = $1 AND id = $2"},
      {"device_exists", "SELECT 1 FROM devices WHERE site_id = $1 AND id = $2"},
      {"prescription_exists", "SELECT 1 FROM prescriptions WHERE site_id = $1 AND id = $2"},
      // therapists
      {"therapist_insert",
       "INSERT INTO therapists (site_id, id, name, role, password_hash, active, created_utc_ns, updated_utc_ns, "
       "revision) VALUES ($1,$2,$3,$4,$5,true,$6,$6,1)"},
      {"therapist_update",
       "UPDATE therapists SET name = $3, role = $4, active = $5, password_hash = COALESCE($6, password_hash), "
       "updated_utc_ns = $7, revision = revision + 1 WHERE site_id = $1 AND id = $2 AND revision = $8"},
      {"therapist_end_sessions", "DELETE FROM auth_sessions WHERE site_id = $1 AND therapist_id = $2"},
      {"therapist", std::string("SELECT ") + kTherapistCols + " FROM therapists WHERE site_id = $1 AND id = $2"},
      {"therapists", std::string("SELECT ") + kTherapistCols + " FROM therapists WHERE site_id = $1 ORDER BY id"},
      {"password_hash", "SELECT password_hash FROM therapists WHERE site_id = $1 AND id = $2"},
      {"therapist_count", "SELECT count(*) FROM therapists WHERE site_id = $1"},
      // patients
      {"patient_insert",
       "INSERT INTO patients (site_id, id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision) "
       "VALUES ($1,$2,$3,$4,$5,$5,1)"},
      {"patient_update",
       "UPDATE patients SET alias = $3, therapist_id = $4, updated_utc_ns = $5, revision = revision + 1 "
       "WHERE site_id = $1 AND id = $2 AND revision = $6"},
      {"patient", std::string("SELECT ") + kPatientCols + " FROM patients WHERE site_id = $1 AND id = $2"},
      {"patients", std::string("SELECT ") + kPatientCols + " FROM patients WHERE site_id = $1 ORDER BY id"},
      {"care_team",
       "SELECT therapist_id FROM patient_care_team WHERE site_id = $1 AND patient_id = $2"},
      {"care_teams",
       "SELECT patient_id, therapist_id FROM patient_care_team WHERE site_id = $1"},
      {"care_team_clear", "DELETE FROM patient_care_team WHERE site_id = $1 AND patient_id = $2"},
      {"care_team_insert",
       "INSERT INTO patient_care_team (site_id, patient_id, therapist_id, added_utc_ns) VALUES ($1,$2,$3,$4)"},
      {"identity_upsert",
       "INSERT INTO patient_identity (site_id, patient_id, full_name, birth_date, record_number, contact, "
       "updated_utc_ns) VALUES ($1,$2,$3,$4,$5,$6,$7) ON CONFLICT (site_id, patient_id) DO UPDATE SET "
       "full_name = excluded.full_name, birth_date = excluded.birth_date, record_number = excluded.record_number, "
       "contact = excluded.contact, updated_utc_ns = excluded.updated_utc_ns"},
      {"identity",
       "SELECT full_name, birth_date, record_number, contact, updated_utc_ns FROM patient_identity "
       "WHERE site_id = $1 AND patient_id = $2"},
      // devices
      {"device_register",
       "INSERT INTO devices (site_id, id, model, serial, created_utc_ns, updated_utc_ns, revision) "
       "VALUES ($1,$2,$3,$4,$5,$5,1)"},
      {"device_discover",
       "INSERT INTO devices (site_id, id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, "
       "created_utc_ns, updated_utc_ns, revision) VALUES ($1,$2,$3,$4,$5,$6,$6,$7,$7,1)"},
      {"device_refresh",
       "UPDATE devices SET report_utc_ns = $3, last_seen_utc_ns = GREATEST(last_seen_utc_ns, $3) "
       "WHERE site_id = $1 AND id = $2"},
      {"device_info",
       "UPDATE devices SET model = $3, serial = $4, report_json = $5, report_utc_ns = $6, "
       "last_seen_utc_ns = GREATEST(last_seen_utc_ns, $6), updated_utc_ns = $7, revision = revision + 1 "
       "WHERE site_id = $1 AND id = $2"},
      {"device_seen",
       "UPDATE devices SET last_seen_utc_ns = $3 WHERE site_id = $1 AND id = $2 AND last_seen_utc_ns < $3"},
      {"device_assign",
       "UPDATE devices SET assigned_patient_id = $3, updated_utc_ns = $4, revision = revision + 1 "
       "WHERE site_id = $1 AND id = $2"},
      {"device", std::string("SELECT ") + kDeviceCols + " FROM devices WHERE site_id = $1 AND id = $2"},
      {"devices", std::string("SELECT ") + kDeviceCols + " FROM devices WHERE site_id = $1 ORDER BY id"},
      // prescriptions
      {"in_force",
       "SELECT p.id, p.patient_id, p.latest_version FROM prescriptions p JOIN prescription_versions v "
       "ON v.site_id = p.site_id AND v.prescription_id = p.id AND v.version = p.latest_version "
       "WHERE p.site_id = $1 AND p.device_id = $2 AND v.active ORDER BY v.issue_seq DESC LIMIT 1"},
      {"next_issue_seq", "SELECT COALESCE(MAX(issue_seq), 0) + 1 FROM prescription_versions WHERE site_id = $1"},
      {"prescription_insert",
       "INSERT INTO prescriptions (site_id, id, patient_id, device_id, latest_version, created_utc_ns) "
       "VALUES ($1,$2,$3,$4,1,$5)"},
      {"prescription_bump",
       "UPDATE prescriptions SET latest_version = $3 WHERE site_id = $1 AND id = $2 AND latest_version = $4"},
      {"version_insert",
       "INSERT INTO prescription_versions (site_id, prescription_id, version, issue_seq, therapist_id, issued_utc_ns, "
       "active, revoke_reason, plan_json, source_format, source_text) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11)"},
      {"delivery_insert",
       "INSERT INTO delivery (site_id, prescription_id, version, state, updated_utc_ns) VALUES ($1,$2,$3,'pending',$4)"},
      {"version_at", std::string(kVersionSelect) + "AND v.prescription_id = $2 AND v.version = $3"},
      {"version_latest", std::string(kVersionSelect) + "AND v.prescription_id = $2 AND v.version = p.latest_version"},
      {"history", std::string(kVersionSelect) + "AND v.prescription_id = $2 ORDER BY v.version"},
      {"prescriptions",
       std::string(kVersionSelect) +
           "AND v.version = p.latest_version AND ($2::text IS NULL OR p.patient_id = $2) "
           "AND ($3::text IS NULL OR p.device_id = $3) ORDER BY v.issue_seq DESC"},
      {"device_versions", std::string(kVersionSelect) + "AND p.device_id = $2 ORDER BY v.issue_seq"},
      {"delivery",
       "SELECT state, reason FROM delivery WHERE site_id = $1 AND prescription_id = $2 AND version = $3"},
      {"delivery_update",
       "UPDATE delivery SET state = $4, reason = $5, "
       "published_utc_ns = CASE WHEN $6::bigint = 0 THEN published_utc_ns ELSE $6::bigint END, "
       "acked_utc_ns = CASE WHEN $7::bigint = 0 THEN acked_utc_ns ELSE $7::bigint END, updated_utc_ns = $8 "
       "WHERE site_id = $1 AND prescription_id = $2 AND version = $3"},
      // login sessions
      {"auth_insert",
       "INSERT INTO auth_sessions (site_id, token_hash, therapist_id, created_utc_ns, expires_utc_ns, "
       "last_used_utc_ns, idle_timeout_ns) VALUES ($1,$2,$3,$4,$5,$6,$7)"},
      {"auth",
       "SELECT token_hash, therapist_id, created_utc_ns, expires_utc_ns, last_used_utc_ns, idle_timeout_ns "
       "FROM auth_sessions WHERE site_id = $1 AND token_hash = $2"},
      {"auth_touch",
       "UPDATE auth_sessions SET last_used_utc_ns = $3 WHERE site_id = $1 AND token_hash = $2 "
       "AND last_used_utc_ns < $3"},
      {"auth_delete", "DELETE FROM auth_sessions WHERE site_id = $1 AND token_hash = $2"},
      {"auth_purge",
       "DELETE FROM auth_sessions WHERE site_id = $1 AND (expires_utc_ns <= $2 OR "
       "last_used_utc_ns + idle_timeout_ns <= $2)"},
      // exercise sessions
      {"session_upsert",
       "INSERT INTO exercise_sessions AS e (site_id, device_id, session_id, patient_id, prescription_id, "
       "prescription_version, started_utc_ns, ended_utc_ns, completed, blocks_completed, blocks_prescribed, "
       "received_utc_ns) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12) "
       "ON CONFLICT (site_id, device_id, session_id) DO UPDATE SET patient_id = excluded.patient_id, "
       "prescription_id = excluded.prescription_id, prescription_version = excluded.prescription_version, "
       "started_utc_ns = excluded.started_utc_ns, ended_utc_ns = excluded.ended_utc_ns, "
       "completed = excluded.completed, blocks_completed = excluded.blocks_completed, "
       "blocks_prescribed = excluded.blocks_prescribed, received_utc_ns = excluded.received_utc_ns "
       "WHERE (e.patient_id, e.prescription_id, e.prescription_version, e.started_utc_ns, e.ended_utc_ns, "
       "e.completed, e.blocks_completed, e.blocks_prescribed) IS DISTINCT FROM (excluded.patient_id, "
       "excluded.prescription_id, excluded.prescription_version, excluded.started_utc_ns, excluded.ended_utc_ns, "
       "excluded.completed, excluded.blocks_completed, excluded.blocks_prescribed)"},
      {"sessions",
       "SELECT device_id, session_id, patient_id, prescription_id, prescription_version, started_utc_ns, "
       "ended_utc_ns, completed, blocks_completed, blocks_prescribed, received_utc_ns FROM exercise_sessions "
       "WHERE site_id = $1 AND patient_id = $2 AND started_utc_ns >= $3 AND started_utc_ns < $4 "
       "ORDER BY started_utc_ns"},
      // audit
      {"audit",
       "SELECT seq, t_utc_ns, actor, action, entity_type, entity_id, detail FROM audit_log WHERE site_id = $1 "
       "AND seq > $2 AND ($3::text IS NULL OR entity_type = $3) AND ($4::text IS NULL OR entity_id = $4) "
       "AND ($5::text IS NULL OR actor = $5) AND ($7::jsonb IS NULL OR actor IN "
       "(SELECT jsonb_array_elements_text($7::jsonb)) OR entity_type || chr(31) || entity_id IN "
       "(SELECT jsonb_array_elements_text($8::jsonb))) ORDER BY seq DESC LIMIT $6"},
  };
  return s;
}

// ------------------------------------------------------------ helpers

// A failure of libpqxx as a typed error naming what was being done.
tl::unexpected<Error> db_fail(const std::exception& e, const std::string& what) {
  const auto f = pgsql::describe(e);
  const std::string msg = what + ": " + f.message;
  const std::string& c = f.sqlstate;
  if (f.connection) return fail(Errc::kUnavailable, msg + " (the database server is unreachable)");
  if (c == "23505") return fail(Errc::kConflict, msg);
  if (c == "23503" || c == "23514" || c == "23502" || c.starts_with("22")) return fail(Errc::kInvalid, msg);
  if (c == "40001" || c == "40P01" || c == "55P03" || c == "57014")
    return fail(Errc::kUnavailable, msg + " (the database is busy; try again)");
  return fail(Errc::kStorage, msg);
}

Opt null_if_empty(const std::string& v) { return v.empty() ? Opt() : Opt(v); }
std::string txt(const pqxx::field& f) { return f.is_null() ? std::string() : f.as<std::string>(); }
std::int64_t i64(const pqxx::field& f) { return f.is_null() ? 0 : f.as<std::int64_t>(); }

void audit_row(Tx& t, const std::string& site, const ChangeContext& ctx, const std::string& action,
               const std::string& type, const std::string& id, const json& detail) {
  t.exec_prepared("audit_insert", site, ctx.t_utc_ns, ctx.actor, action, type, id, detail.dump());
}

std::string last_change(Tx& t, const std::string& site, const std::string& type, const std::string& id) {
  const auto r = t.exec_prepared("last_change", site, type, id);
  if (r.empty()) return "someone else";
  return txt(r[0][0]) + " at " + format_utc(i64(r[0][1]));
}

bool exists(Tx& t, const char* stmt, const std::string& site, const std::string& id) {
  return !t.exec_prepared(stmt, site, id).empty();
}

json change(const std::string& from, const std::string& to) { return {{"from", from}, {"to", to}}; }

Therapist read_therapist(const pqxx::row& r) {
  Therapist t;
  t.id = txt(r[0]);
  t.name = txt(r[1]);
  t.role = parse_role(txt(r[2])).value_or(Role::kTherapist);
  t.active = r[3].as<bool>();
  t.created_utc_ns = i64(r[4]);
  t.updated_utc_ns = i64(r[5]);
  t.revision = i64(r[6]);
  return t;
}

Patient read_patient(const pqxx::row& r) {
  Patient p;
  p.id = txt(r[0]);
  p.alias = txt(r[1]);
  p.therapist_id = txt(r[2]);
  p.created_utc_ns = i64(r[3]);
  p.updated_utc_ns = i64(r[4]);
  p.revision = i64(r[5]);
  return p;
}

Result<Device> read_device(const pqxx::row& r) {
  Device d;
  d.id = txt(r[0]);
  d.model = static_cast<DeviceModel>(i64(r[1]));
  d.serial = txt(r[2]);
  if (!r[3].is_null()) {
    json j = json::parse(txt(r[3]), nullptr, false);
    if (j.is_discarded()) return fail(Errc::kStorage, "device " + d.id + ": stored report is not JSON");
    auto rep = device_report_from_json(j);
    if (!rep) return fail(Errc::kStorage, "device " + d.id + ": " + rep.error().message);
    d.report = *rep;
  }
  d.report_utc_ns = i64(r[4]);
  d.last_seen_utc_ns = i64(r[5]);
  d.assigned_patient_id = txt(r[6]);
  d.created_utc_ns = i64(r[7]);
  d.updated_utc_ns = i64(r[8]);
  d.revision = i64(r[9]);
  return d;
}

Result<PrescriptionVersion> read_version(const pqxx::row& r) {
  PrescriptionVersion v;
  v.id = txt(r[0]);
  v.version = static_cast<std::uint32_t>(i64(r[1]));
  v.issue_seq = i64(r[2]);
  v.patient_id = txt(r[3]);
  v.device_id = txt(r[4]);
  v.therapist_id = txt(r[5]);
  v.issued_utc_ns = i64(r[6]);
  v.active = r[7].as<bool>();
  v.revoke_reason = txt(r[8]);
  json pj = json::parse(txt(r[9]), nullptr, false);
  if (pj.is_discarded())
    return fail(Errc::kStorage, "prescription " + v.id + " v" + std::to_string(v.version) + ": stored plan is not JSON");
  auto plan = plan_from_storage(pj);
  if (!plan)
    return fail(Errc::kStorage, "prescription " + v.id + " v" + std::to_string(v.version) + ": " + plan.error().message);
  v.plan = std::move(*plan);
  v.source_format = txt(r[10]);
  v.source_text = txt(r[11]);
  v.delivery = parse_delivery(txt(r[12])).value_or(Delivery::kPending);
  v.delivery_reason = txt(r[13]);
  v.published_utc_ns = i64(r[14]);
  v.acked_utc_ns = i64(r[15]);
  return v;
}

Result<std::vector<PrescriptionVersion>> read_versions(const pqxx::result& rows) {
  std::vector<PrescriptionVersion> out;
  for (const auto& row : rows) {
    auto v = read_version(row);
    if (!v) return tl::unexpected(v.error());
    out.push_back(std::move(*v));
  }
  return out;
}

Result<Therapist> get_therapist(Tx& t, const std::string& site, const std::string& id) {
  const auto r = t.exec_prepared("therapist", site, id);
  if (r.empty()) return fail(Errc::kNotFound, "therapist " + id + " does not exist");
  return read_therapist(r[0]);
}

Result<Patient> get_patient(Tx& t, const std::string& site, const std::string& id) {
  const auto r = t.exec_prepared("patient", site, id);
  if (r.empty()) return fail(Errc::kNotFound, "patient " + id + " does not exist");
  Patient p = read_patient(r[0]);
  for (const auto& row : t.exec_prepared("care_team", site, id)) p.care_team.push_back(txt(row[0]));
  std::sort(p.care_team.begin(), p.care_team.end());  // byte order, whatever the collation
  return p;
}

// A care team as given: sorted, without duplicates.
std::vector<std::string> normalised(std::vector<std::string> team) {
  std::sort(team.begin(), team.end());
  team.erase(std::unique(team.begin(), team.end()), team.end());
  return team;
}

// Replaces a patient's care team (inside the caller's transaction).
Status store_care_team(Tx& t, const std::string& site, const std::string& patient_id,
                       const std::vector<std::string>& team, std::int64_t t_utc_ns) {
  t.exec_prepared("care_team_clear", site, patient_id);
  for (const auto& th : team) {
    if (!exists(t, "therapist_exists", site, th))
      return fail(Errc::kInvalid, "care team of patient " + patient_id + ": therapist " + th + " does not exist");
    t.exec_prepared("care_team_insert", site, patient_id, th, t_utc_ns);
  }
  return {};
}

Result<Device> get_device(Tx& t, const std::string& site, const std::string& id) {
  const auto r = t.exec_prepared("device", site, id);
  if (r.empty()) return fail(Errc::kNotFound, "device " + id + " does not exist");
  return read_device(r[0]);
}

Result<PrescriptionVersion> get_version(Tx& t, const std::string& site, const std::string& id,
                                        std::optional<std::uint32_t> version) {
  const auto r = version ? t.exec_prepared("version_at", site, id, static_cast<std::int64_t>(*version))
                         : t.exec_prepared("version_latest", site, id);
  if (r.empty()) {
    if (version && exists(t, "prescription_exists", site, id))
      return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(*version));
    return fail(Errc::kNotFound, "prescription " + id + " does not exist");
  }
  return read_version(r[0]);
}

struct InForce {
  std::string id;
  std::string patient_id;
  std::uint32_t version;
};
std::optional<InForce> in_force(Tx& t, const std::string& site, const std::string& device_id) {
  const auto r = t.exec_prepared("in_force", site, device_id);
  if (r.empty()) return std::nullopt;
  return InForce{txt(r[0][0]), txt(r[0][1]), static_cast<std::uint32_t>(i64(r[0][2]))};
}

std::int64_t next_issue_seq(Tx& t, const std::string& site) {
  return t.exec_prepared1("next_issue_seq", site)[0].as<std::int64_t>();
}

}  // namespace

// ------------------------------------------------------------ open

struct PgClinicStore::Impl {
  std::unique_ptr<pqxx::connection> conn;
};

PgClinicStore::PgClinicStore() : impl_(std::make_unique<Impl>()) {}
PgClinicStore::~PgClinicStore() = default;

Result<std::unique_ptr<PgClinicStore>> PgClinicStore::open(const std::string& uri, const PgClinicOptions& options) {
  auto target = pgsql::parse_target(uri);
  if (!target) return fail(Errc::kInvalid, target.error().message);
  auto conn = pgsql::connect(*target, "rehab-clinic", kSchema);
  if (!conn) return fail(Errc::kUnavailable, conn.error().message);
  std::unique_ptr<PgClinicStore> st(new PgClinicStore());
  st->impl_->conn = std::move(*conn);
  st->site_ = target->site;
  st->shown_ = target->shown;
  auto v = pgsql::migrate(*st->impl_->conn, kSchema, kMigrations, options.migrate_to.value_or(kPgClinicSchemaVersion),
                          st->shown_);
  if (!v) return fail(Errc::kStorage, "clinic database " + v.error().message);
  st->schema_version_ = *v;
  // Registered here, prepared by the server on first use (so a schema stopped
  // at an old version for tests still serves the statements it has tables for).
  try {
    for (const auto& s : statements()) st->impl_->conn->prepare(s.name, s.sql);
  } catch (const std::exception& e) {
    return db_fail(e, "clinic database " + st->shown_ + ": cannot prepare statements");
  }
  return st;
}

// Every call: its own transaction; libpqxx exceptions become typed errors
// naming the database and site. A write transaction takes the site's lock first.
#define REHAB_PG_CALL(what, ...)                                                         \
  try {                                                                                  \
    __VA_ARGS__                                                                          \
  } catch (const std::exception& rehab_pg_e) {                                                    \
    return db_fail(rehab_pg_e, std::string("clinic database ") + shown_ + " site " + site_ + ": " + (what)); \
  }

#define REHAB_PG_WRITE pqxx::work tx(*impl_->conn); tx.exec_prepared("lock", site_)
#define REHAB_PG_READ pqxx::read_transaction tx(*impl_->conn)

#define REHAB_TRY(expr)                                            \
  do {                                                             \
    if (auto rehab_try_ = (expr); !rehab_try_)                     \
      return tl::unexpected<Error>(std::move(rehab_try_).error()); \
  } while (false)

// ------------------------------------------------------------ therapists

Result<Therapist> PgClinicStore::add_therapist(const NewTherapist& t, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot add therapist " + t.id, {
    REHAB_PG_WRITE;
    if (exists(tx, "therapist_exists", site_, t.id)) return fail(Errc::kConflict, "therapist " + t.id + " already exists");
    tx.exec_prepared("therapist_insert", site_, t.id, t.name, std::string(to_string(t.role)), t.password_hash,
                     ctx.t_utc_ns);
    audit_row(tx, site_, ctx, "therapist.create", "therapist", t.id,
              {{"name", t.name}, {"role", std::string(to_string(t.role))}});
    auto out = get_therapist(tx, site_, t.id);
    tx.commit();
    return out;
  })
}

Result<Therapist> PgClinicStore::update_therapist(const TherapistUpdate& u, std::int64_t expected_revision,
                                                  const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot update therapist " + u.id, {
    REHAB_PG_WRITE;
    auto cur = get_therapist(tx, site_, u.id);
    if (!cur) return cur;
    if (cur->revision != expected_revision)
      return fail(Errc::kConflict, "therapist " + u.id + " was changed by " + last_change(tx, site_, "therapist", u.id) +
                                       " (now revision " + std::to_string(cur->revision) +
                                       "); your change was based on revision " + std::to_string(expected_revision));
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
    tx.exec_prepared("therapist_update", site_, u.id, next.name, std::string(to_string(next.role)), next.active,
                     u.password_hash, ctx.t_utc_ns, expected_revision);
    // A deactivated therapist or a new password ends every login session.
    if (!next.active || u.password_hash) tx.exec_prepared("therapist_end_sessions", site_, u.id);
    audit_row(tx, site_, ctx, "therapist.update", "therapist", u.id, {{"changed", changed}});
    auto out = get_therapist(tx, site_, u.id);
    tx.commit();
    return out;
  })
}

Result<Therapist> PgClinicStore::therapist(const std::string& id) {
  REHAB_PG_CALL("cannot read therapist " + id, {
    REHAB_PG_READ;
    return get_therapist(tx, site_, id);
  })
}

Result<std::string> PgClinicStore::password_hash(const std::string& therapist_id) {
  REHAB_PG_CALL("cannot read therapist " + therapist_id, {
    REHAB_PG_READ;
    const auto r = tx.exec_prepared("password_hash", site_, therapist_id);
    if (r.empty()) return fail(Errc::kNotFound, "therapist " + therapist_id + " does not exist");
    return txt(r[0][0]);
  })
}

Result<std::vector<Therapist>> PgClinicStore::therapists() {
  REHAB_PG_CALL("cannot read therapists", {
    REHAB_PG_READ;
    std::vector<Therapist> out;
    for (const auto& r : tx.exec_prepared("therapists", site_)) out.push_back(read_therapist(r));
    return out;
  })
}

Result<std::size_t> PgClinicStore::therapist_count() {
  REHAB_PG_CALL("cannot count therapists", {
    REHAB_PG_READ;
    return static_cast<std::size_t>(tx.exec_prepared1("therapist_count", site_)[0].as<std::int64_t>());
  })
}

// ------------------------------------------------------------ patients

Result<Patient> PgClinicStore::add_patient(const Patient& p, const std::optional<PatientIdentity>& identity,
                                           const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot add patient " + p.id, {
    REHAB_PG_WRITE;
    if (exists(tx, "patient_exists", site_, p.id)) return fail(Errc::kConflict, "patient " + p.id + " already exists");
    if (!p.therapist_id.empty() && !exists(tx, "therapist_exists", site_, p.therapist_id))
      return fail(Errc::kInvalid, "therapist " + p.therapist_id + " does not exist");
    tx.exec_prepared("patient_insert", site_, p.id, p.alias, null_if_empty(p.therapist_id), ctx.t_utc_ns);
    const auto team = normalised(p.care_team);
    REHAB_TRY(store_care_team(tx, site_, p.id, team, ctx.t_utc_ns));
    if (identity) {
      tx.exec_prepared("identity_upsert", site_, p.id, identity->full_name, identity->birth_date,
                       identity->record_number, identity->contact, ctx.t_utc_ns);
    }
    audit_row(tx, site_, ctx, "patient.create", "patient", p.id,
              {{"alias", p.alias},
               {"therapist_id", p.therapist_id},
               {"care_team", team},
               {"identity", identity.has_value()}});
    auto out = get_patient(tx, site_, p.id);
    tx.commit();
    return out;
  })
}

Result<Patient> PgClinicStore::update_patient(const PatientUpdate& u, std::int64_t expected_revision,
                                              const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot update patient " + u.id, {
    REHAB_PG_WRITE;
    auto cur = get_patient(tx, site_, u.id);
    if (!cur) return cur;
    if (cur->revision != expected_revision)
      return fail(Errc::kConflict, "patient " + u.id + " was changed by " + last_change(tx, site_, "patient", u.id) +
                                       " (now revision " + std::to_string(cur->revision) +
                                       "); your change was based on revision " + std::to_string(expected_revision) +
                                       ": reload and apply it again");
    json changed = json::object();
    Patient next = *cur;
    if (u.alias && *u.alias != cur->alias) {
      changed["alias"] = change(cur->alias, *u.alias);
      next.alias = *u.alias;
    }
    if (u.therapist_id && *u.therapist_id != cur->therapist_id) {
      if (!u.therapist_id->empty() && !exists(tx, "therapist_exists", site_, *u.therapist_id))
        return fail(Errc::kInvalid, "therapist " + *u.therapist_id + " does not exist");
      changed["therapist_id"] = change(cur->therapist_id, *u.therapist_id);
      next.therapist_id = *u.therapist_id;
    }
    std::optional<std::vector<std::string>> team;
    if (u.care_team && normalised(*u.care_team) != cur->care_team) {
      team = normalised(*u.care_team);
      changed["care_team"] = {{"from", cur->care_team}, {"to", *team}};
    }
    if (changed.empty()) return cur;
    tx.exec_prepared("patient_update", site_, u.id, next.alias, null_if_empty(next.therapist_id), ctx.t_utc_ns,
                     expected_revision);
    if (team) REHAB_TRY(store_care_team(tx, site_, u.id, *team, ctx.t_utc_ns));
    audit_row(tx, site_, ctx, "patient.update", "patient", u.id, {{"changed", changed}});
    auto out = get_patient(tx, site_, u.id);
    tx.commit();
    return out;
  })
}

Result<Patient> PgClinicStore::patient(const std::string& id) {
  REHAB_PG_CALL("cannot read patient " + id, {
    REHAB_PG_READ;
    return get_patient(tx, site_, id);
  })
}

Result<std::vector<Patient>> PgClinicStore::patients() {
  REHAB_PG_CALL("cannot read patients", {
    REHAB_PG_READ;
    std::vector<Patient> out;
    for (const auto& r : tx.exec_prepared("patients", site_)) out.push_back(read_patient(r));
    // Care teams in one query.
    std::unordered_map<std::string, std::size_t> at;
    for (std::size_t i = 0; i < out.size(); ++i) at.emplace(out[i].id, i);
    for (const auto& r : tx.exec_prepared("care_teams", site_))
      if (auto it = at.find(txt(r[0])); it != at.end()) out[it->second].care_team.push_back(txt(r[1]));
    for (auto& p : out) std::sort(p.care_team.begin(), p.care_team.end());  // byte order, whatever the collation
    return out;
  })
}

Result<std::optional<PatientIdentity>> PgClinicStore::read_identity(const std::string& patient_id,
                                                                    const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot read identifying details", {
    REHAB_PG_WRITE;  // the read is audited: a write
    if (!exists(tx, "patient_exists", site_, patient_id))
      return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    const auto r = tx.exec_prepared("identity", site_, patient_id);
    std::optional<PatientIdentity> out;
    if (!r.empty()) out = PatientIdentity{txt(r[0][0]), txt(r[0][1]), txt(r[0][2]), txt(r[0][3]), i64(r[0][4])};
    audit_row(tx, site_, ctx, "patient.identity.read", "patient", patient_id, {{"present", out.has_value()}});
    tx.commit();
    return out;
  })
}

Status PgClinicStore::set_identity(const std::string& patient_id, const PatientIdentity& identity,
                                   const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot store identifying details", {
    REHAB_PG_WRITE;
    if (!exists(tx, "patient_exists", site_, patient_id))
      return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    tx.exec_prepared("identity_upsert", site_, patient_id, identity.full_name, identity.birth_date,
                     identity.record_number, identity.contact, ctx.t_utc_ns);
    // The audit names which fields are set, never their values.
    json fields = json::array();
    if (!identity.full_name.empty()) fields.push_back("full_name");
    if (!identity.birth_date.empty()) fields.push_back("birth_date");
    if (!identity.record_number.empty()) fields.push_back("record_number");
    if (!identity.contact.empty()) fields.push_back("contact");
    audit_row(tx, site_, ctx, "patient.identity.set", "patient", patient_id, {{"fields", fields}});
    tx.commit();
    return {};
  })
}

// ------------------------------------------------------------ devices

Result<Device> PgClinicStore::register_device(const DeviceRegistration& r, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot register device " + r.id, {
    REHAB_PG_WRITE;
    if (exists(tx, "device_exists", site_, r.id)) return fail(Errc::kConflict, "device " + r.id + " already exists");
    tx.exec_prepared("device_register", site_, r.id, static_cast<std::int32_t>(r.model), r.serial, ctx.t_utc_ns);
    audit_row(tx, site_, ctx, "device.register", "device", r.id,
              {{"model", std::string(to_string(r.model))}, {"serial", r.serial}});
    auto out = get_device(tx, site_, r.id);
    tx.commit();
    return out;
  })
}

Result<Device> PgClinicStore::apply_device_info(const DeviceInfoUpdate& u, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot update device " + u.id, {
    REHAB_PG_WRITE;
    const std::string report = to_json(u.report).dump();
    auto cur = get_device(tx, site_, u.id);
    if (!cur && kind(cur.error()) != Errc::kNotFound) return cur;
    if (!cur) {
      tx.exec_prepared("device_discover", site_, u.id, static_cast<std::int32_t>(u.model), u.serial, report,
                       u.received_utc_ns, ctx.t_utc_ns);
      audit_row(tx, site_, ctx, "device.discover", "device", u.id,
                {{"model", std::string(to_string(u.model))},
                 {"serial", u.serial},
                 {"calibration_version", u.report.calibration_version}});
    } else {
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
      if (changed.empty()) {
        tx.exec_prepared("device_refresh", site_, u.id, u.received_utc_ns);
      } else {
        tx.exec_prepared("device_info", site_, u.id, static_cast<std::int32_t>(u.model), u.serial, report,
                         u.received_utc_ns, ctx.t_utc_ns);
        audit_row(tx, site_, ctx, "device.info", "device", u.id, {{"changed", changed}});
      }
    }
    auto out = get_device(tx, site_, u.id);
    tx.commit();
    return out;
  })
}

Status PgClinicStore::record_device_seen(const std::string& device_id, std::int64_t t_utc_ns) {
  REHAB_PG_CALL("cannot record when device " + device_id + " was seen", {
    pqxx::work tx(*impl_->conn);  // one statement, no lock: liveliness is high-rate
    tx.exec_prepared("device_seen", site_, device_id, t_utc_ns);
    tx.commit();
    return {};
  })
}

Result<Device> PgClinicStore::assign_device(const std::string& device_id, const std::string& patient_id,
                                            std::optional<std::int64_t> expected_revision, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot assign device " + device_id, {
    REHAB_PG_WRITE;
    auto cur = get_device(tx, site_, device_id);
    if (!cur) return cur;
    if (!patient_id.empty() && !exists(tx, "patient_exists", site_, patient_id))
      return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
    if (expected_revision && *expected_revision != cur->revision)
      return fail(Errc::kConflict, "device " + device_id + " was changed by " +
                                       last_change(tx, site_, "device", device_id) + " (now revision " +
                                       std::to_string(cur->revision) + "); your change was based on revision " +
                                       std::to_string(*expected_revision));
    if (cur->assigned_patient_id == patient_id) return cur;
    const auto force = in_force(tx, site_, device_id);
    if (force && force->patient_id != patient_id)
      return fail(Errc::kConflict, "device " + device_id + " runs prescription " + force->id + " (version " +
                                       std::to_string(force->version) + ") of patient " + force->patient_id +
                                       ": revoke it before assigning the device to " +
                                       (patient_id.empty() ? std::string("nobody") : "patient " + patient_id));
    tx.exec_prepared("device_assign", site_, device_id, null_if_empty(patient_id), ctx.t_utc_ns);
    audit_row(tx, site_, ctx, patient_id.empty() ? "device.unassign" : "device.assign", "device", device_id,
              {{"patient_id", change(cur->assigned_patient_id, patient_id)}});
    auto out = get_device(tx, site_, device_id);
    tx.commit();
    return out;
  })
}

Result<Device> PgClinicStore::device(const std::string& id) {
  REHAB_PG_CALL("cannot read device " + id, {
    REHAB_PG_READ;
    return get_device(tx, site_, id);
  })
}

Result<std::vector<Device>> PgClinicStore::devices() {
  REHAB_PG_CALL("cannot read devices", {
    REHAB_PG_READ;
    std::vector<Device> out;
    for (const auto& r : tx.exec_prepared("devices", site_)) {
      auto d = read_device(r);
      if (!d) return tl::unexpected(d.error());
      out.push_back(std::move(*d));
    }
    return out;
  })
}

// ------------------------------------------------------------ prescriptions

Result<PrescriptionVersion> PgClinicStore::issue(const NewVersion& v, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot issue prescription " + (v.prescription_id.empty() ? v.new_id : v.prescription_id), {
    REHAB_PG_WRITE;
    if (!exists(tx, "patient_exists", site_, v.patient_id))
      return fail(Errc::kNotFound, "patient " + v.patient_id + " does not exist");
    auto dev = get_device(tx, site_, v.device_id);
    if (!dev) return tl::unexpected(dev.error());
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
      if (exists(tx, "prescription_exists", site_, id))
        return fail(Errc::kConflict, "prescription " + id + " already exists");
      if (const auto force = in_force(tx, site_, v.device_id))
        return fail(Errc::kConflict, "device " + v.device_id + " already runs prescription " + force->id +
                                         " (version " + std::to_string(force->version) +
                                         "): issue a new version of it or revoke it first");
      tx.exec_prepared("prescription_insert", site_, id, v.patient_id, v.device_id, ctx.t_utc_ns);
    } else {
      auto latest = get_version(tx, site_, id, std::nullopt);
      if (!latest) return latest;
      if (latest->patient_id != v.patient_id || latest->device_id != v.device_id)
        return fail(Errc::kInvalid, "prescription " + id + " belongs to patient " + latest->patient_id +
                                        " on device " + latest->device_id + ", not patient " + v.patient_id +
                                        " on device " + v.device_id);
      if (v.base_version && *v.base_version != latest->version)
        return fail(Errc::kConflict, "prescription " + id + " is at version " + std::to_string(latest->version) +
                                         " (issued by " + latest->therapist_id + " at " +
                                         format_utc(latest->issued_utc_ns) + "); your edit was based on version " +
                                         std::to_string(*v.base_version) + ": reload it and apply your changes again");
      if (!latest->active)
        return fail(Errc::kConflict, "prescription " + id + " was revoked at version " +
                                         std::to_string(latest->version) + "; issue a new prescription instead");
      version = latest->version + 1;
      tx.exec_prepared("prescription_bump", site_, id, static_cast<std::int64_t>(version),
                       static_cast<std::int64_t>(latest->version));
    }
    if (dev->assigned_patient_id.empty()) {
      // A free device goes to the patient it is prescribed for.
      tx.exec_prepared("device_assign", site_, v.device_id, Opt(v.patient_id), ctx.t_utc_ns);
      audit_row(tx, site_, ctx, "device.assign", "device", v.device_id,
                {{"patient_id", change("", v.patient_id)}, {"by", "prescription " + id}});
    }
    tx.exec_prepared("version_insert", site_, id, static_cast<std::int64_t>(version), next_issue_seq(tx, site_),
                     v.therapist_id, ctx.t_utc_ns, true, std::string(), plan_to_storage(v.plan).dump(),
                     v.source_format, v.source_text);
    tx.exec_prepared("delivery_insert", site_, id, static_cast<std::int64_t>(version), ctx.t_utc_ns);
    json detail = {{"version", version},
                   {"patient_id", v.patient_id},
                   {"device_id", v.device_id},
                   {"blocks", v.plan.blocks.size()},
                   {"source_format", v.source_format}};
    if (v.base_version) detail["base_version"] = *v.base_version;
    audit_row(tx, site_, ctx, "prescription.issue", "prescription", id, detail);
    auto out = get_version(tx, site_, id, version);
    tx.commit();
    return out;
  })
}

Result<PrescriptionVersion> PgClinicStore::revoke(const std::string& prescription_id,
                                                  std::optional<std::uint32_t> base_version,
                                                  const std::string& therapist_id, const std::string& reason,
                                                  const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot revoke prescription " + prescription_id, {
    REHAB_PG_WRITE;
    auto latest = get_version(tx, site_, prescription_id, std::nullopt);
    if (!latest) return latest;
    if (base_version && *base_version != latest->version)
      return fail(Errc::kConflict, "prescription " + prescription_id + " is at version " +
                                       std::to_string(latest->version) + " (issued by " + latest->therapist_id +
                                       " at " + format_utc(latest->issued_utc_ns) +
                                       "); your request was based on version " + std::to_string(*base_version));
    if (!latest->active)
      return fail(Errc::kConflict, "prescription " + prescription_id + " is already revoked (version " +
                                       std::to_string(latest->version) + ")");
    const std::uint32_t version = latest->version + 1;
    tx.exec_prepared("prescription_bump", site_, prescription_id, static_cast<std::int64_t>(version),
                     static_cast<std::int64_t>(latest->version));
    tx.exec_prepared("version_insert", site_, prescription_id, static_cast<std::int64_t>(version),
                     next_issue_seq(tx, site_), therapist_id, ctx.t_utc_ns, false, reason,
                     plan_to_storage(latest->plan).dump(), std::string(), std::string());
    tx.exec_prepared("delivery_insert", site_, prescription_id, static_cast<std::int64_t>(version), ctx.t_utc_ns);
    audit_row(tx, site_, ctx, "prescription.revoke", "prescription", prescription_id,
              {{"version", version}, {"reason", reason}});
    auto out = get_version(tx, site_, prescription_id, version);
    tx.commit();
    return out;
  })
}

Result<PrescriptionVersion> PgClinicStore::prescription(const std::string& id, std::optional<std::uint32_t> version) {
  REHAB_PG_CALL("cannot read prescription " + id, {
    REHAB_PG_READ;
    return get_version(tx, site_, id, version);
  })
}

Result<std::vector<PrescriptionVersion>> PgClinicStore::history(const std::string& id) {
  REHAB_PG_CALL("cannot read prescription " + id, {
    REHAB_PG_READ;
    auto rows = read_versions(tx.exec_prepared("history", site_, id));
    if (rows && rows->empty()) return fail(Errc::kNotFound, "prescription " + id + " does not exist");
    return rows;
  })
}

Result<std::vector<PrescriptionVersion>> PgClinicStore::prescriptions(const PrescriptionFilter& f) {
  REHAB_PG_CALL("cannot read prescriptions", {
    REHAB_PG_READ;
    return read_versions(tx.exec_prepared("prescriptions", site_, f.patient_id, f.device_id));
  })
}

Result<std::vector<PrescriptionVersion>> PgClinicStore::device_versions(const std::string& device_id) {
  REHAB_PG_CALL("cannot read prescriptions of device " + device_id, {
    REHAB_PG_READ;
    return read_versions(tx.exec_prepared("device_versions", site_, device_id));
  })
}

Status PgClinicStore::set_delivery(const std::string& id, std::uint32_t version, Delivery state,
                                   const std::string& reason, std::int64_t published_utc_ns, std::int64_t acked_utc_ns,
                                   const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot store the delivery state", {
    REHAB_PG_WRITE;
    const auto c = tx.exec_prepared("delivery", site_, id, static_cast<std::int64_t>(version));
    if (c.empty()) return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(version));
    const std::string from = txt(c[0][0]), from_reason = txt(c[0][1]);
    const std::string to(to_string(state));
    tx.exec_prepared("delivery_update", site_, id, static_cast<std::int64_t>(version), to, reason, published_utc_ns,
                     acked_utc_ns, ctx.t_utc_ns);
    if (from != to || from_reason != reason) {
      json detail = {{"version", version}, {"from", from}, {"to", to}};
      if (!reason.empty()) detail["reason"] = reason;
      audit_row(tx, site_, ctx, "prescription.delivery", "prescription", id, detail);
    }
    tx.commit();
    return {};
  })
}

// ------------------------------------------------------------ login sessions

Status PgClinicStore::create_auth_session(const AuthSession& a, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot store the login session", {
    REHAB_PG_WRITE;
    tx.exec_prepared("auth_insert", site_, a.token_hash, a.therapist_id, a.created_utc_ns, a.expires_utc_ns,
                     a.last_used_utc_ns, a.idle_timeout_ns);
    // The token hash's prefix lets an administrator match log lines to sessions.
    audit_row(tx, site_, ctx, "login", "therapist", a.therapist_id,
              {{"session", a.token_hash.substr(0, 8)}, {"expires_utc", format_utc(a.expires_utc_ns)}});
    tx.commit();
    return {};
  })
}

Result<std::optional<AuthSession>> PgClinicStore::auth_session(const std::string& token_hash) {
  REHAB_PG_CALL("cannot read login sessions", {
    REHAB_PG_READ;
    const auto r = tx.exec_prepared("auth", site_, token_hash);
    if (r.empty()) return std::optional<AuthSession>();
    return std::optional<AuthSession>(
        AuthSession{txt(r[0][0]), txt(r[0][1]), i64(r[0][2]), i64(r[0][3]), i64(r[0][4]), i64(r[0][5])});
  })
}

Status PgClinicStore::touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) {
  REHAB_PG_CALL("cannot update the login session", {
    pqxx::work tx(*impl_->conn);
    tx.exec_prepared("auth_touch", site_, token_hash, t_utc_ns);
    tx.commit();
    return {};
  })
}

Status PgClinicStore::delete_auth_session(const std::string& token_hash, const ChangeContext& ctx) {
  REHAB_PG_CALL("cannot end the login session", {
    REHAB_PG_WRITE;
    const auto r = tx.exec_prepared("auth", site_, token_hash);
    if (r.empty()) {
      tx.commit();
      return {};
    }
    tx.exec_prepared("auth_delete", site_, token_hash);
    audit_row(tx, site_, ctx, "logout", "therapist", txt(r[0][1]), {{"session", token_hash.substr(0, 8)}});
    tx.commit();
    return {};
  })
}

Result<std::size_t> PgClinicStore::purge_auth_sessions(std::int64_t t_utc_ns) {
  REHAB_PG_CALL("cannot purge login sessions", {
    pqxx::work tx(*impl_->conn);
    const auto r = tx.exec_prepared("auth_purge", site_, t_utc_ns);
    tx.commit();
    return static_cast<std::size_t>(r.affected_rows());
  })
}

// ------------------------------------------------------------ exercise sessions

Result<bool> PgClinicStore::record_session(const SessionRecord& r) {
  REHAB_PG_CALL("cannot record session " + r.session_id, {
    pqxx::work tx(*impl_->conn);
    const auto res = tx.exec_prepared("session_upsert", site_, r.device_id, r.session_id, r.patient_id,
                                      r.prescription_id, static_cast<std::int64_t>(r.prescription_version),
                                      r.started_utc_ns, r.ended_utc_ns, r.completed,
                                      static_cast<std::int64_t>(r.blocks_completed),
                                      static_cast<std::int64_t>(r.blocks_prescribed), r.received_utc_ns);
    tx.commit();
    return res.affected_rows() > 0;
  })
}

Result<std::vector<SessionRecord>> PgClinicStore::sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                           std::int64_t to_utc_ns) {
  REHAB_PG_CALL("cannot read sessions", {
    REHAB_PG_READ;
    std::vector<SessionRecord> out;
    for (const auto& q : tx.exec_prepared("sessions", site_, patient_id, from_utc_ns, to_utc_ns)) {
      SessionRecord r;
      r.device_id = txt(q[0]);
      r.session_id = txt(q[1]);
      r.patient_id = txt(q[2]);
      r.prescription_id = txt(q[3]);
      r.prescription_version = static_cast<std::uint32_t>(i64(q[4]));
      r.started_utc_ns = i64(q[5]);
      r.ended_utc_ns = i64(q[6]);
      r.completed = q[7].as<bool>();
      r.blocks_completed = static_cast<std::uint32_t>(i64(q[8]));
      r.blocks_prescribed = static_cast<std::uint32_t>(i64(q[9]));
      r.received_utc_ns = i64(q[10]);
      out.push_back(std::move(r));
    }
    return out;
  })
}

// ------------------------------------------------------------ audit

Status PgClinicStore::append_audit(const AuditEntry& e) {
  REHAB_PG_CALL("cannot write the audit log", {
    json detail = json::parse(e.detail.empty() ? std::string("{}") : e.detail, nullptr, false);
    if (detail.is_discarded()) detail = {{"text", e.detail}};
    pqxx::work tx(*impl_->conn);
    audit_row(tx, site_, {e.actor, e.t_utc_ns}, e.action, e.entity_type, e.entity_id, detail);
    tx.commit();
    return {};
  })
}

Result<std::vector<AuditEntry>> PgClinicStore::audit(const AuditFilter& f) {
  REHAB_PG_CALL("cannot read the audit log", {
    REHAB_PG_READ;
    std::vector<AuditEntry> out;
    const auto limit = static_cast<std::int64_t>(std::min<std::size_t>(f.limit, 10000));
    Opt actors, entities;
    if (f.scope) {
      const auto h = json::error_handler_t::replace;
      json keys = json::array();
      for (const auto& [type, id] : f.scope->entities) keys.push_back(type + '\x1f' + id);
      actors = json(f.scope->actors).dump(-1, ' ', false, h);
      entities = keys.dump(-1, ' ', false, h);
    }
    for (const auto& q :
         tx.exec_prepared("audit", site_, f.after_seq, f.entity_type, f.entity_id, f.actor, limit, actors, entities))
      out.push_back({i64(q[0]), i64(q[1]), txt(q[2]), txt(q[3]), txt(q[4]), txt(q[5]), txt(q[6])});
    return out;
  })
}

}  // namespace rehab::prescription
