#include "device/core/civil_zone.hpp"

#include <cstdio>
#include <cstdlib>
#include <exception>

#include <date/tz.h>

namespace rehab {

namespace {
namespace ch = std::chrono;

const date::time_zone* tz(const void* z) { return static_cast<const date::time_zone*>(z); }

ch::sys_time<ch::nanoseconds> instant(std::int64_t t) { return ch::sys_time<ch::nanoseconds>{ch::nanoseconds{t}}; }
}  // namespace

std::string civil_date_text(ch::sys_days d) {
  const ch::year_month_day ymd{d};
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(ymd.year()), static_cast<unsigned>(ymd.month()),
                static_cast<unsigned>(ymd.day()));
  return buf;
}

Result<TimeZone> TimeZone::named(std::string_view name, std::string_view field) {
  const std::string shown(name.substr(0, 64));
  const std::string what = std::string(field) + ": '" + shown + "'";
  if (name.empty()) return error(std::string(field) + ": empty, expected an IANA time zone name (e.g. Europe/Rome)");
  if (name.size() > 64) return error(what + "... is longer than an IANA time zone name (64 characters at most)");
  try {
    const date::time_zone* z = date::locate_zone(name);
    return TimeZone(z, std::string(name));
  } catch (const std::exception&) {
    // date/tz throws for an unknown name or an unreadable tzdata: both are
    // "this name cannot be used here".
    return error(what + " is not an IANA time zone name known to this host's tzdata (e.g. Europe/Rome, UTC)");
  }
}

TimeZone TimeZone::host() {
  try {
    const date::time_zone* z = date::current_zone();
    return TimeZone(z, std::string(z->name()));
  } catch (const std::exception&) {
    return TimeZone{};
  }
}

std::int32_t TimeZone::offset_seconds(std::int64_t t_utc_ns) const noexcept {
  if (zone_ == nullptr) return 0;
  try {
    return static_cast<std::int32_t>(tz(zone_)->get_info(ch::floor<ch::seconds>(instant(t_utc_ns))).offset.count());
  } catch (const std::exception&) {
    return 0;  // not reached for a located zone; noexcept kept honest
  }
}

ch::sys_days TimeZone::local_day_of(std::int64_t t_utc_ns) const noexcept {
  const auto local = instant(t_utc_ns) + ch::seconds{offset_seconds(t_utc_ns)};
  return ch::floor<ch::days>(local);
}

std::int64_t TimeZone::day_start_utc_ns(ch::sys_days d) const noexcept {
  const std::int64_t midnight = ch::duration_cast<ch::nanoseconds>(d.time_since_epoch()).count();
  if (zone_ == nullptr) return midnight;
  try {
    const date::local_seconds lm{ch::duration_cast<ch::seconds>(d.time_since_epoch())};
    const auto info = tz(zone_)->get_info(lm);
    ch::sys_seconds start;
    switch (info.result) {
      case date::local_info::unique:
      case date::local_info::ambiguous:  // the earlier of the two midnights
        start = ch::sys_seconds{lm.time_since_epoch() - info.first.offset};
        break;
      case date::local_info::nonexistent:  // 00:00 skipped: the day begins at the jump
      default:
        start = info.second.begin;
        break;
    }
    return ch::duration_cast<ch::nanoseconds>(start.time_since_epoch()).count();
  } catch (const std::exception&) {
    return midnight;
  }
}

std::string TimeZone::format_local(std::int64_t t_utc_ns, bool milliseconds) const {
  if (t_utc_ns == 0) return "";
  const std::int32_t off = offset_seconds(t_utc_ns);
  const auto local = instant(t_utc_ns) + ch::seconds{off};
  const auto day = ch::floor<ch::days>(local);
  const ch::hh_mm_ss<ch::milliseconds> tod{ch::floor<ch::milliseconds>(local - day)};
  const int a = off < 0 ? -off : off;
  char frac[8] = "";
  if (milliseconds) std::snprintf(frac, sizeof frac, ".%03d", static_cast<int>(tod.subseconds().count()));
  char buf[64];
  std::snprintf(buf, sizeof buf, "%sT%02d:%02d:%02d%s%c%02d:%02d", civil_date_text(day).c_str(),
                static_cast<int>(tod.hours().count()), static_cast<int>(tod.minutes().count()),
                static_cast<int>(tod.seconds().count()), frac, off < 0 ? '-' : '+', a / 3600, (a % 3600) / 60);
  return buf;
}

std::string TimeZone::format_local_date(std::int64_t t_utc_ns) const {
  return civil_date_text(local_day_of(t_utc_ns));
}

}  // namespace rehab
