// ClinicStore conformance, access-rule data: care teams (stored sorted,
// versioned and audited with the patient; only existing therapists) and
// audit readings restricted to one reader's scope; the patient's time zone
// (stored, changed and audited; unknown names refused). Linked into every
// backend's test binary with store_conformance.cpp.
#include <algorithm>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/clinic/prescription/store_conformance.hpp"

namespace rehab::prescription::conformance {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

void add_therapists(ClinicStore& s) {
  ASSERT_TRUE(s.add_therapist({"bob", "Bob", Role::kTherapist, "$h"}, ctx("therapist:alice")));
  ASSERT_TRUE(s.add_therapist({"carol", "Carol", Role::kTherapist, "$h"}, ctx("therapist:alice")));
}

PatientUpdate team_update(const std::string& id, std::vector<std::string> team) {
  PatientUpdate u;
  u.id = id;
  u.care_team = std::move(team);
  return u;
}

TEST_P(Conformance, CareTeamIsStoredSortedVersionedAndAudited) {
  auto s = seeded();
  add_therapists(*s);
  auto p = s->patient("p-001");
  ASSERT_TRUE(p);
  EXPECT_TRUE(p->care_team.empty());
  auto a = s->update_patient(team_update("p-001", {"carol", "bob", "bob"}), p->revision, ctx("therapist:alice", 50));
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_THAT(a->care_team, ElementsAre("bob", "carol"));
  EXPECT_EQ(a->revision, p->revision + 1);
  auto log = s->audit(by_entity("patient", "p-001"));
  ASSERT_FALSE(log->empty());
  EXPECT_EQ(log->front().action, "patient.update");
  EXPECT_EQ(log->front().actor, "therapist:alice");
  const auto d = nlohmann::json::parse(log->front().detail);
  EXPECT_EQ(d["changed"]["care_team"]["to"], nlohmann::json::array({"bob", "carol"}));
  EXPECT_EQ(d["changed"]["care_team"]["from"], nlohmann::json::array());
  // The same team again (in another order) changes nothing.
  auto same = s->update_patient(team_update("p-001", {"bob", "carol"}), a->revision, ctx("therapist:alice", 51));
  ASSERT_TRUE(same);
  EXPECT_EQ(same->revision, a->revision);
  // An unknown therapist: kInvalid, nothing changed.
  auto bad = s->update_patient(team_update("p-001", {"bob", "ghost"}), a->revision, ctx("therapist:alice", 52));
  ASSERT_FALSE(bad);
  EXPECT_EQ(kind(bad.error()), Errc::kInvalid);
  EXPECT_THAT(bad.error().message, HasSubstr("ghost"));
  EXPECT_THAT(s->patient("p-001")->care_team, ElementsAre("bob", "carol"));
  EXPECT_EQ(s->patient("p-001")->revision, a->revision);
  // A stale revision: kConflict, nothing changed.
  auto late = s->update_patient(team_update("p-001", {}), p->revision, ctx("therapist:bob", 53));
  ASSERT_FALSE(late);
  EXPECT_EQ(kind(late.error()), Errc::kConflict);
  // Changed again, and listed with the patients; it survives a new connection.
  auto empty = s->update_patient(team_update("p-001", {"carol"}), a->revision, ctx("therapist:alice", 54));
  ASSERT_TRUE(empty);
  Patient q;
  q.id = "p-002";
  q.therapist_id = "bob";
  q.care_team = {"carol", "alice"};
  auto added = s->add_patient(q, std::nullopt, ctx("therapist:bob", 55));
  ASSERT_TRUE(added) << added.error().message;
  EXPECT_THAT(added->care_team, ElementsAre("alice", "carol"));
  s.reset();
  auto again = open();
  auto all = again->patients();
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 2u);
  EXPECT_THAT((*all)[0].care_team, ElementsAre("carol"));
  EXPECT_THAT((*all)[1].care_team, ElementsAre("alice", "carol"));
  EXPECT_EQ((*all)[1].therapist_id, "bob");
  // Adding a patient with an unknown care-team member stores nothing.
  Patient r;
  r.id = "p-003";
  r.care_team = {"ghost"};
  auto refused = again->add_patient(r, std::nullopt, ctx("therapist:bob", 56));
  ASSERT_FALSE(refused);
  EXPECT_EQ(kind(refused.error()), Errc::kInvalid);
  EXPECT_EQ(kind(again->patient("p-003").error()), Errc::kNotFound);
}

TEST_P(Conformance, AuditReadingsCanBeLimitedToOneReadersScope) {
  auto s = seeded();  // 3 entries: therapist.create, patient.create, device.register
  ASSERT_TRUE(s->append_audit({0, 10, "therapist:bob", "access.denied", "patient", "p-009", "{}"}));
  ASSERT_TRUE(s->append_audit({0, 11, "therapist:alice", "patient.identity.read", "patient", "p-001", "{}"}));
  ASSERT_TRUE(s->append_audit({0, 12, "system", "prescription.delivery", "prescription", "rx-7", "{}"}));
  ASSERT_TRUE(s->append_audit({0, 13, "system", "prescription.delivery", "prescription", "rx-8", "{}"}));
  ASSERT_TRUE(s->append_audit({0, 14, "anonymous", "login.failed", "therapist", "bob", "{}"}));
  AuditFilter f;
  f.scope = AuditScope{{"therapist:bob"}, {{"prescription", "rx-7"}, {"therapist", "bob"}}};
  auto mine = s->audit(f);
  ASSERT_TRUE(mine) << mine.error().message;
  std::vector<std::string> actions;
  for (const auto& e : *mine) actions.push_back(e.action + " " + e.entity_id);
  EXPECT_THAT(actions, ElementsAre("login.failed bob", "prescription.delivery rx-7", "access.denied p-009"));
  // The type of an entity counts: "patient"/"bob" is not "therapist"/"bob".
  f.scope = AuditScope{{}, {{"patient", "p-001"}}};
  mine = s->audit(f);
  ASSERT_EQ(mine->size(), 2u);  // the identity read and patient.create
  for (const auto& e : *mine) EXPECT_EQ(e.entity_id, "p-001");
  // Combined with the other filters and the limit, newest first.
  f.entity_type = "patient";
  f.actor = "therapist:alice";
  f.limit = 1;
  mine = s->audit(f);
  ASSERT_EQ(mine->size(), 1u);
  EXPECT_EQ(mine->front().action, "patient.identity.read");
  // An empty scope sees nothing; no scope sees everything.
  AuditFilter none;
  none.scope = AuditScope{};
  EXPECT_TRUE(s->audit(none)->empty());
  EXPECT_EQ(s->audit({})->size(), 8u);
}

TEST_P(Conformance, PatientTimeZoneIsStoredChangedAuditedAndChecked) {
  auto s = seeded();
  EXPECT_EQ(s->patient("p-001")->time_zone, "");  // the clinic's zone
  Patient q;
  q.id = "p-002";
  q.alias = "right hemiparesis";
  q.time_zone = "Australia/Brisbane";
  auto added = s->add_patient(q, std::nullopt, ctx("therapist:alice", 40));
  ASSERT_TRUE(added) << added.error().message;
  EXPECT_EQ(added->time_zone, "Australia/Brisbane");
  PatientUpdate u;
  u.id = "p-002";
  u.time_zone = "America/Los_Angeles";
  auto moved = s->update_patient(u, added->revision, ctx("therapist:alice", 41));
  ASSERT_TRUE(moved) << moved.error().message;
  EXPECT_EQ(moved->time_zone, "America/Los_Angeles");
  EXPECT_EQ(moved->revision, added->revision + 1);
  const auto d = nlohmann::json::parse(s->audit(by_entity("patient", "p-002"))->front().detail);
  EXPECT_EQ(d["changed"]["time_zone"]["from"], "Australia/Brisbane");
  EXPECT_EQ(d["changed"]["time_zone"]["to"], "America/Los_Angeles");
  // An unknown zone: kInvalid naming the field and the value, nothing changed.
  u.time_zone = "Mars/Olympus";
  auto bad = s->update_patient(u, moved->revision, ctx("therapist:alice", 42));
  ASSERT_FALSE(bad);
  EXPECT_EQ(kind(bad.error()), Errc::kInvalid);
  EXPECT_THAT(bad.error().message, HasSubstr("time_zone: 'Mars/Olympus'"));
  q.id = "p-003";
  q.time_zone = "Europe/Rom";
  EXPECT_FALSE(s->add_patient(q, std::nullopt, ctx("therapist:alice", 43)));
  EXPECT_FALSE(s->patient("p-003"));
  // What was stored survives a new connection.
  auto again = open();
  EXPECT_EQ(again->patient("p-002")->time_zone, "America/Los_Angeles");
  EXPECT_EQ(again->patient("p-002")->revision, moved->revision);
}

TEST_P(Conformance, PatientLanguageIsStoredCanonicalChangedAuditedAndChecked) {
  auto s = seeded();
  EXPECT_EQ(s->patient("p-001")->language, "");  // the display's own
  Patient q;
  q.id = "p-002";
  q.alias = "aphasia";
  q.language = "ZH-hans";
  auto added = s->add_patient(q, std::nullopt, ctx("therapist:alice", 40));
  ASSERT_TRUE(added) << added.error().message;
  EXPECT_EQ(added->language, "zh-Hans");  // canonical case
  PatientUpdate u;
  u.id = "p-002";
  u.language = "ar";
  auto changed = s->update_patient(u, added->revision, ctx("therapist:alice", 41));
  ASSERT_TRUE(changed) << changed.error().message;
  EXPECT_EQ(changed->language, "ar");
  EXPECT_EQ(changed->revision, added->revision + 1);
  const auto d = nlohmann::json::parse(s->audit(by_entity("patient", "p-002"))->front().detail);
  EXPECT_EQ(d["changed"]["language"]["from"], "zh-Hans");
  EXPECT_EQ(d["changed"]["language"]["to"], "ar");
  // Not a tag: kInvalid naming the field and the value, nothing changed.
  const std::vector<std::string> bad_tags = {"x", "arabic language", "en-", "de-x-private", "ar-" + std::string(33, 'a')};
  for (const auto& bad_tag : bad_tags) {
    u.language = bad_tag;
    auto bad = s->update_patient(u, changed->revision, ctx("therapist:alice", 42));
    ASSERT_FALSE(bad) << bad_tag;
    EXPECT_EQ(kind(bad.error()), Errc::kInvalid);
    EXPECT_THAT(bad.error().message, HasSubstr("language: the language tag"));
  }
  EXPECT_EQ(s->patient("p-002")->language, "ar");
  q.id = "p-003";
  q.language = "e1";
  EXPECT_FALSE(s->add_patient(q, std::nullopt, ctx("therapist:alice", 43)));
  EXPECT_FALSE(s->patient("p-003"));
  // "" gives it back to the display.
  u.language = "";
  auto cleared = s->update_patient(u, changed->revision, ctx("therapist:alice", 44));
  ASSERT_TRUE(cleared) << cleared.error().message;
  EXPECT_EQ(cleared->language, "");
  u.language = "es-419";
  ASSERT_TRUE(s->update_patient(u, cleared->revision, ctx("therapist:alice", 45)));
  // What was stored survives a new connection.
  auto again = open();
  EXPECT_EQ(again->patient("p-002")->language, "es-419");
}

}  // namespace
}  // namespace rehab::prescription::conformance
