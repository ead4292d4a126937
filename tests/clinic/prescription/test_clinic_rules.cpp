// ClinicRules over an in-memory row store (memory_rows.hpp): the ClinicStore
// conformance cases (store_conformance*.cpp) hold for the rules alone, and
// what the rules do with their row transactions: the access each call
// takes, a failing or throwing row call or a failed commit rolls all of the
// call back and leaves the store usable, a row that moved on under a guarded
// update is a conflict, care teams come back sorted whatever order the rows
// have, delivery changes are audited only when they change something, and a
// damaged stored plan or report is a storage error naming it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <stdexcept>

#include "clinic/prescription/rules.hpp"
#include "tests/clinic/prescription/memory_rows.hpp"
#include "tests/clinic/prescription/store_conformance.hpp"

namespace rehab::prescription {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using namespace conformance;
using testing::MemoryDb;
using testing::MemoryRows;
using Access = ClinicRows::Access;

class MemorySite final : public Site {
 public:
  std::unique_ptr<ClinicStore> open() override {
    return std::make_unique<ClinicRules>(std::make_unique<MemoryRows>(db_));
  }

 private:
  std::shared_ptr<MemoryDb> db_ = std::make_shared<MemoryDb>();
};

INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(Backend{"memory", [] { return std::make_unique<MemorySite>(); }}), name_of);

class ClinicRulesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    seed(rules);
    db->begun.clear();
    db->calls.clear();
  }
  std::size_t audit_size() { return rules.audit({})->size(); }

  std::shared_ptr<MemoryDb> db = std::make_shared<MemoryDb>();
  ClinicRules rules{std::make_unique<MemoryRows>(db)};
};

TEST_F(ClinicRulesTest, EachCallIsOneTransactionOfTheAccessItNeeds) {
  ASSERT_TRUE(rules.issue(first_version(), ctx("therapist:alice", 10)));
  ASSERT_TRUE(rules.prescription("rx-1", std::nullopt));
  ASSERT_TRUE(rules.record_device_seen("ulrr-1", 20));
  ASSERT_TRUE(rules.touch_auth_session("nobody", 30));
  ASSERT_TRUE(rules.append_audit({0, 40, "system", "login.failed", "therapist", "x", "{}"}));
  ASSERT_TRUE(rules.read_identity("p-001", ctx("therapist:alice", 50)));  // audited: checked, then written
  ASSERT_TRUE(rules.set_delivery("rx-1", 1, Delivery::kPublished, "", 60, 0, ctx("system", 60)));
  ASSERT_TRUE(rules.record_session({"ulrr-1", "s-1", "p-001", "rx-1", 1, 1, 2, true, 1, 1, 3}));
  ASSERT_TRUE(rules.audit({}));
  EXPECT_THAT(db->begun, ElementsAre(Access::kExclusive, Access::kRead, Access::kWrite, Access::kWrite, Access::kWrite,
                                     Access::kExclusive, Access::kExclusive, Access::kWrite, Access::kRead));
  EXPECT_EQ(db->commits, 9 + 3);  // and the three of seed()
  EXPECT_EQ(db->rollbacks, 0);
  // A refused call rolls back and commits nothing.
  auto refused = rules.issue(first_version("rx-2"), ctx("therapist:alice", 70));
  ASSERT_FALSE(refused);
  EXPECT_EQ(kind(refused.error()), Errc::kConflict);
  EXPECT_EQ(db->commits, 12);
  EXPECT_EQ(db->rollbacks, 1);
}

TEST_F(ClinicRulesTest, AFailingRowCallRollsBackEverythingTheCallWroteBeforeIt) {
  const auto before = audit_size();
  db->on_call = [](const std::string& call) -> Status {
    if (call == "insert_audit") return fail(Errc::kStorage, "memory rows: the audit log is full");
    return {};
  };
  Patient p;
  p.id = "p-002";
  p.care_team = {"alice"};
  auto r = rules.add_patient(p, PatientIdentity{"Jane Roe", "", "", "", 0}, ctx("therapist:alice", 10));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kStorage);
  EXPECT_THAT(r.error().message, HasSubstr("the audit log is full"));
  EXPECT_THAT(db->calls, ::testing::IsSupersetOf({"insert_patient", "insert_care_team", "upsert_identity"}));
  EXPECT_EQ(db->rollbacks, 1);
  db->on_call = nullptr;
  // Nothing of it stayed, and the store goes on (no transaction left open).
  EXPECT_EQ(kind(rules.patient("p-002").error()), Errc::kNotFound);
  EXPECT_TRUE(db->tables.care_team.empty());
  EXPECT_TRUE(db->tables.identities.empty());
  EXPECT_EQ(audit_size(), before);
  ASSERT_TRUE(rules.add_patient(p, std::nullopt, ctx("therapist:alice", 20)));
  EXPECT_THAT(rules.patient("p-002")->care_team, ElementsAre("alice"));
}

TEST_F(ClinicRulesTest, AnExceptionInARowCallIsAStorageErrorAndRollsBack) {
  db->on_call = [](const std::string& call) -> Status {
    if (call == "insert_delivery") throw std::runtime_error("disk on fire");
    return {};
  };
  auto r = rules.issue(first_version(), ctx("therapist:alice", 10));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kStorage);
  EXPECT_THAT(r.error().message, HasSubstr("disk on fire"));
  db->on_call = nullptr;
  // The device was assigned in the same transaction: that is undone too.
  EXPECT_EQ(rules.device("ulrr-1")->assigned_patient_id, "");
  EXPECT_EQ(kind(rules.prescription("rx-1", std::nullopt).error()), Errc::kNotFound);
  ASSERT_TRUE(rules.issue(first_version(), ctx("therapist:alice", 20)));
}

TEST_F(ClinicRulesTest, AFailedCommitIsReportedAndNothingStays) {
  db->on_commit = [] { return Status(fail(Errc::kUnavailable, "memory rows: busy")); };
  auto r = rules.register_device({"ulrr-2", DeviceModel::kUlrr, "SN-2"}, ctx("therapist:alice", 10));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kUnavailable);
  db->on_commit = nullptr;
  EXPECT_EQ(kind(rules.device("ulrr-2").error()), Errc::kNotFound);
  ASSERT_TRUE(rules.register_device({"ulrr-2", DeviceModel::kUlrr, "SN-2"}, ctx("therapist:alice", 20)));
}

TEST_F(ClinicRulesTest, ARowThatMovedOnUnderAGuardedUpdateIsAConflictAndChangesNothing) {
  // Another writer bumps the revision between the rules' read and their write.
  db->on_call = [this](const std::string& call) -> Status {
    if (call == "update_patient") ++db->tables.patients.at("p-001").revision;
    return {};
  };
  const auto rev = rules.patient("p-001")->revision;
  auto r = rules.update_patient({"p-001", std::string("bilateral"), std::nullopt, std::nullopt, std::nullopt, std::nullopt}, rev,
                                ctx("therapist:alice", 10));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kConflict);
  db->on_call = nullptr;
  EXPECT_EQ(rules.patient("p-001")->alias, "left hemiparesis");
  EXPECT_EQ(rules.patient("p-001")->revision, rev);
}

TEST_F(ClinicRulesTest, CareTeamsComeBackSortedWhateverOrderTheRowsHave) {
  for (const char* id : {"zed", "amy", "mia"})
    ASSERT_TRUE(rules.add_therapist({id, id, Role::kTherapist, "$h"}, ctx("therapist:alice")));
  Patient p;
  p.id = "p-002";
  p.care_team = {"mia", "zed", "amy", "mia"};
  auto added = rules.add_patient(p, std::nullopt, ctx("therapist:alice", 10));
  ASSERT_TRUE(added) << added.error().message;
  EXPECT_THAT(added->care_team, ElementsAre("amy", "mia", "zed"));
  auto all = rules.patients();
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 2u);
  EXPECT_THAT((*all)[1].care_team, ElementsAre("amy", "mia", "zed"));
  // The rows themselves are not in that order (the memory rows give the newest first).
  ASSERT_TRUE(db->mutex.try_lock());
  std::vector<std::string> raw;
  for (const auto& m : db->tables.care_team) raw.push_back(m.therapist_id);
  db->mutex.unlock();
  EXPECT_THAT(raw, ElementsAre("amy", "mia", "zed"));  // inserted sorted, read back reversed
}

TEST_F(ClinicRulesTest, DeliveryIsAuditedOnlyWhenItsStateOrReasonChangesAndKeepsTimesGivenAsZero) {
  ASSERT_TRUE(rules.issue(first_version(), ctx("therapist:alice", 10)));
  const auto before = audit_size();
  ASSERT_TRUE(rules.set_delivery("rx-1", 1, Delivery::kPublished, "", 100, 0, ctx("system", 100)));
  ASSERT_TRUE(rules.set_delivery("rx-1", 1, Delivery::kPublished, "", 0, 0, ctx("system", 110)));  // no change
  EXPECT_EQ(audit_size(), before + 1);
  ASSERT_TRUE(rules.set_delivery("rx-1", 1, Delivery::kRejected, "too fast", 0, 120, ctx("device:ulrr-1", 120)));
  ASSERT_TRUE(rules.set_delivery("rx-1", 1, Delivery::kRejected, "too far", 0, 0, ctx("device:ulrr-1", 130)));
  EXPECT_EQ(audit_size(), before + 3);
  auto v = rules.prescription("rx-1", 1);
  EXPECT_EQ(v->delivery, Delivery::kRejected);
  EXPECT_EQ(v->delivery_reason, "too far");
  EXPECT_EQ(v->published_utc_ns, 100);
  EXPECT_EQ(v->acked_utc_ns, 120);
  auto log = rules.audit(by_entity("prescription", "rx-1"));
  EXPECT_THAT(log->front().detail, HasSubstr(R"("from":"rejected")"));
  EXPECT_THAT(log->front().detail, HasSubstr(R"("reason":"too far")"));
}

TEST_F(ClinicRulesTest, ADamagedStoredPlanOrReportIsAStorageErrorNamingTheRecord) {
  ASSERT_TRUE(rules.issue(first_version(), ctx("therapist:alice", 10)));
  db->tables.versions.at({"rx-1", 1}).plan_json = "{ not json";
  auto v = rules.prescription("rx-1", 1);
  ASSERT_FALSE(v);
  EXPECT_EQ(kind(v.error()), Errc::kStorage);
  EXPECT_THAT(v.error().message, HasSubstr("prescription rx-1 v1: stored plan is not JSON"));
  EXPECT_EQ(kind(rules.history("rx-1").error()), Errc::kStorage);
  db->tables.devices.at("ulrr-1").report_json = "[";
  auto d = rules.device("ulrr-1");
  ASSERT_FALSE(d);
  EXPECT_THAT(d.error().message, HasSubstr("device ulrr-1: stored report is not JSON"));
  // What depends on the damaged record refuses too, and changes nothing.
  EXPECT_EQ(kind(rules.assign_device("ulrr-1", "", std::nullopt, ctx("therapist:alice", 20)).error()), Errc::kStorage);
  EXPECT_EQ(db->tables.devices.at("ulrr-1").assigned_patient_id, "p-001");
}

}  // namespace
}  // namespace rehab::prescription
