#include "tests/clinic/prescription/memory_rows.hpp"

#include <algorithm>

namespace rehab::prescription::testing {

namespace {

// Fails the enclosing row call when the hook (or the transaction state) says so.
#define MEMORY_ENTER(name)                                                                                 \
  do {                                                                                                     \
    if (auto entered_ = enter(name); !entered_) return tl::unexpected<Error>(std::move(entered_).error()); \
  } while (false)

Status duplicate(const std::string& what) { return fail(Errc::kConflict, "memory rows: duplicate " + what); }
Status moved_on(const std::string& what) { return fail(Errc::kConflict, "memory rows: " + what + " moved on"); }

template <class Map, class Key>
auto find_value(const Map& m, const Key& k) -> std::optional<typename Map::mapped_type> {
  auto it = m.find(k);
  if (it == m.end()) return std::nullopt;
  return it->second;
}

}  // namespace

Status MemoryRows::begin(Access access) {
  if (lock_.owns_lock()) return fail(Errc::kStorage, "memory rows: a transaction is already open");
  lock_ = std::unique_lock<std::mutex>(db_->mutex);
  db_->begun.push_back(access);
  if (access != Access::kRead) before_ = db_->tables;
  return {};
}

Status MemoryRows::commit() {
  if (!lock_.owns_lock()) return fail(Errc::kStorage, "memory rows: no transaction to commit");
  if (db_->on_commit) {
    if (auto ok = db_->on_commit(); !ok) return ok;  // still open: the caller rolls back
  }
  ++db_->commits;
  before_.reset();
  lock_.unlock();
  return {};
}

void MemoryRows::rollback() noexcept {
  if (!lock_.owns_lock()) return;
  ++db_->rollbacks;
  if (before_) db_->tables = std::move(*before_);
  before_.reset();
  lock_.unlock();
}

Status MemoryRows::enter(const std::string& call) {
  if (!lock_.owns_lock()) return fail(Errc::kStorage, "memory rows: " + call + " outside a transaction");
  db_->calls.push_back(call);
  if (db_->on_call) return db_->on_call(call);
  return {};
}

// ------------------------------------------------------------ therapists

Result<std::optional<Therapist>> MemoryRows::therapist(const std::string& id) {
  MEMORY_ENTER("therapist");
  auto it = t().therapists.find(id);
  if (it == t().therapists.end()) return std::optional<Therapist>();
  return std::optional<Therapist>(it->second.first);
}

Result<std::vector<Therapist>> MemoryRows::therapists() {
  MEMORY_ENTER("therapists");
  std::vector<Therapist> out;
  for (const auto& [id, row] : t().therapists) out.push_back(row.first);
  return out;
}

Result<std::size_t> MemoryRows::therapist_count() {
  MEMORY_ENTER("therapist_count");
  return t().therapists.size();
}

Result<std::optional<std::string>> MemoryRows::password_hash(const std::string& therapist_id) {
  MEMORY_ENTER("password_hash");
  auto it = t().therapists.find(therapist_id);
  if (it == t().therapists.end()) return std::optional<std::string>();
  return std::optional<std::string>(it->second.second);
}

Status MemoryRows::insert_therapist(const Therapist& th, const std::string& password_hash) {
  MEMORY_ENTER("insert_therapist");
  if (!t().therapists.emplace(th.id, std::make_pair(th, password_hash)).second) return duplicate("therapist " + th.id);
  return {};
}

Status MemoryRows::update_therapist(const Therapist& th, const std::optional<std::string>& password_hash,
                                    std::int64_t expected_revision) {
  MEMORY_ENTER("update_therapist");
  auto it = t().therapists.find(th.id);
  if (it == t().therapists.end() || it->second.first.revision != expected_revision)
    return moved_on("therapist " + th.id);
  it->second.first = th;
  if (password_hash) it->second.second = *password_hash;
  return {};
}

// ------------------------------------------------------------ patients

Result<std::optional<Patient>> MemoryRows::patient(const std::string& id) {
  MEMORY_ENTER("patient");
  auto p = find_value(t().patients, id);
  if (p) p->care_team.clear();  // not a column
  return p;
}

Result<std::vector<Patient>> MemoryRows::patients() {
  MEMORY_ENTER("patients");
  std::vector<Patient> out;
  for (auto [id, p] : t().patients) {
    p.care_team.clear();
    out.push_back(std::move(p));
  }
  return out;
}

Status MemoryRows::insert_patient(const Patient& p) {
  MEMORY_ENTER("insert_patient");
  if (!t().patients.emplace(p.id, p).second) return duplicate("patient " + p.id);
  return {};
}

Status MemoryRows::update_patient(const Patient& p, std::int64_t expected_revision) {
  MEMORY_ENTER("update_patient");
  auto it = t().patients.find(p.id);
  if (it == t().patients.end() || it->second.revision != expected_revision) return moved_on("patient " + p.id);
  it->second = p;
  return {};
}

Result<std::vector<CareTeamRow>> MemoryRows::care_team(const std::optional<std::string>& patient_id) {
  MEMORY_ENTER("care_team");
  std::vector<CareTeamRow> out;
  for (auto it = t().care_team.rbegin(); it != t().care_team.rend(); ++it)  // newest first: not sorted
    if (!patient_id || it->patient_id == *patient_id) out.push_back(*it);
  return out;
}

Status MemoryRows::delete_care_team(const std::string& patient_id) {
  MEMORY_ENTER("delete_care_team");
  std::erase_if(t().care_team, [&](const CareTeamRow& r) { return r.patient_id == patient_id; });
  return {};
}

Status MemoryRows::insert_care_team(const CareTeamRow& r) {
  MEMORY_ENTER("insert_care_team");
  for (const auto& m : t().care_team)
    if (m.patient_id == r.patient_id && m.therapist_id == r.therapist_id) return duplicate("care-team member");
  t().care_team.push_back(r);
  return {};
}

Result<std::optional<PatientIdentity>> MemoryRows::identity(const std::string& patient_id) {
  MEMORY_ENTER("identity");
  return find_value(t().identities, patient_id);
}

Status MemoryRows::upsert_identity(const std::string& patient_id, const PatientIdentity& i) {
  MEMORY_ENTER("upsert_identity");
  t().identities[patient_id] = i;
  return {};
}

// ------------------------------------------------------------ devices

Result<std::optional<DeviceRow>> MemoryRows::device(const std::string& id) {
  MEMORY_ENTER("device");
  return find_value(t().devices, id);
}

Result<std::vector<DeviceRow>> MemoryRows::devices() {
  MEMORY_ENTER("devices");
  std::vector<DeviceRow> out;
  for (const auto& [id, d] : t().devices) out.push_back(d);
  return out;
}

Status MemoryRows::insert_device(const DeviceRow& d) {
  MEMORY_ENTER("insert_device");
  if (!t().devices.emplace(d.id, d).second) return duplicate("device " + d.id);
  return {};
}

Status MemoryRows::update_device(const DeviceRow& d, std::int64_t expected_revision) {
  MEMORY_ENTER("update_device");
  auto it = t().devices.find(d.id);
  if (it == t().devices.end() || it->second.revision != expected_revision) return moved_on("device " + d.id);
  const auto seen = std::max(it->second.last_seen_utc_ns, d.last_seen_utc_ns);
  it->second = d;
  it->second.last_seen_utc_ns = seen;
  return {};
}

Status MemoryRows::raise_last_seen(const std::string& device_id, std::int64_t t_utc_ns) {
  MEMORY_ENTER("raise_last_seen");
  if (auto it = t().devices.find(device_id); it != t().devices.end())
    it->second.last_seen_utc_ns = std::max(it->second.last_seen_utc_ns, t_utc_ns);
  return {};
}

// ------------------------------------------------------------ prescriptions

Result<std::optional<PrescriptionRow>> MemoryRows::prescription(const std::string& id) {
  MEMORY_ENTER("prescription");
  return find_value(t().prescriptions, id);
}

Status MemoryRows::insert_prescription(const PrescriptionRow& p) {
  MEMORY_ENTER("insert_prescription");
  if (!t().prescriptions.emplace(p.id, p).second) return duplicate("prescription " + p.id);
  return {};
}

Status MemoryRows::update_latest_version(const std::string& id, std::uint32_t latest, std::uint32_t expected) {
  MEMORY_ENTER("update_latest_version");
  auto it = t().prescriptions.find(id);
  if (it == t().prescriptions.end() || it->second.latest_version != expected) return moved_on("prescription " + id);
  it->second.latest_version = latest;
  return {};
}

Result<std::int64_t> MemoryRows::max_issue_seq() {
  MEMORY_ENTER("max_issue_seq");
  std::int64_t m = 0;
  for (const auto& [key, v] : t().versions) m = std::max(m, v.issue_seq);
  return m;
}

Status MemoryRows::insert_version(const VersionRow& v) {
  MEMORY_ENTER("insert_version");
  for (const auto& [key, w] : t().versions)
    if (w.issue_seq == v.issue_seq) return duplicate("issue_seq");
  if (!t().versions.emplace(std::make_pair(v.prescription_id, v.version), v).second) return duplicate("version");
  return {};
}

Result<std::optional<DeliveryRow>> MemoryRows::delivery(const std::string& id, std::uint32_t version) {
  MEMORY_ENTER("delivery");
  return find_value(t().delivery, std::make_pair(id, version));
}

Status MemoryRows::insert_delivery(const DeliveryRow& d) {
  MEMORY_ENTER("insert_delivery");
  if (!t().delivery.emplace(std::make_pair(d.prescription_id, d.version), d).second) return duplicate("delivery");
  return {};
}

Status MemoryRows::update_delivery(const DeliveryRow& d) {
  MEMORY_ENTER("update_delivery");
  if (auto it = t().delivery.find(std::make_pair(d.prescription_id, d.version)); it != t().delivery.end())
    it->second = d;
  return {};
}

std::optional<IssuedRow> MemoryRows::issued(const VersionRow& v) {
  auto p = t().prescriptions.find(v.prescription_id);
  auto d = t().delivery.find(std::make_pair(v.prescription_id, v.version));
  if (p == t().prescriptions.end() || d == t().delivery.end()) return std::nullopt;  // an inner join
  return IssuedRow{v, p->second.patient_id, p->second.device_id, d->second};
}

Result<std::optional<IssuedRow>> MemoryRows::version(const std::string& id, std::optional<std::uint32_t> version) {
  MEMORY_ENTER("version");
  auto p = t().prescriptions.find(id);
  if (p == t().prescriptions.end()) return std::optional<IssuedRow>();
  auto v = t().versions.find(std::make_pair(id, version.value_or(p->second.latest_version)));
  if (v == t().versions.end()) return std::optional<IssuedRow>();
  return issued(v->second);
}

Result<std::vector<IssuedRow>> MemoryRows::history(const std::string& id) {
  MEMORY_ENTER("history");
  std::vector<IssuedRow> out;
  for (const auto& [key, v] : t().versions)  // keyed by (id, version): in version order
    if (key.first == id)
      if (auto r = issued(v)) out.push_back(std::move(*r));
  return out;
}

Result<std::vector<IssuedRow>> MemoryRows::latest_versions(const std::optional<std::string>& patient_id,
                                                           const std::optional<std::string>& device_id) {
  MEMORY_ENTER("latest_versions");
  std::vector<IssuedRow> out;
  for (const auto& [id, p] : t().prescriptions) {
    if ((patient_id && p.patient_id != *patient_id) || (device_id && p.device_id != *device_id)) continue;
    if (auto v = t().versions.find(std::make_pair(id, p.latest_version)); v != t().versions.end())
      if (auto r = issued(v->second)) out.push_back(std::move(*r));
  }
  std::sort(out.begin(), out.end(),
            [](const IssuedRow& a, const IssuedRow& b) { return a.version.issue_seq > b.version.issue_seq; });
  return out;
}

Result<std::vector<IssuedRow>> MemoryRows::device_versions(const std::string& device_id) {
  MEMORY_ENTER("device_versions");
  std::vector<IssuedRow> out;
  for (const auto& [key, v] : t().versions)
    if (auto r = issued(v); r && r->device_id == device_id) out.push_back(std::move(*r));
  std::sort(out.begin(), out.end(),
            [](const IssuedRow& a, const IssuedRow& b) { return a.version.issue_seq < b.version.issue_seq; });
  return out;
}

// ------------------------------------------------------------ login sessions

Result<std::optional<AuthSession>> MemoryRows::auth_session(const std::string& token_hash) {
  MEMORY_ENTER("auth_session");
  return find_value(t().auth, token_hash);
}

Status MemoryRows::insert_auth_session(const AuthSession& s) {
  MEMORY_ENTER("insert_auth_session");
  if (!t().auth.emplace(s.token_hash, s).second) return duplicate("login session");
  return {};
}

Status MemoryRows::touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) {
  MEMORY_ENTER("touch_auth_session");
  if (auto it = t().auth.find(token_hash); it != t().auth.end())
    it->second.last_used_utc_ns = std::max(it->second.last_used_utc_ns, t_utc_ns);
  return {};
}

Status MemoryRows::delete_auth_session(const std::string& token_hash) {
  MEMORY_ENTER("delete_auth_session");
  t().auth.erase(token_hash);
  return {};
}

Status MemoryRows::delete_auth_sessions_of(const std::string& therapist_id) {
  MEMORY_ENTER("delete_auth_sessions_of");
  std::erase_if(t().auth, [&](const auto& kv) { return kv.second.therapist_id == therapist_id; });
  return {};
}

Result<std::size_t> MemoryRows::delete_expired_auth_sessions(std::int64_t t_utc_ns) {
  MEMORY_ENTER("delete_expired_auth_sessions");
  return std::erase_if(t().auth, [&](const auto& kv) {
    return kv.second.expires_utc_ns <= t_utc_ns || kv.second.last_used_utc_ns + kv.second.idle_timeout_ns <= t_utc_ns;
  });
}

// ------------------------------------------------------------ exercise sessions

Result<bool> MemoryRows::upsert_session(const SessionReport& s) {
  MEMORY_ENTER("upsert_session");
  auto [it, inserted] = t().sessions.try_emplace(std::make_pair(s.session.device_id, s.session.session_id), s);
  if (inserted) return true;
  SessionReport stored = it->second;
  stored.received_utc_ns = s.received_utc_ns;
  if (stored == s) return false;
  it->second = s;
  return true;
}

Result<std::vector<SessionReport>> MemoryRows::sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                        std::int64_t to_utc_ns) {
  MEMORY_ENTER("sessions");
  std::vector<SessionReport> out;
  for (const auto& [key, s] : t().sessions)
    if (s.patient_id == patient_id && s.started_utc_ns >= from_utc_ns && s.started_utc_ns < to_utc_ns) out.push_back(s);
  std::stable_sort(out.begin(), out.end(),
                   [](const SessionReport& a, const SessionReport& b) { return a.started_utc_ns < b.started_utc_ns; });
  return out;
}

// ------------------------------------------------------------ audit

Status MemoryRows::insert_audit(const AuditEntry& e) {
  MEMORY_ENTER("insert_audit");
  AuditEntry row = e;
  row.seq = static_cast<std::int64_t>(t().audit.size()) + 1;
  t().audit.push_back(std::move(row));
  return {};
}

Result<std::vector<AuditEntry>> MemoryRows::audit(const AuditFilter& f) {
  MEMORY_ENTER("audit");
  std::vector<AuditEntry> out;
  for (auto it = t().audit.rbegin(); it != t().audit.rend() && out.size() < f.limit; ++it) {
    const AuditEntry& e = *it;
    if (e.seq <= f.after_seq || (f.entity_type && e.entity_type != *f.entity_type) ||
        (f.entity_id && e.entity_id != *f.entity_id) || (f.actor && e.actor != *f.actor))
      continue;
    if (f.scope) {
      const auto& s = *f.scope;
      const bool actor = std::find(s.actors.begin(), s.actors.end(), e.actor) != s.actors.end();
      const bool entity = std::find(s.entities.begin(), s.entities.end(), std::make_pair(e.entity_type, e.entity_id)) !=
                          s.entities.end();
      if (!actor && !entity) continue;
    }
    out.push_back(e);
  }
  return out;
}

}  // namespace rehab::prescription::testing
