// Recorded sessions through the clinic's API (/api/sessions, a session, its
// report, a patient's trend and its report) over the review fixture's site
// database: the routes, who sees which session (the patients' access rule),
// the errors for bad query values, and the content: a session and a trend
// are what `rehab-review show --json` / `trend --json` print for them.
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/api/api.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/stores/open.hpp"
#include "tests/clinic/review/fixture.hpp"
#include "tests/clinic/api/api_request.hpp"

namespace rehab::clinic {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using review::test::TempDir;

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// rehab-review's stdout (the built executable) and its exit code.
std::pair<int, std::string> rehab_review(const std::string& args) {
  const char* bin = std::getenv("REHAB_BINARY_DIR");
  const std::string cmd = std::string(bin ? bin : ".") + "/bin/rehab-review " + args;
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {-1, ""};
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

class Sessions : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    site_dir_ = new TempDir();
    review::test::build_fixture(site_dir_->file("site.db"));
  }
  static void TearDownTestSuite() {
    delete site_dir_;
    site_dir_ = nullptr;
  }
  void SetUp() override {
    site_ = site_dir_->file("site.db");
    auto store = rx::SqliteClinicStore::open(dir_.file("clinic.db"));
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_.load(); });
    core_->sessions().attach(
        [db = site_] { return stores::open_session_store(db, {.read_only = true, .quick_check = false}); });
    router_ = std::make_unique<ApiRouter>(*core_);
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
    admin_ = login("admin", "admin password 1");
    for (const char* t : {"alice", "bob", "carol"})
      ASSERT_EQ(call("POST", "/api/therapists", {{"id", t}, {"password", std::string(t) + " password 1"}}, admin_).status,
                201);
    alice_ = login("alice", "alice password 1");
    bob_ = login("bob", "bob password 1");
    carol_ = login("carol", "carol password 1");
    // The fixture's patients: P-001 (three ULRR sessions) is Alice's, P-002
    // (a SPINDLE session) Bob's; P-003 (S-dup on two devices) is not registered.
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-001"}}, alice_).status, 201);
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-002"}}, bob_).status, 201);
  }

  HttpResponse call(const std::string& method, const std::string& path, const json& b = nullptr,
                    const std::string& token = "") {
    return router_->handle(rehab::clinic::testing::api_request(method, path, b, token));
  }
  HttpResponse get(const std::string& path, const std::string& token) { return call("GET", path, nullptr, token); }
  static json body(const HttpResponse& r) { return json::parse(r.body); }
  std::string login(const std::string& u, const std::string& p) {
    auto r = call("POST", "/api/login", {{"user", u}, {"password", p}});
    return r.status == 200 ? body(r)["token"].get<std::string>() : "";
  }
  static std::vector<std::string> ids(const HttpResponse& r) {
    std::vector<std::string> out;
    const json b = body(r);
    for (const auto& s : b["sessions"]) out.push_back(s["device_id"].get<std::string>() + "/" + s["session_id"].get<std::string>());
    return out;
  }
  // The error's field (path) and its status.
  static void expect_field_error(const HttpResponse& r, int status, const std::string& field) {
    ASSERT_EQ(r.status, status) << r.body;
    const json e = body(r)["error"];
    ASSERT_TRUE(e.contains("fields")) << r.body;
    EXPECT_EQ(e["fields"][0]["path"], field) << r.body;
    EXPECT_THAT(e["message"].get<std::string>(), HasSubstr(field));
  }
  static std::string header(const HttpResponse& r, const std::string& name) {
    for (const auto& [k, v] : r.headers)
      if (k == name) return v;
    return "";
  }

  static inline TempDir* site_dir_ = nullptr;
  std::atomic<std::int64_t> now_{1'765'000'000'000'000'000};
  TempDir dir_;
  std::string site_;
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::string admin_, alice_, bob_, carol_;
};

TEST_F(Sessions, APatientsSessionsNewestFirstWithHeadlineMetricsInPages) {
  auto r = get("/api/sessions?patient=P-001", alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(ids(r), (std::vector<std::string>{"ulrr-1/S-102", "ulrr-1/S-101", "ulrr-1/S-100"}));
  const json b = body(r);
  EXPECT_EQ(b["total"], 3);
  EXPECT_EQ(b["limit"], 50);
  // The fixture's constant x offsets: 1, 2, 4 mm (metres inside).
  EXPECT_NEAR(b["sessions"][2]["metrics"]["tracking_md"][0].get<double>(), 0.004, 1e-6);
  EXPECT_NEAR(b["sessions"][0]["metrics"]["tracking_md"][0].get<double>(), 0.001, 1e-6);
  EXPECT_EQ(b["sessions"][2]["metrics_source"], "stored");
  EXPECT_EQ(b["sessions"][0]["metrics_source"], "computed");  // S-102 has no stored summary
  EXPECT_EQ(b["sessions"][0]["status"], "stopped");

  r = get("/api/sessions?patient=P-001&limit=2", alice_);
  EXPECT_EQ(ids(r), (std::vector<std::string>{"ulrr-1/S-102", "ulrr-1/S-101"}));
  EXPECT_EQ(body(r)["total"], 3);
  r = get("/api/sessions?patient=P-001&limit=2&offset=2", alice_);
  EXPECT_EQ(ids(r), (std::vector<std::string>{"ulrr-1/S-100"}));
  r = get("/api/sessions?patient=P-001&offset=3", alice_);
  EXPECT_TRUE(ids(r).empty());
  // Filters as rehab-review's: from a day on, to a day inclusive, a device.
  EXPECT_EQ(ids(get("/api/sessions?patient=P-001&from=2025-10-10", alice_)),
            (std::vector<std::string>{"ulrr-1/S-102", "ulrr-1/S-101"}));
  EXPECT_EQ(ids(get("/api/sessions?patient=P-001&to=2025-10-10", alice_)),
            (std::vector<std::string>{"ulrr-1/S-101", "ulrr-1/S-100"}));
  EXPECT_EQ(ids(get("/api/sessions?patient=P-001&from=2025-10-10&to=2025-10-10", alice_)),
            (std::vector<std::string>{"ulrr-1/S-101"}));
  EXPECT_TRUE(ids(get("/api/sessions?patient=P-001&device=ulrr-2", alice_)).empty());
  EXPECT_EQ(ids(get("/api/sessions?patient=P-001&device=ulrr-1&from=2025-10-11T00:00:00Z", alice_)),
            (std::vector<std::string>{"ulrr-1/S-102"}));
}

TEST_F(Sessions, PlainDatesAreThePatientsLocalDays) {
  // The fixture's P-001 sessions start at 08:53 UTC on Oct 9, 10, 11: in
  // Honolulu (UTC-10) that is 22:53 on Oct 8, 9, 10.
  ASSERT_EQ(call("PATCH", "/api/patients/P-001", {{"revision", 1}, {"time_zone", "Pacific/Honolulu"}}, alice_).status,
            200);
  const auto r = get("/api/sessions?patient=P-001&from=2025-10-10&to=2025-10-10", alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(ids(r), (std::vector<std::string>{"ulrr-1/S-102"}));
  EXPECT_EQ(body(r)["time_zone"], "Pacific/Honolulu");
  EXPECT_EQ(body(r)["sessions"][0]["date"], "2025-10-10");
  EXPECT_EQ(body(r)["sessions"][0]["started_local"], "2025-10-10T22:53:20.000-10:00");
  // A UTC instant stays an instant.
  EXPECT_EQ(ids(get("/api/sessions?patient=P-001&from=2025-10-11T00:00:00Z", alice_)),
            (std::vector<std::string>{"ulrr-1/S-102"}));
  const auto t = get("/api/patients/P-001/trend?from=2025-10-08&to=2025-10-08", alice_);
  ASSERT_EQ(t.status, 200) << t.body;
  ASSERT_EQ(body(t)["sessions"].size(), 1u);
  EXPECT_EQ(body(t)["sessions"][0]["date"], "2025-10-08");
}

// The API's JSON less what it adds for people (the zone, and beside each UTC
// instant its local time and date): then it is rehab-review's.
json review_part(json j) {
  std::vector<json*> todo{&j};
  while (!todo.empty()) {
    json* o = todo.back();
    todo.pop_back();
    if (o->is_object())
      for (auto it = o->begin(); it != o->end();) {
        const std::string& k = it.key();
        const bool added = k == "time_zone" || k == "date" || k == "local" ||
                           (k.size() > 6 && k.compare(k.size() - 6, 6, "_local") == 0);
        it = added ? o->erase(it) : std::next(it);
      }
    if (o->is_structured())
      for (auto& v : *o)
        if (v.is_structured()) todo.push_back(&v);
  }
  return j;
}

TEST_F(Sessions, ASessionIsWhatRehabReviewShowJsonPrints) {
  for (const auto& [who, spec] : {std::pair{alice_, "ulrr-1/S-100"}, std::pair{alice_, "ulrr-1/S-102"},
                                  std::pair{bob_, "spindle-1/S-200"}, std::pair{admin_, "ulrr-2/S-dup"}}) {
    auto r = get(std::string("/api/sessions/") + spec, who);
    ASSERT_EQ(r.status, 200) << spec << ": " << r.body;
    auto [code, out] = rehab_review("show " + std::string(spec) + " --json --db " + quote(site_));
    ASSERT_EQ(code, 0) << spec;
    EXPECT_EQ(review_part(body(r)), json::parse(out)) << spec;
    EXPECT_EQ(body(r)["time_zone"], "UTC") << spec;  // the clinic's, for patients without their own
    EXPECT_EQ(body(r)["session"]["started_local"].get<std::string>().substr(19), ".000+00:00") << spec;
    EXPECT_EQ(body(r)["blocks"][0]["started_local"].get<std::string>().substr(19), "+00:00") << spec;
  }
  // The fault and the gap of S-200 are in it.
  const json j = body(get("/api/sessions/spindle-1/S-200", bob_));
  EXPECT_EQ(j["faults"].size(), 1u);
  EXPECT_EQ(j["gaps"].size(), 1u);
  EXPECT_EQ(j["session"]["patient_id"], "P-002");
}

TEST_F(Sessions, TheTrendIsWhatRehabReviewTrendJsonPrints) {
  auto r = get("/api/patients/P-001/trend", alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  auto [code, out] = rehab_review("trend --patient P-001 --json --db " + quote(site_));
  ASSERT_EQ(code, 0);
  EXPECT_EQ(review_part(body(r)), json::parse(out));
  EXPECT_EQ(body(r)["sessions"].size(), 3u);
  // The most recent N, oldest first; a range.
  r = get("/api/patients/P-001/trend?limit=2", alice_);
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(body(r)["total"], 3);
  ASSERT_EQ(body(r)["sessions"].size(), 2u);
  EXPECT_EQ(body(r)["sessions"][0]["session_id"], "S-101");
  EXPECT_EQ(body(r)["sessions"][1]["session_id"], "S-102");
  r = get("/api/patients/P-001/trend?to=2025-10-09", alice_);
  ASSERT_EQ(body(r)["sessions"].size(), 1u);
  EXPECT_EQ(body(r)["sessions"][0]["session_id"], "S-100");
  // A patient without sessions has an empty trend, and no trend report.
  ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-NEW"}}, alice_).status, 201);
  r = get("/api/patients/P-NEW/trend", alice_);
  ASSERT_EQ(r.status, 200);
  EXPECT_TRUE(body(r)["sessions"].empty());
  EXPECT_EQ(get("/api/patients/P-NEW/trend/report", alice_).status, 404);
}

TEST_F(Sessions, ReportsAreTheReviewLibrarysSelfContainedHtml) {
  auto r = get("/api/sessions/spindle-1/S-200/report", bob_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(r.body.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_THAT(r.body, HasSubstr("id=\"handle-orientation\""));
  EXPECT_EQ(r.body.find("<script"), std::string::npos);
  EXPECT_THAT(header(r, "Content-Security-Policy"), HasSubstr("default-src 'none'"));
  EXPECT_EQ(header(r, "Content-Disposition"), "inline; filename=\"session-spindle-1-S-200.html\"");
  // The same document rehab-review report writes.
  const std::string file = dir_.file("s200.html");
  ASSERT_EQ(rehab_review("report spindle-1/S-200 --out " + quote(file) + " --db " + quote(site_)).first, 0);
  EXPECT_EQ(r.body, review::test::read_all(file));

  r = get("/api/patients/P-001/trend/report", alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
  EXPECT_THAT(r.body, HasSubstr("id=\"trend-tracking\""));
  const std::string pfile = dir_.file("p001.html");
  ASSERT_EQ(rehab_review("report --patient P-001 --out " + quote(pfile) + " --db " + quote(site_)).first, 0);
  EXPECT_EQ(r.body, review::test::read_all(pfile));
}

TEST_F(Sessions, ATherapistSeesOnlyTheSessionsOfThePatientsTheyTreat) {
  // Bob: not Alice's patient's sessions, list, session, report, trend; the
  // same answer as for what does not exist.
  auto list = get("/api/sessions?patient=P-001", bob_);
  EXPECT_EQ(list.status, 404);
  EXPECT_EQ(get("/api/sessions?patient=P-NOPE", bob_).status, 404);
  EXPECT_EQ(body(list)["error"]["message"], "patient P-001 does not exist or is not in your care");
  auto mine = get("/api/sessions/ulrr-1/S-100", bob_);
  auto missing = get("/api/sessions/ulrr-1/S-999", bob_);
  EXPECT_EQ(mine.status, 404);
  EXPECT_EQ(missing.status, 404);
  EXPECT_EQ(body(mine)["error"]["message"],
            "session ulrr-1/S-100 does not exist or is not of a patient in your care");
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-100/report", bob_).status, 404);
  EXPECT_EQ(get("/api/patients/P-001/trend", bob_).status, 404);
  EXPECT_EQ(get("/api/patients/P-001/trend/report", bob_).status, 404);
  // Alice not Bob's.
  EXPECT_EQ(get("/api/sessions/spindle-1/S-200", alice_).status, 404);
  // A session of a patient nobody registered: the admin's only.
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-dup", alice_).status, 404);
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-dup", admin_).status, 200);
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-999", admin_).status, 404);
  // The care team sees them: Carol once on P-001's team.
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-100", carol_).status, 404);
  const std::int64_t rev = body(get("/api/patients/P-001", alice_))["revision"];
  ASSERT_EQ(call("PATCH", "/api/patients/P-001", {{"revision", rev}, {"care_team", {"carol"}}}, alice_).status, 200);
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-100", carol_).status, 200);
  EXPECT_EQ(get("/api/sessions?patient=P-001", carol_).status, 200);
  EXPECT_EQ(get("/api/patients/P-001/trend", carol_).status, 200);
  // Refusals are audited, an existing and a missing session alike.
  std::map<std::string, std::string> detail;
  const json entries = body(get("/api/audit?actor=therapist:bob", admin_))["entries"];
  for (const auto& e : entries)
    if (e["action"] == "access.denied" && e["entity_type"] == "session") detail[e["entity_id"]] = e["detail"].dump();
  ASSERT_EQ(detail.count("ulrr-1/S-100"), 1u);
  ASSERT_EQ(detail.count("ulrr-1/S-999"), 1u);
  EXPECT_EQ(detail["ulrr-1/S-100"], detail["ulrr-1/S-999"]);
  // Without a session: 401 on every route.
  for (const char* path : {"/api/sessions?patient=P-001", "/api/sessions/ulrr-1/S-100",
                           "/api/sessions/ulrr-1/S-100/report", "/api/patients/P-001/trend",
                           "/api/patients/P-001/trend/report"})
    EXPECT_EQ(get(path, "").status, 401) << path;
}

TEST_F(Sessions, BadQueryValuesAreRefusedNamingTheField) {
  expect_field_error(get("/api/sessions", alice_), 400, "patient");
  expect_field_error(get("/api/sessions?patient=P-001&from=2025-13-01", alice_), 400, "from");
  expect_field_error(get("/api/sessions?patient=P-001&from=yesterday", alice_), 400, "from");
  expect_field_error(get("/api/sessions?patient=P-001&to=2025-02-30", alice_), 400, "to");
  expect_field_error(get("/api/sessions?patient=P-001&from=2025-10-11&to=2025-10-10", alice_), 400, "to");
  expect_field_error(get("/api/sessions?patient=P-001&limit=0", alice_), 400, "limit");
  expect_field_error(get("/api/sessions?patient=P-001&limit=201", alice_), 400, "limit");
  expect_field_error(get("/api/sessions?patient=P-001&limit=ten", alice_), 400, "limit");
  expect_field_error(get("/api/sessions?patient=P-001&offset=-1", alice_), 400, "offset");
  expect_field_error(get("/api/sessions?patient=P-001&sort=asc", alice_), 400, "sort");
  expect_field_error(get("/api/patients/P-001/trend?limit=1001", alice_), 400, "limit");
  expect_field_error(get("/api/patients/P-001/trend?from=2025-1-1", alice_), 400, "from");
  expect_field_error(get("/api/patients/P-001/trend/report?device=ulrr-1", alice_), 400, "device");
  expect_field_error(get("/api/sessions/ulrr-1/S-100?x=1", alice_), 400, "x");
  // Ids: a device id longer than any stored one; an unknown patient.
  auto r = get("/api/sessions?patient=P-001&device=" + std::string(65, 'd'), alice_);
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("device id"));
  r = get("/api/sessions/" + std::string(65, 'd') + "/S-100", admin_);
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("device id"));
  r = get("/api/sessions?patient=P-404", admin_);
  EXPECT_EQ(r.status, 404);
  EXPECT_THAT(body(r)["error"]["message"].get<std::string>(), HasSubstr("P-404"));
  EXPECT_EQ(get("/api/patients/P-404/trend", admin_).status, 404);
  // Only GET.
  EXPECT_EQ(call("POST", "/api/sessions/ulrr-1/S-100", json::object(), alice_).status, 405);
}

TEST_F(Sessions, WithoutASiteDatabaseTheyAreUnavailable) {
  auto store = rx::SqliteClinicStore::open(dir_.file("other.db"));
  ASSERT_TRUE(store);
  CoreOptions o;
  o.hash_cost = HashCost::kMinimum;
  ClinicCore core(std::move(*store), o);
  ApiRouter local(core, Principal{"", rx::Role::kAdmin, "tester"});
  HttpRequest r;
  r.method = "GET";
  r.path = "/api/sessions/ulrr-1/S-100";
  const HttpResponse out = local.handle(r);
  EXPECT_EQ(out.status, 503);
  EXPECT_THAT(out.body, HasSubstr("--site-db"));
  // A file that is not a site database (yet): 503 with the reason, the file untouched.
  const std::string bad = dir_.file("bad.db");
  { std::ofstream(bad) << "not a database"; }
  core.sessions().attach([bad] { return stores::open_session_store(bad, {.read_only = true}); });
  const HttpResponse refused = local.handle(r);
  EXPECT_EQ(refused.status, 503);
  EXPECT_THAT(refused.body, HasSubstr("is not a SQLite database"));
  EXPECT_EQ(review::test::read_all(bad), "not a database");
}


// Successful reads are audited: one entry per user, record and action within
// the window, so a refreshing console does not flood the log.
TEST_F(Sessions, ReadsAreAuditedOncePerUserRecordAndActionInAWindow) {
  auto reads = [&] {
    std::map<std::string, int> n;  // "entity_type entity_id action" -> entries
    const json entries = body(get("/api/audit?actor=therapist:alice", admin_))["entries"];
    for (const auto& e : entries)
      if (e["action"] == "record.read")
        n[e["entity_type"].get<std::string>() + " " + e["entity_id"].get<std::string>() + " " +
          e["detail"]["action"].get<std::string>()]++;
    return n;
  };
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(get("/api/sessions/ulrr-1/S-100", alice_).status, 200);
    ASSERT_EQ(get("/api/sessions/ulrr-1/S-100/report", alice_).status, 200);
    ASSERT_EQ(get("/api/sessions?patient=P-001", alice_).status, 200);
    ASSERT_EQ(get("/api/patients/P-001/trend", alice_).status, 200);
    ASSERT_EQ(get("/api/patients/P-001/trend/report", alice_).status, 200);
  }
  const std::map<std::string, int> once = {{"session ulrr-1/S-100 session.read", 1},
                                           {"session ulrr-1/S-100 session.report", 1},
                                           {"patient P-001 sessions.list", 1},
                                           {"patient P-001 patient.trend", 1},
                                           {"patient P-001 patient.trend_report", 1}};
  EXPECT_EQ(reads(), once);
  now_ += kReadAuditWindowNs;
  ASSERT_EQ(get("/api/sessions/ulrr-1/S-100", alice_).status, 200);
  EXPECT_EQ(reads()["session ulrr-1/S-100 session.read"], 2) << "a read after the window is audited again";
  // A refused read is not a read (it is audited as access.denied).
  ASSERT_EQ(get("/api/sessions/spindle-1/S-200", alice_).status, 404);
  EXPECT_EQ(reads().count("session spindle-1/S-200 session.read"), 0u);
}

// At most kMaxConcurrentReports reports are made at once; one more is
// answered 503 at once, and the others complete.
TEST_F(Sessions, ReportsBeyondTheConcurrencyLimitAreAnswered503) {
  std::mutex m;
  std::condition_variable cv;
  int inside = 0;
  bool release = false;
  core_->sessions().attach([&, db = site_] {
    {
      std::unique_lock<std::mutex> l(m);
      ++inside;
      cv.notify_all();
      // Bounded: without the limit the call over it would wait here (and pass as 200).
      cv.wait_for(l, std::chrono::seconds(5), [&] { return release; });
    }
    return stores::open_session_store(db, {.read_only = true, .quick_check = false});
  });
  std::vector<std::thread> busy;
  std::vector<int> status(static_cast<std::size_t>(kMaxConcurrentReports), 0);
  for (int i = 0; i < kMaxConcurrentReports; ++i)
    busy.emplace_back([&, i] { status[static_cast<std::size_t>(i)] = get("/api/sessions/ulrr-1/S-100/report", alice_).status; });
  {
    std::unique_lock<std::mutex> l(m);
    ASSERT_TRUE(cv.wait_for(l, std::chrono::seconds(20), [&] { return inside == kMaxConcurrentReports; }));
  }
  const auto over = get("/api/patients/P-001/trend/report", alice_);
  EXPECT_EQ(over.status, 503) << over.body;
  EXPECT_THAT(body(over)["error"]["message"].get<std::string>(), HasSubstr("reports are being made"));
  {
    std::lock_guard<std::mutex> l(m);
    release = true;
  }
  cv.notify_all();
  for (auto& t : busy) t.join();
  for (int s : status) EXPECT_EQ(s, 200);
  EXPECT_EQ(get("/api/sessions/ulrr-1/S-100/report", alice_).status, 200) << "the slots are free again";
}

// GET /api/attention: the home screen's overview in one call, under the
// patients' access rule: each patient one treats with their assigned devices,
// last session (headline metrics) and adherence; nobody else's.
TEST_F(Sessions, AttentionGivesEachTreatedPatientsDevicesLastSessionAndAdherence) {
  ASSERT_EQ(call("POST", "/api/devices", {{"id", "ulrr-1"}, {"model", "ulrr"}}, alice_).status, 201);
  ASSERT_EQ(call("POST", "/api/devices/ulrr-1/assign", {{"patient_id", "P-001"}}, alice_).status, 200);
  ASSERT_EQ(call("POST", "/api/devices", {{"id", "spindle-1"}, {"model", "spindle"}}, bob_).status, 201);
  ASSERT_EQ(call("POST", "/api/devices/spindle-1/assign", {{"patient_id", "P-002"}}, bob_).status, 200);

  auto r = get("/api/attention", alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  json b = body(r);
  EXPECT_EQ(b["days"], 7);
  ASSERT_EQ(b["patients"].size(), 1u) << r.body;  // P-002 is Bob's
  const json& p = b["patients"][0];
  EXPECT_EQ(p["patient"]["id"], "P-001");
  ASSERT_EQ(p["devices"].size(), 1u);
  EXPECT_EQ(p["devices"][0]["id"], "ulrr-1");
  EXPECT_EQ(p["devices"][0]["online"], false);
  // The newest session, as the first entry of /api/sessions?patient=P-001.
  EXPECT_EQ(p["last_session"]["session_id"], "S-102");
  EXPECT_EQ(p["last_session"], body(get("/api/sessions?patient=P-001&limit=1", alice_))["sessions"][0]);
  EXPECT_NEAR(p["last_session"]["metrics"]["tracking_md"][0].get<double>(), 0.001, 1e-6);
  EXPECT_EQ(p["sessions_error"], "");
  EXPECT_TRUE(p["prescriptions"].is_array() && p["prescriptions"].empty()) << r.body;  // none issued here
  // Adherence as its own route gives it (no prescription: nothing expected).
  EXPECT_EQ(p["adherence"], body(get("/api/patients/P-001/adherence?days=7", alice_)));

  r = get("/api/attention?days=14", bob_);
  ASSERT_EQ(r.status, 200) << r.body;
  b = body(r);
  EXPECT_EQ(b["days"], 14);
  ASSERT_EQ(b["patients"].size(), 1u);
  EXPECT_EQ(b["patients"][0]["patient"]["id"], "P-002");
  EXPECT_EQ(b["patients"][0]["devices"][0]["id"], "spindle-1");
  EXPECT_EQ(b["patients"][0]["adherence"]["days"], 14) << r.body;

  // Carol treats nobody: an empty list, not another's patients.
  r = get("/api/attention", carol_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_TRUE(body(r)["patients"].empty()) << r.body;
  // Admins see every patient.
  EXPECT_EQ(body(get("/api/attention", admin_))["patients"].size(), 2u);

  EXPECT_EQ(get("/api/attention", "").status, 401);
  EXPECT_EQ(get("/api/attention?days=0", alice_).status, 400);
  EXPECT_EQ(get("/api/attention?days=x", alice_).status, 400);
  EXPECT_EQ(get("/api/attention?patient=P-002", alice_).status, 400);
}

// Without a site database the overview is still given, each patient naming
// why there is no session.
TEST_F(Sessions, AttentionWithoutASiteDatabaseNamesWhySessionsAreMissing) {
  auto store = rx::SqliteClinicStore::open(dir_.file("bare.db"));
  ASSERT_TRUE(store) << store.error().message;
  CoreOptions o;
  o.hash_cost = HashCost::kMinimum;
  ClinicCore core(std::move(*store), o, [] { return 1'765'000'000'000'000'000; });
  ApiRouter router(core);
  ASSERT_TRUE(*core.auth().bootstrap_admin("admin", "Admin", "admin password 1"));
  auto login = router.handle(rehab::clinic::testing::api_request("POST", "/api/login",
                                                                 {{"user", "admin"}, {"password", "admin password 1"}}));
  const std::string token = body(login)["token"];
  ASSERT_EQ(router.handle(rehab::clinic::testing::api_request("POST", "/api/patients", {{"id", "P-001"}}, token)).status, 201);
  auto r = router.handle(rehab::clinic::testing::api_request("GET", "/api/attention", nullptr, token));
  ASSERT_EQ(r.status, 200) << r.body;
  const json p = body(r)["patients"][0];
  EXPECT_TRUE(p["last_session"].is_null());
  EXPECT_THAT(p["sessions_error"].get<std::string>(), HasSubstr("--site-db"));
  EXPECT_TRUE(p["adherence"].is_object()) << r.body;
}

}  // namespace
}  // namespace rehab::clinic
