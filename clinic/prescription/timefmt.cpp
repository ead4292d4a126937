#include "clinic/prescription/timefmt.hpp"

#include <cstdio>

namespace rehab::prescription {

namespace {
namespace ch = std::chrono;

constexpr ch::year_month_day kFirstPlanDay{ch::year{1970}, ch::January, ch::day{1}};

std::string ymd_text(const ch::year_month_day& d) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(d.year()), static_cast<unsigned>(d.month()),
                static_cast<unsigned>(d.day()));
  return buf;
}
}  // namespace

std::optional<std::int64_t> parse_date(std::string_view s) noexcept {
  const auto d = parse_civil_date(s);
  if (!d || *d < kFirstPlanDay) return std::nullopt;
  return utc_ns_of(*d);  // nullopt after kLastNsDay
}

std::optional<std::string> birth_date_problem(std::string_view s, std::int64_t now_utc_ns) {
  const std::string shown(s.substr(0, 32));
  const auto d = parse_civil_date(s);
  if (!d) return "birth_date '" + shown + "' is not a calendar date (YYYY-MM-DD)";
  if (*d < kFirstBirthDate) return "birth_date '" + shown + "' is before " + ymd_text(kFirstBirthDate);
  const ch::year_month_day today{utc_day_of(now_utc_ns + 14 * 3600 * kNsPerSecond)};
  if (*d > today) return "birth_date '" + shown + "' is in the future (today is " + ymd_text(today) + ")";
  return std::nullopt;
}

std::string format_date(std::int64_t t_utc_ns) { return ymd_text(ch::year_month_day{utc_day_of(t_utc_ns)}); }

std::string format_utc(std::int64_t t_utc_ns) {
  if (t_utc_ns == 0) return "";
  const ch::sys_time<ch::nanoseconds> t{ch::nanoseconds{t_utc_ns}};
  const auto day = utc_day_of(t_utc_ns);
  const ch::hh_mm_ss<ch::milliseconds> tod{ch::floor<ch::milliseconds>(t - day)};
  char buf[48];
  std::snprintf(buf, sizeof buf, "%sT%02d:%02d:%02d.%03dZ", ymd_text(ch::year_month_day{day}).c_str(),
                static_cast<int>(tod.hours().count()), static_cast<int>(tod.minutes().count()),
                static_cast<int>(tod.seconds().count()), static_cast<int>(tod.subseconds().count()));
  return buf;
}

}  // namespace rehab::prescription
