// PgStore: the SessionStore conformance cases (store_conformance.cpp)
// against PostgreSQL, then PostgreSQL-only tests (schema, refusal of foreign
// or newer schemas, sites, COPY batches, errors).
// Needs the pg_server CTest fixture (deploy/postgres/test-server).
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <string_view>
#include <chrono>
#include <cmath>
#include <memory>
#include <thread>

#include "clinic/recording/pg_store.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/recording/store_conformance.hpp"
#include "tests/clinic/recording/test_util.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;
using namespace rehab::recording::conformance;
using rehab::test::pg_exec;
using rehab::test::pg_uri;
using rehab::test::with_param;
using rehab::error;
using rehab::Result;
using rehab::Status;

namespace {

std::unique_ptr<PgStore> open_pg(const std::string& uri, bool read_only = false,
                                 SampleFormat format = SampleFormat::kBlocks) {
  PgOptions o;
  o.read_only = read_only;
  o.sample_format = format;
  auto s = PgStore::open(uri, o);
  if (!s) throw std::runtime_error(s.error().message);
  return std::move(*s);
}

// A site of its own in the shared test database.
class PgSite final : public Site {
 public:
  PgSite() : uri_(with_param(pg_uri(), "site=" + rehab::test::unique_site("rec"))) {}
  std::unique_ptr<SessionStore> open(bool read_only, SampleFormat format) override {
    return open_pg(uri_, read_only, format);
  }

 private:
  std::string uri_;
};

}  // namespace

INSTANTIATE_TEST_SUITE_P(
    Backends, Conformance,
    ::testing::Values(Backend{"postgresql_blocks", [] { return std::make_unique<PgSite>(); }, SampleFormat::kBlocks},
                      Backend{"postgresql_rows", [] { return std::make_unique<PgSite>(); }, SampleFormat::kRows}),
    name_of);

// --- PostgreSQL only ---

TEST(PgStore, SchemaIsVersionedAndIndexedAndMigratedOnce) {
  const auto uri = rehab::test::fresh_database("rec_schema");
  {
    auto s = open_pg(uri);
    EXPECT_EQ(s->schema_version(), kPgSchemaVersion);
    EXPECT_EQ(s->site(), "default");
  }
  auto again = open_pg(uri);
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM rehab_recording.schema_version")[0][0].as<int>(), kPgSchemaVersion);
  for (const char* idx : {"sessions_by_patient", "sessions_by_device", "sessions_by_time", "sessions_by_session_id",
                          "state_samples_by_session_time", "sample_blocks_by_session_time", "events_by_session",
                          "gaps_by_session"}) {
    EXPECT_EQ(pg_exec(uri, std::string("SELECT count(*) FROM pg_indexes WHERE schemaname = 'rehab_recording' AND "
                                       "indexname = '") + idx + "'")[0][0].as<int>(), 1)
        << idx;
  }
}

TEST(PgStore, NewerSchemaIsRefusedAndLeftUntouched) {
  const auto uri = rehab::test::fresh_database("rec_newer");
  { ASSERT_TRUE(open_pg(uri)->write(session_batch("d1", "S1", 1, 3))); }
  pg_exec(uri, "INSERT INTO rehab_recording.schema_version VALUES (99, 'future', 0)");
  auto s = PgStore::open(uri);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("newer than this build"), std::string::npos) << s.error().message;
  EXPECT_EQ(pg_exec(uri, "SELECT sum(samples) FROM rehab_recording.sample_blocks")[0][0].as<int>(), 2);
}

TEST(PgStore, ForeignSchemaIsRefusedAndLeftUntouched) {
  const auto uri = rehab::test::fresh_database("rec_foreign");
  pg_exec(uri, "CREATE SCHEMA rehab_recording; CREATE TABLE rehab_recording.invoices (id int); "
               "INSERT INTO rehab_recording.invoices VALUES (1)");
  auto s = PgStore::open(uri);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("no RehabLink schema version"), std::string::npos) << s.error().message;
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'rehab_recording'")[0][0]
                .as<int>(),
            1);
}

TEST(PgStore, SitesShareADatabaseButNotTheirRows) {
  const auto base = pg_uri();
  const auto north = with_param(base, "site=" + rehab::test::unique_site("north"));
  const auto south = with_param(base, "site=" + rehab::test::unique_site("south"));
  auto n = open_pg(north);
  auto s = open_pg(south);
  ASSERT_TRUE(n->write(session_batch("d1", "S1", 1, 11)));
  ASSERT_TRUE(s->write(session_batch("d1", "S1", 1, 6)));  // same device and session ids, other site
  EXPECT_EQ(count_samples(*n, {"d1", "S1"}), 10u);
  EXPECT_EQ(count_samples(*s, {"d1", "S1"}), 5u);
  EXPECT_EQ(n->sessions({})->size(), 1u);
  EXPECT_EQ((*n->session({"d1", "S1"}))->record.samples_recorded, 10u);
  EXPECT_EQ((*s->session({"d1", "S1"}))->record.samples_recorded, 5u);
}

TEST(PgStore, LargeBatchIsAtomic) {
  auto s = open_pg(with_param(pg_uri(), "site=" + rehab::test::unique_site("copy")));
  ASSERT_TRUE(s->write(session_batch("d1", "S1", 0, 20000)));
  EXPECT_EQ(count_samples(*s, {"d1", "S1"}), 20000u);  // several keyset pages
  auto bad = session_batch("d1", "S2", 0, 20000);
  bad.samples.push_back(sample("d1", "NO-SUCH-SESSION", 1));
  ASSERT_FALSE(s->write(bad));
  EXPECT_EQ(count_samples(*s, {"d1", "S2"}), 0u);
  EXPECT_FALSE(*s->session({"d1", "S2"}));
}

TEST(PgStore, BadTargetsGiveOneLineErrorsWithoutThePassword) {
  auto s = PgStore::open("postgresql://rehab:s3cret@/rehab?host=/nonexistent-socket-dir&port=5999");
  ASSERT_FALSE(s);
  const auto& m = s.error().message;
  EXPECT_NE(m.find("cannot connect to PostgreSQL at postgresql://rehab:***@/rehab"), std::string::npos) << m;
  EXPECT_EQ(m.find("s3cret"), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  auto bad_site = PgStore::open(with_param(pg_uri(), "site=no/slashes"));
  ASSERT_FALSE(bad_site);
  EXPECT_NE(bad_site.error().message.find("site 'no/slashes'"), std::string::npos) << bad_site.error().message;
}

TEST(PgStore, ReadOnlyOfAnEmptyDatabaseIsRefused) {
  const auto uri = rehab::test::fresh_database("rec_ro");
  PgOptions o;
  o.read_only = true;
  auto s = PgStore::open(uri, o);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("nothing to read"), std::string::npos) << s.error().message;
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM pg_namespace WHERE nspname = 'rehab_recording'")[0][0].as<int>(), 0);
}

// A schema of version 1 (samples in rows, before blocks) is read as it is by
// a reader and migrated by a writer, which keeps the rows and adds blocks.
TEST(PgStore, Version1SchemaIsReadAsItIsAndMigratedByAWriter) {
  const auto uri = rehab::test::fresh_database("rec_v1");
  { ASSERT_TRUE(open_pg(uri, false, SampleFormat::kRows)->write(session_batch("d1", "S1", 1, 101))); }
  pg_exec(uri, "DROP TABLE rehab_recording.sample_blocks; DROP TABLE rehab_recording.recorder_members; "
               "DELETE FROM rehab_recording.schema_version WHERE version >= 2");
  {
    auto r = open_pg(uri, /*read_only=*/true);
    EXPECT_EQ(r->schema_version(), 1);
    EXPECT_EQ(count_samples(*r, {"d1", "S1"}), 100u);
  }
  EXPECT_TRUE(pg_exec(uri, "SELECT to_regclass('rehab_recording.sample_blocks') IS NULL")[0][0].as<bool>())
      << "a reader never migrates";
  {
    auto w = open_pg(uri);
    EXPECT_EQ(w->schema_version(), kPgSchemaVersion);
    ASSERT_TRUE(w->write(session_batch("d1", "S1", 101, 201)));
  }
  auto r = open_pg(uri, /*read_only=*/true);
  std::uint64_t expect = 1;
  ASSERT_TRUE(r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample& s) {
    EXPECT_EQ(s.sequence, expect);
    EXPECT_EQ(s.joint_position_si, sample("d1", "S1", expect).joint_position_si);
    ++expect;
    return true;
  }));
  EXPECT_EQ(expect, 201u);
  EXPECT_EQ(pg_exec(uri, "SELECT count(*) FROM rehab_recording.state_samples")[0][0].as<int>(), 100);
}

TEST(PgStore, DamagedBlockIsAnErrorNotGarbage) {
  const auto uri = rehab::test::fresh_database("rec_damaged");
  {
    auto w = open_pg(uri);
    ASSERT_TRUE(w->write(session_batch("d1", "S1", 1, 301)));
    ASSERT_TRUE(w->write(session_batch("d1", "S2", 1, 301)));
  }
  pg_exec(uri, "UPDATE rehab_recording.sample_blocks SET data = substring(data from 1 for length(data) - 3) "
               "WHERE session_ref = (SELECT id FROM rehab_recording.sessions WHERE session_id = 'S1')");
  auto r = open_pg(uri, /*read_only=*/true);
  std::size_t n = 0;
  auto st = r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample&) {
    ++n;
    return true;
  });
  ASSERT_FALSE(st);
  EXPECT_EQ(n, 0u);
  EXPECT_NE(st.error().message.find("sample block"), std::string::npos) << st.error().message;
  EXPECT_EQ(count_samples(*r, {"d1", "S2"}), 300u);
}

// As in SQLite: one block per commit, merged at 2000 samples and at the
// session's end, every sample read back in order.
TEST(PgStore, ASessionsCommitsAreMergedIntoLargerBlocks) {
  const auto uri = rehab::test::fresh_database("rec_merge");
  auto w = open_pg(uri);
  auto blocks = [&] {
    return pg_exec(uri, "SELECT count(*) || ' ' || sum(samples) FROM rehab_recording.sample_blocks")[0][0]
        .as<std::string>();
  };
  for (std::uint64_t i = 1; i <= 1951; i += 50) ASSERT_TRUE(w->write(session_batch("d1", "S1", i, i + 50)));
  EXPECT_EQ(blocks(), "1 2000");
  for (std::uint64_t i = 2001; i <= 2951; i += 50) ASSERT_TRUE(w->write(session_batch("d1", "S1", i, i + 50)));
  EXPECT_EQ(blocks(), "21 3000");
  auto end = session_batch("d1", "S1", 3001, 3051);
  end.sessions[0].end_reason = EndReason::kStopped;
  end.sessions[0].ended_utc_ns = kT0 + 3'100'000'000;
  ASSERT_TRUE(w->write(end));
  EXPECT_EQ(blocks(), "2 3050");
  auto r = open_pg(uri, /*read_only=*/true);
  std::uint64_t expect = 1;
  ASSERT_TRUE(r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample& s) {
    EXPECT_EQ(s.sequence, expect);
    EXPECT_EQ(s.task_position_si, sample("d1", "S1", expect).task_position_si);
    ++expect;
    return true;
  }));
  EXPECT_EQ(expect, 3051u);
}

// --- several writers of one site (PgOptions::group) ---

namespace {

std::uint64_t stored_count(SessionStore& s, const SessionIdentity& key) {
  std::uint64_t n = 0;
  auto st = s.for_each_sample(key, {}, [&](const StateSample&) {
    ++n;
    return true;
  });
  EXPECT_TRUE(st) << st.error().message;
  return n;
}

std::unique_ptr<PgStore> open_member(const std::string& uri, const std::string& id,
                                     std::chrono::milliseconds lease = std::chrono::milliseconds(3000)) {
  PgOptions o;
  o.group = PgGroupOptions{id, lease};
  auto s = PgStore::open(uri, o);
  if (!s) throw std::runtime_error(s.error().message);
  return std::move(*s);
}

}  // namespace

TEST(PgGroup, MembersSeeEachOtherAndAClosedConnectionLeavesAtOnce) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("grp"));
  auto a = open_member(uri, "rec-a");
  auto b = open_member(uri, "rec-b");
  auto m = a->group()->heartbeat();
  ASSERT_TRUE(m) << m.error().message;
  EXPECT_EQ(*m, (std::vector<std::string>{"rec-a", "rec-b"}));
  // The same id twice is refused (each recorder of a site needs its own).
  PgOptions dup;
  dup.group = PgGroupOptions{"rec-a", std::chrono::milliseconds(3000)};
  auto again = PgStore::open(uri, dup);
  ASSERT_FALSE(again);
  EXPECT_NE(again.error().message.find("'rec-a' is already running"), std::string::npos) << again.error().message;
  // kill -9 of b: its connection closes; a sees it gone at its next
  // heartbeat, before b's lease (3 s) has run out.
  b.reset();
  std::vector<std::string> left;
  for (int i = 0; i < 50; ++i) {  // the server ends b's backend asynchronously
    left = *a->group()->heartbeat();
    if (left.size() == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(left, std::vector<std::string>{"rec-a"});
  // Another site's members are not this site's.
  auto other = open_member(with_param(pg_uri(), "site=" + rehab::test::unique_site("grp")), "rec-b");
  EXPECT_EQ(*a->group()->heartbeat(), std::vector<std::string>{"rec-a"});
}

TEST(PgGroup, ADeviceIsWrittenByOneWriterOnlyAndMovesWhenItsHolderGoes) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("grp"));
  auto a = open_member(uri, "rec-a");
  auto b = open_member(uri, "rec-b");
  ASSERT_TRUE(*a->group()->claim("d1"));
  EXPECT_FALSE(*b->group()->claim("d1")) << "held by a";
  EXPECT_TRUE(a->group()->holds("d1"));
  EXPECT_FALSE(b->group()->holds("d1"));
  ASSERT_TRUE(a->write(session_batch("d1", "S1", 1, 101)));
  // b cannot write d1, whatever its member list says: refused, nothing stored.
  auto refused = b->write(session_batch("d1", "S1", 101, 201));
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("device d1 is not held by recorder rec-b"), std::string::npos)
      << refused.error().message;
  EXPECT_EQ(stored_count(*a, {"d1", "S1"}), 100u);
  // a dies (connection closed without leaving): b takes d1 at once and
  // continues the same session row.
  a.reset();
  bool got = false;
  for (int i = 0; i < 50 && !got; ++i) {
    got = *b->group()->claim("d1");
    if (!got) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(got);
  ASSERT_TRUE(b->write(session_batch("d1", "S1", 101, 201)));
  auto s = b->session({"d1", "S1"});
  ASSERT_TRUE(s && *s);
  EXPECT_EQ(stored_count(*b, {"d1", "S1"}), 200u);
  auto all = b->sessions({});
  ASSERT_TRUE(all);
  EXPECT_EQ(all->size(), 1u);
  // A clean release and leave free it for the next at once.
  auto c = open_member(uri, "rec-c");
  EXPECT_FALSE(*c->group()->claim("d1"));
  ASSERT_TRUE(b->group()->release("d1"));
  EXPECT_TRUE(*c->group()->claim("d1"));
  ASSERT_TRUE(b->group()->leave());
  EXPECT_EQ(*c->group()->heartbeat(), std::vector<std::string>{"rec-c"});
}

// Two writers of different devices commit in parallel (no site lock) and
// each device's rows are exactly what its writer wrote.
TEST(PgGroup, TwoWritersOfDifferentDevicesWriteConcurrently) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("grp"));
  auto a = open_member(uri, "rec-a");
  auto b = open_member(uri, "rec-b");
  auto run = [](PgStore& s, const std::string& prefix, std::string* failure) {
    for (int d = 0; d < 3; ++d) {
      auto c = s.group()->claim(prefix + std::to_string(d));
      if (!c || !*c) {
        *failure = "claim failed";
        return;
      }
    }
    for (std::uint64_t k = 0; k < 40; ++k) {
      WriteBatch batch;
      for (int d = 0; d < 3; ++d) {
        auto part = session_batch(prefix + std::to_string(d), "S1", 1 + k * 50, 1 + (k + 1) * 50);
        part.sessions[0].samples_recorded = (k + 1) * 50;
        part.sessions[0].last_sequence = (k + 1) * 50;
        for (auto& x : part.sessions) batch.sessions.push_back(x);
        for (auto& x : part.blocks) batch.blocks.push_back(x);
        for (auto& x : part.samples) batch.samples.push_back(x);
        batch.device_progress.push_back({prefix + std::to_string(d), (k + 1) * 50, part.samples.back().t_utc_ns});
      }
      if (auto st = s.write(batch); !st) {
        *failure = st.error().message;
        return;
      }
    }
  };
  std::string fa, fb;
  std::thread ta([&] { run(*a, "a-", &fa); });
  std::thread tb([&] { run(*b, "b-", &fb); });
  ta.join();
  tb.join();
  EXPECT_EQ(fa, "");
  EXPECT_EQ(fb, "");
  auto reader = open_pg(uri, true);
  for (const char* p : {"a-", "b-"}) {
    for (int d = 0; d < 3; ++d) {
      const std::string dev = p + std::to_string(d);
      EXPECT_EQ(stored_count(*reader, {dev, "S1"}), 2000u) << dev;
      auto pr = reader->progress(dev);
      ASSERT_TRUE(pr && *pr) << dev;
      EXPECT_EQ((*pr)->last_sequence, 2000u) << dev;
    }
  }
}

// --- a lost connection (server restart, network cut, pg_terminate_backend) ---

namespace {

// Ends the server process of a connection as an administrator would
// (pg_terminate_backend) and waits until it is gone.
void terminate_backend(const std::string& uri, int pid) {
  ASSERT_GT(pid, 0);
  pg_exec(uri, "SELECT pg_terminate_backend(" + std::to_string(pid) + ")");
  for (int i = 0; i < 200; ++i) {
    if (pg_exec(uri, "SELECT count(*) FROM pg_stat_activity WHERE pid = " + std::to_string(pid))[0][0].as<int>() == 0)
      return;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  FAIL() << "backend " << pid << " still running";
}

// write() until it succeeds (the store reconnects with backoff), at most ~5 s.
Status write_until_stored(SessionStore& s, const WriteBatch& b, int* failures = nullptr) {
  Status st;
  for (int i = 0; i < 100; ++i) {
    st = s.write(b);
    if (st) return st;
    if (failures) ++*failures;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return st;
}

WriteBatch with_progress(WriteBatch b) {
  const auto& last = b.samples.back();
  b.device_progress.push_back({last.device_id.str(), last.sequence, last.t_utc_ns});
  return b;
}

}  // namespace

TEST(PgStore, AWriterReconnectsAfterItsBackendIsTerminatedAndStoresNothingTwice) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("rc"));
  PgOptions o;
  o.reconnect_min = std::chrono::milliseconds(20);
  auto opened = PgStore::open(uri, o);
  ASSERT_TRUE(opened) << opened.error().message;
  auto& s = **opened;
  ASSERT_TRUE(s.write(with_progress(session_batch("d1", "S1", 1, 101))));
  const int first_pid = s.backend_pid();
  terminate_backend(uri, first_pid);
  // The batch after the loss: refused while the connection is down (nothing
  // of it stored), stored once the store has reconnected by itself.
  int failures = 0;
  auto st = write_until_stored(s, with_progress(session_batch("d1", "S1", 101, 201)), &failures);
  ASSERT_TRUE(st) << st.error().message;
  EXPECT_GE(failures, 1) << "the write on the terminated connection failed first";
  EXPECT_EQ(s.reconnects(), 1u);
  EXPECT_NE(s.backend_pid(), first_pid);
  // Reads reconnect too, and the session row continues.
  terminate_backend(uri, s.backend_pid());
  Result<std::optional<SessionInfo>> info = error("not read");
  for (int i = 0; i < 100 && !(info && *info); ++i) {
    info = s.session({"d1", "S1"});
    if (!(info && *info)) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(info && *info);
  EXPECT_EQ(s.reconnects(), 2u);
  auto reader = open_pg(uri, true);
  auto all = reader->sessions({});
  ASSERT_TRUE(all);
  EXPECT_EQ(all->size(), 1u);
  const auto seqs = stored_sequences(*reader, {"d1", "S1"});
  ASSERT_EQ(seqs.size(), 200u);
  for (std::size_t i = 0; i < seqs.size(); ++i) EXPECT_EQ(seqs[i], i + 1);
}

TEST(PgStore, TheSitesOneRecorderRefusesASecondAndAGroupMemberNamingTheHolder) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("ex"));
  PgOptions ex;
  ex.exclusive = true;
  {
    auto first = PgStore::open(uri, ex);
    ASSERT_TRUE(first) << first.error().message;
    auto second = PgStore::open(uri, ex);
    ASSERT_FALSE(second);
    EXPECT_NE(second.error().message.find("another recorder already records this site"), std::string::npos)
        << second.error().message;
    const std::string holder = "rehab-recorder on ";
    EXPECT_NE(second.error().message.find(holder), std::string::npos) << second.error().message;
    EXPECT_NE(second.error().message.find("pid " + std::to_string(getpid())), std::string::npos)
        << second.error().message;
    PgOptions member;
    member.group = PgGroupOptions{"rec-a", std::chrono::milliseconds(3000)};
    auto m = PgStore::open(uri, member);
    ASSERT_FALSE(m);
    EXPECT_NE(m.error().message.find("a recorder without --share-devices records this site"), std::string::npos)
        << m.error().message;
    // Readers and plain writers (the summariser, rehab-review) are not recorders.
    EXPECT_TRUE(PgStore::open(uri));
    PgOptions reader;
    reader.read_only = true;
    EXPECT_TRUE(PgStore::open(uri, reader));
    // Another site of the same database has its own recorder.
    EXPECT_TRUE(PgStore::open(with_param(pg_uri(), "site=" + rehab::test::unique_site("ex")), ex));
  }
  // The holder gone (its connection closed), the next one starts.
  std::unique_ptr<PgStore> next;
  for (int i = 0; i < 100 && !next; ++i) {
    auto n = PgStore::open(uri, ex);
    if (n) next = std::move(*n);
    else std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(next);
  next.reset();
  // Members sharing the devices: a recorder without sharing is refused.
  std::unique_ptr<PgStore> a;
  for (int i = 0; i < 100 && !a; ++i) {
    PgOptions member;
    member.group = PgGroupOptions{"rec-a", std::chrono::milliseconds(3000)};
    auto n = PgStore::open(uri, member);
    if (n) a = std::move(*n);
    else std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(a);
  auto b = open_member(uri, "rec-b");  // members share the lock
  auto refused = PgStore::open(uri, ex);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("recorders sharing its devices (--share-devices) record this site"),
            std::string::npos)
      << refused.error().message;
  EXPECT_NE(refused.error().message.find("rehab-recorder 'rec-a' on "), std::string::npos) << refused.error().message;
  EXPECT_NE(refused.error().message.find("rehab-recorder 'rec-b' on "), std::string::npos) << refused.error().message;
}

TEST(PgGroup, AMemberReconnectsTakesItsFreeDevicesBackAndLosesTheOnesTakenMeanwhile) {
  const auto uri = with_param(pg_uri(), "site=" + rehab::test::unique_site("grc"));
  PgOptions o;
  o.group = PgGroupOptions{"rec-a", std::chrono::milliseconds(3000)};
  o.reconnect_min = std::chrono::milliseconds(20);
  auto opened = PgStore::open(uri, o);
  ASSERT_TRUE(opened) << opened.error().message;
  auto& a = **opened;
  auto b = open_member(uri, "rec-b");
  for (const char* d : {"d1", "d2", "d3"}) ASSERT_TRUE(*a.group()->claim(d));
  WriteBatch first;
  for (const char* d : {"d1", "d2", "d3"}) {
    auto part = with_progress(session_batch(d, "S1", 1, 51));
    for (auto& x : part.sessions) first.sessions.push_back(x);
    for (auto& x : part.blocks) first.blocks.push_back(x);
    for (auto& x : part.samples) first.samples.push_back(x);
    for (auto& x : part.device_progress) first.device_progress.push_back(x);
  }
  ASSERT_TRUE(a.write(first));
  terminate_backend(uri, a.backend_pid());
  // a's locks went with its backend: b takes d2 and stores more of it; it
  // takes d3 too, writes it and hands it back (released).
  ASSERT_TRUE(*b->group()->claim("d2"));
  ASSERT_TRUE(*b->group()->claim("d3"));
  ASSERT_TRUE(b->write(with_progress(session_batch("d3", "S1", 60, 71))));
  ASSERT_TRUE(b->group()->release("d3"));
  // a's next call reconnects: d1 is its own again; d2 (held by b) and d3
  // (free, but written by b meanwhile) are lost, each reported once.
  Result<std::vector<std::string>> members = error("not yet");
  for (int i = 0; i < 100 && !members; ++i) {
    members = a.group()->heartbeat();
    if (!members) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(members) << members.error().message;
  EXPECT_EQ(*members, (std::vector<std::string>{"rec-a", "rec-b"}));
  EXPECT_EQ(a.reconnects(), 1u);
  auto lost = a.take_lost_devices();
  std::sort(lost.begin(), lost.end());
  EXPECT_EQ(lost, (std::vector<std::string>{"d2", "d3"}));
  EXPECT_TRUE(a.take_lost_devices().empty());
  EXPECT_TRUE(a.group()->holds("d1"));
  EXPECT_FALSE(a.group()->holds("d2"));
  EXPECT_FALSE(a.group()->holds("d3"));
  // Its buffered rows of d2 are refused (b records it), d1's stored.
  auto refused = a.write(with_progress(session_batch("d2", "S1", 51, 101)));
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("device d2 is not held by recorder rec-a"), std::string::npos)
      << refused.error().message;
  ASSERT_TRUE(a.write(with_progress(session_batch("d1", "S1", 51, 101))));
  EXPECT_EQ(stored_count(*b, {"d1", "S1"}), 100u);
  EXPECT_EQ(stored_count(*b, {"d2", "S1"}), 50u);
  // Nobody else can take d1 from a now.
  EXPECT_FALSE(*b->group()->claim("d1"));
}

// --- a COMMIT whose answer is lost ---

namespace {

// A Unix-socket proxy in front of the test server that, once armed, lets
// the next COMMIT through, waits for the server's answer (the transaction
// is committed then) and closes the client's connection instead of passing
// the answer on: the client cannot know whether its write was stored.
class CommitEatingProxy {
 public:
  explicit CommitEatingProxy(const std::string& server_uri) {
    const auto h = server_uri.find("host=") + 5;
    server_path_ = server_uri.substr(h, server_uri.find('&', h) - h) + "/.s.PGSQL.5432";
    dir_ = std::filesystem::temp_directory_path() / ("rehab-pg-proxy-" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    const std::string p = (dir_ / ".s.PGSQL.5432").string();
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", p.c_str());
    if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(listen_fd_, 16) != 0)
      throw std::runtime_error("proxy: cannot listen on " + p);
    uri_ = server_uri.substr(0, h) + dir_.string() + server_uri.substr(server_uri.find('&', h));
    accept_ = std::thread([this] { accept_loop(); });
  }
  ~CommitEatingProxy() {
    stop_ = true;
    ::shutdown(listen_fd_, SHUT_RDWR);
    ::close(listen_fd_);
    accept_.join();
    for (auto& t : conns_) t.join();
    std::filesystem::remove_all(dir_);
  }
  const std::string& uri() const { return uri_; }
  // forward: the server gets the COMMIT (commits) and its answer is eaten;
  // otherwise the COMMIT itself is dropped with the connection (the server
  // rolls back). The client cannot tell the two apart.
  void arm(bool forward = true) {
    forward_ = forward;
    armed_ = true;
  }
  int ate() const { return ate_; }

 private:
  void accept_loop() {
    while (!stop_) {
      const int c = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (c < 0) return;
      conns_.emplace_back([this, c] { pump(c); });
    }
  }
  void pump(int client) {
    const int server = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", server_path_.c_str());
    if (::connect(server, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(client);
      ::close(server);
      return;
    }
    bool eating = false;
    char buf[65536];
    while (!stop_) {
      pollfd fds[2] = {{client, POLLIN, 0}, {server, POLLIN, 0}};
      if (::poll(fds, 2, 100) <= 0) continue;
      if (fds[0].revents & (POLLIN | POLLHUP)) {
        const ssize_t n = ::read(client, buf, sizeof buf);
        if (n <= 0) break;
        if (armed_ && std::string_view(buf, static_cast<std::size_t>(n)).find("COMMIT") != std::string_view::npos) {
          armed_ = false;
          eating = true;
          if (!forward_) {
            ++ate_;
            break;
          }
        }
        if (::write(server, buf, static_cast<std::size_t>(n)) != n) break;
      }
      if (fds[1].revents & (POLLIN | POLLHUP)) {
        const ssize_t n = ::read(server, buf, sizeof buf);
        if (n <= 0) break;
        if (eating) {  // the server answered the COMMIT: committed; the client never hears it
          ++ate_;
          break;
        }
        if (::write(client, buf, static_cast<std::size_t>(n)) != n) break;
      }
    }
    ::close(client);
    ::close(server);
  }
  std::filesystem::path dir_;
  std::string server_path_, uri_;
  int listen_fd_ = -1;
  std::atomic<bool> stop_{false}, armed_{false}, forward_{true};
  std::atomic<int> ate_{0};
  std::thread accept_;
  std::vector<std::thread> conns_;
};

}  // namespace

TEST(PgStore, AWriteWhoseCommitAnswerIsLostIsNotStoredTwice) {
  CommitEatingProxy proxy(pg_uri());
  const auto uri = with_param(proxy.uri(), "site=" + rehab::test::unique_site("doubt"));
  PgOptions o;
  o.exclusive = true;
  o.reconnect_min = std::chrono::milliseconds(20);
  auto opened = PgStore::open(uri, o);
  ASSERT_TRUE(opened) << opened.error().message;
  auto& s = **opened;
  auto b1 = with_progress(session_batch("d1", "S1", 1, 101));
  b1.gaps.push_back({"d1", "S1", 50, 1, rehab::recording::test::kT0, rehab::recording::test::kT0});  // a gap row too
  ASSERT_TRUE(s.write(b1));
  // The second batch commits, but its answer is lost with the connection.
  auto b2 = with_progress(session_batch("d1", "S1", 101, 201));
  b2.gaps.push_back({"d1", "S1", 150, 1, rehab::recording::test::kT0, rehab::recording::test::kT0 + 1});
  proxy.arm();
  auto doubtful = s.write(b2);
  ASSERT_FALSE(doubtful) << "the write's answer was eaten";
  ASSERT_EQ(proxy.ate(), 1);
  // The caller repeats it with new rows appended (as RecorderCore does);
  // the first repeat's COMMIT is lost with its connection (rolled back).
  WriteBatch b3 = b2;
  auto more = session_batch("d1", "S1", 201, 251);
  for (auto& x : more.samples) b3.samples.push_back(x);
  b3.device_progress = {{"d1", 250, more.samples.back().t_utc_ns}};
  b3.gaps.push_back({"d1", "S1", 220, 1, rehab::recording::test::kT0 + 2, rehab::recording::test::kT0 + 3});
  proxy.arm(false);
  auto st = write_until_stored(s, b3);
  ASSERT_TRUE(st) << st.error().message;
  EXPECT_EQ(proxy.ate(), 2);
  EXPECT_EQ(s.reconnects(), 2u);
  // And on: the next batch is written whole.
  auto b4 = with_progress(session_batch("d1", "S1", 251, 261));
  ASSERT_TRUE(s.write(b4));
  auto reader = open_pg(with_param(pg_uri(), uri.substr(uri.find("site="))), true);
  const auto seqs = stored_sequences(*reader, {"d1", "S1"});
  ASSERT_EQ(seqs.size(), 260u) << "each sample once";
  for (std::size_t i = 0; i < seqs.size(); ++i) EXPECT_EQ(seqs[i], i + 1);
  auto gaps = reader->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  EXPECT_EQ(gaps->size(), 3u) << "each gap row once";
}
