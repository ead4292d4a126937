#pragma once
// rehab::review: remote review of recorded sessions (library behind rehab-review).
//
// Every query returns JSON in SI units with the unit named next to the value
// (rehab-review prints it as text in mm / deg, or as-is with --json). Exports
// and reports write to "<file>.partial" and rename on success, so a failed
// export never leaves a truncated file. The store is only read.
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "clinic/recording/store.hpp"

namespace rehab::review {

// Error categories, mapped to the CLI's exit codes.
enum class ErrorKind { kUsage = 1, kNotFound = 2, kDatabase = 3, kOutput = 4 };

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

// JSON of the metrics with units for the device model.
nlohmann::json metrics_json(const metrics::MovementMetrics& m, recording::DeviceModel model);
nlohmann::json session_json(const recording::SessionInfo& s);

ReviewResult<nlohmann::json> list_sessions(recording::SessionStore& store, const recording::SessionFilter& filter);
ReviewResult<nlohmann::json> show_session(recording::SessionStore& store, const recording::SessionInfo& s);
ReviewResult<nlohmann::json> compare_sessions(recording::SessionStore& store, const recording::SessionInfo& a,
                                              const recording::SessionInfo& b);
ReviewResult<nlohmann::json> patient_trend(recording::SessionStore& store, const std::string& patient_id);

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

// Self-contained HTML reports (inline SVG, no scripts, no network).
ReviewResult<void> report_session(recording::SessionStore& store, const recording::SessionInfo& s,
                                  const std::string& path);
ReviewResult<void> report_patient(recording::SessionStore& store, const std::string& patient_id,
                                  const std::string& path);

}  // namespace rehab::review
