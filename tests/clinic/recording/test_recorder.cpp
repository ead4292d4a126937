// Recorder: threads, flush bound, backpressure, store failures, kill -9.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/wait.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "clinic/recording/recorder.hpp"
#include "test_util.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;
using namespace std::chrono_literals;

namespace {

// Decorator: delays or refuses writes, to play a slow or full disk.
class FaultyStore final : public SessionStore {
 public:
  FaultyStore(std::unique_ptr<SessionStore> inner, std::chrono::milliseconds delay, std::atomic<int>* fail_writes)
      : inner_(std::move(inner)), delay_(delay), fail_(fail_writes) {}
  rehab::Status write(const WriteBatch& b) override {
    std::this_thread::sleep_for(delay_);
    if (fail_ && fail_->load() != 0) {
      if (fail_->load() > 0) fail_->fetch_sub(1);
      return rehab::error("disk full (simulated)");
    }
    return inner_->write(b);
  }
  rehab::Result<std::vector<SessionInfo>> sessions(const SessionFilter& f) override { return inner_->sessions(f); }
  rehab::Result<std::optional<SessionInfo>> session(const SessionIdentity& k) override { return inner_->session(k); }
  rehab::Result<std::vector<SessionInfo>> sessions_with_id(const std::string& s) override {
    return inner_->sessions_with_id(s);
  }
  rehab::Result<std::vector<BlockRecord>> blocks(const SessionIdentity& k) override { return inner_->blocks(k); }
  rehab::Result<std::vector<SessionEventRecord>> events(const SessionIdentity& k) override { return inner_->events(k); }
  rehab::Result<std::vector<FaultRecord>> faults(const SessionIdentity& k) override { return inner_->faults(k); }
  rehab::Result<std::vector<GapRecord>> gaps(const SessionIdentity& k) override { return inner_->gaps(k); }
  rehab::Result<std::vector<SummaryRecord>> summaries(const SessionIdentity& k) override { return inner_->summaries(k); }
  rehab::Result<std::optional<DeviceInfoRecord>> device(const std::string& d) override { return inner_->device(d); }
  rehab::Result<std::optional<DeviceProgress>> progress(const std::string& d) override { return inner_->progress(d); }
  rehab::Result<std::vector<RunRecord>> runs() override { return inner_->runs(); }
  rehab::Status for_each_sample(const SessionIdentity& k, const TimeRange& r,
                                const std::function<bool(const StateSample&)>& v) override {
    return inner_->for_each_sample(k, r, v);
  }

 private:
  std::unique_ptr<SessionStore> inner_;
  std::chrono::milliseconds delay_;
  std::atomic<int>* fail_;
};

Recorder::StoreFactory sqlite_factory(const std::string& path) {
  return [path]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    auto s = SqliteStore::open(path);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<SessionStore>(std::move(*s));
  };
}

Recorder::StoreFactory faulty_factory(const std::string& path, std::chrono::milliseconds delay,
                                      std::atomic<int>* fail) {
  return [=]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    auto s = SqliteStore::open(path);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<SessionStore>(std::make_unique<FaultyStore>(std::move(*s), delay, fail));
  };
}

// A recorder without summaries whose store refuses writes while `fail` is
// not 0 (fail > 0: that many more times), retrying every 10 ms.
rehab::Result<std::unique_ptr<Recorder>> start_failing(const std::string& path, std::atomic<int>* fail) {
  RecorderOptions o;
  o.summaries = false;
  o.retry_backoff = 10ms;
  return Recorder::start(faulty_factory(path, 0ms, fail), o);
}

std::uint64_t stored_samples(const std::string& path, const SessionIdentity& k) {
  auto s = open_store(path, true);
  std::uint64_t n = 0;
  EXPECT_TRUE(s->for_each_sample(k, {}, [&](const StateSample&) {
    ++n;
    return true;
  }));
  return n;
}

}  // namespace

TEST(Recorder, IngestsFromManyThreads) {
  TempDir dir;
  const auto path = dir.file("site.db");
  RecorderOptions o;
  o.summaries = false;
  auto rec = Recorder::start(sqlite_factory(path), o);
  ASSERT_TRUE(rec) << rec.error().message;
  std::vector<std::thread> producers;
  for (int d = 0; d < 4; ++d) {
    producers.emplace_back([&, d] {
      const std::string dev = "dev-" + std::to_string(d);
      (*rec)->push(event(dev, "S", EventKind::kStart, 1));
      for (std::uint64_t i = 1; i <= 5000; ++i) {
        while (!(*rec)->push(sample(dev, "S", i))) std::this_thread::yield();  // test only: never drop here
      }
      (*rec)->push(event(dev, "S", EventKind::kStop, 5000));
    });
  }
  for (auto& t : producers) t.join();
  ASSERT_TRUE((*rec)->flush(10s));
  const auto st = (*rec)->stats();
  EXPECT_EQ(st.core.samples_batched, 20000u);
  EXPECT_EQ(st.core.gaps, 0u);
  (*rec)->stop();
  for (int d = 0; d < 4; ++d) {
    EXPECT_EQ(stored_samples(path, {"dev-" + std::to_string(d), "S"}), 5000u);
  }
  auto store = open_store(path, true);
  auto runs = store->runs();
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_GT((*runs)[0].stopped_utc_ns, 0);
  EXPECT_EQ((*runs)[0].samples_stored, 20000u);
}

// A session stopped just before the recorder stops, its last samples never
// received: the stop still records them as a gap.
TEST(Recorder, ALostTailIsAGapEvenWhenTheRecorderStopsAtOnce) {
  TempDir dir;
  const auto path = dir.file("site.db");
  RecorderOptions o;
  o.summaries = false;
  auto rec = Recorder::start(sqlite_factory(path), o);
  ASSERT_TRUE(rec) << rec.error().message;
  (*rec)->push(event("d", "S", EventKind::kStart, 1));
  for (std::uint64_t i = 2; i <= 90; ++i) ASSERT_TRUE((*rec)->push(sample("d", "S", i)));
  (*rec)->push(event("d", "S", EventKind::kStop, 100));  // 91..100 never arrive
  (*rec)->stop();
  auto store = open_store(path, /*read_only=*/true);
  auto gaps = store->gaps({"d", "S"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 91u);
  EXPECT_EQ((*gaps)[0].count, 10u);
  EXPECT_EQ((*store->session({"d", "S"}))->record.samples_lost, 10u);
}

TEST(Recorder, CommitsWithinTheFlushIntervalWithoutBeingAsked) {
  TempDir dir;
  const auto path = dir.file("site.db");
  RecorderOptions o;
  o.summaries = false;
  o.flush_interval = 50ms;
  auto rec = Recorder::start(sqlite_factory(path), o);
  ASSERT_TRUE(rec);
  for (std::uint64_t i = 1; i <= 100; ++i) ASSERT_TRUE((*rec)->push(sample("d", "S", i)));
  // No flush(): after 150 ms the samples must be on disk, readable by another connection.
  std::this_thread::sleep_for(150ms);
  EXPECT_EQ(stored_samples(path, {"d", "S"}), 100u);
}

TEST(Recorder, RefusesAFlushIntervalThatBreaksTheCrashBound) {
  TempDir dir;
  RecorderOptions o;
  o.flush_interval = 500ms;
  auto rec = Recorder::start(sqlite_factory(dir.file("site.db")), o);
  ASSERT_FALSE(rec);
  EXPECT_NE(rec.error().message.find("flush_interval"), std::string::npos);
}

TEST(Recorder, BackpressureDropsAndCountsAndTheGapsAccountForIt) {
  TempDir dir;
  const auto path = dir.file("site.db");
  RecorderOptions o;
  o.summaries = false;
  o.sample_capacity = 1000;
  o.record_reserve = 16;
  o.max_batch_rows = 500;
  auto rec = Recorder::start(faulty_factory(path, 20ms, nullptr), o);  // a slow disk
  ASSERT_TRUE(rec);
  ASSERT_TRUE((*rec)->push(event("d", "S", EventKind::kStart, 1)));
  const std::uint64_t n = 20000;
  std::uint64_t refused = 0;
  bool event_accepted_while_full = false;
  for (std::uint64_t i = 1; i <= n; ++i) {
    if (!(*rec)->push(sample("d", "S", i))) {
      ++refused;
      if (refused == 100) event_accepted_while_full = (*rec)->push(event("d", "S", EventKind::kPause, i));
    }
  }
  ASSERT_GT(refused, 0u) << "the burst must overrun the queue";
  EXPECT_TRUE(event_accepted_while_full) << "events have reserved room";
  // Let the queue drain, then one last sample so trailing drops become a gap too.
  auto until = std::chrono::steady_clock::now() + 10s;
  while ((*rec)->stats().queue_depth > 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  ASSERT_TRUE((*rec)->push(sample("d", "S", n + 1)));
  ASSERT_TRUE((*rec)->flush(10s));
  const auto st = (*rec)->stats();
  EXPECT_EQ(st.samples_dropped, refused);
  EXPECT_EQ(st.samples_accepted + st.samples_dropped, n + 1);
  EXPECT_LE(st.queue_high_water, o.sample_capacity + o.record_reserve);
  (*rec)->stop();
  const std::uint64_t stored = stored_samples(path, {"d", "S"});
  EXPECT_EQ(stored + refused, n + 1);
  auto store = open_store(path, true);
  const auto s = (*store->session({"d", "S"}))->record;
  EXPECT_EQ(s.samples_lost, refused) << "every dropped sample is accounted for as a gap";
  EXPECT_EQ((*store->runs())[0].samples_dropped, refused);
}

// A DDS batch pushed at once: the same as pushing its samples one by one
// (in order, the refused ones counted and recorded as gaps), under one lock.
TEST(Recorder, BatchPushIsThePushOfEachSample) {
  TempDir dir;
  const auto path = dir.file("site.db");
  RecorderOptions o;
  o.summaries = false;
  o.sample_capacity = 1000;
  o.max_batch_rows = 500;
  auto rec = Recorder::start(faulty_factory(path, 20ms, nullptr), o);  // a slow disk
  ASSERT_TRUE(rec);
  ASSERT_TRUE((*rec)->push(event("d", "S", EventKind::kStart, 1)));
  const std::uint64_t n = 20000;
  std::uint64_t accepted = 0;
  std::vector<StateSample> batch;
  for (std::uint64_t i = 1; i <= n; i += 10) {
    batch.clear();
    for (std::uint64_t k = i; k < i + 10; ++k) batch.push_back(sample("d", "S", k));
    const auto got = (*rec)->push(std::span<const StateSample>(batch));
    ASSERT_LE(got, batch.size());
    accepted += got;
  }
  ASSERT_LT(accepted, n) << "the burst must overrun the queue";
  auto until = std::chrono::steady_clock::now() + 10s;
  while ((*rec)->stats().queue_depth > 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  const std::vector<StateSample> last{sample("d", "S", n + 1)};
  ASSERT_EQ((*rec)->push(std::span<const StateSample>(last)), 1u);
  ASSERT_TRUE((*rec)->flush(10s));
  const auto st = (*rec)->stats();
  EXPECT_EQ(st.samples_accepted, accepted + 1);
  EXPECT_EQ(st.samples_dropped, n - accepted);
  EXPECT_LE(st.queue_high_water, o.sample_capacity + o.record_reserve);
  (*rec)->stop();
  EXPECT_EQ(stored_samples(path, {"d", "S"}), accepted + 1);
  auto store = open_store(path, true);
  EXPECT_EQ((*store->session({"d", "S"}))->record.samples_lost, n - accepted) << "every dropped sample is a gap";
}

TEST(Recorder, RetriesAFailedBatchWithoutLosingIt) {
  TempDir dir;
  const auto path = dir.file("site.db");
  std::atomic<int> fail{3};
  auto rec = start_failing(path, &fail);
  ASSERT_TRUE(rec);
  for (std::uint64_t i = 1; i <= 3000; ++i) ASSERT_TRUE((*rec)->push(sample("d", "S", i)));
  ASSERT_TRUE((*rec)->flush(10s));
  const auto st = (*rec)->stats();
  EXPECT_GE(st.write_failures, 3u);
  EXPECT_NE(st.last_error.find("disk full"), std::string::npos);
  (*rec)->stop();
  EXPECT_EQ(stored_samples(path, {"d", "S"}), 3000u);
}

// What the recorder reports to the clinic (RecordingProgress) is what the
// store holds: nothing while every batch is refused, then the newest
// committed sample of each device.
TEST(Recorder, StoredProgressIsWhatTheStoreCommitted) {
  TempDir dir;
  const auto path = dir.file("site.db");
  std::atomic<int> fail{-1};  // refuse every batch until set to 0
  auto rec = start_failing(path, &fail);
  ASSERT_TRUE(rec);
  for (std::uint64_t i = 1; i <= 200; ++i) ASSERT_TRUE((*rec)->push(sample("d", "S", i)));
  ASSERT_TRUE((*rec)->push(sample("e", "", 7)));  // outside a session: not stored, but received
  EXPECT_FALSE((*rec)->flush(300ms));
  EXPECT_TRUE((*rec)->stored_progress().empty()) << "nothing committed yet";
  fail = 0;
  ASSERT_TRUE((*rec)->flush(10s));
  auto p = (*rec)->stored_progress();
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0].device_id, "d");
  EXPECT_EQ(p[0].last_sequence, 200u);
  EXPECT_EQ(p[0].last_seen_utc_ns, sample("d", "S", 200).t_utc_ns);
  EXPECT_GT(p[0].stored_utc_ns, 0);
  EXPECT_EQ(p[1].device_id, "e");
  EXPECT_EQ(p[1].last_sequence, 7u);
  const std::int64_t first_commit = p[0].stored_utc_ns;
  ASSERT_TRUE((*rec)->push(sample("d", "S", 201)));
  ASSERT_TRUE((*rec)->flush(10s));
  p = (*rec)->stored_progress();
  EXPECT_EQ(p[0].last_sequence, 201u);
  EXPECT_GE(p[0].stored_utc_ns, first_commit);
  EXPECT_EQ(p[1].last_sequence, 7u) << "a device without new samples keeps its last report";
}

TEST(Recorder, MemoryStaysBoundedWhileTheStoreIsDown) {
  TempDir dir;
  const auto path = dir.file("site.db");
  std::atomic<int> fail{-1};  // refuse every write
  RecorderOptions o;
  o.summaries = false;
  o.sample_capacity = 2000;
  o.max_batch_rows = 500;
  o.max_pending_rows = 3000;
  o.retry_backoff = 5ms;
  o.stop_timeout = 100ms;
  auto rec = Recorder::start(faulty_factory(path, 0ms, &fail), o);
  ASSERT_TRUE(rec);
  std::uint64_t accepted = 0;
  for (std::uint64_t i = 1; i <= 50000; ++i) {
    accepted += (*rec)->push(sample("d", "S", i)) ? 1 : 0;
    if (i % 1000 == 0) std::this_thread::sleep_for(1ms);
  }
  const auto st = (*rec)->stats();
  // In memory at most: the queue plus the pending batch (+ one pop of max_batch_rows).
  EXPECT_LE(accepted, o.sample_capacity + o.max_pending_rows + o.max_batch_rows);
  EXPECT_EQ(st.samples_dropped, 50000u - accepted);
  EXPECT_GT(st.write_failures, 0u);
  const auto t0 = std::chrono::steady_clock::now();
  (*rec)->stop();  // gives up after stop_timeout, does not hang
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
}

TEST(Recorder, ReportsSessionSummariesAfterStop) {
  TempDir dir;
  const auto path = dir.file("site.db");
  std::mutex mu;
  std::vector<SummaryRecord> got;
  auto rec = Recorder::start(sqlite_factory(path), {}, [&](const SessionInfo& info, const std::vector<SummaryRecord>& s) {
    std::lock_guard lock(mu);
    EXPECT_EQ(info.record.key.session_id, "S");
    got = s;
  });
  ASSERT_TRUE(rec);
  (*rec)->push(event("d", "S", EventKind::kStart, 1));
  (*rec)->push(event("d", "S", EventKind::kBlockStart, 1, 0));
  for (std::uint64_t i = 1; i <= 4000; ++i) (*rec)->push(sample("d", "S", i, 0));
  (*rec)->push(event("d", "S", EventKind::kBlockEnd, 4000, 0));
  (*rec)->push(event("d", "S", EventKind::kStop, 4000, 0));
  ASSERT_TRUE((*rec)->flush(10s));
  ASSERT_TRUE((*rec)->wait_summaries(20s));
  (*rec)->stop();
  std::lock_guard lock(mu);
  ASSERT_EQ(got.size(), 2u);  // block 0 and the session
  for (const auto& s : got) {
    // sample(): actual = reference + (1 mm, -0.5 mm, 0).
    EXPECT_NEAR(s.metrics.tracking_md_si[0], 0.001, 1e-9);
    EXPECT_NEAR(s.metrics.tracking_rmsd_si[1], 0.0005, 1e-9);
    EXPECT_EQ(s.metrics.samples, 4000u);
  }
  EXPECT_EQ(got.back().metrics.block_index, rehab::metrics::kWholeSession);
}

// kill -9 mid-session: at most 200 ms lost, the file intact, a restarted
// recorder continues the same session and records the loss as a gap.
TEST(Recorder, SurvivesKillDashNine) {
  TempDir dir;
  const auto path = dir.file("site.db");
  auto* shared = static_cast<std::atomic<std::uint64_t>*>(
      mmap(nullptr, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0));
  ASSERT_NE(shared, MAP_FAILED);
  new (shared) std::atomic<std::uint64_t>(0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    RecorderOptions o;
    o.summaries = false;
    auto rec = Recorder::start(sqlite_factory(path), o);
    if (!rec) _exit(3);
    (*rec)->push(event("ulrr-1", "S1", EventKind::kStart, 1));
    (*rec)->push(event("ulrr-1", "S1", EventKind::kBlockStart, 1, 0));
    auto next = std::chrono::steady_clock::now();
    for (std::uint64_t i = 1;; ++i) {  // a device at 1 kHz, until killed
      (*rec)->push(sample("ulrr-1", "S1", i, 0));
      shared->store(i);
      next += 1ms;
      std::this_thread::sleep_until(next);
    }
  }
  while (shared->load() < 1500) std::this_thread::sleep_for(1ms);
  ASSERT_EQ(kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status));
  const std::uint64_t pushed = shared->load();
  munmap(shared, 4096);

  // The file is intact: a full integrity check passes.
  SqliteOptions full;
  full.check = IntegrityCheck::kFull;
  std::uint64_t stored_before = 0;
  std::uint64_t last_stored = 0;
  {
    auto check = SqliteStore::open(path, full);
    ASSERT_TRUE(check) << check.error().message;
    auto s = (*check)->session({"ulrr-1", "S1"});
    ASSERT_TRUE(s && *s);
    stored_before = (*s)->record.samples_recorded;
    last_stored = (*s)->record.last_sequence;
  }
  EXPECT_EQ(stored_samples(path, {"ulrr-1", "S1"}), stored_before);
  EXPECT_GE(last_stored + 200, pushed) << "lost more than 200 ms at 1 kHz: pushed " << pushed << ", stored up to "
                                       << last_stored;

  // Restart: the device kept publishing; the recorder continues the session.
  auto rec = Recorder::start(sqlite_factory(path), {});
  ASSERT_TRUE(rec);
  for (std::uint64_t i = pushed + 1; i <= pushed + 500; ++i) (*rec)->push(sample("ulrr-1", "S1", i, 0));
  (*rec)->push(event("ulrr-1", "S1", EventKind::kBlockEnd, pushed + 500, 0));
  (*rec)->push(event("ulrr-1", "S1", EventKind::kStop, pushed + 500, 0));
  ASSERT_TRUE((*rec)->flush(10s));
  ASSERT_TRUE((*rec)->wait_summaries(20s));
  EXPECT_EQ((*rec)->stats().core.sessions_resumed, 1u);
  (*rec)->stop();
  auto store = open_store(path, true);
  auto all = store->sessions({});
  ASSERT_EQ(all->size(), 1u);
  const auto r = (*all)[0].record;
  EXPECT_EQ(r.samples_recorded, stored_before + 500);
  EXPECT_EQ(r.samples_lost, pushed - last_stored);
  EXPECT_EQ(r.end_reason, EndReason::kStopped);
  EXPECT_EQ(r.patient_id, "P-001");
  auto gaps = store->gaps({"ulrr-1", "S1"});
  if (pushed > last_stored) {
    ASSERT_EQ(gaps->size(), 1u);
    EXPECT_EQ((*gaps)[0].first_missing, last_stored + 1);
  }
  EXPECT_EQ(store->summaries({"ulrr-1", "S1"})->size(), 2u);
  EXPECT_EQ(store->runs()->size(), 2u);  // the killed run (never stopped) and the new one
  EXPECT_EQ((*store->runs())[0].stopped_utc_ns, 0);
}
