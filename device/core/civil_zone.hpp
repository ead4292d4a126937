#pragma once
// IANA time zones beside the UTC civil dates of civil_time.hpp: which local
// calendar day an instant falls on, where a local day begins and ends in
// UTC (23 or 25 hours across a DST change), and the local time with its
// explicit offset ("2026-03-29T09:30:00+02:00") for what people read.
//
// The rules are the system's tzdata (/usr/share/zoneinfo) read through
// Howard Hinnant's date/tz (libhowardhinnant-date-dev, USE_OS_TZDB): a
// tzdata update changes the answers without a rebuild. Instants are int64
// ns since 1970 UTC as everywhere else; local days are sys_days used as
// plain civil dates (no instant meant).
//
// A TimeZone is a small value (a pointer into the process-wide tzdb, which
// lives until exit) and every member is const and thread-safe. Only
// TimeZone::named() and host() look names up; no member throws.
#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>

#include "device/core/civil_time.hpp"
#include "device/core/result.hpp"

namespace rehab {

class TimeZone {
 public:
  // UTC ("UTC"), always available.
  TimeZone() = default;

  // An IANA name ("Europe/Rome", "Australia/Brisbane", "UTC"). An unknown
  // name is an error naming `field` and the value, e.g. "time_zone:
  // 'Mars/Olympus' is not an IANA time zone name (e.g. Europe/Rome)".
  static Result<TimeZone> named(std::string_view name, std::string_view field = "time_zone");
  // The host's zone (/etc/localtime, TZ is not consulted); UTC when the host
  // names none that tzdata knows.
  static TimeZone host();

  const std::string& name() const noexcept { return name_; }

  // The local calendar day containing t.
  std::chrono::sys_days local_day_of(std::int64_t t_utc_ns) const noexcept;
  // The first instant of local day d (ns since 1970 UTC). A day whose
  // midnight does not exist (a DST jump at 00:00) starts at the jump.
  std::int64_t day_start_utc_ns(std::chrono::sys_days d) const noexcept;
  // UTC offset at t, seconds east of Greenwich (+36000 in Brisbane).
  std::int32_t offset_seconds(std::int64_t t_utc_ns) const noexcept;

  // "YYYY-MM-DDTHH:MM:SS[.mmm]+hh:mm" (RFC 3339 local time with its offset;
  // "+00:00" in UTC); "" for 0, as format_utc() does.
  std::string format_local(std::int64_t t_utc_ns, bool milliseconds = false) const;
  // "YYYY-MM-DD", the local day containing t.
  std::string format_local_date(std::int64_t t_utc_ns) const;

  friend bool operator==(const TimeZone& a, const TimeZone& b) noexcept { return a.zone_ == b.zone_; }

 private:
  TimeZone(const void* zone, std::string name) : zone_(zone), name_(std::move(name)) {}
  const void* zone_ = nullptr;  // const date::time_zone*; nullptr is UTC
  std::string name_ = "UTC";
};

// "YYYY-MM-DD" of a civil day.
std::string civil_date_text(std::chrono::sys_days d);

}  // namespace rehab
