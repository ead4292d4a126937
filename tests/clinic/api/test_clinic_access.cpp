// Who sees and changes which patient, through the JSON API: a therapist
// sees the patients they treat (responsible therapist or care team) and
// nothing of the others' (404, the same answer as for a patient that does
// not exist, and audited); the treating therapists and admins can; who
// treats a patient is changed by its responsible therapist or an admin
// (403 for a care-team member); devices and audit entries follow the
// patients; a local console acts as admin. Birth dates from 1900 to today.
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/api/api.hpp"
#include "tests/clinic/api/api_request.hpp"

namespace rehab::clinic {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_TEST_SOURCE_DIR;
}
json plan() {
  std::ifstream f(source_dir() + "/deploy/clinic/plans/ulrr-short.json");
  std::stringstream ss;
  ss << f.rdbuf();
  return json::parse(ss.str());
}

class Access : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-clinic-access-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_; });
    router_ = std::make_unique<ApiRouter>(*core_);
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
    admin_ = login("admin", "admin password 1");
    for (const char* t : {"alice", "bob", "carol"})
      ASSERT_EQ(call("POST", "/api/therapists", {{"id", t}, {"password", std::string(t) + " password 1"}}, admin_).status,
                201);
    alice_ = login("alice", "alice password 1");
    bob_ = login("bob", "bob password 1");
    carol_ = login("carol", "carol password 1");
    // Alice's patient with identifying details, a device and a prescription; Bob's patient; a free device.
    auto r = call("POST", "/api/patients",
                  {{"id", "P-A"}, {"alias", "left hemiparesis"},
                   {"identity", {{"full_name", "Ada Roe"}, {"birth_date", "1948-05-14"}}}},
                  alice_);
    ASSERT_EQ(r.status, 201) << r.body;
    ASSERT_EQ(body(r)["therapist_id"], "alice");
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-B"}, {"alias", "right"}}, bob_).status, 201);
    for (const char* d : {"ulrr-1", "ulrr-2"})
      ASSERT_EQ(call("POST", "/api/devices", {{"id", d}, {"model", "ulrr"}}, admin_).status, 201);
    r = call("POST", "/api/prescriptions", {{"patient_id", "P-A"}, {"device_id", "ulrr-1"}, {"plan", plan()}}, alice_);
    ASSERT_EQ(r.status, 201) << r.body;
    rx_a_ = body(r)["prescription"]["id"];
  }
  void TearDown() override {
    router_.reset();
    core_.reset();
    fs::remove_all(dir_);
  }
  HttpResponse call(const std::string& method, const std::string& path, const json& b = nullptr,
                    const std::string& token = "", ApiRouter* router = nullptr) {
    return (router ? router : router_.get())->handle(rehab::clinic::testing::api_request(method, path, b, token));
  }
  static json body(const HttpResponse& r) { return json::parse(r.body); }
  static std::string message(const HttpResponse& r) { return body(r)["error"]["message"].get<std::string>(); }
  std::string login(const std::string& u, const std::string& p) {
    auto r = call("POST", "/api/login", {{"user", u}, {"password", p}});
    return r.status == 200 ? body(r)["token"].get<std::string>() : "";
  }
  std::set<std::string> ids(const HttpResponse& r, const char* list, const char* key = "id") {
    std::set<std::string> out;
    const json b = body(r);
    for (const auto& e : b[list]) out.insert(e[key].get<std::string>());
    return out;
  }
  std::int64_t revision(const std::string& patient) {
    return body(call("GET", "/api/patients/" + patient, nullptr, admin_))["revision"];
  }
  json audit(const std::string& token, const std::string& query = "") {
    return body(call("GET", "/api/audit" + query, nullptr, token))["entries"];
  }

  fs::path dir_;
  std::int64_t now_ = 1'741'000'000'000'000'000;  // 2025-03-03
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::string admin_, alice_, bob_, carol_, rx_a_;
};

TEST_F(Access, ASecondTherapistCannotListReadChangeOrPrescribeForAnothersPatient) {
  EXPECT_EQ(ids(call("GET", "/api/patients", nullptr, bob_), "patients"), std::set<std::string>{"P-B"});
  EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, bob_).status, 404);
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", 1}, {"alias", "mine now"}}, bob_).status, 404);
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", 1}, {"therapist_id", "bob"}}, bob_).status, 404);
  EXPECT_EQ(call("GET", "/api/patients/P-A/identity", nullptr, bob_).status, 404);
  EXPECT_EQ(call("PUT", "/api/patients/P-A/identity", {{"full_name", "Mallory"}}, bob_).status, 404);
  EXPECT_EQ(call("GET", "/api/patients/P-A/adherence", nullptr, bob_).status, 404);
  // Prescriptions: not listed, not readable, not changeable, not issuable.
  EXPECT_TRUE(ids(call("GET", "/api/prescriptions", nullptr, bob_), "prescriptions").empty());
  EXPECT_TRUE(ids(call("GET", "/api/prescriptions?patient_id=P-A", nullptr, bob_), "prescriptions").empty());
  EXPECT_EQ(call("GET", "/api/prescriptions/" + rx_a_, nullptr, bob_).status, 404);
  EXPECT_EQ(call("GET", "/api/prescriptions/" + rx_a_ + "/versions", nullptr, bob_).status, 404);
  EXPECT_EQ(call("GET", "/api/prescriptions/" + rx_a_ + "/versions/1", nullptr, bob_).status, 404);
  EXPECT_EQ(call("POST", "/api/prescriptions/" + rx_a_ + "/revoke", {{"reason", "mine"}}, bob_).status, 404);
  for (const char* path : {"/api/prescriptions", "/api/prescriptions/validate"}) {
    EXPECT_EQ(call("POST", path, {{"patient_id", "P-A"}, {"device_id", "ulrr-2"}, {"plan", plan()}}, bob_).status, 404)
        << path;
    // Nor by naming Alice's prescription or device for Bob's own patient.
    EXPECT_EQ(call("POST", path, {{"patient_id", "P-B"}, {"device_id", "ulrr-1"}, {"plan", plan()}}, bob_).status, 404)
        << path;
  }
  auto r = call("POST", "/api/prescriptions",
                {{"patient_id", "P-B"}, {"device_id", "ulrr-2"}, {"prescription_id", rx_a_}, {"plan", plan()}}, bob_);
  EXPECT_EQ(r.status, 404);
  EXPECT_THAT(r.body, ::testing::Not(HasSubstr("P-A")));
  // Devices: the free one, not the one serving Alice's patient.
  EXPECT_EQ(ids(call("GET", "/api/devices", nullptr, bob_), "devices"), std::set<std::string>{"ulrr-2"});
  EXPECT_EQ(call("GET", "/api/devices/ulrr-1", nullptr, bob_).status, 404);
  EXPECT_EQ(call("GET", "/api/devices/ulrr-1/schema", nullptr, bob_).status, 404);
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/assign", {{"patient_id", "P-B"}}, bob_).status, 404);
  EXPECT_EQ(call("POST", "/api/devices/ulrr-2/assign", {{"patient_id", "P-A"}}, bob_).status, 404);
  // Nothing changed.
  auto a = body(call("GET", "/api/patients/P-A", nullptr, alice_));
  EXPECT_EQ(a["alias"], "left hemiparesis");
  EXPECT_EQ(a["therapist_id"], "alice");
  EXPECT_EQ(a["revision"], 1);
  EXPECT_EQ(body(call("GET", "/api/patients/P-A/identity", nullptr, alice_))["identity"]["full_name"], "Ada Roe");
  EXPECT_TRUE(body(call("GET", "/api/prescriptions/" + rx_a_, nullptr, alice_))["active"].get<bool>());
  EXPECT_EQ(body(call("GET", "/api/devices/ulrr-2", nullptr, admin_))["assigned_patient_id"], "");
}

TEST_F(Access, TheTreatingTherapistAndAnAdminCan) {
  for (const auto* t : {&alice_, &admin_}) {
    EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, *t).status, 200);
    EXPECT_EQ(call("GET", "/api/patients/P-A/identity", nullptr, *t).status, 200);
    EXPECT_EQ(call("GET", "/api/patients/P-A/adherence", nullptr, *t).status, 200);
    EXPECT_EQ(call("GET", "/api/prescriptions/" + rx_a_ + "/versions", nullptr, *t).status, 200);
    EXPECT_EQ(call("GET", "/api/devices/ulrr-1/schema", nullptr, *t).status, 200);
    EXPECT_EQ(call("POST", "/api/prescriptions/validate", {{"patient_id", "P-A"}, {"device_id", "ulrr-1"}, {"plan", plan()}},
                   *t).status,
              200);
  }
  EXPECT_EQ(ids(call("GET", "/api/patients", nullptr, alice_), "patients"), std::set<std::string>{"P-A"});
  EXPECT_EQ(ids(call("GET", "/api/patients", nullptr, admin_), "patients"), (std::set<std::string>{"P-A", "P-B"}));
  EXPECT_EQ(ids(call("GET", "/api/devices", nullptr, alice_), "devices"), (std::set<std::string>{"ulrr-1", "ulrr-2"}));
  EXPECT_EQ(call("PUT", "/api/patients/P-A/identity", {{"full_name", "Ada Roe"}, {"birth_date", "1900-01-01"}}, alice_)
                .status,
            200);
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"alias", "ward 3"}}, alice_).status, 200);
  EXPECT_EQ(call("PATCH", "/api/patients/P-B", {{"revision", revision("P-B")}, {"alias", "ward 4"}}, admin_).status, 200);
}

TEST_F(Access, TheCareTeamTreatsTooAndOnlyTheResponsibleTherapistChangesIt) {
  auto r = call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"care_team", {"bob"}}}, alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(body(r)["care_team"], json::array({"bob"}));
  // Bob now treats P-A as well.
  EXPECT_EQ(ids(call("GET", "/api/patients", nullptr, bob_), "patients"), (std::set<std::string>{"P-A", "P-B"}));
  EXPECT_EQ(call("GET", "/api/patients/P-A/identity", nullptr, bob_).status, 200);
  json p = plan();
  p["notes"] = "bob's change";
  r = call("POST", "/api/prescriptions",
           {{"patient_id", "P-A"}, {"device_id", "ulrr-1"}, {"prescription_id", rx_a_}, {"base_version", 1}, {"plan", p}},
           bob_);
  EXPECT_EQ(r.status, 201) << r.body;
  // A care-team member may not change who treats the patient: 403, audited.
  r = call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"care_team", {"bob", "carol"}}}, bob_);
  EXPECT_EQ(r.status, 403);
  EXPECT_THAT(message(r), HasSubstr("responsible therapist (alice)"));
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"therapist_id", "bob"}}, bob_).status,
            403);
  EXPECT_EQ(body(call("GET", "/api/patients/P-A", nullptr, admin_))["therapist_id"], "alice");
  // An unknown therapist in a care team: 400, nothing changed.
  r = call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"care_team", {"bob", "ghost"}}}, alice_);
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"care_team", "bob"}}, alice_).status, 400);
  // Alice hands P-A over to Carol (keeping Bob): Alice no longer sees it.
  r = call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"therapist_id", "carol"}}, alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, alice_).status, 404);
  EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, carol_).status, 200);
  EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, bob_).status, 200);
  // An admin changes any care team.
  EXPECT_EQ(call("PATCH", "/api/patients/P-A", {{"revision", revision("P-A")}, {"care_team", json::array()}}, admin_)
                .status,
            200);
  EXPECT_EQ(call("GET", "/api/patients/P-A", nullptr, bob_).status, 404);
}

TEST_F(Access, ExistenceDoesNotLeakNotYoursIsAnsweredLikeNotThere) {
  auto theirs = call("GET", "/api/patients/P-A", nullptr, bob_);
  auto none = call("GET", "/api/patients/P-ZZZ", nullptr, bob_);
  EXPECT_EQ(theirs.status, none.status);
  EXPECT_EQ(message(theirs), "patient P-A does not exist or is not in your care");
  EXPECT_EQ(message(none), "patient P-ZZZ does not exist or is not in your care");
  auto id_theirs = call("GET", "/api/patients/P-A/identity", nullptr, bob_);
  auto id_none = call("GET", "/api/patients/P-ZZZ/identity", nullptr, bob_);
  EXPECT_EQ(id_theirs.status, 404);
  EXPECT_EQ(id_none.status, 404);
  // Both attempts are audited alike: Bob's own audit view cannot tell them apart.
  std::map<std::string, std::string> detail;
  for (const auto& e : audit(bob_, "?actor=therapist:bob"))
    if (e["action"] == "access.denied") detail[e["entity_id"]] = e["detail"].dump();
  ASSERT_EQ(detail.count("P-A"), 1u);
  ASSERT_EQ(detail.count("P-ZZZ"), 1u);
  EXPECT_EQ(detail["P-A"], detail["P-ZZZ"]);
}

TEST_F(Access, DenialsAndIdentityReadsAreAuditedAndAuditReadsFollowThePatients) {
  call("GET", "/api/patients/P-A/identity", nullptr, bob_);
  call("PUT", "/api/patients/P-A/identity", {{"full_name", "Mallory"}}, bob_);
  call("GET", "/api/patients/P-A/identity", nullptr, alice_);
  // The admin sees every denial with who, what and which patient.
  std::set<std::string> denied;
  for (const auto& e : audit(admin_, "?entity_id=P-A"))
    if (e["action"] == "access.denied") {
      EXPECT_EQ(e["actor"], "therapist:bob");
      denied.insert(e["detail"]["action"].get<std::string>());
    }
  EXPECT_EQ(denied, (std::set<std::string>{"patient.identity.read", "patient.identity.set"}));
  // The identity read by Alice is audited; Bob's refused one read nothing.
  int reads = 0;
  for (const auto& e : audit(admin_, "?entity_id=P-A"))
    if (e["action"] == "patient.identity.read") {
      ++reads;
      EXPECT_EQ(e["actor"], "therapist:alice");
    }
  EXPECT_EQ(reads, 1);
  // Alice sees what happened to her patient, Bob's attempts included, and her prescription's entries...
  std::set<std::string> alice_sees;
  for (const auto& e : audit(alice_)) alice_sees.insert(e["action"].get<std::string>() + " " + e["entity_id"].get<std::string>());
  EXPECT_TRUE(alice_sees.count("access.denied P-A"));
  EXPECT_TRUE(alice_sees.count("patient.create P-A"));
  EXPECT_TRUE(alice_sees.count("prescription.issue " + rx_a_));
  EXPECT_FALSE(alice_sees.count("patient.create P-B"));
  // ... Bob sees his own actions and his patient, nothing of P-A's record.
  for (const auto& e : audit(bob_)) {
    const bool own = e["actor"] == "therapist:bob";
    const bool his = e["entity_id"] == "P-B" || (e["entity_type"] == "therapist" && e["entity_id"] == "bob");
    EXPECT_TRUE(own || his) << e.dump();
  }
  EXPECT_TRUE(audit(bob_, "?entity_id=" + rx_a_).empty());
  EXPECT_FALSE(audit(admin_, "?entity_id=" + rx_a_).empty());
}

TEST_F(Access, ATherapistRegistersPatientsIntoTheirOwnCare) {
  auto r = call("POST", "/api/patients", {{"alias", "x"}, {"therapist_id", "alice"}}, bob_);
  EXPECT_EQ(r.status, 403);
  EXPECT_THAT(message(r), HasSubstr("own care"));
  r = call("POST", "/api/patients", {{"alias", "x"}}, bob_);
  ASSERT_EQ(r.status, 201);
  EXPECT_EQ(body(r)["therapist_id"], "bob");
  EXPECT_EQ(call("POST", "/api/patients", {{"alias", "y"}, {"therapist_id", "alice"}}, admin_).status, 201);
}

TEST_F(Access, ALocalConsoleActsAsAdmin) {
  ApiRouter console(*core_, Principal{"", rx::Role::kAdmin, "root"});
  auto r = call("GET", "/api/patients", nullptr, "", &console);
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(ids(r, "patients"), (std::set<std::string>{"P-A", "P-B"}));
  EXPECT_EQ(call("GET", "/api/patients/P-B/identity", nullptr, "", &console).status, 200);
}

TEST_F(Access, BirthDatesFrom1900ToToday) {
  auto add = [&](const std::string& birth) {
    return call("POST", "/api/patients", {{"alias", "x"}, {"identity", {{"birth_date", birth}}}}, admin_);
  };
  for (const char* ok : {"1900-01-01", "1948-05-14", "1969-12-31", "2000-02-29", "2025-03-03"})
    EXPECT_EQ(add(ok).status, 201) << ok;
  for (const auto& [bad, why] : std::vector<std::pair<std::string, std::string>>{{"1899-12-31", "before 1900-01-01"},
                                                                                  {"1900-02-29", "not a calendar date"},
                                                                                  {"2023-02-29", "not a calendar date"},
                                                                                  {"9999-12-31", "in the future"},
                                                                                  {"2025-03-05", "in the future"}}) {
    auto r = add(bad);
    EXPECT_EQ(r.status, 400) << bad;
    EXPECT_THAT(message(r), HasSubstr(why)) << bad;
  }
  EXPECT_EQ(call("PUT", "/api/patients/P-A/identity", {{"birth_date", "1899-12-31"}}, alice_).status, 400);
  EXPECT_EQ(call("PUT", "/api/patients/P-A/identity", {{"birth_date", "1936-02-29"}}, alice_).status, 200);
}

}  // namespace
}  // namespace rehab::clinic
