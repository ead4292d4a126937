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
