// Local days and offsets from the system tzdata: a zone without DST east of
// Greenwich, one with DST west of it on both of its change days, and names
// that are refused.
#include "device/core/civil_zone.hpp"

#include <gtest/gtest.h>

namespace rehab {
namespace {
namespace ch = std::chrono;

std::int64_t at(std::string_view utc) {
  const auto t = parse_utc_seconds(utc);
  EXPECT_TRUE(t.has_value()) << utc;
  return ch::duration_cast<ch::nanoseconds>(t.value_or(ch::sys_seconds{}).time_since_epoch()).count();
}
ch::sys_days day(int y, unsigned m, unsigned d) { return ch::sys_days{ch::year{y} / m / d}; }
constexpr std::int64_t kHour = 3600LL * 1'000'000'000LL;

TEST(CivilZone, BrisbaneMorningIsTheLocalDayNotThePreviousUtcDay) {
  const auto z = TimeZone::named("Australia/Brisbane");
  ASSERT_TRUE(z) << z.error().message;
  // 08:30 in Brisbane on 2026-03-10 is 22:30 UTC on 2026-03-09.
  const std::int64_t t = at("2026-03-09T22:30:00Z");
  EXPECT_EQ(z->local_day_of(t), day(2026, 3, 10));
  EXPECT_EQ(utc_day_of(t), day(2026, 3, 9));
  EXPECT_EQ(z->offset_seconds(t), 10 * 3600);
  EXPECT_EQ(z->format_local(t), "2026-03-10T08:30:00+10:00");
  EXPECT_EQ(z->format_local_date(t), "2026-03-10");
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 3, 10)), at("2026-03-09T14:00:00Z"));
}

TEST(CivilZone, LosAngelesDaysAcrossBothDstChangesHaveTheirRealLength) {
  const auto z = TimeZone::named("America/Los_Angeles");
  ASSERT_TRUE(z) << z.error().message;
  // 2026-03-08: clocks go 02:00 PST -> 03:00 PDT, the day has 23 hours.
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 3, 8)), at("2026-03-08T08:00:00Z"));
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 3, 9)) - z->day_start_utc_ns(day(2026, 3, 8)), 23 * kHour);
  // 2026-11-01: clocks go 02:00 PDT -> 01:00 PST, the day has 25 hours.
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 11, 1)), at("2026-11-01T07:00:00Z"));
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 11, 2)) - z->day_start_utc_ns(day(2026, 11, 1)), 25 * kHour);
  // 23:30 local on 2026-11-01 is 07:30 UTC the next day: still Nov 1st.
  const std::int64_t late = at("2026-11-02T07:30:00Z");
  EXPECT_EQ(z->local_day_of(late), day(2026, 11, 1));
  EXPECT_EQ(z->format_local(late), "2026-11-01T23:30:00-08:00");
  EXPECT_EQ(z->format_local(at("2026-03-08T17:00:00Z")), "2026-03-08T10:00:00-07:00");
}

TEST(CivilZone, MidnightThatDoesNotExistStartsTheDayAtTheJump) {
  // Santiago moves its clocks at 24:00 -> 01:00 in September: 2026-09-06 starts at 01:00 -03.
  const auto z = TimeZone::named("America/Santiago");
  ASSERT_TRUE(z) << z.error().message;
  EXPECT_EQ(z->day_start_utc_ns(day(2026, 9, 6)), at("2026-09-06T04:00:00Z"));
  EXPECT_EQ(z->local_day_of(at("2026-09-06T04:00:00Z")), day(2026, 9, 6));
}

TEST(CivilZone, UnknownNamesAreRefusedNamingTheField) {
  for (const char* bad : {"Mars/Olympus", "Europe/Rom", "../../etc/passwd", "utc+2"}) {
    const auto z = TimeZone::named(bad, "patient time_zone");
    ASSERT_FALSE(z) << bad;
    EXPECT_NE(z.error().message.find("patient time_zone: '"), std::string::npos) << z.error().message;
    EXPECT_NE(z.error().message.find("not an IANA time zone name"), std::string::npos) << z.error().message;
  }
  EXPECT_FALSE(TimeZone::named(""));
  EXPECT_FALSE(TimeZone::named(std::string(100, 'A')));
}

TEST(CivilZone, UtcIsTheDefaultAndFormatsWithAZeroOffset) {
  const TimeZone utc;
  EXPECT_EQ(utc.name(), "UTC");
  EXPECT_EQ(utc.format_local(at("2026-03-29T09:30:00Z"), true), "2026-03-29T09:30:00.000+00:00");
  EXPECT_EQ(utc.format_local(0), "");
  const auto named = TimeZone::named("UTC");
  ASSERT_TRUE(named);
  EXPECT_EQ(named->local_day_of(at("2026-03-29T23:59:59Z")), day(2026, 3, 29));
  EXPECT_FALSE(TimeZone::host().name().empty());
}

}  // namespace
}  // namespace rehab
