// SqliteClinicStore: the ClinicStore conformance cases (store_conformance.cpp:
// transactions and audit, optimistic versioning, immutability, ...), then
// SQLite-only tests: WAL and application id, migrations from an older schema,
// refusal of foreign files.
#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include "tests/support/file_modes.hpp"
#include "tests/support/temp_dir.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "tests/clinic/prescription/store_conformance.hpp"

namespace rehab::prescription {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using namespace conformance;
// tests/support/temp_dir.hpp, named for this test.
struct TempDir : rehab::testing::TempDir {
  TempDir() : rehab::testing::TempDir("rehab-clinic-store") {}
};


// A database file of its own per conformance case.
class SqliteSite final : public Site {
 public:
  std::unique_ptr<ClinicStore> open() override {
    auto s = SqliteClinicStore::open(dir_.file("clinic.db"));
    if (!s) throw std::runtime_error(s.error().message);
    return std::move(*s);
  }

 private:
  TempDir dir_;
};

INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(Backend{"sqlite", [] { return std::make_unique<SqliteSite>(); }}),
                         name_of);

TEST(SqliteStore, OpensFreshDatabaseAtCurrentSchemaInWalMode) {
  TempDir d;
  auto s = SqliteClinicStore::open(d.file("clinic.db"));
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ((*s)->schema_version(), kClinicSchemaVersion);
  EXPECT_TRUE((*s)->backup_path().empty());  // nothing to back up
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(d.file("clinic.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);
  sqlite3_prepare_v2(db, "PRAGMA application_id", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), kClinicApplicationId);
  sqlite3_finalize(st);
  sqlite3_close(db);
}

// ---------------------------------------------------------------- files on disk

TEST(SqliteStoreFiles, RefusesFilesItDoesNotOwnAndLeavesThemUntouched) {
  TempDir d;
  const std::string text = d.file("notes.db");
  { std::ofstream(text) << "not a database at all, just some text that happens to be here\n"; }
  auto r = SqliteClinicStore::open(text);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("is not a SQLite database"));
  std::ifstream in(text);
  std::string content((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(content, "not a database at all, just some text that happens to be here\n");

  const std::string foreign = d.file("foreign.db");
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(foreign.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t (x); INSERT INTO t VALUES (1);", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  const auto size = fs::file_size(foreign);
  r = SqliteClinicStore::open(foreign);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("another application"));
  EXPECT_EQ(fs::file_size(foreign), size);
  EXPECT_FALSE(fs::exists(foreign + "-wal"));

  const std::string newer = d.file("newer.db");
  { ASSERT_TRUE(SqliteClinicStore::open(newer)); }
  ASSERT_EQ(sqlite3_open(newer.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version = 99", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  r = SqliteClinicStore::open(newer);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("newer than this build"));

  EXPECT_FALSE(SqliteClinicStore::open(d.file("missing-dir/clinic.db")));
}

// The version-1 schema exactly as released (never edit: it is what old
// databases on disk contain).
constexpr const char* kFrozenV1 = R"sql(
CREATE TABLE therapists (id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64), name TEXT NOT NULL,
  role TEXT NOT NULL CHECK (role IN ('therapist', 'admin')), password_hash TEXT NOT NULL,
  active INTEGER NOT NULL DEFAULT 1 CHECK (active IN (0, 1)), created_utc_ns INTEGER NOT NULL,
  updated_utc_ns INTEGER NOT NULL, revision INTEGER NOT NULL DEFAULT 1);
CREATE TABLE patients (id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64), alias TEXT NOT NULL DEFAULT '',
  therapist_id TEXT REFERENCES therapists(id), created_utc_ns INTEGER NOT NULL, updated_utc_ns INTEGER NOT NULL,
  revision INTEGER NOT NULL DEFAULT 1);
CREATE TABLE patient_identity (patient_id TEXT PRIMARY KEY NOT NULL REFERENCES patients(id),
  full_name TEXT NOT NULL DEFAULT '', birth_date TEXT NOT NULL DEFAULT '', record_number TEXT NOT NULL DEFAULT '',
  contact TEXT NOT NULL DEFAULT '', updated_utc_ns INTEGER NOT NULL);
CREATE TABLE devices (id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 32),
  model INTEGER NOT NULL CHECK (model IN (0, 1, 2)), serial TEXT NOT NULL DEFAULT '', report_json TEXT,
  report_utc_ns INTEGER NOT NULL DEFAULT 0, last_seen_utc_ns INTEGER NOT NULL DEFAULT 0,
  assigned_patient_id TEXT REFERENCES patients(id), created_utc_ns INTEGER NOT NULL, updated_utc_ns INTEGER NOT NULL,
  revision INTEGER NOT NULL DEFAULT 1);
CREATE TABLE prescriptions (id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  patient_id TEXT NOT NULL REFERENCES patients(id), device_id TEXT NOT NULL REFERENCES devices(id),
  latest_version INTEGER NOT NULL CHECK (latest_version >= 1), created_utc_ns INTEGER NOT NULL);
CREATE INDEX prescriptions_device ON prescriptions(device_id);
CREATE INDEX prescriptions_patient ON prescriptions(patient_id);
CREATE TABLE prescription_versions (prescription_id TEXT NOT NULL REFERENCES prescriptions(id),
  version INTEGER NOT NULL CHECK (version >= 1), issue_seq INTEGER NOT NULL UNIQUE, therapist_id TEXT NOT NULL,
  issued_utc_ns INTEGER NOT NULL, active INTEGER NOT NULL CHECK (active IN (0, 1)),
  revoke_reason TEXT NOT NULL DEFAULT '', plan_json TEXT NOT NULL, source_format TEXT NOT NULL DEFAULT '',
  source_text TEXT NOT NULL DEFAULT '', PRIMARY KEY (prescription_id, version));
CREATE TRIGGER prescription_versions_immutable BEFORE UPDATE ON prescription_versions
BEGIN SELECT RAISE(ABORT, 'issued prescription versions are immutable'); END;
CREATE TRIGGER prescription_versions_kept BEFORE DELETE ON prescription_versions
BEGIN SELECT RAISE(ABORT, 'issued prescription versions are never deleted'); END;
CREATE TABLE audit_log (seq INTEGER PRIMARY KEY AUTOINCREMENT, t_utc_ns INTEGER NOT NULL, actor TEXT NOT NULL,
  action TEXT NOT NULL, entity_type TEXT NOT NULL, entity_id TEXT NOT NULL, detail TEXT NOT NULL DEFAULT '{}');
CREATE INDEX audit_entity ON audit_log(entity_type, entity_id, seq);
CREATE TRIGGER audit_log_append_only BEFORE UPDATE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
CREATE TRIGGER audit_log_kept BEFORE DELETE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
PRAGMA application_id = 1380467532;
PRAGMA user_version = 1;
)sql";

TEST(SqliteStoreMigrations, UpgradesAVersion1DatabaseKeepingItsData) {
  TempDir d;
  const std::string path = d.file("old.db");
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, kFrozenV1, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  const std::string plan = plan_to_storage(sample_plan()).dump();
  const std::string rows =
      "INSERT INTO therapists VALUES ('alice', 'Alice', 'admin', '$argon2id$x', 1, 1, 1, 1);"
      "INSERT INTO patients VALUES ('p-001', 'old alias', 'alice', 2, 2, 1);"
      "INSERT INTO devices (id, model, serial, assigned_patient_id, created_utc_ns, updated_utc_ns) "
      "VALUES ('ulrr-1', 2, 'SN', 'p-001', 3, 3);"
      "INSERT INTO prescriptions VALUES ('rx-1', 'p-001', 'ulrr-1', 2, 4);"
      "INSERT INTO prescription_versions VALUES ('rx-1', 1, 1, 'alice', 4, 1, '', '" + plan + "', 'toml', 'v1');"
      "INSERT INTO prescription_versions VALUES ('rx-1', 2, 2, 'alice', 5, 1, '', '" + plan + "', 'toml', 'v2');"
      "INSERT INTO audit_log (t_utc_ns, actor, action, entity_type, entity_id) VALUES (4, 'therapist:alice', "
      "'prescription.issue', 'prescription', 'rx-1');";
  ASSERT_EQ(sqlite3_exec(db, rows.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  sqlite3_close(db);

  auto s = SqliteClinicStore::open(path);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ((*s)->schema_version(), kClinicSchemaVersion);
  // A copy of the version-1 file was kept before migrating.
  ASSERT_FALSE((*s)->backup_path().empty());
  EXPECT_TRUE(fs::exists((*s)->backup_path()));
  sqlite3* bak = nullptr;
  ASSERT_EQ(sqlite3_open((*s)->backup_path().c_str(), &bak), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(bak, "PRAGMA user_version", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), 1);
  sqlite3_finalize(st);
  sqlite3_close(bak);
  // Every row survived; versions issued before delivery tracking are pending.
  EXPECT_EQ((*s)->patient("p-001")->alias, "old alias");
  EXPECT_EQ((*s)->patient("p-001")->time_zone, "");  // v5: no zone of their own, the clinic's
  EXPECT_EQ((*s)->patient("p-001")->language, "");  // v6: no language of their own, the display's
  EXPECT_EQ((*s)->device("ulrr-1")->assigned_patient_id, "p-001");
  auto h = (*s)->history("rx-1");
  ASSERT_TRUE(h) << h.error().message;
  ASSERT_EQ(h->size(), 2u);
  EXPECT_EQ((*h)[1].source_text, "v2");
  EXPECT_EQ((*h)[1].delivery, Delivery::kPending);
  EXPECT_EQ((*h)[0].plan, sample_plan());
  EXPECT_EQ((*s)->audit({})->size(), 1u);
  // And the new features work on it.
  NewVersion v = first_version();
  v.prescription_id = "rx-1";
  v.base_version = 2;
  auto r = (*s)->issue(v, ctx("therapist:alice", 9));
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->version, 3u);
  EXPECT_TRUE(*(*s)->record_session({"ulrr-1", "s-1", "p-001", "rx-1", 3, 1, 2, true, 1, 1, 3}));
  ASSERT_TRUE((*s)->create_auth_session({"h", "alice", 1, 100, 1, 50}, ctx("therapist:alice")));
}

TEST(SqliteStoreMigrations, StepwiseMigrationThroughTheRealCode) {
  TempDir d;
  const std::string path = d.file("step.db");
  {
    SqliteClinicOptions o;
    o.migrate_to = 1;
    auto s = SqliteClinicStore::open(path, o);
    ASSERT_TRUE(s) << s.error().message;
    EXPECT_EQ((*s)->schema_version(), 1);
    ASSERT_TRUE((*s)->add_therapist({"bob", "Bob", Role::kTherapist, "$h"}, ctx("local:root")));
  }
  {
    SqliteClinicOptions o;
    o.migrate_to = 2;
    auto s = SqliteClinicStore::open(path, o);
    ASSERT_TRUE(s);
    EXPECT_EQ((*s)->schema_version(), 2);
  }
  auto s = SqliteClinicStore::open(path);
  ASSERT_TRUE(s);
  EXPECT_EQ((*s)->schema_version(), kClinicSchemaVersion);
  EXPECT_EQ((*s)->therapist("bob")->name, "Bob");
}

// Patient data and password hashes are private whatever the umask (a
// clinic started from a shell has 022, here 0 to be sure): the database,
// its -wal and -shm, and the backup written before a migration are 0600.
TEST(SqliteStoreModes, DatabaseWalShmAndBackupAre0600UnderAPermissiveUmask) {
  using rehab::testing::mode_of;
  TempDir d;
  const std::string path = d.file("clinic.db");
  rehab::testing::ScopedUmask mask(0);
  {
    SqliteClinicOptions o;
    o.migrate_to = 1;
    auto s = SqliteClinicStore::open(path, o);
    ASSERT_TRUE(s) << s.error().message;
    ASSERT_TRUE((*s)->add_therapist({"bob", "Bob", Role::kTherapist, "$h"}, ctx("local:root")));
    EXPECT_EQ(mode_of(path), 0600);
    EXPECT_EQ(mode_of(path + "-wal"), 0600);
    EXPECT_EQ(mode_of(path + "-shm"), 0600);
    EXPECT_TRUE((*s)->restricted_modes().empty());
  }
  auto s = SqliteClinicStore::open(path);  // migrates, with a backup first
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_FALSE((*s)->backup_path().empty());
  EXPECT_EQ(mode_of((*s)->backup_path()), 0600);
  EXPECT_EQ((*s)->therapist("bob")->name, "Bob");
}

// A database an earlier run left readable by every user loses the "other"
// bits on open (group bits stay: a site may grant a group on purpose), with
// a line saying so; its data is untouched.
TEST(SqliteStoreModes, ExistingWorldReadableDatabaseLosesOtherPermissions) {
  using rehab::testing::mode_of;
  TempDir d;
  const std::string path = d.file("clinic.db");
  {
    auto s = SqliteClinicStore::open(path);
    ASSERT_TRUE(s);
    ASSERT_TRUE((*s)->add_therapist({"bob", "Bob", Role::kTherapist, "$h"}, ctx("local:root")));
  }
  ASSERT_EQ(::chmod(path.c_str(), 0644), 0);
  auto s = SqliteClinicStore::open(path);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(mode_of(path), 0640);
  ASSERT_EQ((*s)->restricted_modes().size(), 1u);
  EXPECT_THAT((*s)->restricted_modes()[0], HasSubstr("0644"));
  EXPECT_EQ((*s)->therapist("bob")->name, "Bob");
}

}  // namespace
}  // namespace rehab::prescription
