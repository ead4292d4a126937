// SqliteStore: the SessionStore conformance cases (store_conformance.cpp:
// round trips, atomic batches, upserts, filters, ...), then SQLite-only tests:
// schema and WAL, careful opening of what is already on disk.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <cmath>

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
  std::unique_ptr<SessionStore> open(bool read_only) override { return open_store(dir_.file("site.db"), read_only); }

 private:
  TempDir dir_;
};

}  // namespace

INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(Backend{"sqlite", [] { return std::make_unique<SqliteSite>(); }}),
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
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM schema_migrations"), "1");
  // Indexes by patient, device, session and time exist.
  for (const char* idx : {"sessions_by_patient", "sessions_by_device", "sessions_by_time",
                          "state_samples_by_session_time", "events_by_session", "gaps_by_session"}) {
    EXPECT_EQ(pragma_text(path, (std::string("SELECT count(*) FROM sqlite_schema WHERE type='index' AND name='") +
                                 idx + "'")
                                    .c_str()),
              "1")
        << idx;
  }
  // Reopening applies no migration twice.
  auto again = open_store(path);
  EXPECT_EQ(pragma_text(path, "SELECT count(*) FROM schema_migrations"), "1");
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
  EXPECT_EQ(default_site_database(), "/var/lib/rehablink/site.db");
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
  SessionRecord r;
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
  SessionRecord r;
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
