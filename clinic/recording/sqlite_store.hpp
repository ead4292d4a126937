#pragma once
// SQLite implementation of SessionStore: one database file per site.
//
// Opening is careful about what is already on disk:
//  1. the file's 100-byte header is read directly; a file that is not a
//     SQLite database is refused and never opened by SQLite;
//  2. the file is then opened read-only and checked: application_id (a
//     RehabLink database, or an empty one), schema version (not newer than
//     this build), and PRAGMA quick_check (or integrity_check);
//  3. only then is it opened read-write and migrated (one transaction per
//     schema version). A file that failed a check is left byte-for-byte untouched.
// A reader opens an older schema as it is and never migrates it: version 1
// (samples in rows, before sample blocks) is read like the current one.
// Settings: WAL journal (a killed process loses at most the uncommitted
// batch, the file stays consistent), synchronous=NORMAL (durable against
// process crashes; an OS crash may lose the last commits, never corrupt),
// foreign_keys=ON, busy_timeout so the writer and readers can share the file.
#include <memory>
#include <string>
#include <vector>

#include "clinic/recording/store.hpp"

struct sqlite3;

namespace rehab::recording {

inline constexpr std::int32_t kSqliteApplicationId = 0x52484C4B;  // "RHLK"
inline constexpr int kSqliteSchemaVersion = 2;

enum class IntegrityCheck {
  kNone,   // header and schema checks only
  kQuick,  // PRAGMA quick_check (O(database size), skips index cross-checks)
  kFull,   // PRAGMA integrity_check
};

struct SqliteOptions {
  bool read_only = false;           // review: never writes, never creates
  bool create_if_missing = true;    // ignored when read_only
  IntegrityCheck check = IntegrityCheck::kQuick;
  int busy_timeout_ms = 5000;
  SampleFormat sample_format = SampleFormat::kBlocks;  // what a writer stores (both are always read)
  // A session's blocks (one per commit) are merged into one block once they
  // hold this many samples, and at the session's end: larger blocks compress
  // better. The merge is part of a batch's transaction.
  std::size_t block_samples = 2000;
  // The one recorder of this file (rehab-recorder): holds an exclusive
  // flock on <path>-recorder.lock for the store's life (the kernel drops it
  // when the process ends, also on kill -9), with its holder written in it;
  // a second exclusive writer is refused naming that holder. Not with read_only.
  bool exclusive = false;
};

// The default site database: $REHAB_DATA_DIR/site.db, else /var/lib/rehablink/site/site.db (device/core/paths.hpp).
std::string default_site_database();

class SqliteStore final : public SessionStore {
 public:
  static Result<std::unique_ptr<SqliteStore>> open(const std::string& path, const SqliteOptions& options = {});
  ~SqliteStore() override;
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;

  Status write(const WriteBatch& batch) override;
  Result<std::vector<SessionInfo>> sessions(const SessionFilter& filter) override;
  Result<std::optional<SessionInfo>> session(const SessionIdentity& key) override;
  Result<std::vector<SessionInfo>> sessions_with_id(const std::string& session_id) override;
  Result<std::vector<BlockRecord>> blocks(const SessionIdentity& key) override;
  Result<std::vector<SessionEventRecord>> events(const SessionIdentity& key) override;
  Result<std::vector<FaultRecord>> faults(const SessionIdentity& key) override;
  Result<std::vector<GapRecord>> gaps(const SessionIdentity& key) override;
  Result<std::vector<SummaryRecord>> summaries(const SessionIdentity& key) override;
  Result<std::optional<DeviceInfoRecord>> device(const std::string& device_id) override;
  Result<std::optional<DeviceProgress>> progress(const std::string& device_id) override;
  Result<std::vector<RunRecord>> runs() override;
  Status for_each_sample(const SessionIdentity& key, const TimeRange& range,
                         const std::function<bool(const StateSample&)>& visit) override;

  int schema_version() const noexcept { return schema_version_; }
  const std::string& path() const noexcept { return path_; }
  // Files whose "other" permissions open() removed (writers only; one line
  // each; the database and its -wal/-shm are 0600 when created here).
  const std::vector<std::string>& restricted_modes() const noexcept { return restricted_modes_; }

 private:
  struct Impl;
  SqliteStore(std::string path, sqlite3* db, int schema_version);
  std::string path_;
  std::vector<std::string> restricted_modes_;
  std::unique_ptr<Impl> impl_;
  int schema_version_ = 0;
  int recorder_lock_fd_ = -1;  // SqliteOptions::exclusive
};

}  // namespace rehab::recording
