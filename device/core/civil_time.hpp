#pragma once
// Calendar dates and UTC time stamps as C++20 <chrono> civil types: the
// platform's one parser of "YYYY-MM-DD" and "YYYY-MM-DDTHH:MM:SSZ".
//
// Days come from std::chrono::year_month_day (checked with .ok(), so only
// days of the proleptic Gregorian calendar pass: 2000-02-29 yes, 1900-02-29
// and 2023-02-29 no) and become instants through sys_days; no epoch-seconds
// arithmetic and no hand-written day algorithms. UTC only, no leap seconds
// (sys_time). libstdc++ 12 has the civil types but not chrono::parse, so
// the digits are read here.
//
// Instants are stored as int64 nanoseconds since 1970-01-01T00:00:00Z,
// which covers 1677-09-21 .. 2262-04-11: utc_ns_of() refuses days outside
// [kFirstNsDay, kLastNsDay] instead of overflowing. Range rules of a field
// (a birth date, a plan's start date) are the caller's.
//
// Header-only, no allocation, every function is thread-safe.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace rehab {

inline constexpr std::chrono::year_month_day kFirstNsDay{std::chrono::year{1678}, std::chrono::January,
                                                         std::chrono::day{1}};
inline constexpr std::chrono::year_month_day kLastNsDay{std::chrono::year{2261}, std::chrono::December,
                                                        std::chrono::day{31}};

namespace civil_detail {
// n ASCII digits of s from `from` -> out; false for anything else.
constexpr bool digits(std::string_view s, std::size_t from, std::size_t n, int& out) noexcept {
  if (from + n > s.size()) return false;
  out = 0;
  for (std::size_t i = from; i < from + n; ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    out = out * 10 + (s[i] - '0');
  }
  return true;
}
}  // namespace civil_detail

// "YYYY-MM-DD" exactly (ten characters, four-digit year 0000..9999, two-digit
// month and day) naming a day that exists; nullopt otherwise.
constexpr std::optional<std::chrono::year_month_day> parse_civil_date(std::string_view s) noexcept {
  if (s.size() != 10 || s[4] != '-' || s[7] != '-') return std::nullopt;
  int y = 0, m = 0, d = 0;
  if (!civil_detail::digits(s, 0, 4, y) || !civil_detail::digits(s, 5, 2, m) || !civil_detail::digits(s, 8, 2, d))
    return std::nullopt;
  const std::chrono::year_month_day ymd{std::chrono::year{y}, std::chrono::month{static_cast<unsigned>(m)},
                                        std::chrono::day{static_cast<unsigned>(d)}};
  if (!ymd.ok()) return std::nullopt;
  return ymd;
}

// "YYYY-MM-DDTHH:MM:SSZ" exactly (hours 00..23, minutes and seconds 00..59)
// -> that instant; nullopt otherwise.
inline std::optional<std::chrono::sys_seconds> parse_utc_seconds(std::string_view s) noexcept {
  if (s.size() != 20 || s[10] != 'T' || s[13] != ':' || s[16] != ':' || s[19] != 'Z') return std::nullopt;
  const auto day = parse_civil_date(s.substr(0, 10));
  if (!day) return std::nullopt;
  int h = 0, mi = 0, sec = 0;
  if (!civil_detail::digits(s, 11, 2, h) || !civil_detail::digits(s, 14, 2, mi) ||
      !civil_detail::digits(s, 17, 2, sec))
    return std::nullopt;
  if (h > 23 || mi > 59 || sec > 59) return std::nullopt;
  return std::chrono::sys_days{*day} + std::chrono::hours{h} + std::chrono::minutes{mi} + std::chrono::seconds{sec};
}

// 00:00 UTC of d in ns since 1970; nullopt for a day that is not ok() or
// lies outside [kFirstNsDay, kLastNsDay].
inline std::optional<std::int64_t> utc_ns_of(std::chrono::year_month_day d) noexcept {
  if (!d.ok() || d < kFirstNsDay || d > kLastNsDay) return std::nullopt;
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::sys_days{d}.time_since_epoch()).count();
}

// An instant in ns since 1970; nullopt outside the days utc_ns_of() takes.
inline std::optional<std::int64_t> utc_ns_of(std::chrono::sys_seconds t) noexcept {
  const auto day = std::chrono::floor<std::chrono::days>(t);
  if (!utc_ns_of(std::chrono::year_month_day{day})) return std::nullopt;
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}

// The UTC calendar day containing t (ns since 1970; any int64).
inline std::chrono::sys_days utc_day_of(std::int64_t t_utc_ns) noexcept {
  return std::chrono::floor<std::chrono::days>(std::chrono::sys_time<std::chrono::nanoseconds>{
      std::chrono::nanoseconds{t_utc_ns}});
}

}  // namespace rehab
