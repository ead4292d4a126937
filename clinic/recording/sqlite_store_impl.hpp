#pragma once
// Internal to SqliteStore: its connection, prepared statements and caches,
// shared by the files that implement it: sqlite_store.cpp (schema, checks
// and opening), sqlite_write.cpp (writing a batch), sqlite_read.cpp
// (queries). Statements and row loops are rehab::sqlite's (clinic/sqlite).
#include <sqlite3.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>

#include "clinic/recording/block_writer.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "clinic/sqlite/sqlite.hpp"

namespace rehab::recording {

using sqlite::Stmt;

inline std::string sqlite_message(sqlite3* db) { return sqlite::failure(db).message; }

// 0 (not set: an open session's end, a running recorder) is stored as NULL.
inline std::optional<std::int64_t> opt_ns(std::int64_t v) {
  return v ? std::optional<std::int64_t>(v) : std::nullopt;
}

// A column cursor over the current row of q (record_columns.hpp).
class SqliteCols {
 public:
  explicit SqliteCols(const Stmt& q) : q_(q) {}
  std::string text() { return q_.text(c_++); }
  std::int64_t i64() { return q_.i64(c_++); }
  std::uint64_t u64() { return q_.u64(c_++); }
  std::uint32_t u32() { return q_.u32(c_++); }
  std::int32_t i32() { return q_.i32(c_++); }
  bool boolean() { return q_.boolean(c_++); }
  double real() { return q_.real(c_++); }
  // Three REAL columns.
  Axes metric_axes() {
    Axes a{};
    for (double& v : a) v = real();
    return a;
  }
  // A blob of three little-endian doubles; a damaged one (wrong size) reads
  // as NaNs, never as garbage numbers.
  Axes sample_axes() {
    Axes a{};
    std::size_t n = 0;
    const void* p = q_.blob(c_++, n);
    if (p != nullptr && n == sizeof(a)) {
      std::memcpy(a.data(), p, sizeof(a));
    } else {
      a.fill(std::numeric_limits<double>::quiet_NaN());
    }
    return a;
  }

 private:
  const Stmt& q_;
  int c_ = 0;
};

struct SqliteStore::Impl final : detail::BlockRows {
  sqlite3* db = nullptr;
  SampleFormat format = SampleFormat::kBlocks;
  std::map<SessionIdentity, std::int64_t> refs;                 // session key -> sessions.id
  std::map<std::string, DeviceModel, std::less<>> models;  // device id -> model, for the block policy
  detail::BlockWriter blocks;
  Stmt select_block, delete_block;
  Stmt upsert_device_info, upsert_progress, ensure_device, upsert_session, session_ref_q, upsert_block, insert_sample,
      insert_sample_block, device_model, insert_event, insert_fault, insert_command, insert_prescription, insert_gap,
      upsert_summary, upsert_run;
  bool prepared = false;
  std::string prepare_error;

  ~Impl() override { sqlite3_close_v2(db); }

  // The write statements, prepared on the first write (a reader never needs them).
  Status prepare();
  Status write(const WriteBatch& b);
  Status step_done(Stmt& s, const char* what);

  // detail::BlockRows
  Result<std::int64_t> session_ref(const SessionIdentity& k) override;
  Result<DeviceModel> model(std::string_view device_id) override;
  Result<std::int64_t> insert(std::int64_t ref, const BlockBounds& b, std::size_t n, const std::string& data) override;
  Result<std::optional<std::string>> data(std::int64_t id) override;
  Status remove(std::int64_t id) override;
};

}  // namespace rehab::recording
