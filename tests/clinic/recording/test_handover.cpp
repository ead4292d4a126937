// Several recorders, one database: the device assignment (rendezvous
// hashing, shard.hpp), and the hand-over of a device from one recorder to
// another in RecorderCore and in the threaded Recorder (a WriterGroup over
// SQLite, in memory: the locks and leases PgStore keeps in PostgreSQL,
// tests/clinic/recording/test_pg_store.cpp). No DDS.
#include <gtest/gtest.h>

#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "clinic/recording/recorder.hpp"
#include "clinic/recording/recorder_core.hpp"
#include "clinic/recording/shard.hpp"
#include "test_util.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;
using namespace std::chrono_literals;

namespace {

std::vector<std::string> device_ids(int n) {
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.push_back("dev-" + std::to_string(i));
  return out;
}

std::map<std::string, std::string> assign(const std::vector<std::string>& devices,
                                          const std::vector<std::string>& members) {
  std::map<std::string, std::string> out;
  for (const auto& d : devices) out[d] = rendezvous_owner(d, members);
  return out;
}

void commit(RecorderCore& core, SessionStore& store) {
  auto st = store.write(core.prepare_batch());
  ASSERT_TRUE(st) << st.error().message;
  core.batch_written();
}

}  // namespace

// --- assignment ---

TEST(Rendezvous, WeightsAreFixedAcrossBuilds) {
  // Recorders of different builds must agree: these values are the hash's
  // definition (FNV-1a 64 of length + member + device, splitmix64 finaliser).
  EXPECT_EQ(rendezvous_weight("rec-a", "spindle-01"), rendezvous_weight("rec-a", "spindle-01"));
  EXPECT_NE(rendezvous_weight("rec-a", "spindle-01"), rendezvous_weight("rec-b", "spindle-01"));
  EXPECT_NE(rendezvous_weight("ab", "c"), rendezvous_weight("a", "bc"));
  EXPECT_EQ(rendezvous_weight("", ""), 0x5ba314b8cfda3b6bULL) << std::hex << rendezvous_weight("", "");
  EXPECT_EQ(rendezvous_weight("rec-a", "spindle-01"), 0xe9deb9a1bee2655bULL)
      << std::hex << rendezvous_weight("rec-a", "spindle-01");
}

TEST(Rendezvous, EveryDeviceHasOneOwnerAndTheSharesAreEven) {
  const auto devices = device_ids(3000);
  const std::vector<std::string> members{"rec-a", "rec-b", "rec-c"};
  std::map<std::string, int> count;
  for (const auto& [d, m] : assign(devices, members)) {
    ASSERT_TRUE(m == "rec-a" || m == "rec-b" || m == "rec-c") << d << " -> " << m;
    ++count[m];
  }
  for (const auto& m : members) {
    EXPECT_GT(count[m], 850) << m;  // 1000 each expected
    EXPECT_LT(count[m], 1150) << m;
  }
  // The order of the member list does not matter.
  EXPECT_EQ(assign(devices, members), assign(devices, {"rec-c", "rec-a", "rec-b"}));
  EXPECT_EQ(rendezvous_owner("dev-1", {}), "");
}

TEST(Rendezvous, OnlyTheDevicesOfALeavingRecorderMove) {
  const auto devices = device_ids(2000);
  const auto three = assign(devices, {"rec-a", "rec-b", "rec-c"});
  const auto two = assign(devices, {"rec-a", "rec-c"});  // rec-b stopped
  int moved = 0;
  std::map<std::string, int> to;
  for (const auto& d : devices) {
    if (three.at(d) == "rec-b") {
      ++moved;
      ++to[two.at(d)];
    } else {
      EXPECT_EQ(two.at(d), three.at(d)) << d << " moved although its recorder stayed";
    }
  }
  EXPECT_GT(moved, 500);
  // ... and they spread over the remaining ones, not all onto one.
  EXPECT_GT(to["rec-a"], moved / 3);
  EXPECT_GT(to["rec-c"], moved / 3);
  // A recorder joining takes devices only for itself.
  const auto four = assign(devices, {"rec-a", "rec-b", "rec-c", "rec-d"});
  int taken = 0;
  for (const auto& d : devices) {
    if (four.at(d) == "rec-d") ++taken;
    else EXPECT_EQ(four.at(d), three.at(d)) << d;
  }
  EXPECT_GT(taken, 350);
  EXPECT_LT(taken, 650);
}

// --- RecorderCore hand-over (two cores, one store) ---

TEST(Handover, TakerContinuesTheSessionRowAndRecordsTheGap) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  const SessionIdentity key{"ulrr-1", "S1"};
  {
    RecorderCore a(*store);
    a.on_event(event("ulrr-1", "S1", EventKind::kStart, 1));
    for (std::uint64_t i = 1; i <= 100; ++i) a.on_sample(sample("ulrr-1", "S1", i));
    commit(a, *store);
    for (std::uint64_t i = 101; i <= 120; ++i) a.on_sample(sample("ulrr-1", "S1", i));
    // a is killed here: 101..120 were never committed.
  }
  RecorderCore b(*store);
  // b received the device all along but did not own it; now it takes over.
  b.adopt_device("ulrr-1", "taken over by recorder rec-b");
  for (std::uint64_t i = 131; i <= 200; ++i) b.on_sample(sample("ulrr-1", "S1", i));
  b.on_event(event("ulrr-1", "S1", EventKind::kStop, 200));
  commit(b, *store);
  commit(b, *store);

  auto all = store->sessions({});
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 1u) << "the same session row, not a second one";
  const auto& r = (*all)[0].record;
  EXPECT_EQ(r.samples_recorded, 170u);
  EXPECT_EQ(r.samples_lost, 30u);
  EXPECT_EQ(r.gaps, 1u);
  EXPECT_EQ(r.first_sequence, 1u);
  EXPECT_EQ(r.last_sequence, 200u);
  EXPECT_EQ(r.end_reason, EndReason::kStopped);
  auto gaps = store->gaps(key);
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 101u);
  EXPECT_EQ((*gaps)[0].count, 30u);
  EXPECT_EQ((*gaps)[0].before_utc_ns, sample("ulrr-1", "S1", 100).t_utc_ns) << "from the last sample the other stored";
  auto seqs = stored_sequences(*store, key);
  ASSERT_EQ(seqs.size(), 170u);
  EXPECT_TRUE(std::is_sorted(seqs.begin(), seqs.end()));
  EXPECT_EQ(std::set<std::uint64_t>(seqs.begin(), seqs.end()).size(), seqs.size()) << "no sample twice";
  auto events = store->events(key);
  ASSERT_TRUE(events);
  bool noted = false;
  for (const auto& e : *events)
    if (e.kind == EventKind::kRecorderResumed)
      noted = e.detail.find("taken over by recorder rec-b") != std::string::npos;
  EXPECT_TRUE(noted) << "the hand-over is in the session's event log";
}

TEST(Handover, LateSamplesTheOtherStoredAreDuplicatesNotAReset) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  const SessionIdentity key{"ulrr-1", "S1"};
  {
    RecorderCore a(*store);
    a.on_event(event("ulrr-1", "S1", EventKind::kStart, 1));
    for (std::uint64_t i = 1; i <= 100; ++i) a.on_sample(sample("ulrr-1", "S1", i));
    commit(a, *store);
  }
  RecorderCore b(*store);
  b.adopt_device("ulrr-1", "taken over by recorder rec-b");
  // The taker's reader lags: it still delivers samples the other stored.
  for (std::uint64_t i = 95; i <= 150; ++i) b.on_sample(sample("ulrr-1", "S1", i));
  commit(b, *store);
  EXPECT_EQ(b.counters().duplicates, 6u);
  EXPECT_EQ(b.counters().sequence_resets, 0u) << "not taken for a device restart";
  EXPECT_EQ(b.counters().sessions_abandoned, 0u);
  auto s = store->session(key);
  ASSERT_TRUE(s && *s);
  EXPECT_EQ((*s)->record.samples_recorded, 150u);
  EXPECT_EQ((*s)->record.samples_lost, 0u);
  EXPECT_EQ((*s)->record.ended_utc_ns, 0) << "still open";
  EXPECT_EQ(stored_sequences(*store, key).size(), 150u);
  // A genuine device restart after the hand-over is still one.
  for (std::uint64_t i = 1; i <= 10; ++i) {
    auto x = sample("ulrr-1", "S2", i);
    x.t_utc_ns += 1'000'000'000;  // after the stored samples
    b.on_sample(x);
  }
  EXPECT_EQ(b.counters().sequence_resets, 1u);
}

TEST(Handover, AReleasedDeviceTakenBackIsReloadedFromTheStore) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  const SessionIdentity key{"ulrr-1", "S1"};
  RecorderCore b(*store);
  b.on_event(event("ulrr-1", "S1", EventKind::kStart, 1));
  for (std::uint64_t i = 1; i <= 50; ++i) b.on_sample(sample("ulrr-1", "S1", i));
  commit(b, *store);
  b.release_device("ulrr-1");  // the device moved to a
  {
    RecorderCore a(*store);
    a.adopt_device("ulrr-1", "taken over by recorder rec-a");
    for (std::uint64_t i = 51; i <= 100; ++i) a.on_sample(sample("ulrr-1", "S1", i));
    commit(a, *store);
  }
  // ... and back to b, whose memory of the device (50) is stale.
  b.adopt_device("ulrr-1", "taken over by recorder rec-b");
  for (std::uint64_t i = 101; i <= 120; ++i) b.on_sample(sample("ulrr-1", "S1", i));
  commit(b, *store);
  auto s = store->session(key);
  ASSERT_TRUE(s && *s);
  EXPECT_EQ((*s)->record.samples_recorded, 120u) << "b continued a's counters, not its own of before";
  EXPECT_EQ((*s)->record.samples_lost, 0u) << "a's samples are not a gap";
  EXPECT_EQ((*s)->record.last_sequence, 120u);
  auto gaps = store->gaps(key);
  ASSERT_TRUE(gaps);
  EXPECT_TRUE(gaps->empty());
  EXPECT_EQ(stored_sequences(*store, key).size(), 120u);
}

// --- the threaded Recorder with a group of writers ---

namespace {

// What PostgreSQL does for PgStore's groups: member leases and per-device
// locks, in memory. kill() is a kill -9: the member's locks and membership
// are gone at once; its store then refuses every write (its connection is).
class FakeServer {
 public:
  std::vector<std::string> heartbeat(const std::string& m) {
    std::lock_guard l(mu_);
    if (!dead_.count(m)) members_.insert(m);
    return {members_.begin(), members_.end()};
  }
  bool claim(const std::string& m, const std::string& d) {
    std::lock_guard l(mu_);
    if (dead_.count(m)) return false;
    auto [it, inserted] = owner_.try_emplace(d, m);
    return inserted || it->second == m;
  }
  void release(const std::string& m, const std::string& d) {
    std::lock_guard l(mu_);
    if (auto it = owner_.find(d); it != owner_.end() && it->second == m) owner_.erase(it);
  }
  bool holds(const std::string& m, std::string_view d) const {
    std::lock_guard l(mu_);
    auto it = owner_.find(std::string(d));
    return !dead_.count(m) && it != owner_.end() && it->second == m;
  }
  void leave(const std::string& m) {
    std::lock_guard l(mu_);
    members_.erase(m);
    for (auto it = owner_.begin(); it != owner_.end();) it = it->second == m ? owner_.erase(it) : std::next(it);
  }
  void kill(const std::string& m) {
    leave(m);
    std::lock_guard l(mu_);
    dead_.insert(m);
  }
  bool dead(const std::string& m) const {
    std::lock_guard l(mu_);
    return dead_.count(m) != 0;
  }

 private:
  mutable std::mutex mu_;
  std::set<std::string> members_, dead_;
  std::map<std::string, std::string> owner_;
};

class FakeGroup final : public WriterGroup {
 public:
  FakeGroup(FakeServer& s, std::string id) : s_(s), id_(std::move(id)) {}
  const std::string& member_id() const noexcept override { return id_; }
  rehab::Result<std::vector<std::string>> heartbeat() override {
    if (s_.dead(id_)) return rehab::error("connection lost");
    return s_.heartbeat(id_);
  }
  rehab::Result<bool> claim(const std::string& d) override {
    if (s_.dead(id_)) return rehab::error("connection lost");
    return s_.claim(id_, d);
  }
  rehab::Status release(const std::string& d) override {
    s_.release(id_, d);
    return {};
  }
  bool holds(std::string_view d) const noexcept override { return s_.holds(id_, d); }
  rehab::Status leave() override {
    s_.leave(id_);
    return {};
  }

 private:
  FakeServer& s_;
  std::string id_;
};

// A SqliteStore connection as one writer of a group: refuses rows of a
// device it does not hold, as PgStore does.
class GroupStore final : public SessionStore {
 public:
  GroupStore(std::unique_ptr<SqliteStore> inner, FakeServer& s, std::string id)
      : inner_(std::move(inner)), group_(s, std::move(id)) {}
  WriterGroup* group() noexcept override { return &group_; }
  rehab::Status write(const WriteBatch& b) override {
    auto foreign = [&](std::string_view d) { return !group_.holds(d); };
    for (const auto& x : b.samples)
      if (foreign(x.device_id.view())) return rehab::error("write refused: " + x.device_id.str() + " not held");
    for (const auto& x : b.sessions)
      if (foreign(x.key.device_id)) return rehab::error("write refused: " + x.key.device_id + " not held");
    for (const auto& x : b.events)
      if (foreign(x.device_id)) return rehab::error("write refused: " + x.device_id + " not held");
    for (const auto& x : b.gaps)
      if (foreign(x.device_id)) return rehab::error("write refused: " + x.device_id + " not held");
    for (const auto& x : b.device_progress)
      if (foreign(x.device_id)) return rehab::error("write refused: " + x.device_id + " not held");
    return inner_->write(b);
  }
  rehab::Result<std::vector<SessionInfo>> sessions(const SessionFilter& f) override { return inner_->sessions(f); }
  rehab::Result<std::optional<SessionInfo>> session(const SessionIdentity& k) override { return inner_->session(k); }
  rehab::Result<std::vector<SessionInfo>> sessions_with_id(const std::string& id) override {
    return inner_->sessions_with_id(id);
  }
  rehab::Result<std::vector<BlockRecord>> blocks(const SessionIdentity& k) override { return inner_->blocks(k); }
  rehab::Result<std::vector<SessionEventRecord>> events(const SessionIdentity& k) override { return inner_->events(k); }
  rehab::Result<std::vector<FaultRecord>> faults(const SessionIdentity& k) override { return inner_->faults(k); }
  rehab::Result<std::vector<GapRecord>> gaps(const SessionIdentity& k) override { return inner_->gaps(k); }
  rehab::Result<std::vector<SummaryRecord>> summaries(const SessionIdentity& k) override {
    return inner_->summaries(k);
  }
  rehab::Result<std::optional<DeviceInfoRecord>> device(const std::string& d) override { return inner_->device(d); }
  rehab::Result<std::optional<DeviceProgress>> progress(const std::string& d) override {
    return inner_->progress(d);
  }
  rehab::Result<std::vector<RunRecord>> runs() override { return inner_->runs(); }
  rehab::Status for_each_sample(const SessionIdentity& k, const TimeRange& r,
                                const std::function<bool(const StateSample&)>& v) override {
    return inner_->for_each_sample(k, r, v);
  }

 private:
  std::unique_ptr<SqliteStore> inner_;
  FakeGroup group_;
};

std::unique_ptr<Recorder> start_member(const std::string& path, FakeServer& server, const std::string& id) {
  RecorderOptions o;
  o.flush_interval = 20ms;
  o.membership_interval = 20ms;
  o.summaries = false;
  o.stop_timeout = 500ms;  // a killed member's store refuses for ever
  auto r = Recorder::start(
      [path, &server, id]() -> rehab::Result<std::unique_ptr<SessionStore>> {
        return std::unique_ptr<SessionStore>(std::make_unique<GroupStore>(open_store(path), server, id));
      },
      o);
  if (!r) throw std::runtime_error(r.error().message);
  return std::move(*r);
}

bool eventually(const std::function<bool()>& f, std::chrono::milliseconds limit = 5s) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (f()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return f();
}

}  // namespace

// Both recorders receive every device (as from DDS); each stores only its
// own, and together every device exactly once. One is killed mid-session:
// the other takes its devices over, continues their session rows, and the
// samples nobody stored are gaps; nothing is stored twice or lost silently.
TEST(GroupRecorder, DevicesAreSharedAndAKilledMembersDevicesAreTakenOver) {
  TempDir dir;
  const std::string path = dir.file("site.db");
  (void)open_store(path);  // schema created once, before the two writers
  FakeServer server;
  auto a = start_member(path, server, "rec-a");
  auto b = start_member(path, server, "rec-b");
  const auto devices = device_ids(8);
  const auto owner = assign(devices, {"rec-a", "rec-b"});
  ASSERT_GT(std::count_if(owner.begin(), owner.end(), [](const auto& p) { return p.second == "rec-a"; }), 0);
  ASSERT_GT(std::count_if(owner.begin(), owner.end(), [](const auto& p) { return p.second == "rec-b"; }), 0);
  std::uint64_t seq = 0;
  auto publish = [&](std::uint64_t until) {  // every device's samples to both recorders
    for (; seq < until; ++seq) {
      for (const auto& d : devices) {
        auto s = sample(d, "S-" + d, seq + 1);
        a->push(s);
        b->push(s);
      }
    }
  };
  // Both see every device; each claims its own.
  publish(10);
  const auto of_a = static_cast<std::size_t>(
      std::count_if(owner.begin(), owner.end(), [](const auto& p) { return p.second == "rec-a"; }));
  ASSERT_TRUE(eventually([&] {
    return a->stats().devices_held == of_a && b->stats().devices_held == devices.size() - of_a;
  })) << a->stats().devices_held << " " << b->stats().devices_held;
  publish(500);
  ASSERT_TRUE(a->flush(5s));
  ASSERT_TRUE(b->flush(5s));
  EXPECT_GT(a->stats().samples_not_owned, 0u);
  {
    auto check = open_store(path, true);
    for (const auto& d : devices) {
      auto s = check->session({d, "S-" + d});
      ASSERT_TRUE(s && *s) << d;
      // The first samples, before the claim, went to nobody: a leading gap is not
      // known (no START), so they are simply not in the session.
      EXPECT_EQ((*s)->record.last_sequence, 500u) << d;
      auto seqs = stored_sequences(*check, {d, "S-" + d});
      EXPECT_EQ(std::set<std::uint64_t>(seqs.begin(), seqs.end()).size(), seqs.size()) << d << ": stored twice";
    }
  }
  std::map<std::string, std::uint64_t> before, gaps_before;
  {
    auto check = open_store(path, true);
    for (const auto& d : devices) {
      const auto r = (*check->session({d, "S-" + d}))->record;
      before[d] = r.samples_recorded;
      gaps_before[d] = r.gaps;
    }
  }
  // kill -9 of rec-a: its locks and membership are gone; whatever it still
  // has uncommitted can no longer be written.
  server.kill("rec-a");
  publish(1500);
  ASSERT_TRUE(eventually([&] { return b->stats().devices_held == devices.size(); })) << b->stats().devices_held;
  publish(2500);
  ASSERT_TRUE(b->flush(5s));
  const auto sb = b->stats();
  EXPECT_GT(sb.devices_claimed, 0u);
  b->stop();
  a->stop();  // its writes are refused: nothing more of it is stored
  auto check = open_store(path, true);
  for (const auto& d : devices) {
    auto s = check->session({d, "S-" + d});
    ASSERT_TRUE(s && *s) << d;
    const auto& r = (*s)->record;
    auto seqs = stored_sequences(*check, {d, "S-" + d});
    EXPECT_EQ(std::set<std::uint64_t>(seqs.begin(), seqs.end()).size(), seqs.size()) << d << ": stored twice";
    EXPECT_EQ(seqs.size(), r.samples_recorded) << d;
    EXPECT_EQ(r.last_sequence, 2500u) << d << " recorded to the end by " << owner.at(d) << " then rec-b";
    // Every sample from the session's first stored one to its last is
    // stored or in a gap (accounted): none vanished.
    EXPECT_EQ(r.samples_recorded + r.samples_lost, r.last_sequence - r.first_sequence + 1) << d;
    if (owner.at(d) == "rec-a") {
      EXPECT_GT(r.gaps, gaps_before[d]) << d << ": the hand-over is a gap";
      EXPECT_GT(r.samples_recorded, before[d]) << d << ": continued by rec-b";
    } else {
      EXPECT_EQ(r.gaps, gaps_before[d]) << d << ": rec-b's own device lost nothing at the kill";
    }
    SessionFilter f;
    f.device_id = d;
    auto sessions = check->sessions(f);
    ASSERT_TRUE(sessions);
    EXPECT_EQ(sessions->size(), 1u) << d << ": one row, continued";
  }
}

// A clean stop hands every device on at once (no lease to wait for) and the
// device moves back when the recorder returns.
TEST(GroupRecorder, AStoppedMemberHandsItsDevicesOnAndGetsThemBack) {
  TempDir dir;
  const std::string path = dir.file("site.db");
  (void)open_store(path);
  FakeServer server;
  auto a = start_member(path, server, "rec-a");
  auto b = start_member(path, server, "rec-b");
  const auto devices = device_ids(6);
  std::uint64_t seq = 0;
  std::vector<Recorder*> live{a.get(), b.get()};
  auto publish = [&](std::uint64_t until) {
    for (; seq < until; ++seq)
      for (const auto& d : devices)
        for (auto* r : live) r->push(sample(d, "S-" + d, seq + 1));
  };
  publish(10);
  ASSERT_TRUE(eventually([&] { return a->stats().devices_held + b->stats().devices_held == devices.size(); }));
  publish(300);
  a->stop();
  live = {b.get()};
  publish(600);
  ASSERT_TRUE(eventually([&] { return b->stats().devices_held == devices.size(); }));
  publish(900);
  auto a2 = start_member(path, server, "rec-a");
  live = {a2.get(), b.get()};
  publish(1000);
  ASSERT_TRUE(eventually([&] { return a2->stats().devices_held > 0 && b->stats().devices_released > 0; }));
  ASSERT_TRUE(eventually([&] {
    return a2->stats().devices_held + b->stats().devices_held == devices.size();
  }));
  publish(1500);
  a2->stop();
  b->stop();
  auto check = open_store(path, true);
  for (const auto& d : devices) {
    auto s = check->session({d, "S-" + d});
    ASSERT_TRUE(s && *s);
    const auto& r = (*s)->record;
    auto seqs = stored_sequences(*check, {d, "S-" + d});
    EXPECT_EQ(std::set<std::uint64_t>(seqs.begin(), seqs.end()).size(), seqs.size()) << d << ": stored twice";
    EXPECT_EQ(r.last_sequence, 1500u) << d;
    EXPECT_EQ(r.samples_recorded + r.samples_lost, r.last_sequence - r.first_sequence + 1) << d;
  }
}

// A device seen for the first time: its START and first samples arrive
// before any recorder has claimed it. They are held back until the
// membership step decides, then stored by the one that claims it: nothing
// of the session's start is lost (it would be lost without a gap: nothing
// before the first stored sample to show a jump).
TEST(GroupRecorder, ANewDevicesFirstRecordsAreKeptUntilItIsClaimed) {
  TempDir dir;
  const std::string path = dir.file("site.db");
  (void)open_store(path);
  FakeServer server;
  auto a = start_member(path, server, "rec-a");
  auto b = start_member(path, server, "rec-b");
  ASSERT_TRUE(eventually([&] { return a->stats().members == 2 && b->stats().members == 2; }));
  const auto devices = device_ids(6);
  for (const auto& d : devices) {
    for (auto* r : {a.get(), b.get()}) {
      r->push(event(d, "S-" + d, EventKind::kStart, 0));
      for (std::uint64_t i = 1; i <= 200; ++i) r->push(sample(d, "S-" + d, i));
    }
  }
  ASSERT_TRUE(eventually([&] { return a->stats().devices_held + b->stats().devices_held == devices.size(); }));
  ASSERT_TRUE(a->flush(5s));
  ASSERT_TRUE(b->flush(5s));
  const auto sa = a->stats(), sb = b->stats();
  EXPECT_EQ(sa.samples_not_owned + sb.samples_not_owned, 200u * devices.size()) << "each sample kept by one";
  a->stop();
  b->stop();
  auto check = open_store(path, true);
  for (const auto& d : devices) {
    auto s = check->session({d, "S-" + d});
    ASSERT_TRUE(s && *s) << d;
    const auto& r = (*s)->record;
    EXPECT_EQ(r.first_sequence, 1u) << d;
    EXPECT_EQ(r.samples_recorded, 200u) << d;
    EXPECT_EQ(r.samples_lost, 0u) << d;
    EXPECT_EQ(r.patient_id, "P-001") << d << ": the START event was stored";
  }
}
