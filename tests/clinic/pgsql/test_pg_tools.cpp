// rehab-review and rehab-console with --db postgresql://...: the same
// commands on the same data give the same answers as on a SQLite file, and
// a server that cannot be reached is a one-line error with the password
// hidden (exit 3 for review, as for an unreadable file); the clinic's
// session routes on a PostgreSQL site database.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/api/api.hpp"
#include "clinic/prescription/pg_store.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/stores/open.hpp"
#include "clinic/recording/pg_store.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/pgsql/service_process.hpp"
#include "tests/clinic/review/fixture.hpp"

using namespace std::chrono_literals;
using nlohmann::json;
using rehab::test::Service;
using rehab::test::service_binary;

namespace {

constexpr const char* kUnreachable = "postgresql://clinic:s3cret@/rehab?host=/nonexistent-socket-dir&port=5999";

struct ToolRun {
  int code;
  std::string out;  // stdout and stderr
};

ToolRun run(const std::string& tool, const std::vector<std::string>& args) {
  static int n = 0;
  const auto log = (std::filesystem::temp_directory_path() /
                    ("pg-tool-" + std::to_string(getpid()) + "-" + std::to_string(n++) + ".log"))
                       .string();
  std::vector<std::string> argv{service_binary(tool)};
  argv.insert(argv.end(), args.begin(), args.end());
  ToolRun r{-3, ""};
  {
    Service s(argv, log);
    r.code = s.wait_exit(60s);
    r.out = s.output();
  }
  std::filesystem::remove(log);
  return r;
}

json parsed(const ToolRun& r) {
  auto j = json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

class PgTools : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new rehab::review::test::TempDir();
    rehab::review::test::build_fixture(dir_->file("site.db"));
    uri_ = new std::string(rehab::test::with_param(rehab::test::pg_uri(),
                                                   "site=" + rehab::test::unique_site("tools")));
    auto pg = rehab::recording::PgStore::open(*uri_);
    if (!pg) throw std::runtime_error(pg.error().message);
    rehab::review::test::fill_fixture(**pg);
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete uri_;
  }
  static inline rehab::review::test::TempDir* dir_ = nullptr;
  static inline std::string* uri_ = nullptr;
};

}  // namespace

TEST_F(PgTools, ReviewGivesTheSameAnswersOnPostgresAsOnSqlite) {
  const std::string sqlite = dir_->file("site.db");
  const std::vector<std::vector<std::string>> commands = {
      {"sessions", "--json"},
      {"sessions", "--patient", "P-001", "--json"},
      {"show", "S-100", "--json"},
      {"show", "S-200", "--json"},  // its summary is computed, not stored
      {"compare", "S-100", "S-101", "--json"},
      {"trend", "--patient", "P-001", "--json"},
  };
  for (const auto& c : commands) {
    auto a = c, b = c;
    a.insert(a.end(), {"--db", sqlite});
    b.insert(b.end(), {"--db", *uri_});
    const ToolRun rs = run("rehab-review", a), rp = run("rehab-review", b);
    ASSERT_EQ(rs.code, 0) << c[0] << ": " << rs.out;
    ASSERT_EQ(rp.code, 0) << c[0] << " on PostgreSQL: " << rp.out;
    EXPECT_EQ(parsed(rp), parsed(rs)) << c[0] << " " << (c.size() > 1 ? c[1] : "");
  }
  // Exports: the CSV of a session is the same file on both backends.
  const std::string csv_s = dir_->file("s.csv"), csv_p = dir_->file("p.csv");
  ASSERT_EQ(run("rehab-review", {"export", "S-200", "--csv", csv_s, "--db", sqlite}).code, 0);
  const ToolRun ep = run("rehab-review", {"export", "S-200", "--csv", csv_p, "--db", *uri_});
  ASSERT_EQ(ep.code, 0) << ep.out;
  EXPECT_EQ(rehab::review::test::read_all(csv_p), rehab::review::test::read_all(csv_s));
  // Unknown session: the same "not found" exit code.
  EXPECT_EQ(run("rehab-review", {"show", "S-404", "--db", *uri_}).code, 2);
}

TEST_F(PgTools, ReviewOfAnUnreachableServerIsAOneLineErrorWithoutThePassword) {
  const ToolRun r = run("rehab-review", {"sessions", "--db", kUnreachable});
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_EQ(r.out.find("s3cret"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("postgresql://"), std::string::npos) << r.out;
}

TEST_F(PgTools, ConsoleWorksOnAPostgresClinicDatabase) {
  const auto uri = rehab::test::with_param(rehab::test::pg_uri(), "site=" + rehab::test::unique_site("console"));
  const ToolRun add = run("rehab-console", {"--db", uri, "--json", "patients", "add", "--id", "P-PG-1", "--alias", "pg test"});
  ASSERT_EQ(add.code, 0) << add.out;
  const ToolRun list = run("rehab-console", {"--db", uri, "--json", "patients", "list"});
  ASSERT_EQ(list.code, 0) << list.out;
  EXPECT_NE(list.out.find("P-PG-1"), std::string::npos) << list.out;
  // It is in the database, at that site, with its audit row.
  auto store = rehab::prescription::PgClinicStore::open(uri);
  ASSERT_TRUE(store) << store.error().message;
  auto p = (*store)->patient("P-PG-1");
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_EQ(p->alias, "pg test");
  EXPECT_FALSE((*store)->audit({})->empty());

  const ToolRun bad = run("rehab-console", {"--db", kUnreachable, "patients", "list"});
  EXPECT_NE(bad.code, 0);
  EXPECT_EQ(bad.out.find("s3cret"), std::string::npos) << bad.out;
}

// The clinic's session routes with the site database in PostgreSQL: the same
// answers as rehab-review on the same data in a SQLite file.
TEST_F(PgTools, ClinicSessionRoutesGiveTheSameAnswersOnPostgres) {
  rehab::review::test::TempDir clinic_dir;
  auto store = rehab::prescription::SqliteClinicStore::open(clinic_dir.file("clinic.db"));
  ASSERT_TRUE(store) << store.error().message;
  rehab::clinic::CoreOptions o;
  o.hash_cost = rehab::clinic::HashCost::kMinimum;
  rehab::clinic::ClinicCore core(std::move(*store), o);
  core.sessions().attach(
      [uri = *uri_] { return rehab::stores::open_session_store(uri, {.read_only = true, .quick_check = false}); });
  rehab::clinic::ApiRouter router(core, rehab::clinic::Principal{"", rehab::prescription::Role::kAdmin, "tester"});
  ASSERT_TRUE(core.directory().add_patient(rehab::clinic::Principal{"", rehab::prescription::Role::kAdmin, "tester"},
                                           {"P-001", "", "", std::nullopt}));
  auto get = [&](const std::string& path, std::multimap<std::string, std::string> query = {}) {
    rehab::clinic::HttpRequest r;
    r.method = "GET";
    r.path = path;
    r.query = std::move(query);
    return router.handle(r);
  };
  const std::string sqlite = dir_->file("site.db");
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {"/api/sessions/ulrr-1/S-100", {"show", "ulrr-1/S-100", "--json"}},
      {"/api/sessions/spindle-1/S-200", {"show", "spindle-1/S-200", "--json"}},
      {"/api/patients/P-001/trend", {"trend", "--patient", "P-001", "--json"}},
  };
  for (const auto& [path, args] : cases) {
    auto a = args;
    a.insert(a.end(), {"--db", sqlite});
    const ToolRun cli = run("rehab-review", a);
    ASSERT_EQ(cli.code, 0) << cli.out;
    const auto r = get(path);
    ASSERT_EQ(r.status, 200) << path << ": " << r.body;
    // Less what the API adds for people (the zone; local times and dates beside the UTC fields).
    json api = json::parse(r.body);
    std::vector<json*> todo{&api};
    while (!todo.empty()) {
      json* node = todo.back();
      todo.pop_back();
      if (node->is_object())
        for (auto it = node->begin(); it != node->end();) {
          const std::string& k = it.key();
          const bool added = k == "time_zone" || k == "date" || k == "local" ||
                             (k.size() > 6 && k.compare(k.size() - 6, 6, "_local") == 0);
          it = added ? node->erase(it) : std::next(it);
        }
      if (node->is_structured())
        for (auto& v : *node)
          if (v.is_structured()) todo.push_back(&v);
    }
    EXPECT_EQ(api, parsed(cli)) << path;
  }
  const auto list = get("/api/sessions", {{"patient", "P-001"}, {"limit", "2"}});
  ASSERT_EQ(list.status, 200) << list.body;
  const json l = json::parse(list.body);
  EXPECT_EQ(l["total"], 3);
  ASSERT_EQ(l["sessions"].size(), 2u);
  EXPECT_EQ(l["sessions"][0]["session_id"], "S-102");
  const auto report = get("/api/sessions/spindle-1/S-200/report");
  ASSERT_EQ(report.status, 200);
  EXPECT_NE(report.body.find("id=\"handle-orientation\""), std::string::npos);
}
