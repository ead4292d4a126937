// The clinic's and the patients' time zones through the API: adherence and
// sessions_per_day counted on the patient's local days (UTC+10 without DST,
// UTC-8/-7 on both DST change days), local times shown with their offset
// beside the UTC fields, unknown zone names refused with a 400 naming the
// field, and a plan without start_date starting on the patient's today.
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/api/api.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "tests/clinic/api/api_request.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::clinic {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

std::int64_t at(std::string_view utc) {
  const auto t = parse_utc_seconds(utc);
  EXPECT_TRUE(t.has_value()) << utc;
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.value_or(std::chrono::sys_seconds{}).time_since_epoch())
      .count();
}

class TimeZones : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = rx::SqliteClinicStore::open(dir_.file("clinic.db"));
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    o.time_zone = TimeZone{};  // the clinic in UTC: the patients' own zones must win
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_; });
    router_ = std::make_unique<ApiRouter>(*core_);
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
  }
  // The clinic's clock at t, and a login made then.
  void start(std::string_view t) {
    now_ = at(t);
    admin_.clear();
    auto r = call("POST", "/api/login", {{"user", "admin"}, {"password", "admin password 1"}});
    ASSERT_EQ(r.status, 200);
    admin_ = json::parse(r.body)["token"];
  }
  void TearDown() override {
    router_.reset();
    core_.reset();
  }
  HttpResponse call(const std::string& method, const std::string& path, const json& body = nullptr) {
    return router_->handle(rehab::clinic::testing::api_request(method, path, body, admin_));
  }
  // A patient in `zone` with one ULRR and a plan of `per_day` sessions a day
  // (`per_week` a week, default 7 x per_day) from `start_date`.
  void patient_with_plan(const std::string& zone, int per_day, int per_week = 0,
                         const std::string& start_date = "2026-01-01") {
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}, {"time_zone", zone}}).status, 201);
    ASSERT_EQ(call("POST", "/api/devices", {{"id", "ulrr-1"}, {"model", "ulrr"}}).status, 201);
    std::ifstream f(std::string(REHAB_TEST_SOURCE_DIR) + "/deploy/clinic/plans/ulrr-short.json");
    std::stringstream ss;
    ss << f.rdbuf();
    json plan = json::parse(ss.str());
    plan["schedule"] = {{"sessions_per_day", per_day},
                        {"sessions_per_week", per_week > 0 ? per_week : 7 * per_day},
                        {"start_date", start_date}};
    auto r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan", plan}});
    ASSERT_EQ(r.status, 201) << r.body;
  }
  void session(const std::string& id, std::string_view started_utc, bool completed = true) {
    rx::SessionReport s;
    s.session = {"ulrr-1", id};
    s.patient_id = "P-1";
    s.prescription_id = "rx";
    s.prescription_version = 1;
    s.started_utc_ns = at(started_utc);
    s.ended_utc_ns = s.started_utc_ns + 600'000'000'000;
    s.completed = completed;
    core_->prescriptions().on_session(s);
  }
  json adherence(int days) {
    auto r = call("GET", "/api/patients/P-1/adherence?days=" + std::to_string(days));
    EXPECT_EQ(r.status, 200) << r.body;
    return json::parse(r.body);
  }
  static json day(const json& a, const std::string& date) {
    for (const auto& d : a["per_day"])
      if (d["date"] == date) return d;
    ADD_FAILURE() << "no row for " << date;
    return json::object();
  }

  rehab::testing::TempDir dir_{"rehab-clinic-tz"};  // removed after the core closes its database
  std::int64_t now_ = 0;
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::string admin_;
};

TEST_F(TimeZones, BrisbaneMorningSessionCountsOnTheLocalDayNotThePreviousUtcDay) {
  start("2026-03-10T12:00:00Z");  // 22:00 in Brisbane
  patient_with_plan("Australia/Brisbane", 1);
  session("s-1", "2026-03-09T22:30:00Z");  // 08:30 on 2026-03-10 in Brisbane
  const json a = adherence(2);
  EXPECT_EQ(a["time_zone"], "Australia/Brisbane");
  EXPECT_EQ(a["from_date"], "2026-03-09");
  EXPECT_EQ(a["to_date"], "2026-03-10");
  EXPECT_EQ(day(a, "2026-03-10")["completed"], 1);
  EXPECT_EQ(day(a, "2026-03-09")["completed"], 0);
  EXPECT_EQ(day(a, "2026-03-10")["starts"], "2026-03-10T00:00:00+10:00");
  ASSERT_EQ(a["sessions"].size(), 1u);
  // UTC stays the record; the local time with its offset sits beside it.
  EXPECT_EQ(a["sessions"][0]["started_utc"], "2026-03-09T22:30:00.000Z");
  EXPECT_EQ(a["sessions"][0]["started_local"], "2026-03-10T08:30:00.000+10:00");
  EXPECT_EQ(a["sessions"][0]["date"], "2026-03-10");
  // The patient record names the zone; the clinic's is in effect for none.
  const json p = json::parse(call("GET", "/api/patients/P-1").body);
  EXPECT_EQ(p["time_zone"], "Australia/Brisbane");
  EXPECT_EQ(p["time_zone_in_effect"], "Australia/Brisbane");
}

TEST_F(TimeZones, LosAngelesSessionsPerDayAreCountedRightOnBothDstChangeDays) {
  start("2026-11-02T20:00:00Z");  // 12:00 PST on 2026-11-02
  patient_with_plan("America/Los_Angeles", 2);
  // 2026-03-08 (23 hours: 02:00 PST -> 03:00 PDT): 00:30 PST, 12:00 PDT, 23:30 PDT.
  session("m-1", "2026-03-08T08:30:00Z");
  session("m-2", "2026-03-08T19:00:00Z");
  session("m-3", "2026-03-09T06:30:00Z");
  // 2026-11-01 (25 hours: 02:00 PDT -> 01:00 PST): 00:30 PDT, 01:30 PST (the second 01:30), 23:30 PST.
  session("n-1", "2026-11-01T07:30:00Z");
  session("n-2", "2026-11-01T09:30:00Z");
  session("n-3", "2026-11-02T07:30:00Z");
  const json a = adherence(250);
  EXPECT_EQ(a["time_zone"], "America/Los_Angeles");
  for (const char* d : {"2026-03-08", "2026-11-01"}) {
    EXPECT_EQ(day(a, d)["completed"], 3) << d;
    EXPECT_EQ(day(a, d)["sessions_per_day"], 2) << d;
    EXPECT_EQ(day(a, d)["over_daily_limit"], true) << d;
  }
  for (const char* d : {"2026-03-07", "2026-03-09", "2026-10-31", "2026-11-02"}) {
    EXPECT_EQ(day(a, d)["completed"], 0) << d;
    EXPECT_EQ(day(a, d)["over_daily_limit"], false) << d;
  }
  EXPECT_EQ(day(a, "2026-03-08")["starts"], "2026-03-08T00:00:00-08:00");
  EXPECT_EQ(day(a, "2026-03-09")["starts"], "2026-03-09T00:00:00-07:00");
  EXPECT_EQ(day(a, "2026-11-01")["starts"], "2026-11-01T00:00:00-07:00");
  EXPECT_EQ(day(a, "2026-11-02")["starts"], "2026-11-02T00:00:00-08:00");
  EXPECT_EQ(a["completed_sessions"], 6);
  for (const auto& s : a["sessions"])
    if (s["session_id"] == "n-2") {
      EXPECT_EQ(s["started_local"], "2026-11-01T01:30:00.000-08:00");
    }
}

TEST_F(TimeZones, ABadZoneNameIsA400NamingTheFieldAndNothingIsStored) {
  start("2026-03-10T12:00:00Z");
  auto r = call("POST", "/api/patients", {{"id", "P-9"}, {"alias", "a"}, {"time_zone", "Mars/Olympus"}});
  EXPECT_EQ(r.status, 400);
  EXPECT_THAT(r.body, HasSubstr("time_zone: 'Mars/Olympus' is not an IANA time zone name"));
  EXPECT_EQ(call("GET", "/api/patients/P-9").status, 404);
  ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}}).status, 201);
  r = call("PATCH", "/api/patients/P-1", {{"revision", 1}, {"time_zone", "Europe/Rom"}});
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_THAT(r.body, HasSubstr("time_zone: 'Europe/Rom'"));
  const json p = json::parse(call("GET", "/api/patients/P-1").body);
  EXPECT_EQ(p["time_zone"], "");
  EXPECT_EQ(p["time_zone_in_effect"], "UTC");  // the clinic's
  EXPECT_EQ(p["revision"], 1);
  r = call("PATCH", "/api/patients/P-1", {{"revision", 1}, {"time_zone", "Europe/Rome"}});
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["time_zone"], "Europe/Rome");
}

TEST_F(TimeZones, APlanWithoutStartDateStartsOnThePatientsToday) {
  start("2026-06-11T04:00:00Z");  // 21:00 PDT on 2026-06-10; the UTC date is already the 11th
  ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-1"}, {"alias", "a"}, {"time_zone", "America/Los_Angeles"}}).status,
            201);
  ASSERT_EQ(call("POST", "/api/devices", {{"id", "ulrr-1"}, {"model", "ulrr"}}).status, 201);
  std::ifstream f(std::string(REHAB_TEST_SOURCE_DIR) + "/deploy/clinic/plans/ulrr-short.json");
  std::stringstream ss;
  ss << f.rdbuf();
  auto r = call("POST", "/api/prescriptions", {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan", json::parse(ss.str())}});
  ASSERT_EQ(r.status, 201) << r.body;
  session("s-1", "2026-06-11T04:30:00Z");  // 21:30 PDT on the 10th
  const json a = adherence(1);
  EXPECT_EQ(a["prescriptions"][0]["start_date"], "2026-06-10");
  EXPECT_EQ(day(a, "2026-06-10")["sessions_per_day"], 1);
  EXPECT_EQ(day(a, "2026-06-10")["completed"], 1);
}

// Today's sessions may still come: a plan on its first day is not behind on
// the days that have ended, however many sessions today still expects.
TEST_F(TimeZones, AdherenceOnEndedDaysLeavesTodayOutSoAFirstDayIsNotBehind) {
  start("2026-01-01T09:00:00Z");
  patient_with_plan("Europe/Rome", 1);  // 7 a week from 2026-01-01
  json a = adherence(7);
  EXPECT_EQ(a["expected_sessions"], 1.0);
  EXPECT_EQ(a["adherence_percent"], 0.0);
  EXPECT_EQ(a["ended_days"]["expected_sessions"], 0.0);
  EXPECT_TRUE(a["ended_days"]["adherence_percent"].is_null()) << a.dump();
  // Three days later, one session on the first day, one today (local days).
  start("2026-01-04T09:00:00Z");
  session("d-1", "2026-01-01T10:00:00Z");
  session("d-4", "2026-01-04T08:00:00Z");
  a = adherence(7);
  EXPECT_EQ(a["completed_sessions"], 2);
  EXPECT_EQ(a["ended_days"]["expected_sessions"], 3.0);
  EXPECT_EQ(a["ended_days"]["completed_sessions"], 1);
  EXPECT_EQ(a["ended_days"]["adherence_percent"], 33.3);
}

// The home screen's "this week": the patient's local Monday to today. At
// UTC+10 a Monday morning is still Sunday in UTC, so a UTC week would be the
// one before; the Sunday before 00:00 local belongs to the previous week.
TEST_F(TimeZones, ThisWeekInBrisbaneStartsOnTheLocalMondayWhileUtcIsStillSunday) {
  start("2026-03-08T22:00:00Z");  // Monday 2026-03-09 08:00 in Brisbane; Sunday in UTC
  patient_with_plan("Australia/Brisbane", 1, 5);
  session("sun", "2026-03-08T13:00:00Z");  // Sunday 23:00 in Brisbane: the week before
  session("mon", "2026-03-08T21:30:00Z");  // Monday 07:30
  json w = adherence(7)["week"];
  EXPECT_EQ(w["start_date"], "2026-03-09");
  EXPECT_EQ(w["end_date"], "2026-03-15");
  EXPECT_EQ(w["to_date"], "2026-03-09");
  EXPECT_EQ(w["days_so_far"], 1);
  EXPECT_EQ(w["expected_sessions"], 0.7);  // 5 / 7
  EXPECT_EQ(w["expected_whole_sessions"], 1);
  EXPECT_EQ(w["week_whole_sessions"], 5);
  EXPECT_EQ(w["completed_sessions"], 1);
  EXPECT_EQ(w["adherence_percent"], 100.0);

  // Sunday 20:00 in Brisbane: the whole week so far, a partial session kept
  // apart; a one-day window still counts the week from Monday.
  start("2026-03-15T10:00:00Z");
  session("wed", "2026-03-11T00:00:00Z");                // Wednesday 10:00
  session("sun-partial", "2026-03-15T08:00:00Z", false);  // Sunday 18:00, not completed
  session("next-mon", "2026-03-15T14:30:00Z");           // Monday 2026-03-16 00:30: the next week
  const json a = adherence(1);
  w = a["week"];
  EXPECT_EQ(w["start_date"], "2026-03-09");
  EXPECT_EQ(w["to_date"], "2026-03-15");
  EXPECT_EQ(w["days_so_far"], 7);
  EXPECT_EQ(w["expected_sessions"], 5.0);
  EXPECT_EQ(w["expected_whole_sessions"], 5);
  EXPECT_EQ(w["completed_sessions"], 2);
  EXPECT_EQ(w["partial_sessions"], 1);
  EXPECT_EQ(w["adherence_percent"], 40.0);
  // The window's own figures and sessions stay those of its one day.
  EXPECT_EQ(a["completed_sessions"], 0);
  EXPECT_EQ(a["partial_sessions"], 1);
  ASSERT_EQ(a["sessions"].size(), 1u) << a.dump();
  EXPECT_EQ(a["sessions"][0]["session_id"], "sun-partial");
}

// A week across the spring DST change (Los Angeles, Sunday 2026-03-08, 23
// hours): it begins at Monday 00:00 PST and ends at the next Monday 00:00
// PDT, so each boundary has its own offset.
TEST_F(TimeZones, ThisWeekAcrossTheDstChangeInLosAngelesHasEachBoundaryInItsOwnOffset) {
  start("2026-03-09T06:45:00Z");  // Sunday 2026-03-08 23:45 PDT
  patient_with_plan("America/Los_Angeles", 2, 10);
  session("sun-before", "2026-03-02T07:30:00Z");  // Sunday 2026-03-01 23:30 PST: the week before
  session("mon", "2026-03-02T08:30:00Z");         // Monday 2026-03-02 00:30 PST
  session("dst-day", "2026-03-08T19:00:00Z");     // Sunday 12:00 PDT
  session("sun-late", "2026-03-09T06:30:00Z");    // Sunday 23:30 PDT
  json w = adherence(7)["week"];
  EXPECT_EQ(w["start_date"], "2026-03-02");
  EXPECT_EQ(w["to_date"], "2026-03-08");
  EXPECT_EQ(w["days_so_far"], 7);
  EXPECT_EQ(w["expected_whole_sessions"], 10);
  EXPECT_EQ(w["completed_sessions"], 3);
  EXPECT_EQ(w["adherence_percent"], 30.0);
  // Monday 00:15 PDT: a new week, Sunday's late session is last week's.
  start("2026-03-09T07:15:00Z");
  w = adherence(7)["week"];
  EXPECT_EQ(w["start_date"], "2026-03-09");
  EXPECT_EQ(w["days_so_far"], 1);
  EXPECT_EQ(w["expected_sessions"], 1.4);  // 10 / 7
  EXPECT_EQ(w["expected_whole_sessions"], 1);
  EXPECT_EQ(w["completed_sessions"], 0);
  EXPECT_EQ(w["adherence_percent"], 0.0);
}

// Whole sessions as a therapist counts them: the nearest whole number of
// the exact expectation (kept beside it), the week's percent of the whole
// count shown, none due yet for a weekly session on a Monday.
TEST_F(TimeZones, ExpectedSessionsAreGivenAsWholeSessionsBesideTheExactFigure) {
  start("2026-03-11T12:00:00Z");  // Wednesday in Rome
  patient_with_plan("Europe/Rome", 1, 5);
  session("mon", "2026-03-09T09:00:00Z");
  session("tue", "2026-03-10T09:00:00Z");
  json a = adherence(7);
  EXPECT_EQ(a["expected_sessions"], 5.0);
  EXPECT_EQ(a["expected_whole_sessions"], 5);
  EXPECT_EQ(a["week"]["expected_sessions"], 2.1);  // 15 / 7
  EXPECT_EQ(a["week"]["expected_whole_sessions"], 2);
  EXPECT_EQ(a["week"]["adherence_percent"], 100.0);  // 2 of 2, not 2 of 2.14
  start("2026-03-12T12:00:00Z");  // Thursday: 20 / 7 = 2.86
  a = adherence(3);
  EXPECT_EQ(a["expected_sessions"], 2.1);
  EXPECT_EQ(a["expected_whole_sessions"], 2);
  EXPECT_EQ(a["week"]["expected_whole_sessions"], 3);
  EXPECT_EQ(a["week"]["adherence_percent"], 66.7);
}

TEST_F(TimeZones, AWeeklySessionIsNotDueOnMondayAndAPlanFromWednesdayExpectsPartOfTheWeek) {
  start("2026-03-09T12:00:00Z");  // Monday in Rome
  patient_with_plan("Europe/Rome", 1, 1);
  json w = adherence(7)["week"];
  EXPECT_EQ(w["expected_sessions"], 0.1);  // 1 / 7
  EXPECT_EQ(w["expected_whole_sessions"], 0);
  EXPECT_EQ(w["week_whole_sessions"], 1);
  EXPECT_TRUE(w["adherence_percent"].is_null()) << w.dump();
  start("2026-03-12T12:00:00Z");  // Thursday: 4 / 7 of a session, due
  w = adherence(7)["week"];
  EXPECT_EQ(w["expected_whole_sessions"], 1);
  EXPECT_EQ(w["adherence_percent"], 0.0);
}

TEST_F(TimeZones, APlanStartingMidweekExpectsOnlyItsDaysOfTheWeek) {
  start("2026-03-13T12:00:00Z");  // Friday in Rome
  patient_with_plan("Europe/Rome", 1, 5, "2026-03-11");  // from Wednesday
  const json w = adherence(7)["week"];
  EXPECT_EQ(w["start_date"], "2026-03-09");
  EXPECT_EQ(w["expected_sessions"], 2.1);  // Wednesday to Friday: 15 / 7
  EXPECT_EQ(w["expected_whole_sessions"], 2);
  EXPECT_EQ(w["week_whole_sessions"], 4);  // Wednesday to Sunday: 25 / 7 = 3.57
}

}  // namespace
}  // namespace rehab::clinic
