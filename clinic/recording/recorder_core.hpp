#pragma once
// RecorderCore: the recorder's single-threaded logic, without queues or threads.
//
// Feed it records in arrival order; it groups them by session and exercise
// block from the session events, detects sequence gaps per device, and builds
// the next WriteBatch. The threaded Recorder (recorder.hpp) drives it from its
// writer thread; tests drive it directly.
//
// Grouping rules:
//  - A state sample belongs to the session named in its session_id field
//    (DeviceState carries it); samples with an empty session_id are outside any
//    session: counted (samples_idle) but not stored.
//  - A session is opened by its START event or by its first sample, whichever
//    comes first; if the store already has it open (the recorder restarted),
//    it is continued: same row, counters carried on, a recorder_resumed note
//    is logged and the samples missed while down are a gap.
//  - BLOCK_START / BLOCK_END open and close blocks; a block first seen in a
//    sample's block_index with no BLOCK_START is opened at that sample.
//  - STOP / ABORT close the session and its open blocks.
//  - Faults and prescriptions are attached to the device's current session.
// Gaps: every forward jump of a device's sequence_number is stored as a gap
// (first missing, count) and added to the session's samples_lost; a backward
// jump (device restarted its counter) is logged as a note, never silently.
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "clinic/recording/gap_detector.hpp"
#include "clinic/recording/store.hpp"

namespace rehab::recording {

struct CoreCounters {
  std::uint64_t samples_in = 0;
  std::uint64_t samples_batched = 0;  // handed to the store in a batch
  std::uint64_t samples_idle = 0;
  std::uint64_t duplicates = 0;
  std::uint64_t gaps = 0;
  std::uint64_t samples_lost = 0;
  std::uint64_t sequence_resets = 0;
  std::uint64_t sessions_abandoned = 0;  // closed by the recorder: the device restarted without ending them
  std::uint64_t sessions_resumed = 0;
  std::uint64_t store_errors = 0;  // failed look-ups of open sessions
};

// What became complete in the last batch: summaries to compute once it is stored.
struct SummaryJob {
  SessionIdentity key;
  bool session_ended = false;  // true: the whole session (all blocks), else only blocks changed
};

class RecorderCore {
 public:
  // store: used only for look-ups of sessions to continue (read), never written here.
  // late_sample_grace_ns: how long an ended session is kept after its STOP /
  // ABORT so that its last samples, which travel on another topic and may
  // arrive after the event, are still stored (only samples stamped at or
  // before the end count). Its session summary job is issued after the grace.
  explicit RecorderCore(SessionStore& store, std::int64_t late_sample_grace_ns = 0)
      : store_(store), grace_ns_(late_sample_grace_ns) {}

  void on_sample(const StateSample& s);
  void on_event(const SessionEventRecord& e);
  void on_fault(FaultRecord f);
  void on_command(CommandRecord c);
  void on_prescription(PrescriptionRecord p);
  void on_device_info(DeviceInfoRecord d);

  // Rows collected so far (samples, events, ...), held ones included (below),
  // for the flush decision and the pending bound.
  std::size_t pending_rows() const noexcept { return batch_.rows() + held_rows_; }
  // The batch to write now: collected rows plus snapshots of the sessions,
  // blocks and device sequence numbers they changed. Safe to call again after
  // a failed write (snapshots are rebuilt, not appended).
  // A device first seen while the store could not be asked for its stored
  // progress (unreachable) has its samples, session events and faults held,
  // not taken: taken without it, the samples missed since its last stored
  // one would be no gap, its open session a second start, and late copies
  // of stored samples stored again. Each call asks the store again first and
  // takes what is held of every device it now answers for, in arrival order.
  const WriteBatch& prepare_batch();
  // Lets the owner add rows of its own (e.g. the recorder-run counters).
  WriteBatch& mutable_batch() noexcept { return batch_; }
  // Call after the store accepted batch(): clears it, forgets closed sessions,
  // returns the summary jobs now due.
  // now_mono_ns: the caller's monotonic clock (for the late-sample grace).
  std::vector<SummaryJob> batch_written(std::int64_t now_mono_ns = 0);

  // Hand-over between recorders sharing one database (WriterGroup):
  // release_device forgets everything held in memory of the device (its open
  // sessions stay open in the store, for the next owner to continue); call it
  // after the batch holding its last rows was written. adopt_device does the
  // same before this core takes a device over, so that its last committed
  // sequence and open session are reloaded from the store, whoever wrote
  // them: the samples not stored in between become one gap, and the resumed
  // session's note says `why` (e.g. "taken over by recorder B").
  void release_device(const std::string& device_id);
  void adopt_device(const std::string& device_id, std::string why);
  // A device the store can no longer write as this core thought
  // (SessionStore::take_lost_devices: another writer stored it meanwhile):
  // takes its rows out of the pending batch, then adopt_device(why). Its
  // samples and gaps are dropped (nobody stored them: once the device is
  // reloaded they are part of the next gap, never stored twice); its
  // events, faults, commands, prescriptions and device infos are returned,
  // for replay() once the device is this core's to write again (storing
  // them twice changes nothing: they are deduplicated).
  struct Records {
    std::vector<DeviceInfoRecord> device_infos;
    std::vector<SessionEventRecord> events;
    std::vector<FaultRecord> faults;
    std::vector<CommandRecord> commands;
    std::vector<PrescriptionRecord> prescriptions;
    std::size_t size() const noexcept {
      return device_infos.size() + events.size() + faults.size() + commands.size() + prescriptions.size();
    }
  };
  struct Discarded {
    std::size_t samples = 0;  // samples and gap rows dropped
    std::size_t gaps = 0;
    Records records;          // to replay
  };
  Discarded discard_device(const std::string& device_id, std::string why);
  // Feeds records taken out by discard_device again (as on_event() etc., in
  // that order: device infos, events, faults, commands, prescriptions).
  void replay(Records records);

  const CoreCounters& counters() const noexcept { return counters_; }
  std::size_t open_sessions() const noexcept { return sessions_.size(); }
  // Sessions waiting for one more batch to carry their trailing gap.
  bool closing_pending() const noexcept;

 private:
  struct Session {
    RecordedSession record;
    std::map<std::uint32_t, BlockRecord> blocks;  // open or changed since the last batch
    std::set<std::uint32_t> known_blocks;        // every block index seen (also closed ones)
    bool dirty = false;
    bool ended = false;
    bool block_closed = false;
    std::int64_t ended_seen_mono_ns = -1;  // first batch_written after the end
    // Leading-gap check: the START event's state sequence (0: not known) and
    // whether the session's first sample arrived with nothing before it to
    // compare with (the device's first sample, or after a counter reset).
    std::uint64_t start_sequence = 0;
    bool first_unanchored = false;
    std::int64_t start_utc_ns = 0;
    std::int64_t first_sample_utc_ns = 0;
    // Trailing-gap check: the STOP / ABORT event's state sequence (the last
    // sample the device published in the session; 0: not known). Samples
    // after the last one received are lost with nothing behind them to show
    // a jump, so they are recorded as a gap when the session is closed
    // (after the late-sample grace), never left silent.
    std::uint64_t end_sequence = 0;
    std::int64_t last_sample_utc_ns = 0;
    bool closing = false;   // grace over with its tail missing: closes with the next batch
    bool trailed = false;   // that batch's trailing gap is recorded (once, also when it is retried)
  };
  struct Device {
    GapDetector gaps;
    bool loaded = false;  // last sequence fetched from the store
    // Until the first sample after what the store held: a sample at or
    // before the stored one (number and device time) is a late delivery of
    // what another writer (or this one before a restart) already stored: a
    // duplicate, not a counter reset.
    bool resumed = false;
    std::uint64_t stored_sequence = 0;
    std::int64_t stored_t_utc_ns = 0;
    std::string session_id;  // current session ("" outside)
    std::int64_t last_t_utc_ns = 0;
    bool progress_dirty = false;
  };

  Device& device(const std::string& id);
  Session* session(const SessionIdentity& key, std::int64_t t_utc_ns, bool create);
  BlockRecord& block(Session& s, std::uint32_t index, std::int64_t t_utc_ns, std::int32_t mode);
  void note(const SessionIdentity& key, EventKind kind, std::int64_t t_utc_ns, std::uint64_t seq, std::string detail);
  void record_gap(const std::string& device_id, Session* ss, const std::string& session_id, std::uint64_t first_missing,
                  std::uint64_t count, std::int64_t before_utc_ns, std::int64_t after_utc_ns);
  void leading_gap(Session& s, const SessionIdentity& key);
  bool needs_trailing_gap(const Session& s, const std::string& device_id) const;
  void trailing_gap(Session& s, const SessionIdentity& key);

  // The previous sample's device and session: the next sample of the same
  // pair (a DDS batch is a run of one device's samples) finds them without
  // building their ids or searching the maps. Cleared when sessions_ loses an
  // entry (batch_written); devices_ never does.
  struct LastSample {
    DeviceKey device;
    EntityKey session;
    SessionIdentity key;
    Device* dev = nullptr;
    Session* ss = nullptr;  // what session() returned for it (nullptr: look up again)
  };

  // Holds r when its device waits for its stored progress (prepare_batch).
  template <class R>
  bool hold(const R& r, std::string_view device_id);
  void take_held();

  SessionStore& store_;
  std::int64_t grace_ns_ = 0;
  using Held = std::variant<StateSample, SessionEventRecord, FaultRecord>;
  std::map<std::string, std::vector<Held>, std::less<>> held_;  // device -> records in arrival order
  std::size_t held_rows_ = 0;
  LastSample last_;
  std::map<std::string, Device> devices_;
  std::map<SessionIdentity, Session> sessions_;
  std::set<SessionIdentity> closed_;  // cache of sessions known to be closed (not state)
  std::map<std::string, std::string> adopted_;  // device -> why, for the next resumed session's note
  WriteBatch batch_;
  CoreCounters counters_;
};

}  // namespace rehab::recording
