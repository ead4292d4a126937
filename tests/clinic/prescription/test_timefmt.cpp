// Calendar dates: the <chrono> civil parser (device/core/civil_time.hpp),
// plan dates (parse_date), birth dates (birth_date_problem) and formatting.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {
namespace {

namespace ch = std::chrono;
using ::testing::HasSubstr;

constexpr std::int64_t kHour = 3600 * kNsPerSecond;

std::int64_t at(const char* day) {
  auto d = parse_civil_date(day);
  EXPECT_TRUE(d) << day;
  return *utc_ns_of(*d);
}

TEST(CivilDate, OnlyDaysOfTheCalendarInTheExactFormat) {
  for (const char* ok : {"1900-01-01", "1948-05-14", "2000-02-29", "2024-02-29", "1899-12-31", "9999-12-31",
                         "0001-01-01"})
    EXPECT_TRUE(parse_civil_date(ok)) << ok;
  for (const char* bad : {"1900-02-29", "2023-02-29", "2100-02-29", "2023-02-31", "2023-04-31", "2023-13-01",
                          "2023-00-10", "2023-01-00", "2023-1-01", "23-01-01", "+023-01-01", "2023-01-01x",
                          " 2023-01-01", "2023/01/01", "", "２０２３-01-01"})
    EXPECT_FALSE(parse_civil_date(bad)) << bad;
  const auto d = *parse_civil_date("1948-05-14");
  EXPECT_EQ(d, ch::year{1948} / ch::May / 14);
}

TEST(CivilDate, InstantsAreSysDaysAndStayInsideInt64Nanoseconds) {
  EXPECT_EQ(*utc_ns_of(ch::year{1970} / 1 / 1), 0);
  EXPECT_EQ(*utc_ns_of(ch::year{1969} / 12 / 31), -86'400 * kNsPerSecond);
  EXPECT_EQ(*utc_ns_of(ch::year{2025} / 10 / 9), 1'759'968'000LL * kNsPerSecond);
  EXPECT_EQ(*utc_ns_of(ch::year{1900} / 1 / 1), -2'208'988'800LL * kNsPerSecond);
  EXPECT_TRUE(utc_ns_of(kFirstNsDay));
  EXPECT_TRUE(utc_ns_of(kLastNsDay));
  EXPECT_FALSE(utc_ns_of(ch::year{1677} / 12 / 31));
  EXPECT_FALSE(utc_ns_of(ch::year{2262} / 1 / 1));
  EXPECT_FALSE(utc_ns_of(ch::year{9999} / 12 / 31));
  EXPECT_FALSE(utc_ns_of(ch::year{2023} / 2 / 29));
  EXPECT_EQ(utc_day_of(-1), ch::sys_days{ch::year{1969} / 12 / 31});
}

TEST(CivilDate, UtcSecondsStamps) {
  EXPECT_EQ(*utc_ns_of(*parse_utc_seconds("2025-10-09T08:53:20Z")), (1'759'968'000LL + 32'000) * kNsPerSecond);
  EXPECT_EQ(*utc_ns_of(*parse_utc_seconds("1948-05-14T23:59:59Z")), at("1948-05-15") - kNsPerSecond);
  for (const char* bad : {"2025-10-09T24:00:00Z", "2025-10-09T23:60:00Z", "2025-10-09T23:59:60Z",
                          "2023-02-29T00:00:00Z", "2025-10-09T08:53:20", "2025-10-09 08:53:20Z",
                          "2025-10-09T8:53:20Z"})
    EXPECT_FALSE(parse_utc_seconds(bad)) << bad;
}

TEST(PlanDate, From1970ToTheLastYearNanosecondsHold) {
  EXPECT_EQ(*parse_date("1970-01-01"), 0);
  EXPECT_EQ(*parse_date("2024-02-29"), at("2024-02-29"));
  EXPECT_TRUE(parse_date("2261-12-31"));
  EXPECT_FALSE(parse_date("1969-12-31"));
  EXPECT_FALSE(parse_date("2262-01-01"));
  EXPECT_FALSE(parse_date("9999-12-31"));  // 2.5e20 ns: used to overflow int64
  EXPECT_FALSE(parse_date("2023-02-29"));
}

TEST(BirthDate, From1900ToToday) {
  const std::int64_t now = at("2025-03-03") + 9 * kHour;  // 09:00 UTC
  for (const char* ok : {"1900-01-01", "1948-05-14", "1948-12-31", "1969-12-31", "2000-02-29", "2025-03-03"})
    EXPECT_EQ(birth_date_problem(ok, now), std::nullopt) << ok;
  EXPECT_THAT(birth_date_problem("1899-12-31", now).value_or(""), HasSubstr("before 1900-01-01"));
  EXPECT_THAT(birth_date_problem("1900-02-29", now).value_or(""), HasSubstr("not a calendar date"));
  EXPECT_THAT(birth_date_problem("2023-02-29", now).value_or(""), HasSubstr("not a calendar date"));
  EXPECT_THAT(birth_date_problem("1950-02-30", now).value_or(""), HasSubstr("not a calendar date"));
  EXPECT_THAT(birth_date_problem("9999-12-31", now).value_or(""), HasSubstr("in the future"));
  EXPECT_THAT(birth_date_problem("2025-03-05", now).value_or(""), HasSubstr("in the future"));
  EXPECT_THAT(birth_date_problem("03/03/1950", now).value_or(""), HasSubstr("YYYY-MM-DD"));
}

TEST(BirthDate, TodayIsTheLatestCalendarDayOnEarth) {
  // 10:00 UTC: already 00:00 of the next day at UTC+14.
  const std::int64_t morning = at("2025-03-03") + 9 * kHour;
  const std::int64_t later = at("2025-03-03") + 10 * kHour;
  EXPECT_THAT(birth_date_problem("2025-03-04", morning).value_or(""), HasSubstr("in the future"));
  EXPECT_EQ(birth_date_problem("2025-03-04", later), std::nullopt);
}

TEST(Format, DaysAndStampsThroughChrono) {
  EXPECT_EQ(format_date(at("2024-02-29")), "2024-02-29");
  EXPECT_EQ(format_date(at("1948-05-14") + 5 * kHour), "1948-05-14");
  EXPECT_EQ(format_date(-1), "1969-12-31");
  EXPECT_EQ(day_start(-1), -86'400 * kNsPerSecond);
  EXPECT_EQ(day_start(at("2025-03-03") + 5 * kHour), at("2025-03-03"));
  EXPECT_EQ(format_utc(at("2025-03-03") + 3'723'004'000'000), "2025-03-03T01:02:03.004Z");
  EXPECT_EQ(format_utc(at("1948-05-14") + 3'723'004'000'000), "1948-05-14T01:02:03.004Z");
  EXPECT_EQ(format_utc(0), "");
}

}  // namespace
}  // namespace rehab::prescription
