#pragma once
// SessionStore: the recorder's storage interface.
//
// One instance is one connection: not thread-safe, use one per thread (the
// recorder's writer and its summariser each open their own). Writes go
// through write(WriteBatch), which is atomic: all of the batch or none of it.
// The interface has no SQL in it: SqliteStore and PgStore (pg_store.hpp)
// implement it (the conformance tests hold both to the same behaviour).
//
// Keys: a session is identified by (device_id, session_id); session ids are
// unique per device, not necessarily across devices.
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "clinic/metrics/movement.hpp"
#include "clinic/recording/records.hpp"
#include "idl/contract/ids.hpp"
#include "device/core/result.hpp"

namespace rehab::recording {

// (device_id, session_id): idl/contract/ids.hpp.
using contract::SessionIdentity;

enum class EndReason : std::int32_t {
  kOpen = 0,       // still running (or the recorder never saw its end)
  kStopped = 1,    // SESSION_EVENT_STOP
  kAborted = 2,    // SESSION_EVENT_ABORT (fault)
};
const char* to_string(EndReason r) noexcept;

// A session as the recorder recorded it (its samples, gaps, end); the store
// keeps the latest snapshot.
struct RecordedSession {
  SessionIdentity key;
  std::string patient_id;
  std::string prescription_id;
  std::uint32_t prescription_version = 0;
  std::int64_t started_utc_ns = 0;
  std::int64_t ended_utc_ns = 0;  // 0 while open
  EndReason end_reason = EndReason::kOpen;
  std::uint32_t blocks_completed = 0;
  std::uint64_t samples_recorded = 0;
  std::uint64_t samples_lost = 0;  // from sequence gaps
  std::uint32_t gaps = 0;
  std::uint64_t first_sequence = 0;
  std::uint64_t last_sequence = 0;
};

struct SessionInfo {
  RecordedSession record;
  DeviceModel model = DeviceModel::kUnknown;  // from the device's DeviceInfo, if seen
};

struct BlockRecord {
  SessionIdentity key;
  std::uint32_t block_index = 0;
  std::int32_t mode = 0;
  std::int64_t started_utc_ns = 0;
  std::int64_t ended_utc_ns = 0;  // 0 while open
  std::uint32_t repetitions = 0;
};

struct GapRecord {
  std::string device_id;
  std::string session_id;  // "" when the device was outside a session
  std::uint64_t first_missing = 0;
  std::uint64_t count = 0;
  std::int64_t before_utc_ns = 0;  // last sample before the gap
  std::int64_t after_utc_ns = 0;   // first sample after it
};

struct SummaryRecord {
  SessionIdentity key;
  metrics::MovementMetrics metrics;  // block_index kWholeSession: session level
  std::int64_t computed_utc_ns = 0;
};

struct DeviceProgress {
  std::string device_id;
  std::uint64_t last_sequence = 0;
  std::int64_t last_seen_utc_ns = 0;
};

// Counters of one recorder process, kept for audit (what was dropped, when).
struct RunRecord {
  std::int64_t run_id = 0;  // the run's start time in UTC ns; unique per process start
  std::int64_t started_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
  std::int64_t stopped_utc_ns = 0;  // 0 while running (or after a crash)
  std::string host;
  std::int64_t pid = 0;
  std::uint64_t samples_received = 0;
  std::uint64_t samples_stored = 0;
  std::uint64_t samples_dropped = 0;  // queue full (backpressure)
  std::uint64_t records_dropped = 0;  // events, faults, ... dropped (queue full)
  std::uint64_t samples_idle = 0;     // outside any session, not stored
  std::uint64_t duplicates = 0;
};

struct WriteBatch {
  std::vector<DeviceInfoRecord> device_infos;
  std::vector<DeviceProgress> device_progress;
  std::vector<RecordedSession> sessions;  // upserts, applied before the rows below
  std::vector<BlockRecord> blocks;      // upserts
  std::vector<StateSample> samples;
  std::vector<SessionEventRecord> events;
  std::vector<FaultRecord> faults;
  std::vector<CommandRecord> commands;
  std::vector<PrescriptionRecord> prescriptions;
  std::vector<GapRecord> gaps;
  std::vector<SummaryRecord> summaries;
  std::optional<RunRecord> run;

  std::size_t rows() const noexcept {
    return device_infos.size() + device_progress.size() + sessions.size() + blocks.size() + samples.size() +
           events.size() + faults.size() + commands.size() + prescriptions.size() + gaps.size() +
           summaries.size() + (run ? 1 : 0);
  }
  bool empty() const noexcept { return rows() == 0; }
  void clear() noexcept;
};

// How a writer stores samples. Readers read both, also mixed in one session.
enum class SampleFormat {
  kBlocks,  // compressed blocks, one per commit and session (sample_block.hpp)
  kRows,    // one row per sample, as before blocks (for comparison and benchmarks)
};

struct TimeRange {
  std::int64_t from_utc_ns = std::numeric_limits<std::int64_t>::min();
  std::int64_t to_utc_ns = std::numeric_limits<std::int64_t>::max();
};

struct SessionFilter {
  std::optional<std::string> patient_id;
  std::optional<std::string> device_id;
  std::optional<std::int64_t> from_utc_ns;  // started >= from
  std::optional<std::int64_t> to_utc_ns;    // started < to
};

// Several recorders writing one database (PgStore opened with
// PgOptions::group): who is alive, and which devices this connection holds.
// A device is written by the one connection that holds its lock; the store
// refuses a batch with rows of a device it does not hold, so two recorders
// never both write one device, whatever their member lists say. Locks die
// with the connection (a killed recorder's are free at once). Same thread
// rules as the store it belongs to.
class WriterGroup {
 public:
  virtual ~WriterGroup() = default;
  virtual const std::string& member_id() const noexcept = 0;
  // Refreshes this member's lease; returns the live members (this one
  // included), sorted: those whose lease has not expired and whose
  // connection is still open.
  virtual Result<std::vector<std::string>> heartbeat() = 0;
  // Takes the device's lock: true when held now, false while another
  // connection holds it.
  virtual Result<bool> claim(const std::string& device_id) = 0;
  virtual Status release(const std::string& device_id) = 0;
  virtual bool holds(std::string_view device_id) const noexcept = 0;
  // Releases every device and ends the membership at once (a clean stop;
  // without it the others notice within the lease).
  virtual Status leave() = 0;
};

class SessionStore {
 public:
  virtual ~SessionStore() = default;
  // Non-null when this store is one of several writers (see WriterGroup).
  virtual WriterGroup* group() noexcept { return nullptr; }
  // Devices whose rows this connection may no longer write as it thought
  // (PgStore after a reconnect: another writer stored samples of them
  // meanwhile, or, in a group, their lock went with the old connection and
  // was not taken back). Returned once each. The writer must forget what
  // it holds of them in memory, uncommitted rows included, and reload them
  // from the store (RecorderCore::discard_device): their samples nobody
  // stored become the next gap, never a second copy.
  virtual std::vector<std::string> take_lost_devices() { return {}; }

  // Atomic. On failure nothing of the batch is stored and the error names the cause.
  virtual Status write(const WriteBatch& batch) = 0;

  // --- reading ---
  virtual Result<std::vector<SessionInfo>> sessions(const SessionFilter& filter) = 0;
  virtual Result<std::optional<SessionInfo>> session(const SessionIdentity& key) = 0;
  // Every session with this id, on any device (ids are unique per device only).
  virtual Result<std::vector<SessionInfo>> sessions_with_id(const std::string& session_id) = 0;
  virtual Result<std::vector<BlockRecord>> blocks(const SessionIdentity& key) = 0;
  virtual Result<std::vector<SessionEventRecord>> events(const SessionIdentity& key) = 0;
  virtual Result<std::vector<FaultRecord>> faults(const SessionIdentity& key) = 0;
  virtual Result<std::vector<GapRecord>> gaps(const SessionIdentity& key) = 0;
  virtual Result<std::vector<SummaryRecord>> summaries(const SessionIdentity& key) = 0;
  virtual Result<std::optional<DeviceInfoRecord>> device(const std::string& device_id) = 0;
  // The device's last stored sequence number and its sample time (what a
  // restarted recorder continues from); none before its first sample.
  virtual Result<std::optional<DeviceProgress>> progress(const std::string& device_id) = 0;
  virtual Result<std::vector<RunRecord>> runs() = 0;
  // Samples of a session with from <= t_utc_ns <= to, in time order, streamed
  // (sessions hold millions). visit returns false to stop early.
  virtual Status for_each_sample(const SessionIdentity& key, const TimeRange& range,
                                 const std::function<bool(const StateSample&)>& visit) = 0;
};

}  // namespace rehab::recording
