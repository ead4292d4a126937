#pragma once
// Calendar dates and ISO 8601 time stamps for plan files, records and
// displays (UTC), on the <chrono> civil types of device/core/civil_time.hpp.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "device/core/civil_time.hpp"

namespace rehab::prescription {

inline constexpr std::int64_t kNsPerSecond = 1'000'000'000;
inline constexpr std::int64_t kNsPerDay = 86'400 * kNsPerSecond;

// "YYYY-MM-DD", a calendar day of the years 1970..2261 (plan dates; the
// upper end is the last year int64 nanoseconds hold) -> 00:00 UTC of that
// day; nullopt otherwise.
std::optional<std::int64_t> parse_date(std::string_view s) noexcept;

// Birth dates: "YYYY-MM-DD", a calendar day from kFirstBirthDate to today.
// "Today" is the latest calendar day anywhere on earth at now_utc_ns (UTC+14),
// so a date entered just after local midnight east of Greenwich is not "in
// the future". nullopt when the date is acceptable, else what is wrong with
// it (one sentence naming the value and the rule).
inline constexpr std::chrono::year_month_day kFirstBirthDate{std::chrono::year{1900}, std::chrono::January,
                                                             std::chrono::day{1}};
std::optional<std::string> birth_date_problem(std::string_view s, std::int64_t now_utc_ns);

// 00:00 UTC of the day containing t -> "YYYY-MM-DD".
std::string format_date(std::int64_t t_utc_ns);
// "YYYY-MM-DDTHH:MM:SS.mmmZ"; "" for 0.
std::string format_utc(std::int64_t t_utc_ns);
// Start of the UTC day containing t.
inline std::int64_t day_start(std::int64_t t_utc_ns) noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(utc_day_of(t_utc_ns).time_since_epoch()).count();
}

}  // namespace rehab::prescription
