// PgStore: the SessionStore conformance cases (store_conformance.cpp)
// against PostgreSQL, then PostgreSQL-only tests (schema, refusal of foreign
// or newer schemas, sites, COPY batches, errors).
// Needs the pg_server CTest fixture (deploy/postgres/test-server).
#include <gtest/gtest.h>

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
