// The recorder through a cut network to PostgreSQL: the server in a network
// namespace of its own behind a veth pair (tests/deploy/pg-over-veth, TCP),
// and mid-session every packet between them is silently dropped (nftables:
// no RST, no FIN), the server's answers 300 ms before what it receives, so
// that a write arrives and commits but its answer is lost, as when a WAN link
// dies under a write. The link returns after 30 s. With the product's
// timeouts (PgStore: keepalives 10 s + 3 x 5 s, tcp_user_timeout 20 s, on
// both ends) checked:
//  - the recorder notices (a failed write) within the 20 s user timeout
//    (plus retransmission granularity), not the kernel's ~15 min;
//  - it keeps taking samples while cut off (its queue and pending batch,
//    small here so that the outage outlasts them and some are dropped);
//  - it writes again soon after the link returns: the server dropped the
//    dead connection (and its site lock) on its own side too;
//  - every sample stored once or counted in a gap, never both, never twice;
//    the progress the clinic is shown (stored_progress) is what is stored.
// Runs as root: the test moves itself into a network namespace of its own
// first (its links never touch the host's).
#include <gtest/gtest.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "clinic/recording/pg_store.hpp"
#include "clinic/recording/recorder.hpp"
#include "device/core/clock.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/recording/test_util.hpp"

using namespace std::chrono_literals;
using namespace rehab::recording;
using rehab::recording::test::event;
using rehab::recording::test::sample;
using rehab::recording::test::expect_stored_once;
using rehab::recording::test::stored_sequences;

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The server behind the link, in this process's own network namespace.
class ServerOverLink {
 public:
  ServerOverLink() {
    const char* src = std::getenv("REHAB_SOURCE_DIR");
    if (src == nullptr) throw std::runtime_error("REHAB_SOURCE_DIR is not set (rehab_test sets it)");
    script_ = std::string(src) + "/tests/deploy/pg-over-veth";
    // Before any thread: the ones started later (the recorder's) inherit it.
    if (unshare(CLONE_NEWNET) != 0)
      throw std::runtime_error("cannot make a network namespace (unshare CLONE_NEWNET): run as root");
    state_ = (std::filesystem::temp_directory_path() / ("rehab-pg-cut-" + std::to_string(getpid()))).string();
    if (!run("up")) throw std::runtime_error("cannot start the PostgreSQL server behind the link (" + script_ + ")");
    std::ifstream in(state_ + "/uri");
    std::getline(in, uri_);
  }
  ~ServerOverLink() {
    (void)run("down");
    std::filesystem::remove_all(state_);
  }
  bool cut() { return run("cut", "server-first"); }
  bool restore() { return run("restore"); }
  const std::string& uri() const { return uri_; }

 private:
  bool run(const std::string& what, const std::string& arg = "") {
    return std::system((script_ + " " + what + " " + state_ + " " + arg + " >/dev/null").c_str()) == 0;
  }
  std::string script_, state_, uri_;
};

}  // namespace

TEST(PgLinkCut, TheRecorderNoticesACutLinkKeepsBufferingAndStoresEverySampleOnceAfterIt) {
  ServerOverLink server;
  const auto uri = rehab::test::with_param(server.uri(), "site=cut");
  PgStore* writer = nullptr;  // read after stop() only (the writer thread's)
  bool first = true;
  auto factory = [&]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    PgOptions o;
    o.exclusive = first;  // the site's lock: held by the dead connection's backend until the server drops it
    o.reconnect_min = 200ms;
    o.reconnect_max = 1000ms;
    auto s = PgStore::open(uri, o);
    if (!s) return tl::unexpected(s.error());
    if (first) writer = s->get();
    first = false;
    return std::unique_ptr<SessionStore>(std::move(*s));
  };
  RecorderOptions ro;
  ro.sample_capacity = 8192;  // ~4 s at this rate, the pending batch ~4 s more: the 30 s cut outlasts them
  ro.max_pending_rows = 8000;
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
  std::this_thread::sleep_for(2s);
  ASSERT_EQ(rec.stats().write_failures, 0u) << rec.stats().last_error;
  // The recorder's server process (it names itself when it takes the site's lock).
  const auto backend = rehab::test::pg_exec(
      uri, "SELECT pid FROM pg_stat_activity WHERE application_name LIKE 'rehab-recorder on %'");
  ASSERT_EQ(backend.size(), 1u);
  const int old_pid = backend[0][0].as<int>();

  const auto cut_at = Clock::now();
  ASSERT_TRUE(server.cut());
  const std::int64_t cut_utc_ns = rehab::utc_ns();  // nothing answered after this
  double noticed_s = -1;
  std::uint64_t accepted_at_notice = 0;
  while (seconds_since(cut_at) < 30) {
    const auto st = rec.stats();
    if (noticed_s < 0 && st.write_failures > 0) {
      noticed_s = seconds_since(cut_at);
      accepted_at_notice = st.samples_accepted;
    }
    std::this_thread::sleep_for(50ms);
  }
  const auto during = rec.stats();
  const auto progress_during = rec.stored_progress();
  const auto restored_at = Clock::now();
  ASSERT_TRUE(server.restore());
  // The server gave up on the dead connection during the cut (its answer
  // unacknowledged: only its own tcp_user_timeout ends it; keepalives do not
  // run while data is outstanding): the site's lock is free for the
  // reconnection. Otherwise the server holds it until its next
  // retransmission reaches the recorder's host (up to 2 min after the link
  // returns) or its retransmissions run out (~15 min).
  const auto old_left = rehab::test::pg_exec(uri, "SELECT count(*) FROM pg_stat_activity WHERE pid = " + std::to_string(old_pid));
  const auto written_before = rec.stats().batches_written;
  double rewritten_s = -1;
  while (seconds_since(restored_at) < 40) {
    if (rec.stats().batches_written > written_before) {
      rewritten_s = seconds_since(restored_at);
      break;
    }
    std::this_thread::sleep_for(50ms);
  }
  std::this_thread::sleep_for(2s);
  stop = true;
  feeder.join();
  const std::uint64_t n = last.load();
  for (const auto& d : devices) ASSERT_TRUE(rec.push(event(d, "S1", EventKind::kStop, n)));
  EXPECT_TRUE(rec.flush(20s));
  const auto progress = rec.stored_progress();
  rec.stop();
  const auto stats = rec.stats();
  ASSERT_NE(writer, nullptr);
  std::cout << "measured: write failure seen " << noticed_s << " s after the cut; first batch written "
            << rewritten_s << " s after the link returned; " << n << " samples per device, "
            << stats.samples_dropped << " dropped, " << stats.write_failures << " failed writes, "
            << writer->reconnects() << " reconnects; last error: " << during.last_error << "\n";
  // 20 s user timeout plus the retransmission timer's granularity; the
  // kernel alone would take ~15 min (tcp_retries2).
  EXPECT_GT(noticed_s, 0) << "no failed write in the 30 s cut: the writer is stuck in a call";
  EXPECT_LT(noticed_s, 25);
  EXPECT_GT(during.samples_accepted, accepted_at_notice) << "samples still taken while cut off";
  EXPECT_EQ(old_left[0][0].as<int>(), 0) << "the dead connection's server process " << old_pid
                                          << " still held the site's lock when the link returned";
  EXPECT_GT(rewritten_s, 0) << "nothing written in the 40 s after the link returned: " << rec.stats().last_error;
  // A connection attempt under way when the link returns waits for its
  // next SYN (connect_timeout 10 s bounds it), then the backoff (1 s here).
  EXPECT_LT(rewritten_s, 15);
  EXPECT_EQ(writer->reconnects(), 1u);
  EXPECT_EQ(stats.samples_dropped, refused);
  EXPECT_GT(stats.samples_dropped, 0u) << "the cut outlasted the bounds";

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
    lost_total += s.samples_lost;
    // What the clinic is shown: while cut off, no more than was stored
    // before; at the end, exactly the stored progress.
    auto stored = (*reader)->progress(d);
    ASSERT_TRUE(stored && *stored);
    auto shown = std::find_if(progress.begin(), progress.end(), [&](const StoredProgress& p) { return p.device_id == d; });
    ASSERT_NE(shown, progress.end());
    EXPECT_EQ(shown->last_sequence, (*stored)->last_sequence);
    EXPECT_EQ(shown->last_seen_utc_ns, (*stored)->last_seen_utc_ns);
    EXPECT_EQ(shown->last_sequence, n);
    auto before = std::find_if(progress_during.begin(), progress_during.end(),
                               [&](const StoredProgress& p) { return p.device_id == d; });
    ASSERT_NE(before, progress_during.end());
    EXPECT_LE(before->stored_utc_ns, cut_utc_ns) << "progress reported stored during the cut";
    EXPECT_LT(before->last_sequence, n);
  }
  EXPECT_EQ(lost_total, stats.samples_dropped) << "the gaps are exactly what the recorder dropped";
}

// The recorder stopped while the link is cut (SIGTERM during a WAN outage):
// stop() returns once the write under way fails (20 s user timeout) or
// stop_timeout (5 s) after it was called, whichever is later, with no
// further connection attempt (10 s each) after that; not after the kernel's
// ~15 min. What it held uncommitted is reported, and what it had committed
// is intact once the link returns.
TEST(PgLinkCut, ARecorderStoppedDuringACutReturnsWithinTheStoresBounds) {
  ServerOverLink server;
  const auto uri = rehab::test::with_param(server.uri(), "site=cutstop");
  bool first = true;
  auto factory = [&]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    PgOptions o;
    o.exclusive = first;
    first = false;
    auto s = PgStore::open(uri, o);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<SessionStore>(std::move(*s));
  };
  RecorderOptions ro;
  ro.summaries = false;
  auto started = Recorder::start(factory, ro);
  ASSERT_TRUE(started) << started.error().message;
  auto& rec = **started;
  ASSERT_TRUE(rec.push(event("d1", "S1", EventKind::kStart, 0)));
  std::uint64_t seq = 0;
  auto feed = [&](std::chrono::milliseconds for_how_long) {
    const auto until = Clock::now() + for_how_long;
    while (Clock::now() < until) {
      rec.push(sample("d1", "S1", ++seq));
      std::this_thread::sleep_for(1ms);
    }
  };
  feed(2s);
  ASSERT_TRUE(rec.flush(5s));
  ASSERT_TRUE(server.cut());
  feed(2s);
  const auto stop_at = Clock::now();
  rec.stop();
  const double stop_s = seconds_since(stop_at);
  const auto stats = rec.stats();
  ASSERT_TRUE(server.restore());
  std::cout << "measured: stop() took " << stop_s << " s during the cut; last error: " << stats.last_error << "\n";
  EXPECT_LT(stop_s, 20 + 5);  // the cut 2 s before stop(): the blocked write ends ~18 s after it
  EXPECT_NE(stats.last_error.find("rows not stored"), std::string::npos) << stats.last_error;
  PgOptions ro_opts;
  ro_opts.read_only = true;
  auto reader = PgStore::open(uri, ro_opts);
  ASSERT_TRUE(reader) << reader.error().message;
  auto s = (*reader)->session({"d1", "S1"});
  ASSERT_TRUE(s && *s);
  const auto seqs = stored_sequences(**reader, {"d1", "S1"});
  EXPECT_EQ(seqs.size(), (*s)->record.samples_recorded);
  EXPECT_GE(seqs.size(), 1000u) << "what was committed before the cut";
  for (std::size_t i = 1; i < seqs.size(); ++i) ASSERT_EQ(seqs[i - 1] + 1, seqs[i]) << "committed before the cut, in order";
}
