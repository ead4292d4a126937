#pragma once
// Calendar dates and ISO 8601 time stamps for plan files and displays (UTC).
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace rehab::prescription {

inline constexpr std::int64_t kNsPerSecond = 1'000'000'000;
inline constexpr std::int64_t kNsPerDay = 86'400 * kNsPerSecond;

// "YYYY-MM-DD" (years 1970..2261, real calendar days) -> 00:00 UTC of that day.
// Later years are refused: their nanoseconds overflow int64 (April 2262).
std::optional<std::int64_t> parse_date(std::string_view s) noexcept;
// 00:00 UTC of the day containing t -> "YYYY-MM-DD".
std::string format_date(std::int64_t t_utc_ns);
// "YYYY-MM-DDTHH:MM:SS.mmmZ"; "" for 0.
std::string format_utc(std::int64_t t_utc_ns);
// Start of the UTC day containing t.
inline std::int64_t day_start(std::int64_t t_utc_ns) noexcept {
  std::int64_t d = t_utc_ns / kNsPerDay;
  if (t_utc_ns < 0 && d * kNsPerDay != t_utc_ns) --d;
  return d * kNsPerDay;
}

}  // namespace rehab::prescription
