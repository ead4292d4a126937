#include "clinic/prescription/pg_store.hpp"

#include <stdexcept>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "clinic/pgsql/pg.hpp"

namespace rehab::prescription {

namespace {

using Opt = std::optional<std::string>;
using Access = ClinicRows::Access;

constexpr const char* kSchema = "rehab_clinic";

// ------------------------------------------------------------ schema

// The id CHECKs below are the contract's bounds (released migrations are
// never edited, so the numbers are written out and held here).
static_assert(contract::kDeviceIdMaxLength == 32 && contract::kEntityIdMaxLength == 64);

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
    {5, "the patient's time zone (\"\": the clinic's)", R"sql(
ALTER TABLE patients ADD COLUMN time_zone TEXT NOT NULL DEFAULT '' CHECK (length(time_zone) <= 64);
)sql"},
    {6, "the patient's language (BCP 47 tag, \"\": the display's own)", R"sql(
ALTER TABLE patients ADD COLUMN language TEXT NOT NULL DEFAULT '' CHECK (length(language) <= 35);
)sql"},
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kPgClinicSchemaVersion));

// ------------------------------------------------------------ statements ($1 is the site id)

constexpr const char* kTherapistSelect =
    "SELECT id, name, role, active, created_utc_ns, updated_utc_ns, revision FROM therapists WHERE site_id = $1 ";
constexpr const char* kPatientSelect =
    "SELECT id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision, time_zone, language FROM patients WHERE "
    "site_id = "
    "$1 ";
constexpr const char* kDeviceSelect =
    "SELECT id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, assigned_patient_id, created_utc_ns, "
    "updated_utc_ns, revision FROM devices WHERE site_id = $1 ";
constexpr const char* kVersionSelect =
    "SELECT v.prescription_id, v.version, v.issue_seq, v.therapist_id, v.issued_utc_ns, v.active, v.revoke_reason, "
    "v.plan_json, v.source_format, v.source_text, p.patient_id, p.device_id, d.state, d.reason, d.published_utc_ns, "
    "d.acked_utc_ns, d.updated_utc_ns FROM prescription_versions v JOIN prescriptions p ON p.site_id = v.site_id "
    "AND p.id = v.prescription_id JOIN delivery d ON d.site_id = v.site_id AND d.prescription_id = v.prescription_id "
    "AND d.version = v.version WHERE v.site_id = $1 ";

struct Statement {
  const char* name;
  std::string sql;
};

const std::vector<Statement>& statements() {
  static const std::vector<Statement> s = {
      {"lock", "SELECT pg_advisory_xact_lock(hashtext('rehablink-clinic:' || $1))"},
      // therapists
      {"therapist", std::string(kTherapistSelect) + "AND id = $2"},
      {"therapists", std::string(kTherapistSelect) + "ORDER BY id"},
      {"therapist_count", "SELECT count(*) FROM therapists WHERE site_id = $1"},
      {"password_hash", "SELECT password_hash FROM therapists WHERE site_id = $1 AND id = $2"},
      {"therapist_insert",
       "INSERT INTO therapists (site_id, id, name, role, password_hash, active, created_utc_ns, updated_utc_ns, "
       "revision) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9)"},
      {"therapist_update",
       "UPDATE therapists SET name = $3, role = $4, active = $5, password_hash = COALESCE($6, password_hash), "
       "updated_utc_ns = $7, revision = $8 WHERE site_id = $1 AND id = $2 AND revision = $9"},
      // patients
      {"patient", std::string(kPatientSelect) + "AND id = $2"},
      {"patients", std::string(kPatientSelect) + "ORDER BY id"},
      {"patient_insert",
       "INSERT INTO patients (site_id, id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision, time_zone, "
       "language) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9)"},
      {"patient_update",
       "UPDATE patients SET alias = $3, therapist_id = $4, updated_utc_ns = $5, revision = $6, time_zone = $8, "
       "language = $9 "
       "WHERE site_id = $1 AND id = $2 AND revision = $7"},
      {"care_team",
       "SELECT patient_id, therapist_id, added_utc_ns FROM patient_care_team WHERE site_id = $1 AND patient_id = $2"},
      {"care_teams", "SELECT patient_id, therapist_id, added_utc_ns FROM patient_care_team WHERE site_id = $1"},
      {"care_team_clear", "DELETE FROM patient_care_team WHERE site_id = $1 AND patient_id = $2"},
      {"care_team_insert",
       "INSERT INTO patient_care_team (site_id, patient_id, therapist_id, added_utc_ns) VALUES ($1,$2,$3,$4)"},
      {"identity",
       "SELECT full_name, birth_date, record_number, contact, updated_utc_ns FROM patient_identity "
       "WHERE site_id = $1 AND patient_id = $2"},
      {"identity_upsert",
       "INSERT INTO patient_identity (site_id, patient_id, full_name, birth_date, record_number, contact, "
       "updated_utc_ns) VALUES ($1,$2,$3,$4,$5,$6,$7) ON CONFLICT (site_id, patient_id) DO UPDATE SET "
       "full_name = excluded.full_name, birth_date = excluded.birth_date, record_number = excluded.record_number, "
       "contact = excluded.contact, updated_utc_ns = excluded.updated_utc_ns"},
      // devices
      {"device", std::string(kDeviceSelect) + "AND id = $2"},
      {"devices", std::string(kDeviceSelect) + "ORDER BY id"},
      {"device_insert",
       "INSERT INTO devices (site_id, id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, "
       "assigned_patient_id, created_utc_ns, updated_utc_ns, revision) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11)"},
      {"device_update",
       "UPDATE devices SET model = $3, serial = $4, report_json = $5, report_utc_ns = $6, "
       "last_seen_utc_ns = GREATEST(last_seen_utc_ns, $7), assigned_patient_id = $8, updated_utc_ns = $9, "
       "revision = $10 WHERE site_id = $1 AND id = $2 AND revision = $11"},
      {"device_seen",
       "UPDATE devices SET last_seen_utc_ns = $3 WHERE site_id = $1 AND id = $2 AND last_seen_utc_ns < $3"},
      // prescriptions
      {"prescription",
       "SELECT id, patient_id, device_id, latest_version, created_utc_ns FROM prescriptions "
       "WHERE site_id = $1 AND id = $2"},
      {"prescription_insert",
       "INSERT INTO prescriptions (site_id, id, patient_id, device_id, latest_version, created_utc_ns) "
       "VALUES ($1,$2,$3,$4,$5,$6)"},
      {"prescription_bump",
       "UPDATE prescriptions SET latest_version = $3 WHERE site_id = $1 AND id = $2 AND latest_version = $4"},
      {"max_issue_seq", "SELECT COALESCE(MAX(issue_seq), 0) FROM prescription_versions WHERE site_id = $1"},
      {"version_insert",
       "INSERT INTO prescription_versions (site_id, prescription_id, version, issue_seq, therapist_id, issued_utc_ns, "
       "active, revoke_reason, plan_json, source_format, source_text) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11)"},
      {"delivery",
       "SELECT prescription_id, version, state, reason, published_utc_ns, acked_utc_ns, updated_utc_ns FROM delivery "
       "WHERE site_id = $1 AND prescription_id = $2 AND version = $3"},
      {"delivery_insert",
       "INSERT INTO delivery (site_id, prescription_id, version, state, reason, published_utc_ns, acked_utc_ns, "
       "updated_utc_ns) VALUES ($1,$2,$3,$4,$5,$6,$7,$8)"},
      {"delivery_update",
       "UPDATE delivery SET state = $4, reason = $5, published_utc_ns = $6, acked_utc_ns = $7, updated_utc_ns = $8 "
       "WHERE site_id = $1 AND prescription_id = $2 AND version = $3"},
      {"version_at", std::string(kVersionSelect) + "AND v.prescription_id = $2 AND v.version = $3"},
      {"version_latest", std::string(kVersionSelect) + "AND v.prescription_id = $2 AND v.version = p.latest_version"},
      {"history", std::string(kVersionSelect) + "AND v.prescription_id = $2 ORDER BY v.version"},
      {"prescriptions", std::string(kVersionSelect) +
                            "AND v.version = p.latest_version AND ($2::text IS NULL OR p.patient_id = $2) "
                            "AND ($3::text IS NULL OR p.device_id = $3) ORDER BY v.issue_seq DESC"},
      {"device_versions", std::string(kVersionSelect) + "AND p.device_id = $2 ORDER BY v.issue_seq"},
      // login sessions
      {"auth",
       "SELECT token_hash, therapist_id, created_utc_ns, expires_utc_ns, last_used_utc_ns, idle_timeout_ns "
       "FROM auth_sessions WHERE site_id = $1 AND token_hash = $2"},
      {"auth_insert",
       "INSERT INTO auth_sessions (site_id, token_hash, therapist_id, created_utc_ns, expires_utc_ns, "
       "last_used_utc_ns, idle_timeout_ns) VALUES ($1,$2,$3,$4,$5,$6,$7)"},
      {"auth_touch",
       "UPDATE auth_sessions SET last_used_utc_ns = $3 WHERE site_id = $1 AND token_hash = $2 "
       "AND last_used_utc_ns < $3"},
      {"auth_delete", "DELETE FROM auth_sessions WHERE site_id = $1 AND token_hash = $2"},
      {"auth_delete_of", "DELETE FROM auth_sessions WHERE site_id = $1 AND therapist_id = $2"},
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
      {"audit_insert",
       "INSERT INTO audit_log (site_id, t_utc_ns, actor, action, entity_type, entity_id, detail) "
       "VALUES ($1,$2,$3,$4,$5,$6,$7)"},
      {"audit",
       "SELECT seq, t_utc_ns, actor, action, entity_type, entity_id, detail FROM audit_log WHERE site_id = $1 "
       "AND seq > $2 AND ($3::text IS NULL OR entity_type = $3) AND ($4::text IS NULL OR entity_id = $4) "
       "AND ($5::text IS NULL OR actor = $5) AND ($7::jsonb IS NULL OR actor IN "
       "(SELECT jsonb_array_elements_text($7::jsonb)) OR entity_type || chr(31) || entity_id IN "
       "(SELECT jsonb_array_elements_text($8::jsonb))) ORDER BY seq DESC LIMIT $6"},
  };
  return s;
}

// ------------------------------------------------------------ rows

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
Opt opt_txt(const pqxx::field& f) { return f.is_null() ? Opt() : Opt(f.as<std::string>()); }
std::int64_t i64(const pqxx::field& f) { return f.is_null() ? 0 : f.as<std::int64_t>(); }
std::uint32_t u32(const pqxx::field& f) { return static_cast<std::uint32_t>(i64(f)); }
std::int64_t num(std::uint32_t v) { return static_cast<std::int64_t>(v); }

Therapist read_therapist(const pqxx::row& r) {
  return {txt(r[0]), txt(r[1]), parse_role(txt(r[2])).value_or(Role::kTherapist), r[3].as<bool>(), i64(r[4]),
          i64(r[5]), i64(r[6])};
}

Patient read_patient(const pqxx::row& r) {
  return {txt(r[0]), txt(r[1]), txt(r[2]), i64(r[3]), i64(r[4]), i64(r[5]), {}, txt(r[6]), txt(r[7])};
}

DeviceRow read_device(const pqxx::row& r) {
  return {txt(r[0]), static_cast<DeviceModel>(i64(r[1])),
          txt(r[2]), opt_txt(r[3]),
          i64(r[4]), i64(r[5]),
          txt(r[6]), i64(r[7]),
          i64(r[8]), i64(r[9])};
}

DeliveryRow read_delivery(const pqxx::row& r, int at) {
  return {txt(r[at]), u32(r[at + 1]), txt(r[at + 2]), txt(r[at + 3]), i64(r[at + 4]), i64(r[at + 5]), i64(r[at + 6])};
}

IssuedRow read_issued(const pqxx::row& r) {
  IssuedRow out;
  out.version = {txt(r[0]),       u32(r[1]), i64(r[2]), txt(r[3]), i64(r[4]),
                 r[5].as<bool>(), txt(r[6]), txt(r[7]), txt(r[8]), txt(r[9])};
  out.patient_id = txt(r[10]);
  out.device_id = txt(r[11]);
  out.delivery = {
      out.version.prescription_id, out.version.version, txt(r[12]), txt(r[13]), i64(r[14]), i64(r[15]), i64(r[16])};
  return out;
}

template <class Read>
using RowOf = std::invoke_result_t<Read&, const pqxx::row&>;

// One connection's rows of one site (ClinicRows, rows.hpp). Writers of a
// site are serialised (Access::kExclusive) by a transaction-scoped advisory
// lock taken first. Every statement is a prepared one ($1: the site).
class PgRows final : public ClinicRows {
 public:
  PgRows(std::unique_ptr<pqxx::connection> conn, std::string site, std::string shown, int schema_version)
      : conn_(std::move(conn)), site_(std::move(site)), shown_(std::move(shown)), schema_version_(schema_version) {}

  int schema_version() const override { return schema_version_; }

  Status begin(Access a) override {
    if (tx_) return fail(Errc::kStorage, where() + "a transaction is already open");
    return guard("cannot start a transaction", [&]() -> Status {
      if (a == Access::kRead) {
        tx_ = std::make_unique<pqxx::read_transaction>(*conn_);
      } else {
        tx_ = std::make_unique<pqxx::work>(*conn_);
      }
      if (a == Access::kExclusive) tx_->exec_prepared("lock", site_);
      return {};
    });
  }
  Status commit() override {
    auto out = guard("commit failed", [&]() -> Status {
      tx().commit();
      return {};
    });
    tx_.reset();
    return out;
  }
  void rollback() noexcept override { tx_.reset(); }  // the destructor aborts

  Result<std::optional<Therapist>> therapist(const std::string& id) override {
    return first("cannot read therapist " + id, read_therapist, "therapist", id);
  }
  Result<std::vector<Therapist>> therapists() override {
    return all("cannot read therapists", read_therapist, "therapists");
  }
  Result<std::size_t> therapist_count() override {
    auto n = first(
        "cannot count therapists", [](const pqxx::row& r) { return r[0].as<std::size_t>(); }, "therapist_count");
    if (!n) return tl::unexpected(n.error());
    return n->value_or(0);
  }
  Result<std::optional<std::string>> password_hash(const std::string& therapist_id) override {
    return first(
        "cannot read therapist " + therapist_id, [](const pqxx::row& r) { return txt(r[0]); }, "password_hash",
        therapist_id);
  }
  Status insert_therapist(const Therapist& t, const std::string& password_hash) override {
    return run("cannot add therapist " + t.id, "therapist_insert", t.id, t.name, std::string(to_string(t.role)),
               password_hash, t.active, t.created_utc_ns, t.updated_utc_ns, t.revision);
  }
  Status update_therapist(const Therapist& t, const std::optional<std::string>& password_hash,
                          std::int64_t expected_revision) override {
    return guarded("cannot update therapist " + t.id, "therapist_update", t.id, t.name, std::string(to_string(t.role)),
                   t.active, password_hash, t.updated_utc_ns, t.revision, expected_revision);
  }

  Result<std::optional<Patient>> patient(const std::string& id) override {
    return first("cannot read patient " + id, read_patient, "patient", id);
  }
  Result<std::vector<Patient>> patients() override { return all("cannot read patients", read_patient, "patients"); }
  Status insert_patient(const Patient& p) override {
    return run("cannot add patient " + p.id, "patient_insert", p.id, p.alias, null_if_empty(p.therapist_id),
               p.created_utc_ns, p.updated_utc_ns, p.revision, p.time_zone, p.language);
  }
  Status update_patient(const Patient& p, std::int64_t expected_revision) override {
    return guarded("cannot update patient " + p.id, "patient_update", p.id, p.alias, null_if_empty(p.therapist_id),
                   p.updated_utc_ns, p.revision, expected_revision, p.time_zone, p.language);
  }
  Result<std::vector<CareTeamRow>> care_team(const std::optional<std::string>& patient_id) override {
    const auto read = [](const pqxx::row& r) { return CareTeamRow{txt(r[0]), txt(r[1]), i64(r[2])}; };
    if (patient_id) return all("cannot read the care team of patient " + *patient_id, read, "care_team", *patient_id);
    return all("cannot read care teams", read, "care_teams");
  }
  Status delete_care_team(const std::string& patient_id) override {
    return run("cannot change the care team of patient " + patient_id, "care_team_clear", patient_id);
  }
  Status insert_care_team(const CareTeamRow& m) override {
    return run("cannot change the care team of patient " + m.patient_id, "care_team_insert", m.patient_id,
               m.therapist_id, m.added_utc_ns);
  }
  Result<std::optional<PatientIdentity>> identity(const std::string& patient_id) override {
    return first(
        "cannot read identifying details",
        [](const pqxx::row& r) {
          return PatientIdentity{txt(r[0]), txt(r[1]), txt(r[2]), txt(r[3]), i64(r[4])};
        },
        "identity", patient_id);
  }
  Status upsert_identity(const std::string& patient_id, const PatientIdentity& i) override {
    return run("cannot store identifying details", "identity_upsert", patient_id, i.full_name, i.birth_date,
               i.record_number, i.contact, i.updated_utc_ns);
  }

  Result<std::optional<DeviceRow>> device(const std::string& id) override {
    return first("cannot read device " + id, read_device, "device", id);
  }
  Result<std::vector<DeviceRow>> devices() override { return all("cannot read devices", read_device, "devices"); }
  Status insert_device(const DeviceRow& d) override {
    return run("cannot add device " + d.id, "device_insert", d.id, static_cast<std::int32_t>(d.model), d.serial,
               d.report_json, d.report_utc_ns, d.last_seen_utc_ns, null_if_empty(d.assigned_patient_id),
               d.created_utc_ns, d.updated_utc_ns, d.revision);
  }
  Status update_device(const DeviceRow& d, std::int64_t expected_revision) override {
    return guarded("cannot update device " + d.id, "device_update", d.id, static_cast<std::int32_t>(d.model), d.serial,
                   d.report_json, d.report_utc_ns, d.last_seen_utc_ns, null_if_empty(d.assigned_patient_id),
                   d.updated_utc_ns, d.revision, expected_revision);
  }
  Status raise_last_seen(const std::string& device_id, std::int64_t t_utc_ns) override {
    return run("cannot record when device " + device_id + " was seen", "device_seen", device_id, t_utc_ns);
  }

  Result<std::optional<PrescriptionRow>> prescription(const std::string& id) override {
    return first(
        "cannot read prescription " + id,
        [](const pqxx::row& r) {
          return PrescriptionRow{txt(r[0]), txt(r[1]), txt(r[2]), u32(r[3]), i64(r[4])};
        },
        "prescription", id);
  }
  Status insert_prescription(const PrescriptionRow& p) override {
    return run("cannot create prescription " + p.id, "prescription_insert", p.id, p.patient_id, p.device_id,
               num(p.latest_version), p.created_utc_ns);
  }
  Status update_latest_version(const std::string& id, std::uint32_t latest, std::uint32_t expected) override {
    return guarded("cannot update prescription " + id, "prescription_bump", id, num(latest), num(expected));
  }
  Result<std::int64_t> max_issue_seq() override {
    auto n = first(
        "cannot number the prescription version", [](const pqxx::row& r) { return i64(r[0]); }, "max_issue_seq");
    if (!n) return tl::unexpected(n.error());
    return n->value_or(0);
  }
  Status insert_version(const VersionRow& v) override {
    return run("cannot store prescription " + v.prescription_id + " version " + std::to_string(v.version),
               "version_insert", v.prescription_id, num(v.version), v.issue_seq, v.therapist_id, v.issued_utc_ns,
               v.active, v.revoke_reason, v.plan_json, v.source_format, v.source_text);
  }
  Result<std::optional<DeliveryRow>> delivery(const std::string& id, std::uint32_t version) override {
    return first(
        "cannot read the delivery state", [](const pqxx::row& r) { return read_delivery(r, 0); }, "delivery", id,
        num(version));
  }
  Status insert_delivery(const DeliveryRow& d) override {
    return run("cannot store the delivery state", "delivery_insert", d.prescription_id, num(d.version), d.state,
               d.reason, d.published_utc_ns, d.acked_utc_ns, d.updated_utc_ns);
  }
  Status update_delivery(const DeliveryRow& d) override {
    return run("cannot store the delivery state", "delivery_update", d.prescription_id, num(d.version), d.state,
               d.reason, d.published_utc_ns, d.acked_utc_ns, d.updated_utc_ns);
  }
  Result<std::optional<IssuedRow>> version(const std::string& id, std::optional<std::uint32_t> version) override {
    if (version) return first("cannot read prescription " + id, read_issued, "version_at", id, num(*version));
    return first("cannot read prescription " + id, read_issued, "version_latest", id);
  }
  Result<std::vector<IssuedRow>> history(const std::string& id) override {
    return all("cannot read prescription " + id, read_issued, "history", id);
  }
  Result<std::vector<IssuedRow>> latest_versions(const std::optional<std::string>& patient_id,
                                                 const std::optional<std::string>& device_id) override {
    return all("cannot read prescriptions", read_issued, "prescriptions", patient_id, device_id);
  }
  Result<std::vector<IssuedRow>> device_versions(const std::string& device_id) override {
    return all("cannot read prescriptions of device " + device_id, read_issued, "device_versions", device_id);
  }

  Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) override {
    return first(
        "cannot read login sessions",
        [](const pqxx::row& r) {
          return AuthSession{txt(r[0]), txt(r[1]), i64(r[2]), i64(r[3]), i64(r[4]), i64(r[5])};
        },
        "auth", token_hash);
  }
  Status insert_auth_session(const AuthSession& a) override {
    return run("cannot store the login session", "auth_insert", a.token_hash, a.therapist_id, a.created_utc_ns,
               a.expires_utc_ns, a.last_used_utc_ns, a.idle_timeout_ns);
  }
  Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) override {
    return run("cannot update the login session", "auth_touch", token_hash, t_utc_ns);
  }
  Status delete_auth_session(const std::string& token_hash) override {
    return run("cannot end the login session", "auth_delete", token_hash);
  }
  Status delete_auth_sessions_of(const std::string& therapist_id) override {
    return run("cannot end the therapist's sessions", "auth_delete_of", therapist_id);
  }
  Result<std::size_t> delete_expired_auth_sessions(std::int64_t t_utc_ns) override {
    auto n = affected("cannot purge login sessions", "auth_purge", t_utc_ns);
    if (!n) return tl::unexpected(n.error());
    return *n;
  }

  Result<bool> upsert_session(const SessionReport& s) override {
    auto n = affected("cannot record session " + s.session.session_id, "session_upsert", s.session.device_id, s.session.session_id,
                      s.patient_id, s.prescription_id, num(s.prescription_version), s.started_utc_ns, s.ended_utc_ns,
                      s.completed, num(s.blocks_completed), num(s.blocks_prescribed), s.received_utc_ns);
    if (!n) return tl::unexpected(n.error());
    return *n > 0;
  }
  Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                              std::int64_t to_utc_ns) override {
    const auto read = [](const pqxx::row& q) {
      return SessionReport{{txt(q[0]), txt(q[1])}, txt(q[2]), txt(q[3]), u32(q[4]), i64(q[5]),
                           i64(q[6]), q[7].as<bool>(), u32(q[8]), u32(q[9]), i64(q[10])};
    };
    return all("cannot read sessions", read, "sessions", patient_id, from_utc_ns, to_utc_ns);
  }

  Status insert_audit(const AuditEntry& e) override {
    return run("cannot write the audit log", "audit_insert", e.t_utc_ns, e.actor, e.action, e.entity_type, e.entity_id,
               e.detail);
  }
  Result<std::vector<AuditEntry>> audit(const AuditFilter& f) override {
    Opt actors, entities;
    if (f.scope) std::tie(actors, entities) = audit_scope_arrays(*f.scope);
    const auto read = [](const pqxx::row& q) {
      return AuditEntry{i64(q[0]), i64(q[1]), txt(q[2]), txt(q[3]), txt(q[4]), txt(q[5]), txt(q[6])};
    };
    return all("cannot read the audit log", read, "audit", f.after_seq, f.entity_type, f.entity_id, f.actor,
               static_cast<std::int64_t>(f.limit), actors, entities);
  }

 private:
  std::string where() const { return "clinic database " + shown_ + " site " + site_ + ": "; }
  pqxx::transaction_base& tx() {
    if (!tx_) throw std::logic_error("no transaction is open");
    return *tx_;
  }

  // Runs f; a libpqxx exception becomes a typed error naming the database, the site and what.
  template <class F>
  auto guard(const std::string& what, F&& f) -> decltype(f()) {
    try {
      return f();
    } catch (const std::exception& e) {
      return db_fail(e, where() + what);
    }
  }
  template <class... A>
  Status run(const std::string& what, const char* stmt, const A&... a) {
    return guard(what, [&]() -> Status {
      tx().exec_prepared(stmt, site_, a...);
      return {};
    });
  }
  // How many rows the statement wrote.
  template <class... A>
  Result<std::size_t> affected(const std::string& what, const char* stmt, const A&... a) {
    return guard(what, [&]() -> Result<std::size_t> {
      return static_cast<std::size_t>(tx().exec_prepared(stmt, site_, a...).affected_rows());
    });
  }
  // An update guarded by the row's revision: kConflict when no row was at it.
  template <class... A>
  Status guarded(const std::string& what, const char* stmt, const A&... a) {
    auto n = affected(what, stmt, a...);
    if (!n) return tl::unexpected(n.error());
    if (*n == 0) return fail(Errc::kConflict, where() + what + ": the row changed meanwhile");
    return {};
  }
  template <class Read, class... A>
  Result<std::vector<RowOf<Read>>> all(const std::string& what, const Read& read, const char* stmt, const A&... a) {
    return guard(what, [&]() -> Result<std::vector<RowOf<Read>>> {
      const auto rows = tx().exec_prepared(stmt, site_, a...);
      std::vector<RowOf<Read>> out;
      out.reserve(static_cast<std::size_t>(rows.size()));
      for (const auto& r : rows) out.push_back(read(r));
      return out;
    });
  }
  template <class Read, class... A>
  Result<std::optional<RowOf<Read>>> first(const std::string& what, const Read& read, const char* stmt, const A&... a) {
    return guard(what, [&]() -> Result<std::optional<RowOf<Read>>> {
      const auto rows = tx().exec_prepared(stmt, site_, a...);
      if (rows.empty()) return std::optional<RowOf<Read>>();
      return std::optional<RowOf<Read>>(read(rows[0]));
    });
  }

  std::unique_ptr<pqxx::connection> conn_;
  std::unique_ptr<pqxx::transaction_base> tx_;  // declared after conn_: destroyed (aborted) first
  std::string site_;
  std::string shown_;
  int schema_version_;
};

}  // namespace

// ------------------------------------------------------------ open

PgClinicStore::PgClinicStore(std::unique_ptr<ClinicRows> rows, std::string site, std::string shown)
    : ClinicRules(std::move(rows)), site_(std::move(site)), shown_(std::move(shown)) {}

PgClinicStore::~PgClinicStore() = default;

Result<std::unique_ptr<PgClinicStore>> PgClinicStore::open(const std::string& uri, const PgClinicOptions& options) {
  auto target = pgsql::parse_target(uri);
  if (!target) return fail(Errc::kInvalid, target.error().message);
  auto conn = pgsql::connect(*target, "rehab-clinic", kSchema);
  if (!conn) return fail(Errc::kUnavailable, conn.error().message);
  auto v =
      pgsql::migrate(**conn, kSchema, kMigrations, options.migrate_to.value_or(kPgClinicSchemaVersion), target->shown);
  if (!v) return fail(Errc::kStorage, "clinic database " + v.error().message);
  // Registered here, prepared by the server on first use (so a schema stopped
  // at an old version for tests still serves the statements it has tables for).
  try {
    for (const auto& s : statements()) (*conn)->prepare(s.name, s.sql);
  } catch (const std::exception& e) {
    return db_fail(e, "clinic database " + target->shown + ": cannot prepare statements");
  }
  auto rows = std::make_unique<PgRows>(std::move(*conn), target->site, target->shown, *v);
  return std::unique_ptr<PgClinicStore>(new PgClinicStore(std::move(rows), target->site, target->shown));
}

}  // namespace rehab::prescription
