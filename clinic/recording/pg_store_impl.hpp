#pragma once
// Internal to PgStore: its connection and caches, and the value conversions
// its statements use, shared by the files that implement it: pg_store.cpp
// (schema, prepared statements, opening), pg_write.cpp (writing a batch),
// pg_read.cpp (queries). Connection, migrations and number formatting are
// rehab::pgsql's (clinic/pgsql/pg.hpp).
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "clinic/pgsql/pg.hpp"
#include "clinic/recording/block_writer.hpp"
#include "clinic/recording/pg_store.hpp"

namespace rehab::recording::pg {

using Opt = std::optional<std::string>;

inline constexpr const char* kSchema = "rehab_recording";
inline constexpr std::int64_t kSamplePage = 8192;  // rows of state_samples per keyset page
inline constexpr std::int64_t kBlockPage = 256;    // sample blocks per keyset page

// Unsigned counters are stored as BIGINT, bit-cast like SqliteStore does.
inline std::int64_t s64(std::uint64_t v) { return static_cast<std::int64_t>(v); }
// NaN (an undefined value) is NULL; everything else exact text.
inline Opt real(double v) { return std::isnan(v) ? Opt() : Opt(pgsql::num(v)); }
// 0 (not set: an open session's end, a running recorder) is NULL.
inline Opt opt_ns(std::int64_t v) { return v ? Opt(std::to_string(v)) : Opt(); }
// {a,b,c}: a double precision[] literal (array elements may be NaN).
inline std::string arr(const Axes& a) {
  return "{" + pgsql::num(a[0]) + "," + pgsql::num(a[1]) + "," + pgsql::num(a[2]) + "}";
}

inline Axes read_arr(const pqxx::field& f) {
  Axes a;
  a.fill(std::numeric_limits<double>::quiet_NaN());
  if (f.is_null()) return a;
  const char* p = f.c_str();
  if (*p == '{') ++p;
  for (double& v : a) {
    char* end = nullptr;
    v = std::strtod(p, &end);
    if (end == p) {
      a.fill(std::numeric_limits<double>::quiet_NaN());  // damaged: NaNs, never garbage
      return a;
    }
    p = end;
    if (*p == ',') ++p;
  }
  return a;
}

inline std::int64_t i64(const pqxx::field& f) { return f.is_null() ? 0 : f.as<std::int64_t>(); }

// A column cursor over one result row (record_columns.hpp).
class PgCols {
 public:
  explicit PgCols(const pqxx::row& r) : r_(r) {}
  std::string text() {
    const auto f = next();
    return f.is_null() ? std::string() : f.as<std::string>();
  }
  std::int64_t i64() { return pg::i64(next()); }
  std::uint64_t u64() { return static_cast<std::uint64_t>(i64()); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(i64()); }
  std::int32_t i32() { return static_cast<std::int32_t>(i64()); }
  bool boolean() { return next().as<bool>(); }
  double real() {
    const auto f = next();
    return f.is_null() ? std::numeric_limits<double>::quiet_NaN() : pgsql::parse_num(f.c_str());
  }
  Axes metric_axes() { return read_arr(next()); }
  Axes sample_axes() { return read_arr(next()); }

 private:
  pqxx::field next() { return r_[c_++]; }
  const pqxx::row& r_;
  pqxx::row::size_type c_ = 0;
};

}  // namespace rehab::recording::pg

namespace rehab::recording {

struct PgStore::Impl {
  std::unique_ptr<pqxx::connection> conn;
  std::map<SessionIdentity, std::int64_t> refs;                 // session key -> sessions.id
  std::map<std::string, DeviceModel, std::less<>> models;  // device id -> model, for the block policy
  std::string site;
  std::string shown;
  pgsql::Target target;
  PgOptions options;
  SampleFormat format = SampleFormat::kBlocks;
  detail::BlockWriter blocks;
  class BlockRows;  // BlockWriter's row operations in one transaction (pg_write.cpp)
  class Group;      // WriterGroup of this connection (pg_group.cpp)
  std::unique_ptr<Group> group;

  // --- reconnection (pg_store.cpp)
  bool broken = false;  // the connection was lost: the next call reconnects
  std::chrono::steady_clock::time_point next_attempt{};
  std::chrono::milliseconds backoff{0};
  std::uint64_t reconnects = 0;
  std::string last_failure;  // why the connection was lost, for the "reconnecting" errors
  // A write whose COMMIT outcome was lost with the connection: its
  // transaction id, and what it wrote that is not idempotent (samples: each
  // device's last one; gaps), so that a retry after it committed skips them.
  std::optional<std::int64_t> doubt_xid;
  std::map<std::string, DeviceProgress, std::less<>> doubt_progress;
  std::vector<GapRecord> doubt_gaps;
  // What doubtful writes that did commit stored (several if the retries
  // were in doubt too): the next write skips these samples and gaps.
  bool dedupe_next = false;
  std::map<std::string, DeviceProgress, std::less<>> skip_progress;
  std::vector<GapRecord> skip_gaps;
  // Each device's progress as this connection last committed it (exclusive
  // writers and group members): after a reconnect, a device whose stored
  // progress differs was written by another writer meanwhile (lost).
  std::map<std::string, DeviceProgress, std::less<>> committed;
  std::vector<std::string> lost;  // for take_lost_devices

  // Ok when connected (reconnecting first if the connection was lost and
  // the backoff allows); an error naming the cause otherwise.
  Status ensure();
  // After an exception: whether the connection is gone (then marked broken).
  bool lost_connection(const pgsql::Failure& f);
  Status connect_again();
  // The site's recorder lock (exclusive writers exclusively, group members
  // shared); an error naming the holders when another mode holds it.
  Status take_recorder_lock(bool shared, const std::string& member_id = {});
  // Devices this connection committed whose stored progress is not that any more.
  Result<std::vector<std::string>> written_by_others(const std::vector<std::string>& devices);

  // sessions.id of a key, 0 when the session is not stored.
  Result<std::int64_t> ref_of(pqxx::transaction_base& tx, const SessionIdentity& k);
  DeviceModel model_of(pqxx::transaction_base& tx, std::string_view device_id);
  Status write_rows(const WriteBatch& b, pqxx::transaction_base& tx);
};

class PgStore::Impl::Group final : public WriterGroup {
 public:
  static Result<std::unique_ptr<Group>> join(Impl& impl, const PgGroupOptions& options, const std::string& shown);
  ~Group() override = default;
  const std::string& member_id() const noexcept override { return options_.member_id; }
  Result<std::vector<std::string>> heartbeat() override;
  Result<bool> claim(const std::string& device_id) override;
  Status release(const std::string& device_id) override;
  bool holds(std::string_view device_id) const noexcept override { return held_.count(device_id) != 0; }
  Status leave() override;
  // The first device of the batch that this connection does not hold, if any.
  std::optional<std::string> foreign_device(const WriteBatch& b) const;
  // On a new connection: the member lock, the shared recorder lock, the
  // lease and every device held before (those not taken back are lost).
  Status rejoin();

 private:
  Group(Impl& impl, PgGroupOptions options, std::string shown)
      : impl_(impl), options_(std::move(options)), shown_(std::move(shown)) {}
  Impl& impl_;
  PgGroupOptions options_;
  std::string shown_;
  std::set<std::string, std::less<>> held_;
  bool left_ = false;
};

}  // namespace rehab::recording
