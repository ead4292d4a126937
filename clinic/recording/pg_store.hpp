#pragma once
// PostgreSQL implementation of SessionStore, for multi-site clinics: one
// database holds every site; each row carries the site id of its store
// (what one file per site is to SqliteStore). Tables live in the schema
// rehab_recording (the prescription manager's in rehab_clinic, so both can
// share one database).
//
// Same behaviour as SqliteStore (the conformance tests in
// tests/clinic/recording/test_pg_store.cpp hold both to it):
//  - write() is one transaction: all of the batch or nothing; samples go in
//    with COPY inside that transaction. Writers of one site are serialised by
//    a transaction-scoped advisory lock (SQLite's BEGIN IMMEDIATE), except
//    the writers of a group (PgGroupOptions), which hold per-device locks.
//  - the schema is created or migrated on open, one transaction per version
//    (table rehab_recording.schema_version); a schema newer than this build,
//    or a rehab_recording schema with tables but no version, is refused and
//    left untouched.
//  - indexes by patient, device, session id and start time (per site);
//    samples by (session, time).
//  - samples are stored in compressed blocks (sample_block.hpp, table
//    sample_blocks, bytea), one per commit and session, indexed by (session,
//    first time); rows of state_samples (schema version 1, or
//    SampleFormat::kRows) are double precision[3], exact (NaN and infinities
//    kept), and are read together with the blocks. Undefined scalar metrics
//    (NaN) are stored as NULL and read back as NaN.
//
// Target: a libpq URI, postgresql://user@host/db[?site=<id>&...] (see
// clinic/pgsql/uri.hpp); errors name it with its password removed.
//
// Thread safety: one instance is one connection and is not thread-safe; use
// one per thread (the recorder's writer and its summariser open their own).
// Several instances and processes may share one database and one site.
#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "clinic/recording/store.hpp"

namespace rehab::recording {

inline constexpr int kPgSchemaVersion = 3;

// One of several recorders writing one site (rehab-recorder --share-devices).
// Joining takes a session advisory lock named by site and member id (a
// second process with the same id is refused) and registers a lease in
// rehab_recording.recorder_members. Devices are claimed one by one
// (group()->claim: a session advisory lock per site and device); write()
// refuses a batch with rows of a device this connection does not hold, and
// takes no site-wide lock (writers of different devices commit in parallel).
struct PgGroupOptions {
  std::string member_id;                  // unique per site; what rendezvous hashing ranks
  std::chrono::milliseconds lease{3000};  // a member that has not renewed for this long is gone
};

struct PgOptions {
  bool read_only = false;  // review: never writes, never migrates (reads schema version 1 as it is)
  SampleFormat sample_format = SampleFormat::kBlocks;  // what a writer stores (both are always read)
  std::size_t block_samples = 2000;  // a session's blocks are merged at this many samples (SqliteOptions)
  std::optional<PgGroupOptions> group;  // set: one writer of a group (WriterGroup)
  // The one recorder of its site (rehab-recorder without --share-devices):
  // holds the site's recorder lock exclusively (a session advisory lock;
  // group members hold it shared), so a second recorder of the site, or a
  // group member, is refused with a message naming the holder. Not with group.
  bool exclusive = false;
  // After a lost connection, reconnection attempts back off from
  // reconnect_min to reconnect_max (doubling); a call in between fails at
  // once ("reconnecting") without touching the network.
  std::chrono::milliseconds reconnect_min{200};
  std::chrono::milliseconds reconnect_max{5000};
};

// Reconnection (PgStore, writers and readers alike): when the connection
// breaks (server restart, network cut, pg_terminate_backend), the call fails
// naming the cause and nothing of its batch is stored; later calls reconnect
// (with backoff), prepare the statements again and re-establish what the
// connection held: the exclusive site lock, or the group membership and the
// device locks (a device whose lock another writer took meanwhile, or whose
// stored progress is no longer what this connection committed, is reported
// by take_lost_devices()). A write whose COMMIT was sent but whose outcome
// was lost with the connection is resolved on reconnection
// (txid_status): if it committed, the next write skips its samples and gaps
// (the caller repeats the batch with new rows appended), so nothing is stored
// twice.

class PgStore final : public SessionStore {
 public:
  static Result<std::unique_ptr<PgStore>> open(const std::string& uri, const PgOptions& options = {});
  ~PgStore() override;
  PgStore(const PgStore&) = delete;
  PgStore& operator=(const PgStore&) = delete;

  WriterGroup* group() noexcept override;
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

  std::vector<std::string> take_lost_devices() override;

  // Connections made again after a loss (0: the first one still).
  std::uint64_t reconnects() const noexcept;
  // The backend process id of this connection on the server (for tests and
  // logs: pg_terminate_backend); 0 while disconnected.
  int backend_pid() const noexcept;

  int schema_version() const noexcept { return schema_version_; }
  const std::string& site() const noexcept { return site_; }
  // The URI without its password.
  const std::string& shown() const noexcept { return shown_; }

 private:
  struct Impl;  // the connection and the session-ref cache (keeps libpqxx out of this header)
  PgStore();

  std::unique_ptr<Impl> impl_;
  std::string site_;
  std::string shown_;
  int schema_version_ = 0;
};

}  // namespace rehab::recording
