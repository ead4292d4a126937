#pragma once
// rehab::review: remote review of recorded sessions (library behind rehab-review).
//
// Every query returns JSON in SI units with the unit named next to the value
// (rehab-review prints it as text in mm / deg, or as-is with --json). Exports
// and reports write to "<file>.partial" and rename on success, so a failed
// export never leaves a truncated file; they are created owner-only (0600)
// whatever the umask, since they hold patient data (files::AtomicFile). The
// store is only read.
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/recording/store.hpp"
#include "device/core/civil_zone.hpp"

namespace rehab::review {

// Error categories, mapped to the CLI's exit codes.
// The values are rehab-review's exit codes (kUsage: EX_USAGE, device/cli/options.hpp).
enum class ErrorKind { kUsage = 64, kNotFound = 2, kDatabase = 3, kOutput = 4 };

struct ReviewError {
  ErrorKind kind;
  std::string message;  // one line
};
template <class T>
using ReviewResult = Expected<T, ReviewError>;

// "SESSION" or "DEVICE/SESSION"; device narrows an ambiguous id.
ReviewResult<recording::SessionInfo> resolve_session(recording::SessionStore& store, const std::string& spec,
                                                     const std::optional<std::string>& device = {});

// Dates: "YYYY-MM-DD" (UTC midnight) or "YYYY-MM-DDTHH:MM:SSZ". end_of_day: for --to,
// a plain date includes the whole day.
ReviewResult<std::int64_t> parse_date(const std::string& text, bool end_of_day);
std::string format_utc(std::int64_t utc_ns);  // ISO 8601, seconds

// The dates and times shown to people in reports (trend axes, tables) are
// in the zone the caller passes: the clinic passes the patient's zone (else
// its own), rehab-review UTC. In UTC a time reads "YYYY-MM-DDTHH:MM:SSZ",
// elsewhere with its offset ("2026-03-29T09:30:00+02:00").
std::string format_shown(std::int64_t utc_ns, const TimeZone& zone);
// The day of utc_ns in zone, "YYYY-MM-DD".
std::string format_day(std::int64_t utc_ns, const TimeZone& zone = {});

// The software's version (the project's version from CMake), as a report
// footer names it.
const char* software_version() noexcept;

// JSON of the metrics with units for the device model.
nlohmann::json metrics_json(const metrics::MovementMetrics& m, recording::DeviceModel model);
nlohmann::json session_json(const recording::SessionInfo& s);

ReviewResult<nlohmann::json> list_sessions(recording::SessionStore& store, const recording::SessionFilter& filter);

// One page of the sessions a filter selects, newest first, each with its
// session-level metrics (metrics_json, from the stored summaries or
// computed as show_session does): {"sessions": [session_json + "metrics",
// "metrics_source"], "total", "offset", "limit"}. limit 1..kMaxPageLimit.
inline constexpr std::size_t kMaxPageLimit = 200;
struct Page {
  std::size_t offset = 0;
  std::size_t limit = 50;
};
ReviewResult<nlohmann::json> session_page(recording::SessionStore& store, const recording::SessionFilter& filter,
                                          const Page& page);

// Which of a patient's sessions a trend covers: those started in [from, to)
// and of them the most recent max_sessions (0: all), oldest first.
struct TrendOptions {
  std::optional<std::int64_t> from_utc_ns;
  std::optional<std::int64_t> to_utc_ns;
  std::size_t max_sessions = 0;
};
struct TrendSelection {
  std::vector<recording::SessionInfo> sessions;  // oldest first
  std::size_t total = 0;                         // matching before max_sessions
};
// kNotFound when the patient has no session in the range.
ReviewResult<TrendSelection> select_trend(recording::SessionStore& store, const std::string& patient_id,
                                          const TrendOptions& options);
ReviewResult<nlohmann::json> show_session(recording::SessionStore& store, const recording::SessionInfo& s);
ReviewResult<nlohmann::json> compare_sessions(recording::SessionStore& store, const recording::SessionInfo& a,
                                              const recording::SessionInfo& b);
// {"patient_id", "sessions": [...], "total": sessions matching before max_sessions}.
ReviewResult<nlohmann::json> patient_trend(recording::SessionStore& store, const std::string& patient_id,
                                           const TrendOptions& options = {});

// Text renderings of the JSON above (what rehab-review prints without --json).
std::string sessions_text(const nlohmann::json& j);
std::string show_text(const nlohmann::json& j);
std::string compare_text(const nlohmann::json& j);
std::string trend_text(const nlohmann::json& j);

// Exports. CSV: one row per state sample, full double precision, header row
// naming units. MCAP: channels /state, /events, /faults, /gaps (the
// platform's DDS types from idl/), /tf (foxglove::FrameTransform), /log
// (foxglove::Log), CDR messages with OMG IDL schemas, zstd chunks; log time
// = sample UTC time (README.md, "Exports"). Returns the messages written.
ReviewResult<std::uint64_t> export_csv(recording::SessionStore& store, const recording::SessionInfo& s,
                                       const std::string& path);
ReviewResult<std::uint64_t> export_mcap(recording::SessionStore& store, const recording::SessionInfo& s,
                                        const std::string& path);

// Self-contained HTML reports (inline SVG and CSS, no scripts, no network;
// a print stylesheet for A4; the footer names software_version()). The
// plots are in the device's display units: ULRR the top view of the handle
// path (mm), joint angles (deg) and the linear joint (mm) on separate axes,
// the interaction force (N); SPINDLE the handle's orientation (rotations
// about base X and Y, deg), joint angles (deg), the handle torques (N m).
// Times and trend-axis dates are in `zone` (named in the footer). The
// *_html functions return the document (the clinic's API serves it),
// report_* write it to a file.
ReviewResult<std::string> session_report_html(recording::SessionStore& store, const recording::SessionInfo& s,
                                              const TimeZone& zone = {});
ReviewResult<std::string> patient_report_html(recording::SessionStore& store, const std::string& patient_id,
                                              const TrendOptions& options = {}, const TimeZone& zone = {});
ReviewResult<void> report_session(recording::SessionStore& store, const recording::SessionInfo& s,
                                  const std::string& path, const TimeZone& zone = {});
ReviewResult<void> report_patient(recording::SessionStore& store, const std::string& patient_id,
                                  const std::string& path, const TimeZone& zone = {});

}  // namespace rehab::review
