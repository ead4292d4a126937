// The recorder through a lost PostgreSQL connection: its backend terminated
// (pg_terminate_backend) and then the server restarted, mid-session, while
// two devices stream at ~1 kHz. The bounds are small (a 1024-sample queue, a
// pending batch of at most 1500 rows), so the restart (down for 2 s)
// outlasts them and some samples must be dropped. Checked: one session row per device, continued
// and ended; no sample stored twice; stored + lost = the sequence range; the
// gaps hold exactly the samples the recorder dropped, and none of them is
// stored. Runs its own server (deploy/postgres/test-server, as root): the
// restart would break the other tests' connections to the shared one.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "clinic/recording/pg_store.hpp"
#include "clinic/recording/recorder.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/recording/test_util.hpp"

using namespace std::chrono_literals;
using namespace rehab::recording;
using rehab::recording::test::event;
using rehab::recording::test::sample;
using rehab::recording::test::expect_stored_once;
using rehab::recording::test::stored_sequences;

namespace {

class OwnServer {
 public:
  OwnServer() {
    const char* s = std::getenv("REHAB_PG_SERVER");
    if (s == nullptr) throw std::runtime_error("REHAB_PG_SERVER is not set (tests/clinic/pgsql/CMakeLists.txt)");
    script_ = s;
    state_ = (std::filesystem::temp_directory_path() / ("rehab-pg-rc-" + std::to_string(getpid()))).string();
    if (std::system((script_ + " start " + state_ + " >/dev/null").c_str()) != 0)
      throw std::runtime_error("cannot start a PostgreSQL server of this test");
    std::ifstream in(state_ + "/uri");
    std::getline(in, uri_);
  }
  ~OwnServer() {
    (void)std::system((script_ + " stop " + state_ + " >/dev/null 2>&1").c_str());
    std::filesystem::remove_all(state_);
  }
  bool restart(int down_s) {
    return std::system((script_ + " restart " + state_ + " " + std::to_string(down_s) + " >/dev/null").c_str()) == 0;
  }
  const std::string& uri() const { return uri_; }

 private:
  std::string script_, state_, uri_;
};

}  // namespace

TEST(PgRecorder, ContinuesThroughATerminatedBackendAndAServerRestart) {
  OwnServer server;
  const auto uri = rehab::test::with_param(server.uri(), "site=north");
  PgStore* writer = nullptr;  // read after stop() only (the writer thread's)
  bool first = true;
  auto factory = [&]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    PgOptions o;
    o.exclusive = first;
    o.reconnect_min = 50ms;
    o.reconnect_max = 400ms;
    auto s = PgStore::open(uri, o);
    if (!s) return tl::unexpected(s.error());
    if (first) writer = s->get();
    first = false;
    return std::unique_ptr<SessionStore>(std::move(*s));
  };
  RecorderOptions ro;
  ro.sample_capacity = 1024;
  ro.max_pending_rows = 1500;
  ro.flush_interval = 20ms;
  ro.retry_backoff = 50ms;
  ro.summaries = false;
  ro.late_sample_grace = 0ms;
  auto started = Recorder::start(factory, ro);
  ASSERT_TRUE(started) << started.error().message;
  auto& rec = **started;
  const std::vector<std::string> devices = {"d1", "d2"};
  for (const auto& d : devices) ASSERT_TRUE(rec.push(event(d, "S1", EventKind::kStart, 0)));
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> last{0};
  std::uint64_t refused = 0;
  std::thread feeder([&] {
    for (std::uint64_t seq = 1; !stop.load(); ++seq) {
      for (const auto& d : devices)
        if (!rec.push(sample(d, "S1", seq))) ++refused;
      last = seq;
      std::this_thread::sleep_for(1ms);
    }
  });
  std::this_thread::sleep_for(1s);
  // An administrator ends the recorder's connection.
  int pid = 0;
  for (int i = 0; i < 100 && pid == 0; ++i) {
    auto r = rehab::test::pg_exec(
        uri, "SELECT pid FROM pg_stat_activity WHERE application_name LIKE 'rehab-recorder on %'");
    if (!r.empty()) pid = r[0][0].as<int>();
    else std::this_thread::sleep_for(20ms);
  }
  ASSERT_GT(pid, 0) << "the recorder's connection names itself";
  rehab::test::pg_exec(uri, "SELECT pg_terminate_backend(" + std::to_string(pid) + ")");
  std::this_thread::sleep_for(1s);
  // The server restarts (every connection closed), down for 2 s: longer
  // than the bounds hold at this rate (~2 kHz in all, 2524 samples).
  ASSERT_TRUE(server.restart(2));
  std::this_thread::sleep_for(2s);
  stop = true;
  feeder.join();
  const std::uint64_t n = last.load();
  for (const auto& d : devices) ASSERT_TRUE(rec.push(event(d, "S1", EventKind::kStop, n)));
  EXPECT_TRUE(rec.flush(20s));
  rec.stop();
  const auto stats = rec.stats();
  ASSERT_NE(writer, nullptr);
  EXPECT_GE(writer->reconnects(), 2u) << "terminated, then restarted";
  EXPECT_GT(stats.write_failures, 0u);
  EXPECT_EQ(stats.samples_dropped, refused);
  EXPECT_GT(stats.samples_dropped, 0u) << "the outage outlasted the bounds";
  std::cout << "measured: " << n << " samples per device pushed, " << stats.samples_dropped
            << " dropped (queue full while the server was down), " << stats.write_failures << " failed writes, "
            << writer->reconnects() << " reconnects\n";

  PgOptions ro_opts;
  ro_opts.read_only = true;
  auto reader = PgStore::open(uri, ro_opts);
  ASSERT_TRUE(reader) << reader.error().message;
  std::uint64_t lost_total = 0;
  for (const auto& d : devices) {
    SCOPED_TRACE(d);
    RecordedSession s;
    std::vector<std::uint64_t> seqs;
    ASSERT_NO_FATAL_FAILURE(expect_stored_once(**reader, d, n, &s, &seqs));
    EXPECT_EQ(s.started_utc_ns, rehab::recording::test::kT0);
    lost_total += s.samples_lost;
  }
  EXPECT_EQ(lost_total, stats.samples_dropped) << "the gaps are exactly what the recorder dropped";
  auto runs = (*reader)->runs();
  ASSERT_TRUE(runs);
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_NE((*runs)[0].stopped_utc_ns, 0);
}

// Two recorders sharing six devices (--share-devices); rec-a's backend is
// terminated and it stays disconnected for 1.5 s (its reconnection backoff):
// rec-b takes its devices, then rec-a reconnects, finds them held or
// written by rec-b (lost: its buffered rows dropped), and gets them back
// through the assignment. Checked for every device: one session row, no
// sequence stored twice (two recorders never wrote one device at once),
// stored + lost = the sequence range, nothing stored inside a gap.
TEST(PgRecorder, AGroupMemberThatLostItsConnectionHandsOverAndTakesBackCleanly) {
  OwnServer server;
  const auto uri = rehab::test::with_param(server.uri(), "site=grp");
  struct Member {
    std::string id;
    PgStore* writer = nullptr;
    bool first = true;
    std::unique_ptr<Recorder> rec;
  };
  Member a{"rec-a", nullptr, true, nullptr}, b{"rec-b", nullptr, true, nullptr};
  auto start = [&](Member& m, std::chrono::milliseconds reconnect_min) {
    auto factory = [&m, &uri, reconnect_min]() -> rehab::Result<std::unique_ptr<SessionStore>> {
      PgOptions o;
      if (m.first) o.group = PgGroupOptions{m.id, 1000ms};
      o.reconnect_min = reconnect_min;
      o.reconnect_max = reconnect_min;
      auto s = PgStore::open(uri, o);
      if (!s) return tl::unexpected(s.error());
      if (m.first) m.writer = s->get();
      m.first = false;
      return std::unique_ptr<SessionStore>(std::move(*s));
    };
    RecorderOptions ro;
    ro.summaries = false;
    ro.late_sample_grace = 0ms;
    ro.retry_backoff = 50ms;
    auto r = Recorder::start(factory, ro);
    if (!r) throw std::runtime_error(r.error().message);
    m.rec = std::move(*r);
  };
  start(a, 1500ms);
  start(b, 50ms);
  const std::vector<std::string> devices = {"d1", "d2", "d3", "d4", "d5", "d6"};
  for (const auto& d : devices)
    for (auto* m : {&a, &b}) m->rec->push(event(d, "S1", EventKind::kStart, 0));
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> last{0};
  std::thread feeder([&] {
    for (std::uint64_t seq = 1; !stop.load(); ++seq) {
      for (const auto& d : devices)
        for (auto* m : {&a, &b}) m->rec->push(sample(d, "S1", seq));  // each receives every device, as over DDS
      last = seq;
      std::this_thread::sleep_for(1ms);
    }
  });
  std::this_thread::sleep_for(2s);
  int pid = 0;
  for (int i = 0; i < 100 && pid == 0; ++i) {
    auto r = rehab::test::pg_exec(uri, "SELECT pid FROM pg_stat_activity WHERE application_name LIKE 'rehab-recorder ''rec-a'' on %'");
    if (!r.empty()) pid = r[0][0].as<int>();
    else std::this_thread::sleep_for(20ms);
  }
  ASSERT_GT(pid, 0);
  rehab::test::pg_exec(uri, "SELECT pg_terminate_backend(" + std::to_string(pid) + ")");
  // An event of every device while rec-a is cut off and before rec-b has
  // noticed: rec-b drops those of rec-a's devices (not its own yet), rec-a
  // holds them; they must be stored once all the same.
  const std::uint64_t mark = last.load();
  for (const auto& d : devices)
    for (auto* m : {&a, &b}) m->rec->push(event(d, "S1", EventKind::kRepetition, mark, 0, 1));
  std::this_thread::sleep_for(5s);
  stop = true;
  feeder.join();
  const std::uint64_t n = last.load();
  for (const auto& d : devices)
    for (auto* m : {&a, &b}) m->rec->push(event(d, "S1", EventKind::kStop, n));
  EXPECT_TRUE(a.rec->flush(20s));
  EXPECT_TRUE(b.rec->flush(20s));
  std::this_thread::sleep_for(1s);  // a last membership step of both
  a.rec->stop();
  b.rec->stop();
  const auto sa = a.rec->stats(), sb = b.rec->stats();
  std::cout << "measured: " << n << " samples per device; rec-a reconnects " << a.writer->reconnects()
            << ", devices lost " << sa.devices_lost << " (rows dropped: " << sa.samples_discarded << " samples), "
            << "claimed " << sa.devices_claimed << "; rec-b claimed " << sb.devices_claimed << ", released "
            << sb.devices_released << "\n";
  EXPECT_GE(a.writer->reconnects(), 1u);
  EXPECT_GT(sa.devices_lost, 0u) << "rec-b took rec-a's devices while it was disconnected";
  EXPECT_GT(sb.devices_claimed, 0u);

  PgOptions ro_opts;
  ro_opts.read_only = true;
  auto reader = PgStore::open(uri, ro_opts);
  ASSERT_TRUE(reader) << reader.error().message;
  for (const auto& d : devices) {
    SCOPED_TRACE(d);
    SessionFilter f;
    f.device_id = d;
    auto all = (*reader)->sessions(f);
    ASSERT_TRUE(all);
    ASSERT_EQ(all->size(), 1u);
    const auto& s = (*all)[0].record;
    EXPECT_EQ(s.end_reason, EndReason::kStopped);
    const std::vector<std::uint64_t> seqs = stored_sequences(**reader, {d, "S1"});
    for (std::size_t i = 1; i < seqs.size(); ++i) ASSERT_LT(seqs[i - 1], seqs[i]) << "no sample stored twice";
    EXPECT_EQ(seqs.size(), s.samples_recorded);
    EXPECT_EQ(s.samples_recorded + s.samples_lost, n);
    auto gaps = (*reader)->gaps({d, "S1"});
    ASSERT_TRUE(gaps);
    std::uint64_t in_gaps = 0;
    for (const auto& g : *gaps) {
      in_gaps += g.count;
      const auto lo = std::lower_bound(seqs.begin(), seqs.end(), g.first_missing);
      EXPECT_TRUE(lo == seqs.end() || *lo >= g.first_missing + g.count) << "gap " << g.first_missing;
    }
    EXPECT_EQ(in_gaps, s.samples_lost);
    auto events = (*reader)->events({d, "S1"});
    ASSERT_TRUE(events);
    EXPECT_EQ(std::count_if(events->begin(), events->end(),
                            [&](const SessionEventRecord& e) {
                              return e.kind == EventKind::kRepetition && e.state_sequence == mark;
                            }),
              1)
        << "the event sent while rec-a was cut off, stored once";
  }
  EXPECT_EQ(sa.records_discarded, 0u);
}
