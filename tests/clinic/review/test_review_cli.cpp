// rehab-review executable: commands, --json, --help, exit codes, error paths.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/recording/sample_block.hpp"
#include "fixture.hpp"

using namespace rehab::review::test;
using nlohmann::json;

namespace {

struct Outcome {
  int code;
  std::string out;
  std::string err;
};

std::string tool() {
  const char* bin = std::getenv("REHAB_BINARY_DIR");
  return std::string(bin ? bin : ".") + "/bin/rehab-review";
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

Outcome run(const std::string& args, const TempDir& dir) {
  const std::string err_file = dir.file("stderr.txt");
  const std::string cmd = tool() + " " + args + " 2>" + quote(err_file);
  Outcome r{-1, "", ""};
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.err = read_all(err_file);
  return r;
}

class Cli : public ::testing::Test {
 protected:
  // One fixture database for the suite: rehab-review never writes it
  // (the corrupt-file test damages a copy).
  static void SetUpTestSuite() {
    shared_dir_ = new TempDir();
    build_fixture(shared_dir_->file("site.db"));
  }
  static void TearDownTestSuite() {
    delete shared_dir_;
    shared_dir_ = nullptr;
  }
  void SetUp() override { db_ = shared_dir_->file("site.db"); }
  static inline TempDir* shared_dir_ = nullptr;
  Outcome cmd(const std::string& args) { return run(args + " --db " + quote(db_), dir_); }
  TempDir dir_;
  std::string db_;
};

}  // namespace

TEST_F(Cli, HelpWorksEverywhere) {
  for (const char* sub : {"", "sessions", "show", "compare", "trend", "export", "report"}) {
    auto r = run(std::string(sub) + " --help", dir_);
    EXPECT_EQ(r.code, 0) << sub << ": " << r.err;
    EXPECT_NE(r.out.find("--db"), std::string::npos) << sub;
    EXPECT_NE(r.out.find("--json"), std::string::npos) << sub;
  }
}

TEST_F(Cli, SessionsAsJsonAndText) {
  auto r = cmd("sessions --json --patient P-001 --from 2025-10-10 --to 2025-10-11");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = json::parse(r.out);
  ASSERT_EQ(j["sessions"].size(), 2u);
  EXPECT_EQ(j["sessions"][0]["session_id"], "S-101");
  EXPECT_EQ(j["sessions"][1]["session_id"], "S-102");
  auto t = cmd("sessions --device-id spindle-1");
  ASSERT_EQ(t.code, 0);
  EXPECT_NE(t.out.find("S-200"), std::string::npos);
  EXPECT_EQ(t.out.find("S-100"), std::string::npos);
}

TEST_F(Cli, ShowCompareTrend) {
  auto s = cmd("show S-100 --json");
  ASSERT_EQ(s.code, 0) << s.err;
  EXPECT_NEAR(json::parse(s.out)["metrics"]["session"]["tracking_md"][0].get<double>(), 0.004,
              2 * rehab::recording::max_error(rehab::recording::sensor_policy(rehab::recording::DeviceModel::kUlrr).columns[12]));
  auto st = cmd("show S-100");
  EXPECT_NE(st.out.find("MD (mm)"), std::string::npos);
  auto c = cmd("compare S-100 S-101 --json");
  ASSERT_EQ(c.code, 0) << c.err;
  EXPECT_EQ(json::parse(c.out)["b"]["session_id"], "S-101");
  auto t = cmd("trend --patient P-001 --json");
  ASSERT_EQ(t.code, 0) << t.err;
  EXPECT_EQ(json::parse(t.out)["sessions"].size(), 3u);
  auto d = cmd("show ulrr-2/S-dup --json");
  ASSERT_EQ(d.code, 0) << d.err;
  EXPECT_EQ(json::parse(d.out)["session"]["device_id"], "ulrr-2");
}

TEST_F(Cli, ExportAndReport) {
  const auto csv = dir_.file("x.csv"), mcap = dir_.file("x.mcap"), html = dir_.file("x.html"), ph = dir_.file("p.html");
  auto a = cmd("export S-101 --csv " + quote(csv) + " --json");
  ASSERT_EQ(a.code, 0) << a.err;
  EXPECT_EQ(json::parse(a.out)["rows"], 4000u);
  EXPECT_TRUE(std::filesystem::exists(csv));
  auto b = cmd("export S-101 --mcap " + quote(mcap));
  ASSERT_EQ(b.code, 0) << b.err;
  EXPECT_GT(std::filesystem::file_size(mcap), 1000u);
  auto c = cmd("report S-101 --out " + quote(html));
  ASSERT_EQ(c.code, 0) << c.err;
  EXPECT_NE(read_all(html).find("path-xy"), std::string::npos);
  auto d = cmd("report --patient P-001 --out " + quote(ph));
  ASSERT_EQ(d.code, 0) << d.err;
  EXPECT_NE(read_all(ph).find("trend-tracking"), std::string::npos);
}

namespace {
void expect_one_line_error(const Outcome& r, int code, const std::string& part) {
  EXPECT_EQ(r.code, code) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find(part), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("rehab-review: "), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "one line: " << r.err;
}
}  // namespace

TEST_F(Cli, ErrorPathsHaveClearMessagesAndExitCodes) {
  expect_one_line_error(cmd("show S-999"), 2, "unknown session: S-999");
  expect_one_line_error(cmd("show S-dup"), 64, "several devices");
  expect_one_line_error(cmd("trend --patient NOBODY"), 2, "no sessions for patient NOBODY");
  expect_one_line_error(cmd("sessions --from 10/09/2025"), 64, "bad date");
  expect_one_line_error(cmd("export S-100"), 64, "--csv FILE or --mcap FILE");
  expect_one_line_error(cmd("export S-100 --csv /nonexistent-dir/x.csv"), 4, "/nonexistent-dir/x.csv");
  expect_one_line_error(cmd("report --out x.html"), 64, "SESSION or --patient");
  expect_one_line_error(run("frobnicate", dir_), 64, "frobnicate");
  expect_one_line_error(run("sessions --db " + quote(dir_.file("absent.db")), dir_), 3, "no database");
  EXPECT_FALSE(std::filesystem::exists(dir_.file("absent.db")));
}

TEST_F(Cli, CorruptOrForeignDatabaseFileIsRefusedAndUntouched) {
  const auto junk = dir_.file("junk.db");
  {
    std::ofstream o(junk, std::ios::binary);
    for (int i = 0; i < 5000; ++i) o << "not a database " << i << "\n";
  }
  const std::string before = read_all(junk);
  expect_one_line_error(run("sessions --db " + quote(junk), dir_), 3, "not a SQLite database");
  expect_one_line_error(run("show S-100 --json --db " + quote(junk), dir_), 3, "not a SQLite database");
  EXPECT_EQ(read_all(junk), before);
  // A real database whose pages were damaged.
  const auto bad = dir_.file("bad.db");
  std::filesystem::copy_file(db_, bad);
  {
    auto s = rehab::recording::SqliteStore::open(bad);  // checkpoint: all pages into the main file
    ASSERT_TRUE(s);
  }
  std::string bytes = read_all(bad);
  ASSERT_GT(bytes.size(), 200000u);
  for (std::size_t i = 100000; i < 140000; ++i) bytes[i] = static_cast<char>(0xA5 ^ i);
  {
    std::ofstream o(bad, std::ios::binary | std::ios::trunc);
    o << bytes;
  }
  expect_one_line_error(run("sessions --db " + quote(bad), dir_), 3, "corrupt");
  EXPECT_EQ(read_all(bad), bytes);
}

namespace {

std::vector<std::string> listing(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

// rehab-review is read-only: a 0444 database in a 0555 directory (an
// archive, a read-only mount) is read, and nothing is created beside it
// (SQLite in WAL mode otherwise makes site.db-wal and site.db-shm, or
// fails where it cannot). Root ignores the modes, so as root the same runs
// again as an unprivileged user, for whom the directory is really read-only.
TEST_F(Cli, ReadOnlyDatabaseInReadOnlyDirectoryIsReadAndNothingIsCreated) {
  namespace fs = std::filesystem;
  std::vector<std::string> users = {""};
  if (::geteuid() == 0) users.push_back("setpriv --reuid=65534 --regid=65534 --clear-groups ");
  int k = 0;
  for (const auto& as : users) {
    SCOPED_TRACE(as.empty() ? "as this user" : "as uid 65534");
    // A directory of its own per user: what one run left must not help the next.
    const fs::path ro = dir_.path() / ("archive-" + std::to_string(k++));
    fs::create_directory(ro);
    fs::copy_file(db_, ro / "site.db");
    fs::permissions(ro / "site.db", fs::perms::owner_read | fs::perms::group_read | fs::perms::others_read);
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                            fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    const std::string before = read_all((ro / "site.db").string());
    const std::string cmd = as + tool() + " sessions --json --db " + quote((ro / "site.db").string()) + " 2>" +
                            quote(dir_.file("stderr.txt"));
    FILE* p = popen(cmd.c_str(), "r");
    ASSERT_NE(p, nullptr);
    std::string out;
    std::array<char, 4096> buf{};
    std::size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
    const int status = pclose(p);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 0) << read_all(dir_.file("stderr.txt"));
    auto j = json::parse(out, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << out;
    EXPECT_FALSE(j.empty()) << out;
    EXPECT_EQ(listing(ro), std::vector<std::string>{"site.db"});
    EXPECT_EQ(read_all((ro / "site.db").string()), before);
    fs::permissions(ro, fs::perms::owner_all, fs::perm_options::add);  // so that TempDir can remove it
  }
}

// While the recorder holds the database (its -wal and -shm exist), review
// shares them and still creates nothing else.
TEST_F(Cli, ReviewBesideARunningWriterCreatesNothing) {
  namespace fs = std::filesystem;
  const fs::path live = dir_.path() / "live";
  fs::create_directory(live);
  fs::copy_file(db_, live / "site.db");
  auto writer = rehab::recording::SqliteStore::open((live / "site.db").string());
  ASSERT_TRUE(writer) << writer.error().message;
  auto names = listing(live);
  ASSERT_EQ(names, (std::vector<std::string>{"site.db", "site.db-shm", "site.db-wal"}));
  auto r = run("sessions --json --db " + quote((live / "site.db").string()), dir_);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(json::parse(r.out, nullptr, false).empty());
  EXPECT_EQ(listing(live), names);
}
