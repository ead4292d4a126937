// The ClinicStore conformance cases (store_conformance.hpp), run against
// every backend that instantiates them.
#include "tests/clinic/prescription/store_conformance.hpp"

#include <atomic>
#include <thread>

#include <gmock/gmock.h>

namespace rehab::prescription::conformance {
namespace {

using ::testing::HasSubstr;

TEST_P(Conformance, EveryChangeIsAuditedWithActorAndTime) {
  auto s = seeded();
  auto v = s->issue(first_version(), ctx("therapist:alice", 5'000));
  ASSERT_TRUE(v) << v.error().message;
  auto log = s->audit({});
  ASSERT_TRUE(log);
  std::vector<std::string> actions;
  for (const auto& e : *log) actions.push_back(e.action);
  EXPECT_THAT(actions, ::testing::ElementsAre("prescription.issue", "device.assign", "device.register",
                                              "patient.create", "therapist.create"));
  EXPECT_EQ(log->front().actor, "therapist:alice");
  EXPECT_EQ(log->front().t_utc_ns, 5'000);
  EXPECT_EQ(log->front().entity_id, "rx-1");
  EXPECT_EQ(s->prescription("rx-1", 1)->plan, sample_plan());
}

TEST_P(Conformance, PrescriptionVersionsAndOptimisticConflicts) {
  auto s = seeded();
  ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 10)));
  NewVersion v2 = first_version();
  v2.prescription_id = "rx-1";
  v2.base_version = 1;
  v2.plan = sample_plan(0.12);
  auto r2 = s->issue(v2, ctx("therapist:alice", 20));
  ASSERT_TRUE(r2) << r2.error().message;
  EXPECT_EQ(r2->version, 2u);
  EXPECT_EQ(r2->delivery, Delivery::kPending);
  // A second edit based on version 1 loses, names the current version, and changes nothing.
  NewVersion stale = v2;
  stale.plan = sample_plan(0.08);
  auto r3 = s->issue(stale, ctx("therapist:bob", 30));
  ASSERT_FALSE(r3);
  EXPECT_EQ(kind(r3.error()), Errc::kConflict);
  EXPECT_THAT(r3.error().message, HasSubstr("is at version 2"));
  EXPECT_THAT(r3.error().message, HasSubstr("based on version 1"));
  auto h = s->history("rx-1");
  ASSERT_TRUE(h);
  ASSERT_EQ(h->size(), 2u);
  EXPECT_EQ((*h)[0].plan, sample_plan());
  EXPECT_DOUBLE_EQ((*h)[1].plan.blocks[0].path_speed_m_s, 0.12);
  EXPECT_LT((*h)[0].issue_seq, (*h)[1].issue_seq);
  // A new prescription on a device that already runs one is refused.
  auto other = s->issue(first_version("rx-2"), ctx("therapist:alice", 40));
  ASSERT_FALSE(other);
  EXPECT_EQ(kind(other.error()), Errc::kConflict);
  EXPECT_THAT(other.error().message, HasSubstr("already runs prescription rx-1"));
}

TEST_P(Conformance, ConcurrentEditorsOnTwoConnectionsExactlyOneWins) {
  {
    auto s = seeded();
    ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 10)));
  }
  std::atomic<int> wins{0}, conflicts{0};
  std::vector<std::thread> editors;
  for (int i = 0; i < 4; ++i) {
    editors.emplace_back([&, i] {
      auto s = open();
      NewVersion v = first_version();
      v.prescription_id = "rx-1";
      v.base_version = 1;
      v.plan = sample_plan(0.05 + 0.01 * i);
      auto r = s->issue(v, ctx("therapist:editor" + std::to_string(i), 100 + i));
      if (r) {
        ++wins;
      } else {
        EXPECT_EQ(kind(r.error()), Errc::kConflict) << r.error().message;
        ++conflicts;
      }
    });
  }
  for (auto& t : editors) t.join();
  EXPECT_EQ(wins.load(), 1);
  EXPECT_EQ(conflicts.load(), 3);
  auto s = open();
  auto h = s->history("rx-1");
  ASSERT_EQ(h->size(), 2u);
  EXPECT_EQ((*h)[0].plan, sample_plan());  // version 1 untouched
}

TEST_P(Conformance, PatientRevisionConflict) {
  auto s = seeded();
  auto p = s->patient("p-001");
  ASSERT_TRUE(p);
  PatientUpdate u{"p-001", std::string("right hemiparesis"), std::nullopt, std::nullopt, std::nullopt, std::nullopt};
  auto a = s->update_patient(u, p->revision, ctx("therapist:alice", 50));
  ASSERT_TRUE(a);
  EXPECT_EQ(a->revision, p->revision + 1);
  PatientUpdate late{"p-001", std::string("bilateral"), std::nullopt, std::nullopt, std::nullopt, std::nullopt};
  auto b = s->update_patient(late, p->revision, ctx("therapist:bob", 60));
  ASSERT_FALSE(b);
  EXPECT_EQ(kind(b.error()), Errc::kConflict);
  EXPECT_THAT(b.error().message, HasSubstr("changed by therapist:alice"));
  EXPECT_EQ(s->patient("p-001")->alias, "right hemiparesis");
  EXPECT_EQ(kind(s->update_patient({"p-404", std::nullopt, std::nullopt, std::nullopt, std::nullopt, std::nullopt}, 1, ctx("x")).error()), Errc::kNotFound);
}

TEST_P(Conformance, IdentityIsApartAndItsReadsAreAudited) {
  auto s = seeded();
  PatientIdentity id{"Jane Roe", "1950-01-02", "MRN-77", "", 0};
  ASSERT_TRUE(s->set_identity("p-001", id, ctx("therapist:alice", 70)));
  auto got = s->read_identity("p-001", ctx("therapist:alice", 80));
  ASSERT_TRUE(got);
  ASSERT_TRUE(got->has_value());
  EXPECT_EQ((*got)->full_name, "Jane Roe");
  auto log = s->audit(by_entity("patient", "p-001"));
  ASSERT_TRUE(log);
  EXPECT_EQ(log->front().action, "patient.identity.read");
  for (const auto& e : *log) EXPECT_THAT(e.detail, ::testing::Not(HasSubstr("Jane")));
}

TEST_P(Conformance, AssignmentRules) {
  auto s = seeded();
  Patient q;
  q.id = "p-002";
  ASSERT_TRUE(s->add_patient(q, std::nullopt, ctx("therapist:alice")));
  ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 10)));  // assigns ulrr-1 to p-001
  EXPECT_EQ(s->device("ulrr-1")->assigned_patient_id, "p-001");
  auto r = s->assign_device("ulrr-1", "p-002", std::nullopt, ctx("therapist:alice"));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kConflict);
  EXPECT_THAT(r.error().message, HasSubstr("revoke it"));
  NewVersion wrong = first_version("rx-9");
  wrong.patient_id = "p-002";
  EXPECT_EQ(kind(s->issue(wrong, ctx("therapist:alice")).error()), Errc::kConflict);
  // After a revocation the device can move.
  auto rv = s->revoke("rx-1", 1, "alice", "discharged", ctx("therapist:alice", 20));
  ASSERT_TRUE(rv) << rv.error().message;
  EXPECT_EQ(rv->version, 2u);
  EXPECT_FALSE(rv->active);
  EXPECT_EQ(rv->revoke_reason, "discharged");
  EXPECT_EQ(rv->plan, sample_plan());
  EXPECT_EQ(kind(s->revoke("rx-1", std::nullopt, "alice", "again", ctx("x")).error()), Errc::kConflict);
  NewVersion after = first_version();
  after.prescription_id = "rx-1";
  EXPECT_EQ(kind(s->issue(after, ctx("x")).error()), Errc::kConflict);  // revoked: issue a new one
  ASSERT_TRUE(s->assign_device("ulrr-1", "p-002", std::nullopt, ctx("therapist:alice")));
  EXPECT_EQ(s->device("ulrr-1")->assigned_patient_id, "p-002");
}

TEST_P(Conformance, DeliveryStateIsTrackedAndAudited) {
  auto s = seeded();
  ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 10)));
  ASSERT_TRUE(s->set_delivery("rx-1", 1, Delivery::kPublished, "", 100, 0, ctx("system", 100)));
  ASSERT_TRUE(s->set_delivery("rx-1", 1, Delivery::kRejected, "speed above device limit", 0, 200, ctx("device:ulrr-1", 200)));
  auto v = s->prescription("rx-1", 1);
  EXPECT_EQ(v->delivery, Delivery::kRejected);
  EXPECT_EQ(v->delivery_reason, "speed above device limit");
  EXPECT_EQ(v->published_utc_ns, 100);
  EXPECT_EQ(v->acked_utc_ns, 200);
  auto log = s->audit(by_entity("prescription", "rx-1"));
  EXPECT_EQ(log->front().action, "prescription.delivery");
  EXPECT_EQ(log->front().actor, "device:ulrr-1");
  EXPECT_EQ(kind(s->set_delivery("rx-1", 9, Delivery::kAccepted, "", 0, 0, ctx("x")).error()), Errc::kNotFound);
}

TEST_P(Conformance, DeviceInfoCreatesAndRefreshesDevices) {
  auto s = seeded();
  DeviceInfoUpdate u;
  u.id = "spindle-1";
  u.model = DeviceModel::kSpindle;
  u.serial = "SP-9";
  u.report.calibration_version = 2;
  u.report.max_handle_torque_Nm = 5.0;
  u.received_utc_ns = 1000;
  auto dev = s->apply_device_info(u, ctx("device:spindle-1", 1000));
  ASSERT_TRUE(dev) << dev.error().message;
  EXPECT_EQ(dev->model, DeviceModel::kSpindle);
  ASSERT_TRUE(dev->report);
  EXPECT_EQ(dev->report->calibration_version, 2u);
  const auto rev = dev->revision;
  u.received_utc_ns = 2000;
  dev = s->apply_device_info(u, ctx("device:spindle-1", 2000));  // unchanged: not audited
  EXPECT_EQ(dev->revision, rev);
  EXPECT_EQ(dev->last_seen_utc_ns, 2000);
  u.report.calibration_version = 3;
  dev = s->apply_device_info(u, ctx("device:spindle-1", 3000));
  EXPECT_EQ(dev->revision, rev + 1);
  auto log = s->audit(by_entity("device", "spindle-1"));
  ASSERT_EQ(log->size(), 2u);
  EXPECT_EQ(log->front().action, "device.info");
  EXPECT_THAT(log->front().detail, HasSubstr("calibration_version"));
  ASSERT_TRUE(s->record_device_seen("spindle-1", 5000));
  ASSERT_TRUE(s->record_device_seen("spindle-1", 4000));  // never backwards
  EXPECT_EQ(s->device("spindle-1")->last_seen_utc_ns, 5000);
  EXPECT_TRUE(s->record_device_seen("nobody", 1));  // unknown device: no-op
}

TEST_P(Conformance, SessionsAreIdempotentUpserts) {
  auto s = seeded();
  SessionReport r{{"ulrr-1", "s-1"}, "p-001", "rx-1", 1, 100, 200, true, 3, 3, 300};
  EXPECT_TRUE(*s->record_session(r));
  EXPECT_FALSE(*s->record_session(r));  // the recorder re-delivers after a restart
  r.blocks_completed = 2;
  EXPECT_TRUE(*s->record_session(r));
  auto got = s->sessions("p-001", 0, 1000);
  ASSERT_EQ(got->size(), 1u);
  EXPECT_EQ(got->front().blocks_completed, 2u);
  EXPECT_TRUE(s->sessions("p-001", 101, 1000)->empty());
}

TEST_P(Conformance, AuthSessions) {
  auto s = seeded();
  AuthSession a{"abcdef0123", "alice", 10, 1000, 10, 100};
  ASSERT_TRUE(s->create_auth_session(a, ctx("therapist:alice", 10)));
  EXPECT_TRUE(s->auth_session("abcdef0123")->has_value());
  ASSERT_TRUE(s->touch_auth_session("abcdef0123", 50));
  EXPECT_EQ((*s->auth_session("abcdef0123"))->last_used_utc_ns, 50);
  EXPECT_EQ(*s->purge_auth_sessions(100), 0u);
  EXPECT_EQ(*s->purge_auth_sessions(150), 1u);  // idle for 100 ns
  EXPECT_FALSE(s->auth_session("abcdef0123")->has_value());
}

TEST_P(Conformance, RestartLosesNothing) {
  {
    auto s = seeded();
    ASSERT_TRUE(s->issue(first_version(), ctx("therapist:alice", 10)));
    ASSERT_TRUE(s->set_delivery("rx-1", 1, Delivery::kAccepted, "", 11, 12, ctx("device:ulrr-1", 12)));
  }
  auto s = open();
  auto v = s->prescription("rx-1", std::nullopt);
  ASSERT_TRUE(v);
  EXPECT_EQ(v->delivery, Delivery::kAccepted);
  EXPECT_EQ(v->plan, sample_plan());
  EXPECT_EQ(s->therapists()->size(), 1u);
  EXPECT_EQ(s->patients()->size(), 1u);
  EXPECT_EQ(s->audit({})->size(), 6u);
}

TEST_P(Conformance, AFailedWriteLeavesEverythingAsItWas) {
  auto s = seeded();
  const auto audit_before = s->audit({})->size();
  // Fails after the device was found free (it would be assigned in the same transaction).
  NewVersion spindle = first_version("rx-s");
  spindle.plan.model = DeviceModel::kSpindle;
  auto r = s->issue(spindle, ctx("therapist:alice", 10));
  ASSERT_FALSE(r);
  EXPECT_EQ(kind(r.error()), Errc::kInvalid);
  EXPECT_THAT(r.error().message, HasSubstr("device ulrr-1 is a"));
  EXPECT_EQ(s->audit({})->size(), audit_before);
  EXPECT_EQ(s->device("ulrr-1")->assigned_patient_id, "");
  EXPECT_EQ(kind(s->prescription("rx-s", std::nullopt).error()), Errc::kNotFound);
  // Duplicates are conflicts, missing references invalid; nothing is stored by either.
  EXPECT_EQ(kind(s->add_therapist({"alice", "Again", Role::kTherapist, "$h"}, ctx("x")).error()), Errc::kConflict);
  Patient orphan;
  orphan.id = "p-009";
  orphan.therapist_id = "nobody";
  EXPECT_EQ(kind(s->add_patient(orphan, std::nullopt, ctx("x")).error()), Errc::kInvalid);
  EXPECT_EQ(kind(s->patient("p-009").error()), Errc::kNotFound);
  EXPECT_EQ(s->audit({})->size(), audit_before);
  EXPECT_EQ(kind(s->history("rx-404").error()), Errc::kNotFound);
  EXPECT_EQ(kind(s->prescription("rx-404", 2).error()), Errc::kNotFound);
}

TEST_P(Conformance, TherapistsUpdatesAndSessionsEnd) {
  auto s = seeded();
  EXPECT_EQ(*s->therapist_count(), 1u);
  EXPECT_EQ(*s->password_hash("alice"), "$argon2id$fake");
  EXPECT_EQ(kind(s->password_hash("bob").error()), Errc::kNotFound);
  ASSERT_TRUE(s->create_auth_session({"tok1", "alice", 10, 1000, 10, 500}, ctx("therapist:alice", 10)));
  const auto rev = s->therapist("alice")->revision;
  TherapistUpdate u;
  u.id = "alice";
  u.name = "Alice B.";
  u.password_hash = "$argon2id$new";
  auto t = s->update_therapist(u, rev, ctx("therapist:alice", 20));
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->name, "Alice B.");
  EXPECT_EQ(t->revision, rev + 1);
  EXPECT_EQ(*s->password_hash("alice"), "$argon2id$new");
  EXPECT_FALSE(s->auth_session("tok1")->has_value());  // a new password ends the sessions
  auto stale = s->update_therapist(u, rev, ctx("therapist:bob", 30));
  ASSERT_FALSE(stale);
  EXPECT_EQ(kind(stale.error()), Errc::kConflict);
  EXPECT_THAT(stale.error().message, HasSubstr("changed by therapist:alice"));
  ASSERT_TRUE(s->create_auth_session({"tok2", "alice", 40, 1000, 40, 500}, ctx("therapist:alice", 40)));
  ASSERT_TRUE(s->delete_auth_session("tok2", ctx("therapist:alice", 41)));
  ASSERT_TRUE(s->delete_auth_session("tok2", ctx("therapist:alice", 42)));  // already gone: no-op
  auto log = s->audit(by_entity("therapist", "alice"));
  EXPECT_EQ(log->front().action, "logout");
}

TEST_P(Conformance, AuditFiltersAndPaging) {
  auto s = seeded();
  ASSERT_TRUE(s->append_audit({0, 77, "system", "login.failed", "therapist", "mallory", "not json"}));
  AuditFilter f;
  f.actor = "system";
  auto mine = s->audit(f);
  ASSERT_EQ(mine->size(), 1u);
  EXPECT_THAT(mine->front().detail, HasSubstr("not json"));
  auto all = s->audit({});
  ASSERT_EQ(all->size(), 4u);
  AuditFilter after;
  after.after_seq = (*all)[1].seq;  // newest first: entries newer than the second newest
  EXPECT_EQ(s->audit(after)->size(), 1u);
  AuditFilter two;
  two.limit = 2;
  EXPECT_EQ(s->audit(two)->size(), 2u);
  EXPECT_GT((*all)[0].seq, (*all)[1].seq);
}

TEST_P(Conformance, ListsAndFilters) {
  auto s = seeded();
  ASSERT_TRUE(s->register_device({"ulrr-2", DeviceModel::kUlrr, "SN-2"}, ctx("therapist:alice")));
  Patient q;
  q.id = "p-002";
  q.therapist_id = "alice";
  ASSERT_TRUE(s->add_patient(q, PatientIdentity{"John Doe", "", "", "", 0}, ctx("therapist:alice")));
  ASSERT_TRUE(s->issue(first_version("rx-1"), ctx("therapist:alice", 10)));
  NewVersion other = first_version("rx-2");
  other.patient_id = "p-002";
  other.device_id = "ulrr-2";
  ASSERT_TRUE(s->issue(other, ctx("therapist:alice", 20)));
  EXPECT_EQ(s->patients()->size(), 2u);
  EXPECT_EQ(s->devices()->size(), 2u);
  EXPECT_EQ(s->therapists()->size(), 1u);
  auto all = s->prescriptions({});
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, "rx-2");  // newest first
  PrescriptionFilter f;
  f.patient_id = "p-002";
  ASSERT_EQ(s->prescriptions(f)->size(), 1u);
  f = {};
  f.device_id = "ulrr-1";
  ASSERT_EQ(s->prescriptions(f)->size(), 1u);
  EXPECT_EQ(s->device_versions("ulrr-2")->size(), 1u);
  EXPECT_EQ((**s->read_identity("p-002", ctx("therapist:alice"))).full_name, "John Doe");
  EXPECT_FALSE(s->read_identity("p-001", ctx("therapist:alice"))->has_value());
  EXPECT_EQ(kind(s->read_identity("p-404", ctx("x")).error()), Errc::kNotFound);
}

}  // namespace
}  // namespace rehab::prescription::conformance
