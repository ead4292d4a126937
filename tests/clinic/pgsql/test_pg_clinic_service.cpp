// rehab-clinic and rehab-recorder with --db postgresql://...: the clinic
// stores into the test server (DDS off), and an unreachable server is a
// clear start-up error (exit 3, the URI named without its password) for
// both services, reported before any DDS traffic.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "clinic/prescription/pg_store.hpp"
#include "tests/clinic/pgsql/pg_test_server.hpp"
#include "tests/clinic/pgsql/service_process.hpp"

using namespace std::chrono_literals;
using rehab::test::Service;
using rehab::test::service_binary;

namespace {

constexpr const char* kUnreachable = "postgresql://clinic:s3cret@/rehab?host=/nonexistent-socket-dir&port=5999";

std::string log_file(const std::string& name) {
  return (std::filesystem::temp_directory_path() / (name + "-" + std::to_string(getpid()) + ".log")).string();
}

}  // namespace

TEST(PgServices, ClinicStoresIntoPostgres) {
  const auto uri = rehab::test::with_param(rehab::test::pg_uri(), "site=" + rehab::test::unique_site("svc"));
  ::setenv("REHAB_BOOTSTRAP_PASSWORD", "correct horse battery staple", 1);
  const auto log = log_file("pg-clinic");
  {
    Service clinic({service_binary("rehab-clinic"), "--db", uri, "--dds", "off", "--listen", "127.0.0.1", "--port", "0",
                    "--password-cost", "interactive", "--bootstrap-admin", "admin"},
                   log);
    ASSERT_TRUE(clinic.wait_for("listening on", 30s)) << clinic.output();
    EXPECT_NE(clinic.output().find("created admin therapist admin"), std::string::npos) << clinic.output();
    EXPECT_NE(clinic.output().find("database postgresql://"), std::string::npos) << clinic.output();
    clinic.stop();
    EXPECT_EQ(clinic.wait_exit(20s), 0) << clinic.output();
  }
  std::filesystem::remove(log);
  // What the service stored is in the database, at its site.
  auto store = rehab::prescription::PgClinicStore::open(uri);
  ASSERT_TRUE(store) << store.error().message;
  auto admin = (*store)->therapist("admin");
  ASSERT_TRUE(admin) << admin.error().message;
  EXPECT_EQ(admin->role, rehab::prescription::Role::kAdmin);
  EXPECT_NE((*store)->password_hash("admin")->find("$argon2id$"), std::string::npos);
  auto log_rows = (*store)->audit({});
  ASSERT_TRUE(log_rows);
  ASSERT_FALSE(log_rows->empty());
  EXPECT_EQ(log_rows->back().action, "therapist.create");
}

TEST(PgServices, ClinicRefusesToStartWithAnUnreachableServer) {
  const auto log = log_file("pg-clinic-down");
  Service clinic({service_binary("rehab-clinic"), "--db", kUnreachable, "--dds", "off", "--port", "0"}, log);
  EXPECT_EQ(clinic.wait_exit(30s), 3) << clinic.output();
  const auto out = clinic.output();
  EXPECT_NE(out.find("postgresql://clinic:***@/rehab"), std::string::npos) << out;
  EXPECT_EQ(out.find("s3cret"), std::string::npos) << out;
  std::filesystem::remove(log);
}

TEST(PgServices, RecorderRefusesToStartWithAnUnreachableServer) {
  const auto log = log_file("pg-recorder-down");
  Service recorder({service_binary("rehab-recorder"), "--db", kUnreachable}, log);
  EXPECT_EQ(recorder.wait_exit(30s), 3) << recorder.output();
  const auto out = recorder.output();
  EXPECT_NE(out.find("postgresql://clinic:***@/rehab"), std::string::npos) << out;
  EXPECT_EQ(out.find("s3cret"), std::string::npos) << out;
  std::filesystem::remove(log);
}
