// The clinic's JSON API without HTTP or DDS: login and session expiry,
// throttling, authorisation, status codes and messages of rejected requests,
// validation errors per field, optimistic versioning between two therapists.
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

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
std::string read(const std::string& rel) {
  std::ifstream f(source_dir() + "/" + rel);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class Api : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-clinic-api-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    o.session_idle = std::chrono::seconds(60);
    o.throttle.pair_free = 3;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_; });
    router_ = std::make_unique<ApiRouter>(*core_);
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
    admin_ = login("admin", "admin password 1");
    ASSERT_FALSE(admin_.empty());
  }
  void TearDown() override {
    router_.reset();
    core_.reset();
    fs::remove_all(dir_);
  }
  HttpResponse call(const std::string& method, const std::string& path, const json& body = nullptr,
                    const std::string& token = "") {
    return router_->handle(rehab::clinic::testing::api_request(method, path, body, token));
  }
  json body(const HttpResponse& r) { return json::parse(r.body); }
  std::string login(const std::string& u, const std::string& p) {
    auto r = call("POST", "/api/login", {{"user", u}, {"password", p}});
    return r.status == 200 ? body(r)["token"].get<std::string>() : "";
  }
  void setup_device() {
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}}, admin_).status, 201);
    ASSERT_EQ(call("POST", "/api/devices", {{"id", "ulrr-1"}, {"model", "ulrr"}}, admin_).status, 201);
  }
  json plan() { return json::parse(read("deploy/clinic/plans/ulrr-short.json")); }

  fs::path dir_;
  std::int64_t now_ = 1'741'000'000'000'000'000;
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::string admin_;
};

TEST_F(Api, EveryRejectedRequestHasAStatusAndAMessage) {
  auto r = call("GET", "/api/patients");
  EXPECT_EQ(r.status, 401);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("log in first"));
  EXPECT_EQ(call("GET", "/api/patients", nullptr, std::string(64, 'a')).status, 401);
  EXPECT_EQ(call("GET", "/api/nothing", nullptr, admin_).status, 404);
  EXPECT_EQ(call("DELETE", "/api/patients", nullptr, admin_).status, 405);
  HttpRequest bad;
  bad.method = "POST";
  bad.path = "/api/patients";
  bad.body = "{not json";
  bad.content_type = "application/json";
  bad.authorization = "Bearer " + admin_;
  EXPECT_EQ(router_->handle(bad).status, 400);
  bad.content_type = "text/plain";
  EXPECT_EQ(router_->handle(bad).status, 415);
  r = call("POST", "/api/patients", {{"alias", 3}, {"colour", "red"}}, admin_);
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("colour: unknown field"));
  EXPECT_EQ(call("GET", "/api/patients/P-404", nullptr, admin_).status, 404);
  EXPECT_EQ(call("POST", "/api/patients", {{"id", "bad id!"}}, admin_).status, 400);
  EXPECT_EQ(call("GET", "/api/health").status, 200);
}

TEST_F(Api, SessionsExpireAndLogoutEndsThem) {
  EXPECT_EQ(call("GET", "/api/me", nullptr, admin_).status, 200);
  now_ += 61'000'000'000;  // idle longer than 60 s
  auto r = call("GET", "/api/me", nullptr, admin_);
  EXPECT_EQ(r.status, 401);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("expired"));
  const std::string t = login("admin", "admin password 1");
  EXPECT_EQ(call("POST", "/api/logout", json::object(), t).status, 200);
  EXPECT_EQ(call("GET", "/api/me", nullptr, t).status, 401);
}

TEST_F(Api, FailedLoginsAreThrottledAndAudited) {
  for (int i = 0; i < 2; ++i) EXPECT_EQ(call("POST", "/api/login", {{"user", "admin"}, {"password", "wrong"}}).status, 401);
  EXPECT_EQ(call("POST", "/api/login", {{"user", "admin"}, {"password", "wrong"}}).status, 429);
  // This address waits even with the right password (refused before it is checked).
  EXPECT_EQ(call("POST", "/api/login", {{"user", "admin"}, {"password", "admin password 1"}}).status, 429);
  now_ += 61'000'000'000;
  const std::string fresh = login("admin", "admin password 1");  // the old session idled out meanwhile
  ASSERT_FALSE(fresh.empty());
  EXPECT_EQ(call("POST", "/api/login", {{"user", "nobody"}, {"password", "whatever"}}).status, 401);
  auto a = body(call("GET", "/api/audit?entity_type=therapist", nullptr, fresh));
  int failed = 0;
  for (const auto& e : a["entries"]) failed += e["action"] == "login.failed";
  EXPECT_EQ(failed, 4);  // three for admin, one for the unknown user
}

TEST_F(Api, OnlyAdminsManageTherapists) {
  ASSERT_EQ(call("POST", "/api/therapists", {{"id", "bob"}, {"name", "Bob"}, {"password", "bob password 1"}}, admin_).status,
            201);
  EXPECT_EQ(call("POST", "/api/therapists", {{"id", "eve"}, {"password", "short"}}, admin_).status, 400);
  const std::string bob = login("bob", "bob password 1");
  ASSERT_FALSE(bob.empty());
  auto r = call("POST", "/api/therapists", {{"id", "carol"}, {"password", "carol password"}}, bob);
  EXPECT_EQ(r.status, 403);
  // The last admin cannot be demoted.
  r = call("PATCH", "/api/therapists/admin", {{"revision", 1}, {"role", "therapist"}}, admin_);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("active admin"));
}

TEST_F(Api, ValidationFailuresNameEveryFieldAndStoreNothing) {
  setup_device();
  json p = plan();
  p["blocks"][0]["speed_mm_s"] = 400;
  p["limits"]["max_force_n"] = 500;
  auto r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan", p}}, admin_);
  ASSERT_EQ(r.status, 422);
  const json e = body(r)["error"];
  ASSERT_EQ(e["fields"].size(), 2u);
  std::set<std::string> paths;
  for (const auto& f : e["fields"]) paths.insert(f["path"]);
  EXPECT_EQ(paths, (std::set<std::string>{"blocks[0].speed_mm_s", "limits.max_force_n"}));
  EXPECT_EQ(body(call("GET", "/api/prescriptions", nullptr, admin_))["prescriptions"].size(), 0u);
  // A malformed TOML file is a 422 naming the line.
  r = call("POST", "/api/prescriptions",
           {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan_text", "[limits\n"}, {"plan_format", "toml"}}, admin_);
  EXPECT_EQ(r.status, 422);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("line 1"));
  // Unknown device.
  r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ghost"}, {"plan", plan()}}, admin_);
  EXPECT_EQ(r.status, 404);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("device ghost does not exist"));
}

TEST_F(Api, ConcurrentEditorsTheLoserGetsAConflictAndNothingIsLost) {
  setup_device();
  ASSERT_EQ(call("POST", "/api/therapists", {{"id", "bob"}, {"password", "bob password 1"}}, admin_).status, 201);
  ASSERT_EQ(call("PATCH", "/api/patients/P-1", {{"revision", 1}, {"care_team", {"bob"}}}, admin_).status, 200);
  const std::string bob = login("bob", "bob password 1");
  auto r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan", plan()}}, admin_);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = body(r)["prescription"]["id"];
  // Both open version 1 in their editors and change it.
  json a = plan(), b = plan();
  a["notes"] = "admin's change";
  b["notes"] = "bob's change";
  r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"prescription_id", id},
                                          {"base_version", 1}, {"plan", a}}, admin_);
  ASSERT_EQ(r.status, 201);
  r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"prescription_id", id},
                                          {"base_version", 1}, {"plan", b}}, bob);
  ASSERT_EQ(r.status, 409);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("is at version 2"));
  auto h = body(call("GET", "/api/prescriptions/" + id + "/versions", nullptr, admin_));
  ASSERT_EQ(h["versions"].size(), 2u);
  EXPECT_EQ(h["versions"][1]["plan"]["notes"], "admin's change");
  EXPECT_EQ(h["versions"][1]["therapist_id"], "admin");
  // Bob re-bases on version 2: his change becomes version 3.
  r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"prescription_id", id},
                                          {"base_version", 2}, {"plan", b}}, bob);
  ASSERT_EQ(r.status, 201);
  EXPECT_EQ(body(r)["prescription"]["version"], 3);
}

// The patient's language (a BCP 47 tag for the page at home): taken by POST
// and PATCH, stored in its canonical case, a malformed tag a 400 naming it.
TEST_F(Api, ThePatientsLanguageIsATagOrA400) {
  auto r = call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}, {"language", "arabic"}}, admin_);
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("language: the language tag \"arabic\""));
  EXPECT_EQ(call("GET", "/api/patients/P-1", nullptr, admin_).status, 404);
  r = call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}, {"language", "zh-hans"}}, admin_);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(body(r)["language"], "zh-Hans");
  r = call("PATCH", "/api/patients/P-1", {{"revision", 1}, {"language", "de_CH"}}, admin_);
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("\"de_CH\""));
  r = call("PATCH", "/api/patients/P-1", {{"revision", 1}, {"language", "ar"}}, admin_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(body(r)["language"], "ar");
  EXPECT_EQ(body(call("GET", "/api/patients/P-1", nullptr, admin_))["language"], "ar");
  r = call("PATCH", "/api/patients/P-1", {{"revision", 2}, {"language", 7}}, admin_);
  EXPECT_EQ(r.status, 400);
}

TEST_F(Api, IdentityIsSeparateAndReadsAreAudited) {
  auto r = call("POST", "/api/patients", {{"alias", "x"}, {"identity", {{"full_name", "Jane Roe"}, {"birth_date", "1950-02-30"}}}},
                admin_);
  EXPECT_EQ(r.status, 400);
  r = call("POST", "/api/patients", {{"alias", "x"}, {"identity", {{"full_name", "Jane Roe"}}}}, admin_);
  ASSERT_EQ(r.status, 201);
  const std::string id = body(r)["id"];
  EXPECT_EQ(id.rfind("P-", 0), 0u);
  EXPECT_EQ(body(r).dump().find("Jane"), std::string::npos);
  EXPECT_EQ(body(call("GET", "/api/patients", nullptr, admin_)).dump().find("Jane"), std::string::npos);
  EXPECT_EQ(body(call("GET", "/api/patients/" + id + "/identity", nullptr, admin_))["identity"]["full_name"], "Jane Roe");
  auto a = body(call("GET", "/api/audit?entity_id=" + id, nullptr, admin_));
  EXPECT_EQ(a["entries"][0]["action"], "patient.identity.read");
}

TEST_F(Api, SchemaAndDryRun) {
  setup_device();
  auto s = body(call("GET", "/api/devices/ulrr-1/schema", nullptr, admin_));
  EXPECT_EQ(s["model"], "ulrr");
  EXPECT_EQ(s["modes"].size(), 5u);
  auto r = call("POST", "/api/prescriptions/validate", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan", plan()}},
                admin_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_TRUE(body(r)["valid"].get<bool>());
  EXPECT_EQ(body(call("GET", "/api/prescriptions", nullptr, admin_))["prescriptions"].size(), 0u);
}


// The rule alone: a session is "recorded" while the recorder's stored
// samples advance, "pending" at its start, "not_recorded" after the stale
// window without progress.
TEST(RecordingRule, StatesFollowTheLiveSessionAndTheRecordersProgress) {
  constexpr std::int64_t s = 1'000'000'000, stale = 10 * s, t = 1000 * s;
  LiveState live;
  EXPECT_EQ(recording_state(false, &live, t, nullptr, t, stale), RecordingState::kOffline);
  EXPECT_EQ(recording_state(true, nullptr, t, nullptr, t, stale), RecordingState::kOffline);
  EXPECT_EQ(recording_state(true, &live, t, nullptr, t, stale), RecordingState::kIdle);
  live.session_id = "S-1";
  EXPECT_EQ(recording_state(true, &live, t, nullptr, t + 9 * s, stale), RecordingState::kPending);
  EXPECT_EQ(recording_state(true, &live, t, nullptr, t + 10 * s, stale), RecordingState::kNotRecorded);
  RecordingView r;
  r.advanced_utc_ns = t + 5 * s;
  EXPECT_EQ(recording_state(true, &live, t, &r, t + 14 * s, stale), RecordingState::kRecorded);
  EXPECT_EQ(recording_state(true, &live, t, &r, t + 15 * s, stale), RecordingState::kNotRecorded);
  EXPECT_EQ(to_string(RecordingState::kNotRecorded), "not_recorded");
}

// Through the core and the API: the device list and the health document say
// when a running session stops reaching the site database.
TEST_F(Api, ARunningSessionWhoseSamplesAreNotStoredIsFlagged) {
  setup_device();
  constexpr std::int64_t s = 1'000'000'000;
  auto state = [&](const std::string& session, std::uint64_t seq) {
    LiveState l;
    l.received_utc_ns = now_;
    l.sequence = seq;
    l.session_id = session;
    core_->fleet().on_device_state("ulrr-1", l);
  };
  auto recording_of = [&] {
    auto r = call("GET", "/api/devices/ulrr-1", nullptr, admin_);
    EXPECT_EQ(r.status, 200) << r.body;
    return body(r)["recording"];
  };
  auto not_recorded = [&] { return core_->fleet().health()["devices_not_recorded"].get<int>(); };
  EXPECT_EQ(recording_of()["state"], "offline");
  state("", 1);
  EXPECT_EQ(recording_of()["state"], "idle");
  state("S-1", 2);
  EXPECT_EQ(recording_of()["state"], "pending");
  // The recorder stores the session's samples.
  RecordingView r;
  r.recorder_id = "site/1";
  r.last_sequence = 2;
  r.last_sample_utc_ns = now_;
  r.stored_utc_ns = now_;
  core_->fleet().on_recording_progress("ulrr-1", r);
  EXPECT_EQ(recording_of()["state"], "recorded");
  EXPECT_EQ(recording_of()["recorder_id"], "site/1");
  EXPECT_EQ(recording_of()["last_sequence"], 2);
  EXPECT_EQ(not_recorded(), 0);
  // 11 s on: the device still streams, the recorder keeps reporting the
  // same newest sample (it receives nothing new of the device).
  for (int i = 0; i < 11; ++i) {
    now_ += s;
    state("S-1", 3 + static_cast<std::uint64_t>(i));
    core_->fleet().on_recording_progress("ulrr-1", r);
  }
  EXPECT_EQ(recording_of()["state"], "not_recorded");
  EXPECT_EQ(not_recorded(), 1);
  // Samples reach the store again.
  r.last_sequence = 13;
  r.last_sample_utc_ns = now_;
  core_->fleet().on_recording_progress("ulrr-1", r);
  EXPECT_EQ(recording_of()["state"], "recorded");
  EXPECT_EQ(not_recorded(), 0);
  // An older report (a second recorder lagging behind) does not count as progress.
  r.last_sequence = 5;
  now_ += 11 * s;
  state("S-1", 30);
  core_->fleet().on_recording_progress("ulrr-1", r);
  EXPECT_EQ(recording_of()["state"], "not_recorded");
  // A new session starts "pending" again, not flagged at once.
  state("S-2", 31);
  EXPECT_EQ(recording_of()["state"], "pending");
}

// Several recorders sharing the site (rehab-recorder --share-devices): the
// device is recorded while any of them stores it. rec-a stores it, is
// killed (its reports stop), rec-b takes it over after a gap: the newer
// stored sample of rec-b counts, the device never shows not_recorded, and a
// late report of rec-a (older) is not progress.
TEST_F(Api, ADeviceHandedOverBetweenRecordersStaysRecorded) {
  setup_device();
  constexpr std::int64_t s = 1'000'000'000;
  auto state = [&](std::uint64_t seq) {
    LiveState l;
    l.received_utc_ns = now_;
    l.sequence = seq;
    l.session_id = "S-1";
    core_->fleet().on_device_state("ulrr-1", l);
  };
  auto recording_of = [&] { return body(call("GET", "/api/devices/ulrr-1", nullptr, admin_))["recording"]; };
  auto report = [&](const std::string& recorder, std::uint64_t seq, std::int64_t sample_utc_ns) {
    RecordingView r;
    r.recorder_id = recorder;
    r.last_sequence = seq;
    r.last_sample_utc_ns = sample_utc_ns;
    r.stored_utc_ns = now_;
    core_->fleet().on_recording_progress("ulrr-1", r);
  };
  state(1);
  report("rec-a/10", 100, now_);
  EXPECT_EQ(recording_of()["state"], "recorded");
  const std::int64_t a_last = now_;
  // rec-a dies; 3 s later rec-b stores the device from sequence 400 on.
  for (int i = 0; i < 3; ++i) {
    now_ += s;
    state(100 + 100 * static_cast<std::uint64_t>(i));
    EXPECT_EQ(recording_of()["state"], "recorded") << "within the stale window";
  }
  report("rec-b/20", 400, now_);
  EXPECT_EQ(recording_of()["recorder_id"], "rec-b/20");
  for (int i = 0; i < 12; ++i) {
    now_ += s;
    state(400 + 100 * static_cast<std::uint64_t>(i));
    report("rec-b/20", 400 + 100 * static_cast<std::uint64_t>(i), now_);
    report("rec-a/10", 100, a_last);  // a late copy of the dead one's report
    EXPECT_EQ(recording_of()["state"], "recorded") << i;
  }
  EXPECT_EQ(recording_of()["recorder_id"], "rec-b/20");
  EXPECT_EQ(core_->fleet().health()["devices_not_recorded"].get<int>(), 0);
  // Nobody stores it any more: flagged after the stale window.
  for (int i = 0; i < 11; ++i) {
    now_ += s;
    state(2000 + static_cast<std::uint64_t>(i));
    report("rec-a/10", 100, a_last);
  }
  EXPECT_EQ(recording_of()["state"], "not_recorded");
}

}  // namespace
}  // namespace rehab::clinic
