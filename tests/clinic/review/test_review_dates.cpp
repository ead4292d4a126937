// rehab-review's --from/--to dates: calendar days only (the <chrono> civil
// parser), no silent roll-over of impossible days into the next month.
#include <gtest/gtest.h>

#include "clinic/review/review.hpp"

namespace rehab::review {
namespace {

constexpr std::int64_t kNsPerDay = 86'400LL * 1'000'000'000;

TEST(ReviewDateRange, ImpossibleDaysAreRefusedNotRolledOver) {
  for (const char* bad : {"2023-02-29", "2023-02-31", "2025-04-31", "1900-02-29", "2025-10-09T24:00:00Z",
                          "2025-10-09T23:59:60Z", "2025-10-32", "2025-1-09", "9999-12-31"}) {
    auto r = parse_date(bad, false);
    EXPECT_FALSE(r) << bad << " -> " << (r ? std::to_string(*r) : "");
    if (!r) {
      EXPECT_EQ(r.error().kind, ErrorKind::kUsage);
      EXPECT_NE(r.error().message.find(bad), std::string::npos) << r.error().message;
    }
  }
}

TEST(ReviewDateRange, LeapDaysCenturiesAndTheWholeLastDay) {
  EXPECT_EQ(*parse_date("2000-02-29", false), 951'782'400LL * 1'000'000'000);
  EXPECT_EQ(*parse_date("2024-02-29", true), *parse_date("2024-03-01", false));
  EXPECT_EQ(*parse_date("1969-12-31", false), -kNsPerDay);
  EXPECT_EQ(*parse_date("1948-05-14", true) - *parse_date("1948-05-14", false), kNsPerDay);
  EXPECT_EQ(*parse_date("2025-10-09T00:00:00Z", false), *parse_date("2025-10-09", false));
  EXPECT_EQ(format_utc(*parse_date("1948-05-14T12:34:56Z", false)), "1948-05-14T12:34:56Z");
}

}  // namespace
}  // namespace rehab::review
