#pragma once
// Sessions: the recorded sessions and their results, read from the site
// database the recorder writes (SQLite file or PostgreSQL, clinic/recording)
// through the review library (clinic/review), so the API shows what
// `rehab-review` shows, made by the same code:
//   list()          sessions of a patient with their headline metrics (review::session_page)
//   show()          one session's blocks, metrics, events, faults, gaps (review::show_session)
//   report()        its self-contained HTML report (review::session_report_html)
//   trend(), trend_report()   a patient's metrics across sessions (review::patient_trend / patient_report_html)
//
// Access rule (clinic/service/core.hpp): a session is its patient's (the
// patient id the device recorded with it). A therapist sees the sessions of
// the patients they treat; another patient's session, and a session without
// a patient, is answered kNotFound with the message of a missing one and
// audited ("access.denied", entity "session"). Admins and a local console
// see every session.
//
// The site database is opened read-only for each call (a SQLite reader
// opened without a running recorder reads the file as immutable, so a
// connection kept open would not see later sessions); the opener decides
// which checks an open makes (rehab-clinic: all of them until one passed).
// A failed open is kUnavailable with its reason. Nothing here writes it.
//
// Reads are audited ("record.read", entity "session" or "patient", the
// action in the detail): one entry per user, record and action within
// kReadAuditWindowNs, so a console that refreshes does not flood the log.
// At most kMaxConcurrentReports HTML reports are made at once (each reads a
// whole session); one more is kUnavailable (HTTP 503) at once, so reports
// cannot take every HTTP worker from the rest of the API.
//
// Thread safety: every public member is thread-safe; each call has its own
// connection, the clinic's store lock is held only for the access check.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "clinic/recording/store.hpp"
#include "clinic/service/context.hpp"

namespace rehab::clinic {

// Opens a connection to the site database (read-only).
using SiteStoreOpener = std::function<Result<std::unique_ptr<recording::SessionStore>>()>;

struct SessionQuery {
  std::string patient_id;
  std::optional<std::string> device_id;
  std::optional<std::int64_t> from_utc_ns;  // started >= from
  std::optional<std::int64_t> to_utc_ns;    // started < to
  // from/to were plain dates (00:00 UTC of the day, and of the day after
  // for to): they become the patient's local days.
  bool from_is_date = false, to_is_date = false;
  std::size_t offset = 0;
  std::size_t limit = 50;  // 1..kMaxSessionPage
};
inline constexpr std::size_t kMaxSessionPage = 200;

struct TrendQuery {
  std::optional<std::int64_t> from_utc_ns;
  std::optional<std::int64_t> to_utc_ns;
  bool from_is_date = false, to_is_date = false;  // as in SessionQuery
  std::size_t limit = 200;  // the most recent sessions, 1..kMaxTrendSessions
};
inline constexpr std::size_t kMaxTrendSessions = 1000;
inline constexpr std::int64_t kReadAuditWindowNs = 10LL * 60 * 1'000'000'000;  // 10 min
inline constexpr int kMaxConcurrentReports = 2;

class Sessions {
 public:
  explicit Sessions(ServiceContext& c) : c_(c) {}
  Sessions(const Sessions&) = delete;
  Sessions& operator=(const Sessions&) = delete;

  // Set-up: where the site database is. Without it every call is kUnavailable.
  void attach(SiteStoreOpener open);
  bool attached() const;

  Result<nlohmann::json> list(const Principal& p, const SessionQuery& q);
  Result<nlohmann::json> show(const Principal& p, const std::string& device_id, const std::string& session_id);
  Result<std::string> report(const Principal& p, const std::string& device_id, const std::string& session_id);
  // A patient without sessions in the range: {"sessions": [], "total": 0}.
  Result<nlohmann::json> trend(const Principal& p, const std::string& patient_id, const TrendQuery& q);
  // kNotFound when the patient has no session in the range.
  Result<std::string> trend_report(const Principal& p, const std::string& patient_id, const TrendQuery& q);

 private:
  Result<std::unique_ptr<recording::SessionStore>> open() const;
  // The session when p may see it (the access rule above).
  Result<recording::SessionInfo> session(const Principal& p, recording::SessionStore& store,
                                         const std::string& device_id, const std::string& session_id,
                                         const std::string& action);
  // The patient's zone (their own, else the clinic's) when p may see them.
  Result<TimeZone> patient(const Principal& p, const std::string& patient_id, const std::string& action);
  // The zone of a session's patient; the clinic's for an unknown patient.
  TimeZone zone_of(const std::string& patient_id);
  // The audit entry of a successful read (deduplicated, above).
  void audit_read(const Principal& p, const std::string& type, const std::string& id, const std::string& action);
  // A slot for one HTML report, or kUnavailable when kMaxConcurrentReports are being made.
  struct ReportSlot {
    std::atomic<int>* n = nullptr;
    ReportSlot() = default;
    explicit ReportSlot(std::atomic<int>& c) : n(&c) {}
    ReportSlot(ReportSlot&& o) noexcept : n(std::exchange(o.n, nullptr)) {}
    ReportSlot& operator=(ReportSlot&&) = delete;
    ~ReportSlot() {
      if (n) n->fetch_sub(1);
    }
  };
  Result<ReportSlot> report_slot();

  ServiceContext& c_;
  mutable std::mutex m_;
  SiteStoreOpener open_;
  std::map<std::string, std::int64_t> read_audited_;  // "actor|action|id" -> last entry (ns), under m_
  std::atomic<int> reports_{0};
};

}  // namespace rehab::clinic
