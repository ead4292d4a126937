// rehab-recorder --db postgresql://...: the service records into the test
// server (its run record: started, then stopped on SIGTERM). Creates a DDS
// participant: label dds, run inside deploy/netns-exec.
#include <gtest/gtest.h>

#include <filesystem>

#include "clinic/recording/pg_store.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/pgsql/service_process.hpp"

using namespace std::chrono_literals;
using rehab::test::Service;
using rehab::test::service_binary;

TEST(PgServices, RecorderStoresIntoPostgres) {
  const auto uri = rehab::test::with_param(rehab::test::pg_uri(), "site=" + rehab::test::unique_site("rec-svc"));
  const auto log = (std::filesystem::temp_directory_path() / ("pg-recorder-" + std::to_string(getpid()) + ".log")).string();
  {
    Service recorder({service_binary("rehab-recorder"), "--db", uri, "--flush-ms", "20", "--stats-s", "0"}, log);
    ASSERT_TRUE(recorder.wait_for("recording to postgresql://", 30s)) << recorder.output();
    std::this_thread::sleep_for(300ms);  // a few flushes
    recorder.stop();
    EXPECT_EQ(recorder.wait_exit(30s), 0) << recorder.output();
  }
  std::filesystem::remove(log);
  auto store = rehab::recording::PgStore::open(uri);
  ASSERT_TRUE(store) << store.error().message;
  auto runs = (*store)->runs();
  ASSERT_TRUE(runs) << runs.error().message;
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_GT((*runs)[0].started_utc_ns, 0);
  EXPECT_GE((*runs)[0].stopped_utc_ns, (*runs)[0].started_utc_ns) << "the clean stop was recorded";
  EXPECT_NE((*runs)[0].stopped_utc_ns, 0);
}

// One recorder per site database unless every one shares the devices: a
// second rehab-recorder of the site, or one with --share-devices beside one
// without, exits 3 before any DDS traffic, naming the recorder that holds it.
TEST(PgServices, ASecondRecorderOfASiteIsRefusedNamingTheFirst) {
  const auto uri = rehab::test::with_param(rehab::test::pg_uri(), "site=" + rehab::test::unique_site("rec-two"));
  const auto tmp = std::filesystem::temp_directory_path() / ("pg-recorder-two-" + std::to_string(getpid()));
  std::filesystem::create_directories(tmp);
  auto refused = [&](const std::vector<std::string>& args, const std::string& name) {
    Service second(args, (tmp / name).string());
    EXPECT_EQ(second.wait_exit(30s), 3) << second.output();
    return second.output();
  };
  {
    Service first({service_binary("rehab-recorder"), "--db", uri, "--stats-s", "0"}, (tmp / "first.log").string());
    ASSERT_TRUE(first.wait_for("recording to postgresql://", 30s)) << first.output();
    auto out = refused({service_binary("rehab-recorder"), "--db", uri, "--stats-s", "0"}, "second.log");
    EXPECT_NE(out.find("another recorder already records this site: 'rehab-recorder on "), std::string::npos) << out;
    out = refused({service_binary("rehab-recorder"), "--db", uri, "--share-devices", "--recorder-id", "rec-s"},
                  "shared.log");
    EXPECT_NE(out.find("a recorder without --share-devices records this site"), std::string::npos) << out;
    first.stop();
    EXPECT_EQ(first.wait_exit(30s), 0) << first.output();
  }
  {
    // The same for one SQLite file.
    const auto file = (tmp / "site.db").string();
    Service first({service_binary("rehab-recorder"), "--db", file, "--stats-s", "0"}, (tmp / "first-sqlite.log").string());
    ASSERT_TRUE(first.wait_for("recording to ", 30s)) << first.output();
    auto out = refused({service_binary("rehab-recorder"), "--db", file, "--stats-s", "0"}, "second-sqlite.log");
    EXPECT_NE(out.find("another recorder already records this database (rehab-recorder on "), std::string::npos)
        << out;
    first.stop();
    EXPECT_EQ(first.wait_exit(30s), 0) << first.output();
  }
  std::filesystem::remove_all(tmp);
}
