// PgClinicStore: the ClinicStore conformance cases (store_conformance.cpp)
// against PostgreSQL, then PostgreSQL-only tests (schema versions and
// migrations, refusal, immutability triggers, sites, connection errors).
// Needs the pg_server CTest fixture (deploy/postgres/test-server).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/prescription/pg_store.hpp"
#include "clinic/prescription/plan.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/prescription/store_conformance.hpp"

namespace rehab::prescription {
namespace {

using ::testing::HasSubstr;
using namespace conformance;
using rehab::test::pg_exec;
using rehab::test::pg_uri;
using rehab::test::with_param;

std::unique_ptr<PgClinicStore> open_pg(const std::string& uri, const PgClinicOptions& o = {}) {
  auto s = PgClinicStore::open(uri, o);
  if (!s) throw std::runtime_error(s.error().message);
  return std::move(*s);
}

// A site of its own in the shared test database.
class PgSite final : public Site {
 public:
  PgSite() : uri_(with_param(pg_uri(), "site=" + rehab::test::unique_site("clinic"))) {}
  std::unique_ptr<ClinicStore> open() override { return open_pg(uri_); }

 private:
  std::string uri_;
};

INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(Backend{"postgresql", [] { return std::make_unique<PgSite>(); }}),
                         name_of);

// ---------------------------------------------------------------- PostgreSQL only

TEST(PgClinicStore, FreshSchemaIsVersionedIndexedAndTheLogIsImmutable) {
  const auto uri = rehab::test::fresh_database("clinic_schema");
  auto s = open_pg(uri);
  EXPECT_EQ(s->schema_version(), kPgClinicSchemaVersion);
  EXPECT_EQ(s->site(), "default");
  seed(*s);
  ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 5'000)));
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM rehab_clinic.schema_version")[0][0].as<int>(), kPgClinicSchemaVersion);
  for (const char* idx : {"prescriptions_device", "prescriptions_patient", "audit_entity", "audit_time",
                          "exercise_sessions_patient", "devices_patient"}) {
    EXPECT_EQ(pg_exec(uri, std::string("SELECT count(*) FROM pg_indexes WHERE schemaname = 'rehab_clinic' AND "
                                       "indexname = '") + idx + "'")[0][0].as<int>(), 1)
        << idx;
  }
  // The audit log and issued versions cannot be edited, even with SQL.
  for (const char* sql : {"UPDATE rehab_clinic.audit_log SET actor = 'mallory'", "DELETE FROM rehab_clinic.audit_log",
                          "TRUNCATE rehab_clinic.audit_log CASCADE",
                          "UPDATE rehab_clinic.prescription_versions SET plan_json = '{}'",
                          "DELETE FROM rehab_clinic.prescription_versions",
                          "TRUNCATE rehab_clinic.prescription_versions CASCADE"}) {
    EXPECT_THROW(pg_exec(uri, sql), pqxx::sql_error) << sql;
  }
  EXPECT_EQ(s->prescription("rx-1", 1)->plan, sample_plan());
  EXPECT_EQ(s->audit({})->size(), 5u);
  // Reopening migrates nothing twice.
  auto again = open_pg(uri);
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM rehab_clinic.schema_version")[0][0].as<int>(), kPgClinicSchemaVersion);
}

TEST(PgClinicStore, StepwiseMigrationKeepsDataAndMarksOldVersionsPending) {
  const auto uri = rehab::test::fresh_database("clinic_step");
  {
    PgClinicOptions o;
    o.migrate_to = 1;
    auto s = open_pg(uri, o);
    EXPECT_EQ(s->schema_version(), 1);
    ASSERT_TRUE(s->add_therapist({"bob", "Bob", Role::kTherapist, "$h"}, ctx("local:root")));
    // Rows as a version-1 database holds them (no delivery table yet).
    const std::string plan = plan_to_storage(sample_plan()).dump();
    pg_exec(uri,
            "SET search_path TO rehab_clinic;"
            "INSERT INTO patients VALUES ('default', 'p-001', 'old alias', 'bob', 2, 2, 1);"
            "INSERT INTO devices (site_id, id, model, serial, assigned_patient_id, created_utc_ns, updated_utc_ns) "
            "VALUES ('default', 'ulrr-1', 2, 'SN', 'p-001', 3, 3);"
            "INSERT INTO prescriptions VALUES ('default', 'rx-1', 'p-001', 'ulrr-1', 1, 4);"
            "INSERT INTO prescription_versions VALUES ('default', 'rx-1', 1, 1, 'bob', 4, true, '', '" +
                plan + "', 'toml', 'v1');");
  }
  {
    PgClinicOptions o;
    o.migrate_to = 2;
    EXPECT_EQ(open_pg(uri, o)->schema_version(), 2);
  }
  auto s = open_pg(uri);
  EXPECT_EQ(s->schema_version(), kPgClinicSchemaVersion);
  EXPECT_EQ(s->therapist("bob")->name, "Bob");
  EXPECT_EQ(s->patient("p-001")->time_zone, "");  // v5: no zone of their own, the clinic's
  EXPECT_EQ(s->patient("p-001")->language, "");  // v6: no language of their own, the display's
  auto v = s->prescription("rx-1", std::nullopt);
  ASSERT_TRUE(v) << v.error().message;
  EXPECT_EQ(v->delivery, Delivery::kPending);
  EXPECT_EQ(v->plan, sample_plan());
  NewVersion next = first_version();
  next.prescription_id = "rx-1";
  next.base_version = 1;
  next.therapist_id = "bob";
  auto r = s->issue(next, ctx("therapist:bob", 9));
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->version, 2u);
  EXPECT_TRUE(*s->record_session({"ulrr-1", "s-1", "p-001", "rx-1", 2, 1, 2, true, 1, 1, 3}));
}

TEST(PgClinicStore, RefusesNewerAndForeignSchemasLeavingThemUntouched) {
  const auto newer = rehab::test::fresh_database("clinic_newer");
  { seed(*open_pg(newer)); }
  pg_exec(newer, "INSERT INTO rehab_clinic.schema_version VALUES (99, 'future', 0)");
  auto r = PgClinicStore::open(newer);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("newer than this build"));
  EXPECT_EQ(pg_exec(newer, "SELECT count(*) FROM rehab_clinic.therapists")[0][0].as<int>(), 1);
  const auto foreign = rehab::test::fresh_database("clinic_foreign");
  pg_exec(foreign, "CREATE SCHEMA rehab_clinic; CREATE TABLE rehab_clinic.invoices (id int)");
  r = PgClinicStore::open(foreign);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("no RehabLink schema version"));
  EXPECT_EQ(pg_exec(foreign, "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'rehab_clinic'")[0][0]
                .as<int>(),
            1);
}

TEST(PgClinicStore, SitesShareTheDatabaseNotTheirRows) {
  auto north = open_pg(with_param(pg_uri(), "site=" + rehab::test::unique_site("north")));
  auto south = open_pg(with_param(pg_uri(), "site=" + rehab::test::unique_site("south")));
  seed(*north);
  seed(*south);  // the same ids at another site are not conflicts
  ASSERT_TRUE(north->issue(first_version(), ctx("therapist:alice", 10)));
  EXPECT_EQ(north->prescriptions({})->size(), 1u);
  EXPECT_TRUE(south->prescriptions({})->empty());
  EXPECT_EQ(south->device("ulrr-1")->assigned_patient_id, "");
  EXPECT_EQ(north->audit({})->size(), 5u);
  EXPECT_EQ(south->audit({})->size(), 3u);
  // Each site numbers its own prescription versions.
  ASSERT_TRUE(south->issue(first_version(), ctx("therapist:alice", 20)));
  EXPECT_EQ(south->prescription("rx-1", 1)->issue_seq, 1);
}

TEST(PgClinicStore, UnreachableServerIsUnavailableAndThePasswordIsNotShown) {
  auto r = PgClinicStore::open("postgresql://clinic:s3cret@/rehab?host=/nonexistent-socket-dir&port=5999");
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kUnavailable);
  EXPECT_THAT(r.error().message, HasSubstr("postgresql://clinic:***@/rehab"));
  EXPECT_THAT(r.error().message, ::testing::Not(HasSubstr("s3cret")));
  EXPECT_EQ(r.error().message.find('\n'), std::string::npos);
}

}  // namespace
}  // namespace rehab::prescription
