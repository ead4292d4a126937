#pragma once
// Recorder: bounded ingestion queue + batch writer + summariser.
//
// The DDS subscriber process (services/recorder) converts each DDS sample to
// a record of records.hpp and calls push(); everything else happens here.
//
// Threads: push() may be called from any number of threads. It takes a
// mutex for the length of one slot copy, never blocks on I/O and never
// allocates for a StateSample (the ring is preallocated). One writer thread
// drains the queue into RecorderCore and commits a batch (one transaction)
// whenever max_batch_rows are collected or flush_interval has passed since the
// oldest uncommitted record arrived (push(), not when the writer took it:
// the writer's wake-ups, late under CPU load, do not add to the interval):
// with the default 50 ms a kill -9 loses at most the queue plus one batch
// interval (well under 200 ms at the target load).
// A summariser thread, with its own store connection, computes block and
// session metrics after they end and reports them through the callback.
//
// Several recorders, one database: when the store is one of a group of
// writers (SessionStore::group(), PgStore with PgOptions::group), each
// recorder records only the devices that rendezvous hashing over the live
// members gives it; push() drops (and counts) the others' records without
// queueing them. Every membership_interval the writer thread refreshes its
// lease, takes the devices newly its own (claim: the device's lock; then the
// core reloads its last committed sequence and open session, so the samples
// nobody stored during the hand-over are a gap of the same session row) and
// hands on the ones that are no longer (after the batch with their last
// queued rows is committed). stop() leaves the group: its devices move at
// the others' next membership refresh.
//
// A lost database connection (PgStore reconnects on its own, with backoff)
// is a store refusing batches, as below: nothing committed is lost, the
// batch and the queue keep what arrives within their bounds, and what they
// cannot hold is dropped at push() and stored as gaps once writing resumes.
// A device another writer stored meanwhile is forgotten and reloaded
// (handle_lost_devices), so nothing is stored twice.
//
// Backpressure: the queue holds at most sample_capacity samples plus
// record_reserve other records (events, faults: rarer and more valuable, so
// they have room of their own). When full, push() refuses and counts; what is
// refused from the sample stream also appears as a sequence gap in the store.
// When the store refuses a batch (disk full, I/O error) the batch is kept and
// retried; while it exceeds max_pending_rows the writer stops draining the
// queue, so memory stays bounded and the queue's drop counters grow instead.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <span>
#include <thread>
#include <variant>
#include <vector>

#include "clinic/recording/recorder_core.hpp"
#include "clinic/recording/store.hpp"

namespace rehab::recording {

struct RecorderOptions {
  std::size_t sample_capacity = std::size_t{1} << 18;  // ~2.6 s of 100 devices at 1 kHz
  std::size_t record_reserve = 4096;
  std::chrono::milliseconds flush_interval{50};
  std::size_t max_batch_rows = 20000;
  std::size_t max_pending_rows = 200000;
  std::chrono::milliseconds retry_backoff{200};
  // stop() gives up on a store that keeps refusing this long after it was
  // called (a write already blocked on a cut network first runs into the
  // store's own timeouts: PgStore's 20 s).
  std::chrono::milliseconds stop_timeout{5000};
  bool summaries = true;
  // Ended sessions still take samples stamped before their end for this long
  // (state and events travel on different topics); then their summary is made.
  std::chrono::milliseconds late_sample_grace{1000};
  metrics::MetricOptions metric_options;
  // With a store of several writers (SessionStore::group()): how often the
  // membership is refreshed and the devices re-assigned (rendezvous hashing
  // of the device id over the live members, shard.hpp).
  std::chrono::milliseconds membership_interval{500};
};

struct RecorderStats {
  std::uint64_t samples_accepted = 0;
  std::uint64_t samples_dropped = 0;  // queue full
  std::uint64_t records_accepted = 0;
  std::uint64_t records_dropped = 0;  // queue full (events, faults, commands, ...)
  std::size_t queue_depth = 0;
  std::size_t queue_high_water = 0;
  std::uint64_t batches_written = 0;
  std::uint64_t write_failures = 0;
  std::uint64_t summaries_written = 0;
  std::uint64_t summary_failures = 0;
  CoreCounters core;  // samples stored (samples_batched), gaps, lost, idle, duplicates ...
  // Several writers (SessionStore::group()): records of devices another
  // recorder records (not queued, not lost), the devices held, the live
  // members last seen, and hand-overs (devices taken over / handed on).
  std::uint64_t samples_not_owned = 0;
  std::uint64_t records_not_owned = 0;
  std::size_t devices_held = 0;
  std::size_t members = 0;
  std::uint64_t devices_claimed = 0;
  std::uint64_t devices_released = 0;
  // After the store reconnected (SessionStore::take_lost_devices): devices
  // another writer stored meanwhile, and the rows of them this recorder held
  // uncommitted and dropped: samples (in the device's next gap), and events
  // and faults only when the device went to another recorder for good
  // (otherwise stored once it is claimed back).
  std::uint64_t devices_lost = 0;
  std::uint64_t samples_discarded = 0;
  std::uint64_t records_discarded = 0;
  std::string last_error;
};

// The newest sample of a device that the store holds: what the last
// committed batch carried for it (WriteBatch::device_progress: sequence and
// device time), and when that batch was committed (this host's clock).
struct StoredProgress : DeviceProgress {
  std::int64_t stored_utc_ns = 0;
};

class Recorder {
 public:
  using StoreFactory = std::function<Result<std::unique_ptr<SessionStore>>()>;
  // Called on the summariser thread once a session's summaries are stored.
  using SummaryCallback = std::function<void(const SessionInfo&, const std::vector<SummaryRecord>&)>;

  // Opens the writer's store (and, lazily, the summariser's) through factory.
  static Result<std::unique_ptr<Recorder>> start(StoreFactory factory, RecorderOptions options = {},
                                                 SummaryCallback on_summary = {});
  ~Recorder();  // stop()
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Producer side: thread-safe; false when the queue was full (counted).
  bool push(const StateSample& s) noexcept;
  // Several samples (a DDS batch) under one lock: what push(s) does for each,
  // in order. Returns how many were accepted (the others counted as dropped).
  std::size_t push(std::span<const StateSample> samples) noexcept;
  bool push(SessionEventRecord e);
  bool push(FaultRecord f);
  bool push(CommandRecord c);
  bool push(PrescriptionRecord p);
  bool push(DeviceInfoRecord d);

  // Blocks until every record accepted before the call is committed (or timeout).
  bool flush(std::chrono::milliseconds timeout);
  // Blocks until the summariser has no work left (or timeout).
  bool wait_summaries(std::chrono::milliseconds timeout);
  // Drains the queue, commits, finishes summaries, closes the run record. Idempotent.
  void stop();

  RecorderStats stats() const;
  // Every device stored since the start, one entry each (by device id).
  // Thread-safe; copies under the stats lock (not for a real-time thread).
  std::vector<StoredProgress> stored_progress() const;

 private:
  using Record = std::variant<StateSample, SessionEventRecord, FaultRecord, CommandRecord, PrescriptionRecord,
                              DeviceInfoRecord>;
  Recorder(std::unique_ptr<SessionStore> store, StoreFactory factory, RecorderOptions options,
           SummaryCallback on_summary);
  template <class T>
  bool push_record(T&& r);
  void writer_loop();
  void summariser_loop();
  bool write_batch(bool final);
  void publish_stats();
  // Group mode: whether a record of this device is queued (under q_mu_);
  // false: not this recorder's, or held back in waiting_ (keep() makes the
  // record to hold back: copied only for a device still waiting).
  template <class Make>
  bool owned_locked(std::string_view device_id, bool sample, const Make& keep) noexcept;
  // Under q_mu_: one record into the ring (stamping the oldest record's
  // arrival when it was empty), or counted as dropped when the ring or the
  // sample budget is full.
  template <class R>
  bool enqueue_locked(R&& r, bool is_sample);
  // Moves a claimed device's held-back records into the queue (under q_mu_).
  void admit_waiting_locked(const std::string& device_id);
  void membership_step();
  void finish_releases();
  // Writer thread: forgets (and drops the uncommitted rows of) the devices
  // the store reports lost after a reconnect.
  void handle_lost_devices();

  RecorderOptions options_;
  StoreFactory factory_;
  SummaryCallback on_summary_;
  std::unique_ptr<SessionStore> store_;
  RecorderCore core_;
  RunRecord run_;

  // Queue (ring of preallocated slots).
  mutable std::mutex q_mu_;
  std::condition_variable q_cv_;
  std::vector<Record> ring_;
  std::size_t head_ = 0, size_ = 0, samples_queued_ = 0;
  std::size_t high_water_ = 0;
  std::uint64_t samples_accepted_ = 0, samples_dropped_ = 0, records_accepted_ = 0, records_dropped_ = 0;
  std::uint64_t accepted_total_ = 0;  // records + samples accepted, for flush()
  // When the queue last went from empty to not empty: the arrival of its
  // oldest record (at most that old), from which the commit interval counts.
  std::chrono::steady_clock::time_point first_queued_{};

  // Commit progress.
  std::mutex done_mu_;
  std::condition_variable done_cv_;
  std::uint64_t committed_total_ = 0;  // popped records whose batch is committed

  // Summariser jobs.
  std::mutex job_mu_;
  std::condition_variable job_cv_;
  std::deque<SummaryJob> jobs_;
  bool job_busy_ = false;

  mutable std::mutex stats_mu_;
  RecorderStats stats_;
  std::map<std::string, StoredProgress> stored_;  // under stats_mu_

  // Group mode (store_->group() != nullptr).
  WriterGroup* group_ = nullptr;
  std::set<std::string, std::less<>> owned_;  // under q_mu_: devices whose records push() takes
  std::set<std::string, std::less<>> seen_;   // under q_mu_: every device pushed (candidates to claim)
  // Under q_mu_: the first records of devices seen for the first time, held
  // until the next membership step decides whose they are (a session's
  // START and first samples arrive before any recorder has claimed a new
  // device; dropping them would lose them without a gap). Bounded per device.
  std::map<std::string, std::vector<Record>, std::less<>> waiting_;
  std::atomic<bool> membership_due_{false};  // a new device: step now, not at the interval
  std::uint64_t samples_not_owned_ = 0, records_not_owned_ = 0;  // under q_mu_
  std::set<std::string> releasing_;            // writer thread: no longer taken, lock still held
  std::uint64_t release_after_ = 0;            // ... until committed_total_ reaches this
  std::vector<std::string> members_;           // writer thread
  std::uint64_t claimed_ = 0, released_ = 0;   // writer thread (copied into stats_)
  // Writer thread: the events, faults, ... of devices lost after a
  // reconnect, replayed once this recorder claims the device again.
  std::map<std::string, RecorderCore::Records> held_back_;

  std::chrono::steady_clock::time_point stop_requested_{};  // written before stopping_ is set
  std::atomic<bool> stopping_{false};
  bool stopped_ = false;
  std::thread writer_, summariser_;
};

}  // namespace rehab::recording
