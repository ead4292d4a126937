// SqliteStore: the SessionStore conformance cases (store_conformance.cpp:
// round trips, atomic batches, upserts, filters, ...), then SQLite-only tests:
// schema and WAL, careful opening of what is already on disk.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <cmath>
#include <map>

#include "clinic/recording/sample_block.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "tests/support/file_modes.hpp"
#include "tests/clinic/recording/store_conformance.hpp"
#include "test_util.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;
using namespace rehab::recording::conformance;

namespace {

std::string pragma_text(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st = nullptr;
  std::string out;
  if (sqlite3_prepare_v2(db, sql, -1, &st, nullptr) == SQLITE_OK && sqlite3_step(st) == SQLITE_ROW) {
    const auto* t = sqlite3_column_text(st, 0);
    out = t ? reinterpret_cast<const char*>(t) : "";
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return out;
}

// A database file of its own per conformance case.
class SqliteSite final : public Site {
 public:
  std::unique_ptr<SessionStore> open(bool read_only, SampleFormat format) override {
    return open_store(dir_.file("site.db"), read_only, format);
  }

 private:
  TempDir dir_;
};

}  // namespace

INSTANTIATE_TEST_SUITE_P(
    Backends, Conformance,
    ::testing::Values(Backend{"sqlite_blocks", [] { return std::make_unique<SqliteSite>(); }, SampleFormat::kBlocks},
                      Backend{"sqlite_rows", [] { return std::make_unique<SqliteSite>(); }, SampleFormat::kRows}),
    name_of);

TEST(SqliteStore, CreatesVersionedWalDatabase) {
  TempDir dir;
  const auto path = dir.file("site.db");
  {
    auto store = open_store(path);
    EXPECT_EQ(store->schema_version(), kSqliteSchemaVersion);
  }
  EXPECT_EQ(pragma_text(path, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(pragma_text(path, "PRAGMA application_id"), std::to_string(kSqliteApplicationId));
  EXPECT_EQ(pragma_text(path, "PRAGMA user_version"), std::to_string(kSqliteSchemaVersion));
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM schema_migrations"), std::to_string(kSqliteSchemaVersion));
  // Indexes by patient, device, session and time exist.
  for (const char* idx : {"sessions_by_patient", "sessions_by_device", "sessions_by_time",
                          "state_samples_by_session_time", "sample_blocks_by_session_time", "events_by_session",
                          "gaps_by_session"}) {
    EXPECT_EQ(pragma_text(path, (std::string("SELECT count(*) FROM sqlite_schema WHERE type='index' AND name='") +
                                 idx + "'")
                                    .c_str()),
              "1")
        << idx;
  }
  // Reopening applies no migration twice.
  auto again = open_store(path);
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM schema_migrations"), std::to_string(kSqliteSchemaVersion));
}

// --- opening what is already on disk ---

class OpenRefusal : public ::testing::Test {
 protected:
  void expect_refused(const std::string& path, const std::string& message_part, bool read_only = false) {
    const std::string before = read_all(path);
    const bool had_wal = std::filesystem::exists(path + "-wal");
    SqliteOptions o;
    o.read_only = read_only;
    auto s = SqliteStore::open(path, o);
    ASSERT_FALSE(s) << "opened " << path;
    EXPECT_NE(s.error().message.find(message_part), std::string::npos) << s.error().message;
    EXPECT_NE(s.error().message.find(path), std::string::npos) << "error names the file: " << s.error().message;
    EXPECT_EQ(s.error().message.find('\n'), std::string::npos) << "one line";
    EXPECT_EQ(read_all(path), before) << "file must be left untouched";
    // A read-only connection to a WAL-mode file may create an empty -wal / -shm
    // pair (SQLite needs them to read); it never writes content into them.
    if (!had_wal && std::filesystem::exists(path + "-wal")) {
      EXPECT_EQ(std::filesystem::file_size(path + "-wal"), 0u) << "nothing written to a refused file's WAL";
    }
  }
  TempDir dir;
};

TEST_F(OpenRefusal, TextFile) {
  const auto p = dir.file("notes.db");
  write_all(p, std::string(4096, 'x') + "this is not a database\n");
  expect_refused(p, "not a SQLite database");
}

TEST_F(OpenRefusal, TinyFile) {
  const auto p = dir.file("tiny.db");
  write_all(p, "SQLite");
  expect_refused(p, "not a SQLite database");
}

TEST_F(OpenRefusal, AnotherApplicationsDatabase) {
  const auto p = dir.file("other.db");
  sqlite3* db = nullptr;
  sqlite3_open(p.c_str(), &db);
  sqlite3_exec(db, "CREATE TABLE invoices(id INTEGER PRIMARY KEY, amount REAL); INSERT INTO invoices VALUES (1, 9.5);",
               nullptr, nullptr, nullptr);
  sqlite3_close(db);
  expect_refused(p, "not a RehabLink database");
}

TEST_F(OpenRefusal, NewerSchemaVersion) {
  const auto p = dir.file("future.db");
  { auto s = open_store(p); }
  sqlite3* db = nullptr;
  sqlite3_open(p.c_str(), &db);
  sqlite3_exec(db, "PRAGMA user_version = 99", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  expect_refused(p, "newer than this build");
}

TEST_F(OpenRefusal, CorruptDatabaseIsNeverMigratedOrRepaired) {
  const auto p = dir.file("site.db");
  {
    auto s = open_store(p);
    ASSERT_TRUE(s->write(session_batch("d1", "S1", 1, 3001)));
  }
  // Checkpoint the WAL into the main file so the damage below hits real pages.
  sqlite3* db = nullptr;
  sqlite3_open(p.c_str(), &db);
  sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE); PRAGMA journal_mode=DELETE;", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  std::string bytes = read_all(p);
  ASSERT_GT(bytes.size(), 40000u);
  // Damage pages in the middle (keep the header intact, so only the check can tell).
  for (std::size_t i = 8192; i < 8192 + 3 * 4096; ++i) bytes[i] = static_cast<char>(i * 7);
  write_all(p, bytes);
  expect_refused(p, "corrupt");
  expect_refused(p, "corrupt", /*read_only=*/true);
}

TEST_F(OpenRefusal, MissingFileInReadOnlyModeIsNotCreated) {
  const auto p = dir.file("absent.db");
  SqliteOptions o;
  o.read_only = true;
  auto s = SqliteStore::open(p, o);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("no database"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(p));
}

TEST(SqliteStore, DefaultSitePathFollowsEnvironment) {
  ::setenv("REHAB_DATA_DIR", "/srv/rehab", 1);
  EXPECT_EQ(default_site_database(), "/srv/rehab/site.db");
  ::unsetenv("REHAB_DATA_DIR");
  EXPECT_EQ(default_site_database(), "/var/lib/rehablink/site/site.db");
}

// Patient data is private whatever the umask (a recorder started from a
// shell has 022, here 0 to be sure): the database and the -wal and -shm
// SQLite creates beside it are 0600.
TEST(SqliteStoreModes, NewDatabaseAndItsWalAndShmAre0600UnderAPermissiveUmask) {
  using rehab::testing::mode_of;
  TempDir dir;
  const auto path = dir.file("site.db");
  rehab::testing::ScopedUmask mask(0);
  auto store = open_store(path);
  WriteBatch w;
  RecordedSession r;
  r.key = {"dev-1", "S1"};
  r.started_utc_ns = kT0;
  w.sessions.push_back(r);
  ASSERT_TRUE(store->write(w));
  EXPECT_EQ(mode_of(path), 0600);
  EXPECT_EQ(mode_of(path + "-wal"), 0600);
  EXPECT_EQ(mode_of(path + "-shm"), 0600);
  EXPECT_TRUE(store->restricted_modes().empty());
}

// A database some earlier run left readable by every user loses the
// "other" bits (group bits stay: a site may grant a group) when a writer
// opens it; a reader changes nothing.
TEST(SqliteStoreModes, ExistingWorldReadableDatabaseIsRestrictedByWritersOnly) {
  using rehab::testing::mode_of;
  TempDir dir;
  const auto path = dir.file("site.db");
  { open_store(path); }
  ASSERT_EQ(::chmod(path.c_str(), 0664), 0);
  { open_store(path, /*read_only=*/true); }
  EXPECT_EQ(mode_of(path), 0664);
  auto store = open_store(path);
  EXPECT_EQ(mode_of(path), 0660);
  ASSERT_EQ(store->restricted_modes().size(), 1u);
  EXPECT_NE(store->restricted_modes()[0].find("0664"), std::string::npos) << store->restricted_modes()[0];
}

// A copy taken with its -wal but without its -shm holds commits only a
// writer can recover: a reader says so and creates nothing; after a writer
// opened it once, the reader sees every commit.
TEST(SqliteStoreModes, ReaderRefusesAnOrphanWalAndCreatesNothing) {
  TempDir dir;
  const auto live = dir.file("site.db");
  const auto copy = dir.file("copy.db");
  auto writer = open_store(live);
  WriteBatch w;
  RecordedSession r;
  r.key = {"dev-1", "S1"};
  r.started_utc_ns = kT0;
  w.sessions.push_back(r);
  ASSERT_TRUE(writer->write(w));
  std::filesystem::copy_file(live, copy);
  std::filesystem::copy_file(live + "-wal", copy + "-wal");
  ASSERT_GT(std::filesystem::file_size(copy + "-wal"), 0u);
  SqliteOptions ro;
  ro.read_only = true;
  auto refused = SqliteStore::open(copy, ro);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("-shm is missing"), std::string::npos) << refused.error().message;
  EXPECT_FALSE(std::filesystem::exists(copy + "-shm"));
  { open_store(copy); }  // the writer recovers and checkpoints the -wal
  auto reader = SqliteStore::open(copy, ro);
  ASSERT_TRUE(reader) << reader.error().message;
  auto s = (*reader)->session({"dev-1", "S1"});
  ASSERT_TRUE(s && s->has_value());
}

// --- sample storage formats ---

namespace {

void exec_sql(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
  EXPECT_EQ(rc, SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}

// Flips one byte of session 1's first block, as a bad disk sector would.
void flip_block_byte(const std::string& path, int offset) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* q = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT id, data FROM sample_blocks WHERE session_ref = 1 ORDER BY id", -1, &q, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(q), SQLITE_ROW);
  const auto id = sqlite3_column_int64(q, 0);
  std::string blob(static_cast<const char*>(sqlite3_column_blob(q, 1)), static_cast<std::size_t>(sqlite3_column_bytes(q, 1)));
  sqlite3_finalize(q);
  ASSERT_GT(blob.size(), static_cast<std::size_t>(offset));
  blob[static_cast<std::size_t>(offset)] = static_cast<char>(blob[static_cast<std::size_t>(offset)] ^ 0x10);
  ASSERT_EQ(sqlite3_prepare_v2(db, "UPDATE sample_blocks SET data = ? WHERE id = ?", -1, &q, nullptr), SQLITE_OK);
  sqlite3_bind_blob(q, 1, blob.data(), static_cast<int>(blob.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(q, 2, id);
  EXPECT_EQ(sqlite3_step(q), SQLITE_DONE);
  sqlite3_finalize(q);
  sqlite3_close(db);
}

std::size_t samples_of(SessionStore& s, const SessionIdentity& k) {
  std::size_t n = 0;
  auto st = s.for_each_sample(k, {}, [&](const StateSample&) {
    ++n;
    return true;
  });
  EXPECT_TRUE(st) << (st ? "" : st.error().message);
  return n;
}

}  // namespace

// A site database of schema version 1 (samples in rows, before blocks) is
// read as it is by a reader (nothing written: the file keeps its bytes) and
// migrated by a writer, which keeps the rows and adds blocks after them.
TEST(SqliteSampleFormats, Version1DatabaseIsReadAsItIsAndMigratedByAWriter) {
  TempDir dir;
  const auto path = dir.file("site.db");
  { ASSERT_TRUE(open_store(path, false, SampleFormat::kRows)->write(conformance::session_batch("d1", "S1", 1, 101))); }
  // What version 1 was: the same tables without sample_blocks.
  exec_sql(path, "DROP TABLE sample_blocks; DELETE FROM schema_migrations WHERE version = 2; PRAGMA user_version = 1;");
  ASSERT_EQ(pragma_text(path, "PRAGMA user_version"), "1");
  const std::string before = read_all(path);
  {
    auto reader = open_store(path, /*read_only=*/true);
    EXPECT_EQ(reader->schema_version(), 1);
    EXPECT_EQ(samples_of(*reader, {"d1", "S1"}), 100u);
  }
  EXPECT_EQ(read_all(path), before) << "a reader never migrates";
  {
    auto writer = open_store(path);
    EXPECT_EQ(writer->schema_version(), kSqliteSchemaVersion);
    ASSERT_TRUE(writer->write(conformance::session_batch("d1", "S1", 101, 201)));
  }
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM state_samples"), "100");
  EXPECT_EQ(pragma_text(path, "SELECT sum(samples) FROM sample_blocks"), "100");
  auto reader = open_store(path, /*read_only=*/true);
  std::uint64_t expect = 1;
  ASSERT_TRUE(reader->for_each_sample({"d1", "S1"}, {}, [&](const StateSample& s) {
    EXPECT_EQ(s.sequence, expect);
    EXPECT_EQ(s.joint_position_si, sample("d1", "S1", expect).joint_position_si);
    ++expect;
    return true;
  }));
  EXPECT_EQ(expect, 201u);
}

// A damaged block (a flipped byte, a truncated blob) is an error naming the
// database and the block, never garbage samples; other sessions stay readable.
TEST(SqliteSampleFormats, DamagedBlockIsAnErrorNotGarbage) {
  for (const bool truncate : {true, false}) {
    TempDir dir;
    const auto path = dir.file("site.db");
    {
      auto w = open_store(path);
      ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", 1, 501)));
      ASSERT_TRUE(w->write(conformance::session_batch("d1", "S2", 1, 501)));
    }
    if (truncate) {
      exec_sql(path, "UPDATE sample_blocks SET data = substr(data, 1, length(data) - 3) WHERE session_ref = 1");
    } else {
      flip_block_byte(path, 40);
    }
    auto r = open_store(path, /*read_only=*/true);
    std::size_t n = 0;
    auto st = r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample&) {
      ++n;
      return true;
    });
    ASSERT_FALSE(st) << (truncate ? "truncated" : "flipped byte");
    EXPECT_EQ(n, 0u);
    EXPECT_NE(st.error().message.find(path), std::string::npos) << st.error().message;
    EXPECT_NE(st.error().message.find("sample block"), std::string::npos) << st.error().message;
    EXPECT_EQ(st.error().message.find('\n'), std::string::npos);
    EXPECT_EQ(samples_of(*r, {"d1", "S2"}), 500u);
  }
}

// Sizes, not times: the same 10,000 ULRR samples take a fraction of the
// rows' space in blocks (one block per commit of 50 samples, the recorder's
// commit at 1 kHz).
TEST(SqliteSampleFormats, BlocksTakeAFractionOfTheRowsSpace) {
  TempDir dir;
  std::map<SampleFormat, double> bytes;
  for (const auto f : {SampleFormat::kRows, SampleFormat::kBlocks}) {
    const auto path = dir.file(f == SampleFormat::kRows ? "rows.db" : "blocks.db");
    const auto empty = [&] {
      auto w = open_store(path, false, f);
      WriteBatch info;
      DeviceInfoRecord d;
      d.device_id = "ulrr-1";
      d.model = DeviceModel::kUlrr;
      info.device_infos.push_back(d);
      EXPECT_TRUE(w->write(info));
      exec_sql(path, "PRAGMA wal_checkpoint(TRUNCATE)");
      return std::stoll(pragma_text(path, "PRAGMA page_count"));
    }();
    {
      auto w = open_store(path, false, f);
      for (std::uint64_t i = 1; i <= 10'000; i += 50) ASSERT_TRUE(w->write(conformance::session_batch("ulrr-1", "S1", i, i + 50)));
    }
    exec_sql(path, "PRAGMA wal_checkpoint(TRUNCATE)");
    bytes[f] = static_cast<double>(std::stoll(pragma_text(path, "PRAGMA page_count")) - empty) *
               std::stod(pragma_text(path, "PRAGMA page_size")) / 10'000.0;
  }
  EXPECT_LT(bytes[SampleFormat::kBlocks], bytes[SampleFormat::kRows] / 4)
      << "bytes per sample: rows " << bytes[SampleFormat::kRows] << ", blocks " << bytes[SampleFormat::kBlocks];
}

// One block per commit, merged into one once a session's blocks hold
// block_samples samples (2000), and at the session's end; every sample read
// back in order. A failed batch leaves the committed blocks as they are.
TEST(SqliteSampleFormats, ASessionsCommitsAreMergedIntoLargerBlocks) {
  TempDir dir;
  const auto path = dir.file("site.db");
  auto w = open_store(path);
  for (std::uint64_t i = 1; i <= 1950; i += 50) ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", i, i + 50)));
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM sample_blocks"), "39");
  ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", 1951, 2001)));  // 2000 samples: merged
  EXPECT_EQ(pragma_text(path, "SELECT count(*) || ' ' || sum(samples) FROM sample_blocks"), "1 2000");
  for (std::uint64_t i = 2001; i <= 2951; i += 50) ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", i, i + 50)));
  EXPECT_EQ(pragma_text(path, "SELECT count(*) || ' ' || sum(samples) FROM sample_blocks"), "21 3000");
  auto end = conformance::session_batch("d1", "S1", 3001, 3051);
  end.sessions[0].end_reason = EndReason::kStopped;
  end.sessions[0].ended_utc_ns = kT0 + 3'100'000'000;
  ASSERT_TRUE(w->write(end));  // the session's end: its last blocks become one
  EXPECT_EQ(pragma_text(path, "SELECT count(*) || ' ' || sum(samples) FROM sample_blocks"), "2 3050");
  auto bad = conformance::session_batch("d1", "S2", 1, 51);
  bad.samples.push_back(sample("d1", "NO-SUCH-SESSION", 1));
  ASSERT_FALSE(w->write(bad));
  EXPECT_EQ(pragma_text(path, "SELECT count(*) || ' ' || sum(samples) FROM sample_blocks"), "2 3050");
  auto r = open_store(path, /*read_only=*/true);
  std::uint64_t expect = 1;
  ASSERT_TRUE(r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample& s) {
    EXPECT_EQ(s.sequence, expect);
    EXPECT_EQ(s.task_position_si, sample("d1", "S1", expect).task_position_si);
    ++expect;
    return true;
  }));
  EXPECT_EQ(expect, 3051u);
}

// The merge encodes the samples the writer kept for the run: a batch that
// failed in the middle of a run (its transaction rolled back) must not leave
// its samples there, or its retry would store them twice in the merged block.
TEST(SqliteSampleFormats, AFailedBatchInsideARunIsNotInTheMergedBlock) {
  TempDir dir;
  const auto path = dir.file("site.db");
  auto w = open_store(path);
  for (std::uint64_t i = 1; i <= 951; i += 50) ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", i, i + 50)));
  auto bad = conformance::session_batch("d1", "S1", 1001, 1051);
  bad.samples.push_back(sample("d1", "NO-SUCH-SESSION", 1));
  ASSERT_FALSE(w->write(bad));
  for (std::uint64_t i = 1001; i <= 2001; i += 50) ASSERT_TRUE(w->write(conformance::session_batch("d1", "S1", i, i + 50)));
  EXPECT_EQ(pragma_text(path, "SELECT sum(samples) FROM sample_blocks"), "2050");
  auto r = open_store(path, /*read_only=*/true);
  std::uint64_t expect = 1;
  ASSERT_TRUE(r->for_each_sample({"d1", "S1"}, {}, [&](const StateSample& s) {
    EXPECT_EQ(s.sequence, expect);
    ++expect;
    return true;
  }));
  EXPECT_EQ(expect, 2051u);
}

// A session of one commit ends with its one block re-encoded: the
// per-commit blocks are staging blocks (sample_block.hpp), bigger than the
// model's encoding, and none is left once its session has ended.
TEST(SqliteSampleFormats, AShortSessionsOneBlockIsReencodedAtItsEnd) {
  TempDir dir;
  const auto path = dir.file("site.db");
  auto w = open_store(path);
  auto one = conformance::session_batch("d1", "S1", 1, 41);
  const auto plain = encode_block(one.samples, sensor_policy(DeviceModel::kUnknown));
  ASSERT_TRUE(plain);
  ASSERT_TRUE(w->write(one));
  const auto staged = std::stoll(pragma_text(path, "SELECT length(data) FROM sample_blocks"));
  EXPECT_GT(staged, static_cast<long long>(plain->size())) << "the commit's block is a staging block";
  auto end = conformance::session_batch("d1", "S1", 41, 41);
  end.samples.clear();
  end.sessions[0].end_reason = EndReason::kStopped;
  end.sessions[0].ended_utc_ns = kT0 + 100'000'000;
  ASSERT_TRUE(w->write(end));
  EXPECT_EQ(pragma_text(path, "SELECT count(*) || ' ' || sum(samples) FROM sample_blocks"), "1 40");
  EXPECT_EQ(pragma_text(path, "SELECT length(data) FROM sample_blocks"), std::to_string(plain->size()));
}

// Sessions that reach the merge size in the same commit are merged a few per
// commit (kMergesPerWrite), the rest in the next ones.
TEST(SqliteSampleFormats, SessionsReachingTheSizeTogetherAreMergedAFewPerCommit) {
  TempDir dir;
  const auto path = dir.file("site.db");
  auto w = open_store(path);
  constexpr int kSessions = kMergesPerWrite + 2;
  auto commit = [&](std::uint64_t from) {
    WriteBatch b;
    for (int k = 0; k < kSessions; ++k) {
      auto one = conformance::session_batch("d" + std::to_string(k), "S1", from, from + 50);
      b.sessions.insert(b.sessions.end(), one.sessions.begin(), one.sessions.end());
      b.samples.insert(b.samples.end(), one.samples.begin(), one.samples.end());
    }
    return w->write(b);
  };
  for (std::uint64_t i = 1; i <= 1951; i += 50) ASSERT_TRUE(commit(i));
  const auto merged = [&] { return pragma_text(path, "SELECT count(*) FROM sample_blocks WHERE samples >= 2000"); };
  EXPECT_EQ(merged(), std::to_string(kMergesPerWrite));
  ASSERT_TRUE(commit(2001));
  EXPECT_EQ(merged(), std::to_string(kSessions));
  EXPECT_EQ(pragma_text(path, "SELECT sum(samples) FROM sample_blocks"), std::to_string(kSessions * 2050));
}

// rehab-recorder's store (SqliteOptions::exclusive): one recorder per file.
TEST(SqliteStore, ASecondRecorderOfTheFileIsRefusedNamingTheHolder) {
  TempDir dir;
  const auto path = dir.file("site.db");
  SqliteOptions ex;
  ex.exclusive = true;
  {
    auto first = SqliteStore::open(path, ex);
    ASSERT_TRUE(first) << first.error().message;
    ASSERT_TRUE((*first)->write(session_batch("d1", "S1", 1, 11)));
    auto second = SqliteStore::open(path, ex);
    ASSERT_FALSE(second);
    const auto& m = second.error().message;
    EXPECT_NE(m.find("another recorder already records this database"), std::string::npos) << m;
    EXPECT_NE(m.find("rehab-recorder on "), std::string::npos) << m;
    EXPECT_NE(m.find("pid " + std::to_string(getpid()) + " since "), std::string::npos) << m;
    EXPECT_NE(m.find(path + "-recorder.lock"), std::string::npos) << m;
    // Readers and the recorder's own summariser (not exclusive) still open it.
    EXPECT_TRUE(SqliteStore::open(path));
    SqliteOptions reader;
    reader.read_only = true;
    EXPECT_TRUE(SqliteStore::open(path, reader));
  }
  // Closed (or the process gone: the kernel drops an flock), the next one starts.
  auto next = SqliteStore::open(path, ex);
  ASSERT_TRUE(next) << next.error().message;
  EXPECT_EQ(count_samples(**next, {"d1", "S1"}), 10u);
}
