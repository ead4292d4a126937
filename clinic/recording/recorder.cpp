#include "clinic/recording/recorder.hpp"

#include <pthread.h>
#include <unistd.h>

#include <algorithm>
#include <limits>
#include <map>

#include "clinic/recording/shard.hpp"
#include "clinic/recording/summaries.hpp"
#include "device/core/clock.hpp"

namespace rehab::recording {

namespace {
std::string host_name() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "";
  return buf;
}
}  // namespace

Result<std::unique_ptr<Recorder>> Recorder::start(StoreFactory factory, RecorderOptions options,
                                                  SummaryCallback on_summary) {
  if (!factory) return error("recorder: no store factory");
  if (options.sample_capacity == 0 || options.max_batch_rows == 0) return error("recorder: zero queue or batch size");
  if (options.flush_interval.count() <= 0 || options.flush_interval > std::chrono::milliseconds(100)) {
    return error("recorder: flush_interval must be in (0, 100] ms (crash-loss bound)");
  }
  auto store = factory();
  if (!store) return tl::unexpected(store.error());
  std::unique_ptr<Recorder> r(new Recorder(std::move(*store), std::move(factory), options, std::move(on_summary)));
  r->writer_ = std::thread([p = r.get()] { p->writer_loop(); });
  if (options.summaries) r->summariser_ = std::thread([p = r.get()] { p->summariser_loop(); });
  return r;
}

Recorder::Recorder(std::unique_ptr<SessionStore> store, StoreFactory factory, RecorderOptions options,
                   SummaryCallback on_summary)
    : options_(options),
      factory_(std::move(factory)),
      on_summary_(std::move(on_summary)),
      store_(std::move(store)),
      core_(*store_, std::chrono::duration_cast<std::chrono::nanoseconds>(options.late_sample_grace).count()),
      ring_(options.sample_capacity + options.record_reserve) {
  group_ = store_->group();
  run_.run_id = utc_ns();
  run_.started_utc_ns = run_.run_id;
  run_.updated_utc_ns = run_.run_id;
  run_.host = host_name();
  run_.pid = static_cast<std::int64_t>(getpid());
}

Recorder::~Recorder() { stop(); }

namespace {
template <class T>
std::string_view device_of(const T& r) noexcept {
  if constexpr (std::is_same_v<T, StateSample>) return r.device_id.view();
  else return r.device_id;
}
constexpr std::size_t kWaitingPerDevice = 4096;  // ~4 s of a 1 kHz device; the rest is a gap once claimed
constexpr std::size_t kHeldBackPerDevice = 4096;  // events and faults of a lost device (rare records)
}  // namespace

template <class Make>
bool Recorder::owned_locked(std::string_view device_id, bool sample, const Make& keep) noexcept {
  if (!group_ || owned_.find(device_id) != owned_.end()) return true;
  try {
    if (seen_.find(device_id) == seen_.end()) {
      seen_.emplace(device_id);  // once per device
      waiting_[std::string(device_id)].push_back(keep());
      membership_due_ = true;
      q_cv_.notify_one();
      return false;
    }
    if (auto w = waiting_.find(device_id); w != waiting_.end() && w->second.size() < kWaitingPerDevice) {
      w->second.push_back(keep());
      return false;
    }
  } catch (...) {
    // Out of memory: the record is not held back; a gap shows it once claimed.
  }
  ++(sample ? samples_not_owned_ : records_not_owned_);
  return false;
}

template <class R>
bool Recorder::enqueue_locked(R&& r, bool is_sample) {
  if (size_ >= ring_.size() || (is_sample && samples_queued_ >= options_.sample_capacity)) {
    ++(is_sample ? samples_dropped_ : records_dropped_);
    return false;
  }
  // The commit interval runs from the oldest queued record's arrival.
  if (size_ == 0) first_queued_ = std::chrono::steady_clock::now();
  ring_[(head_ + size_) % ring_.size()] = std::forward<R>(r);
  ++size_;
  high_water_ = std::max(high_water_, size_);
  ++accepted_total_;
  if (is_sample) {
    ++samples_queued_;
    ++samples_accepted_;
  } else {
    ++records_accepted_;
  }
  return true;
}

void Recorder::admit_waiting_locked(const std::string& device_id) {
  auto w = waiting_.find(device_id);
  if (w == waiting_.end()) return;
  for (auto& r : w->second) {
    const bool is_sample = std::holds_alternative<StateSample>(r);
    (void)enqueue_locked(std::move(r), is_sample);
  }
  waiting_.erase(w);
}

template <class T>
bool Recorder::push_record(T&& r) {
  constexpr bool is_sample = std::is_same_v<std::decay_t<T>, StateSample>;
  std::lock_guard lock(q_mu_);
  if (!owned_locked(device_of<std::decay_t<T>>(r), is_sample, [&] { return Record(r); }))
    return true;  // another recorder's, or held back until it is claimed
  if (!enqueue_locked(std::forward<T>(r), is_sample)) return false;
  // Samples rely on the writer's periodic wake-up; a full batch wakes it early.
  if (!is_sample || size_ == options_.max_batch_rows) q_cv_.notify_one();
  return true;
}

bool Recorder::push(const StateSample& s) noexcept { return push_record(s); }

std::size_t Recorder::push(std::span<const StateSample> samples) noexcept {
  std::size_t accepted = 0;
  bool wake = false;
  {
    std::lock_guard lock(q_mu_);
    for (const auto& s : samples) {
      if (!owned_locked(s.device_id.view(), true, [&] { return Record(s); })) continue;  // another's, or held back
      if (!enqueue_locked(s, true)) continue;
      ++accepted;
      wake = wake || size_ == options_.max_batch_rows;
    }
  }
  // As for one sample: the writer wakes on its own, early for a full batch.
  if (wake) q_cv_.notify_one();
  return accepted;
}
bool Recorder::push(SessionEventRecord e) { return push_record(std::move(e)); }
bool Recorder::push(FaultRecord f) { return push_record(std::move(f)); }
bool Recorder::push(CommandRecord c) { return push_record(std::move(c)); }
bool Recorder::push(PrescriptionRecord p) { return push_record(std::move(p)); }
bool Recorder::push(DeviceInfoRecord d) { return push_record(std::move(d)); }

void Recorder::publish_stats() {
  RecorderStats s;
  {
    std::lock_guard lock(q_mu_);
    s.samples_accepted = samples_accepted_;
    s.samples_dropped = samples_dropped_;
    s.records_accepted = records_accepted_;
    s.records_dropped = records_dropped_;
    s.queue_depth = size_;
    s.queue_high_water = high_water_;
    s.samples_not_owned = samples_not_owned_;
    s.records_not_owned = records_not_owned_;
    s.devices_held = owned_.size();
  }
  std::lock_guard lock(stats_mu_);
  s.members = members_.size();
  s.devices_claimed = claimed_;
  s.devices_released = released_;
  s.devices_lost = stats_.devices_lost;
  s.samples_discarded = stats_.samples_discarded;
  s.records_discarded = stats_.records_discarded;
  s.batches_written = stats_.batches_written;
  s.write_failures = stats_.write_failures;
  s.summaries_written = stats_.summaries_written;
  s.summary_failures = stats_.summary_failures;
  s.last_error = stats_.last_error;
  s.core = core_.counters();
  stats_ = std::move(s);
}

std::vector<StoredProgress> Recorder::stored_progress() const {
  std::lock_guard lock(stats_mu_);
  std::vector<StoredProgress> out;
  out.reserve(stored_.size());
  for (const auto& [id, p] : stored_) out.push_back(p);
  return out;
}

RecorderStats Recorder::stats() const {
  RecorderStats s;
  {
    std::lock_guard lock(stats_mu_);
    s = stats_;
  }
  std::lock_guard lock(q_mu_);
  s.samples_accepted = samples_accepted_;
  s.samples_dropped = samples_dropped_;
  s.records_accepted = records_accepted_;
  s.records_dropped = records_dropped_;
  s.queue_depth = size_;
  s.queue_high_water = high_water_;
  s.samples_not_owned = samples_not_owned_;
  s.records_not_owned = records_not_owned_;
  s.devices_held = owned_.size();
  return s;
}

bool Recorder::write_batch(bool final) {
  auto& b = core_.mutable_batch();
  {
    std::lock_guard lock(q_mu_);
    run_.samples_received = samples_accepted_ + samples_dropped_;
    run_.samples_dropped = samples_dropped_;
    run_.records_dropped = records_dropped_;
  }
  const auto& c = core_.counters();
  run_.samples_stored = c.samples_batched + b.samples.size();
  run_.samples_idle = c.samples_idle;
  run_.duplicates = c.duplicates;
  run_.updated_utc_ns = utc_ns();
  if (final) run_.stopped_utc_ns = run_.updated_utc_ns;
  b.run = run_;
  const auto& batch = core_.prepare_batch();
  auto st = store_->write(batch);
  handle_lost_devices();
  if (!st) {
    std::lock_guard lock(stats_mu_);
    ++stats_.write_failures;
    stats_.last_error = st.error().message;
    return false;
  }
  const std::int64_t committed_utc_ns = utc_ns();
  {
    std::lock_guard lock(stats_mu_);
    ++stats_.batches_written;
    for (const auto& p : batch.device_progress)
      stored_[p.device_id] = {p, committed_utc_ns};
  }
  // The final batch ends every grace period: nothing is left unsummarised.
  auto jobs = core_.batch_written(final ? std::numeric_limits<std::int64_t>::max() : mono_ns());
  if (options_.summaries && !jobs.empty()) {
    std::lock_guard lock(job_mu_);
    for (auto& j : jobs) jobs_.push_back(std::move(j));
    job_cv_.notify_one();
  }
  // Sessions closed by the final batch whose tail never arrived: one more
  // batch records their trailing gap (no loss left silent at a stop).
  if (final && core_.closing_pending()) return write_batch(true);
  return true;
}

void Recorder::writer_loop() {
  // Named, so that top -H and perf show the storing apart from the summaries and DDS.
  pthread_setname_np(pthread_self(), "rec-writer");
  using clock = std::chrono::steady_clock;
  std::uint64_t popped_uncommitted = 0;
  std::optional<clock::time_point> oldest;  // of the uncommitted records
  auto last_heartbeat = clock::now();
  auto last_membership = clock::now() - options_.membership_interval;  // the first step at once
  auto retry_at = clock::time_point::min();
  std::optional<clock::time_point> stop_deadline;
  for (;;) {
    const bool stopping = stopping_.load();
    const bool backlog = core_.pending_rows() >= options_.max_pending_rows;
    // The records are used where they are in the ring: the lock is held only
    // to see how many there are and, after, to free their slots (producers
    // never touch slots still counted in size_), so pushes do not wait for
    // the writer's work and no record is copied out first.
    std::size_t first = 0, n = 0;
    clock::time_point arrived{};
    if (backlog) {
      std::this_thread::sleep_for(std::min<std::chrono::milliseconds>(options_.retry_backoff, options_.flush_interval));
    } else {
      std::unique_lock lock(q_mu_);
      if (size_ == 0 && !stopping) {
        // Samples do not wake the writer: it looks every quarter interval,
        // and wakes at the commit deadline of what it holds uncommitted
        // (or its retry after a refused batch).
        auto wait = std::chrono::duration_cast<clock::duration>(options_.flush_interval / 4);
        if (oldest) {
          const auto deadline = std::max(*oldest + options_.flush_interval, retry_at);
          wait = std::clamp(deadline - clock::now(), clock::duration::zero(), wait);
        }
        q_cv_.wait_for(lock, wait, [&] { return size_ > 0 || stopping_.load() || membership_due_.load(); });
      }
      n = std::min(size_, options_.max_batch_rows);
      first = head_;
      arrived = first_queued_;
    }
    if (n > 0 && !oldest) oldest = std::min(arrived, clock::now());
    std::size_t samples = 0;
    // Group mode: a record of a device this connection no longer holds (its
    // lock was lost with a connection and another writer took it) cannot be
    // written: it is another recorder's now. Looked up once per run of one
    // device's samples.
    std::uint64_t foreign_samples = 0, foreign_records = 0;
    DeviceKey run_device;
    bool run_held = true, run_known = false;
    for (std::size_t i = 0, at = first; i < n; ++i, at = at + 1 == ring_.size() ? 0 : at + 1) {
      std::visit(
          [&](auto& v) {
            using T = std::decay_t<decltype(v)>;
            if constexpr (std::is_same_v<T, StateSample>) {
              ++samples;
              if (group_) {
                if (!run_known || !(run_device == v.device_id)) {
                  run_device = v.device_id;
                  run_known = true;
                  run_held = group_->holds(v.device_id.view());
                }
                if (!run_held) {
                  ++foreign_samples;
                  return;
                }
              }
              core_.on_sample(v);
            } else if (group_ && !group_->holds(v.device_id)) {
              ++foreign_records;
            } else if constexpr (std::is_same_v<T, SessionEventRecord>) core_.on_event(v);
            else if constexpr (std::is_same_v<T, FaultRecord>) core_.on_fault(std::move(v));
            else if constexpr (std::is_same_v<T, CommandRecord>) core_.on_command(std::move(v));
            else if constexpr (std::is_same_v<T, PrescriptionRecord>) core_.on_prescription(std::move(v));
            else core_.on_device_info(std::move(v));
          },
          ring_[at]);
    }
    if (n > 0) {
      std::lock_guard lock(q_mu_);
      head_ = (first + n) % ring_.size();
      size_ -= n;
      samples_queued_ -= samples;
      samples_not_owned_ += foreign_samples;
      records_not_owned_ += foreign_records;
    }
    popped_uncommitted += n;

    const auto now = clock::now();
    bool queue_empty;
    {
      std::lock_guard lock(q_mu_);
      queue_empty = size_ == 0;
    }
    const bool due = oldest && (core_.pending_rows() >= options_.max_batch_rows ||
                                now - *oldest >= options_.flush_interval || (stopping && queue_empty));
    const bool heartbeat = now - last_heartbeat >= std::chrono::seconds(1);
    if ((due || heartbeat) && now >= retry_at) {
      const bool ok = write_batch(stopping && queue_empty);
      publish_stats();  // before waking flush() callers, so they see the new counters
      if (ok) {
        {
          std::lock_guard lock(done_mu_);
          committed_total_ += popped_uncommitted;
        }
        done_cv_.notify_all();
        popped_uncommitted = 0;
        oldest.reset();
        last_heartbeat = now;
        retry_at = clock::time_point::min();
        if (group_) finish_releases();
      } else {
        retry_at = now + options_.retry_backoff;
      }
    }
    if (group_ && !stopping && (now - last_membership >= options_.membership_interval || membership_due_.exchange(false))) {
      last_membership = now;
      membership_step();
    }
    if (stopping && queue_empty && !oldest) {
      // Final run record (stopped time) even when there was nothing left to write.
      if (!run_.stopped_utc_ns) write_batch(true);
      if (group_) {
        // Everything is committed: hand every device on at once.
        if (auto st = group_->leave(); !st) {
          std::lock_guard lock(stats_mu_);
          stats_.last_error = st.error().message;
        }
        std::lock_guard lock(q_mu_);
        released_ += owned_.size();
        owned_.clear();
      }
      publish_stats();
      return;
    }
    // Counted from stop(), and checked on the clock after this pass: a write
    // blocked on a cut network (up to the store's timeouts) is not followed
    // by more attempts once the time is up.
    if (stopping && !stop_deadline) stop_deadline = stop_requested_ + options_.stop_timeout;
    if (stopping && oldest && clock::now() >= *stop_deadline) {
      // The store keeps refusing at shutdown: give up (counted in write_failures).
      std::lock_guard lock(stats_mu_);
      stats_.last_error = "stopped with " + std::to_string(core_.pending_rows()) +
                          " rows not stored: " + stats_.last_error;
      return;
    }
  }
}

// Writer thread. Members and claims go through the writer's own connection
// (the device locks must be held by the connection that writes).
void Recorder::handle_lost_devices() {
  for (const auto& d : store_->take_lost_devices()) {
    auto dropped = core_.discard_device(
        d, "the database connection was lost and another writer stored the device meanwhile; continued by recorder " +
               (group_ ? group_->member_id() : run_.host + "/" + std::to_string(run_.pid)));
    releasing_.erase(d);
    std::size_t records_dropped = 0;
    if (group_) {
      // Its events and faults wait for the device to be this recorder's
      // again (another recorder dropped them as not its own yet).
      auto& held = held_back_[d];
      if (held.size() + dropped.records.size() <= kHeldBackPerDevice) {
        auto move_into = [](auto& to, auto& from) {
          for (auto& x : from) to.push_back(std::move(x));
        };
        move_into(held.device_infos, dropped.records.device_infos);
        move_into(held.events, dropped.records.events);
        move_into(held.faults, dropped.records.faults);
        move_into(held.commands, dropped.records.commands);
        move_into(held.prescriptions, dropped.records.prescriptions);
      } else {
        records_dropped = dropped.records.size();
      }
      std::lock_guard lock(q_mu_);
      owned_.erase(d);  // taken again at a membership step if it is still this recorder's
      membership_due_ = true;
    } else {
      core_.replay(std::move(dropped.records));  // reloaded, and the site is this recorder's
    }
    std::lock_guard lock(stats_mu_);
    stored_.erase(d);
    ++stats_.devices_lost;
    stats_.samples_discarded += dropped.samples;
    stats_.records_discarded += records_dropped;
  }
}

void Recorder::membership_step() {
  auto members = group_->heartbeat();
  handle_lost_devices();
  if (!members) {
    std::lock_guard lock(stats_mu_);
    stats_.last_error = members.error().message;
    return;  // keep what is held: the locks are still ours while the connection lives
  }
  std::vector<std::string> seen;
  std::vector<std::string> to_release;
  {
    std::lock_guard lock(q_mu_);
    seen.assign(seen_.begin(), seen_.end());
  }
  const std::string& me = group_->member_id();
  std::vector<std::string> to_claim;
  for (const auto& d : seen) {
    const bool mine = rendezvous_owner(d, *members) == me;
    const bool held = group_->holds(d);
    if (!mine) {
      if (auto h = held_back_.find(d); h != held_back_.end()) {  // another recorder's now: not ours to store
        std::lock_guard lock(stats_mu_);
        stats_.records_discarded += h->second.size();
        held_back_.erase(h);
      }
    }
    if (mine && !held) to_claim.push_back(d);
    if (!mine && held && !releasing_.count(d)) to_release.push_back(d);
    if (mine && releasing_.count(d)) {  // assigned back before it was handed on: still held, take it again
      releasing_.erase(d);
      std::lock_guard lock(q_mu_);
      owned_.insert(d);
    }
  }
  if (!to_release.empty()) {
    // Stop taking their records now; the lock goes once what was queued is committed.
    std::lock_guard lock(q_mu_);
    for (const auto& d : to_release) {
      owned_.erase(d);
      releasing_.insert(d);
    }
    release_after_ = accepted_total_;
  }
  for (const auto& d : to_claim) {
    auto got = group_->claim(d);
    if (!got) {
      std::lock_guard lock(stats_mu_);
      stats_.last_error = got.error().message;
      continue;
    }
    handle_lost_devices();  // a claim may have reconnected the store
    if (!*got) continue;  // its previous writer still holds it: again at the next step
    core_.adopt_device(d, "taken over by recorder " + me);
    if (auto h = held_back_.find(d); h != held_back_.end()) {
      core_.replay(std::move(h->second));  // what it held of the device when its connection was lost
      held_back_.erase(h);
    }
    ++claimed_;
    std::lock_guard lock(q_mu_);
    owned_.insert(d);
    admit_waiting_locked(d);  // a new device's first records, in order, before any taken from now on
  }
  {
    // New devices that are another recorder's: their held-back records are not ours.
    std::lock_guard lock(q_mu_);
    for (auto w = waiting_.begin(); w != waiting_.end();) {
      if (rendezvous_owner(w->first, *members) == me) {
        ++w;  // ours, but its previous writer still holds it: again at the next step
        continue;
      }
      for (const auto& r : w->second) ++(std::holds_alternative<StateSample>(r) ? samples_not_owned_ : records_not_owned_);
      w = waiting_.erase(w);
    }
  }
  {
    std::lock_guard lock(stats_mu_);
    members_ = std::move(*members);
  }
}

// Writer thread, after a committed batch: hands on the devices whose last
// queued records are now stored.
void Recorder::finish_releases() {
  if (releasing_.empty()) return;
  {
    std::lock_guard lock(done_mu_);
    if (committed_total_ < release_after_) return;
  }
  for (auto it = releasing_.begin(); it != releasing_.end();) {
    {
      std::lock_guard lock(q_mu_);
      if (owned_.count(*it)) {  // claimed back meanwhile: still ours
        it = releasing_.erase(it);
        continue;
      }
    }
    if (auto st = group_->release(*it); !st) {
      std::lock_guard lock(stats_mu_);
      stats_.last_error = st.error().message;
      ++it;
      continue;
    }
    core_.release_device(*it);
    ++released_;
    {
      std::lock_guard lock(stats_mu_);
      stored_.erase(*it);  // its progress is the next owner's to report
    }
    it = releasing_.erase(it);
  }
}

void Recorder::summariser_loop() {
  pthread_setname_np(pthread_self(), "rec-summaries");
  std::unique_ptr<SessionStore> store;
  for (;;) {
    SummaryJob job;
    {
      std::unique_lock lock(job_mu_);
      job_busy_ = false;
      job_cv_.notify_all();
      job_cv_.wait(lock, [&] { return !jobs_.empty() || stopping_.load(); });
      if (jobs_.empty()) return;
      job = std::move(jobs_.front());
      jobs_.pop_front();
      job_busy_ = true;
    }
    auto fail = [&](const std::string& m) {
      std::lock_guard lock(stats_mu_);
      ++stats_.summary_failures;
      stats_.last_error = "summary of " + job.key.device_id + "/" + job.key.session_id + ": " + m;
    };
    if (!store) {
      auto s = factory_();
      if (!s) {
        fail(s.error().message);
        continue;
      }
      store = std::move(*s);
    }
    auto info = store->session(job.key);
    if (!info || !*info) {
      fail(info ? "session not found" : info.error().message);
      continue;
    }
    auto existing = store->summaries(job.key);
    auto blocks = store->blocks(job.key);
    auto events = store->events(job.key);
    if (!existing || !blocks || !events) {
      fail("cannot read the session");
      continue;
    }
    std::map<std::uint32_t, metrics::MovementMetrics> have;
    for (const auto& s : *existing) have[s.metrics.block_index] = s.metrics;
    WriteBatch batch;
    const auto now = utc_ns();
    std::vector<metrics::MovementMetrics> all;
    bool ok = true;
    for (const auto& b : *blocks) {
      if (b.ended_utc_ns == 0) continue;
      if (auto it = have.find(b.block_index); it != have.end()) {
        all.push_back(it->second);
        continue;
      }
      auto m = compute_block_metrics(*store, **info, b, *events, options_.metric_options);
      if (!m) {
        fail(m.error().message);
        ok = false;
        break;
      }
      all.push_back(*m);
      batch.summaries.push_back({job.key, *m, now});
    }
    if (!ok) continue;
    if (job.session_ended) batch.summaries.push_back({job.key, aggregate_session(all), now});
    if (auto st = store->write(batch); !st) {
      fail(st.error().message);
      continue;
    }
    {
      std::lock_guard lock(stats_mu_);
      stats_.summaries_written += batch.summaries.size();
    }
    if (job.session_ended && on_summary_) {
      auto stored = store->summaries(job.key);
      if (stored) on_summary_(**info, *stored);
    }
  }
}

bool Recorder::flush(std::chrono::milliseconds timeout) {
  std::uint64_t target;
  {
    std::lock_guard lock(q_mu_);
    target = accepted_total_;
    q_cv_.notify_one();
  }
  std::unique_lock lock(done_mu_);
  return done_cv_.wait_for(lock, timeout, [&] { return committed_total_ >= target; });
}

bool Recorder::wait_summaries(std::chrono::milliseconds timeout) {
  std::unique_lock lock(job_mu_);
  return job_cv_.wait_for(lock, timeout, [&] { return jobs_.empty() && !job_busy_; });
}

void Recorder::stop() {
  if (stopped_) return;
  stopped_ = true;
  stop_requested_ = std::chrono::steady_clock::now();  // before stopping_: the writer reads it after
  stopping_ = true;
  q_cv_.notify_all();
  if (writer_.joinable()) writer_.join();
  {
    std::lock_guard lock(job_mu_);
    job_cv_.notify_all();
  }
  if (summariser_.joinable()) summariser_.join();
}

}  // namespace rehab::recording
