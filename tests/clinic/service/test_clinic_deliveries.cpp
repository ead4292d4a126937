// Deliveries: what the DDS link is handed when a prescription changes (the
// device's new target), without a scan of the devices; and the targets of
// the full scan it still runs.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/service/core.hpp"

namespace fs = std::filesystem;
using namespace rehab::clinic;
using namespace std::chrono_literals;

namespace {

std::string read(const std::string& rel) {
  std::ifstream f(std::string(REHAB_TEST_SOURCE_DIR) + "/" + rel);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class DeliveriesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-clinic-deliveries-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o);
    local_.local_user = "test";
    ASSERT_TRUE(core_->directory().add_patient(local_, {"P-1", "test patient", "", std::nullopt}));
    for (const char* d : {"ulrr-a", "ulrr-b"})
      ASSERT_TRUE(core_->directory().register_device(local_, d, rx::DeviceModel::kUlrr, "SN"));
  }
  void TearDown() override {
    core_.reset();
    fs::remove_all(dir_);
  }
  rx::PrescriptionVersion prescribe(const std::string& device, const std::string& notes) {
    PrescribeRequest r;
    r.patient_id = "P-1";
    r.device_id = device;
    auto doc = nlohmann::json::parse(read("deploy/clinic/plans/ulrr-short.json"));
    doc["notes"] = notes;
    r.plan = doc;
    auto v = core_->prescriptions().prescribe(local_, r);
    EXPECT_TRUE(v) << (v ? "" : v.error().error.message);
    return v ? *v : rx::PrescriptionVersion{};
  }
  Deliveries& deliveries() { return core_->deliveries(); }

  fs::path dir_;
  std::unique_ptr<ClinicCore> core_;
  Principal local_;
};

TEST_F(DeliveriesTest, NothingIsHandedOverBeforeAPrescriptionChanges) {
  EXPECT_TRUE(deliveries().take_changes().empty());
  EXPECT_FALSE(deliveries().wait_changes(1ms));
}

TEST_F(DeliveriesTest, ANewVersionIsHandedOverAsItsDevicesTarget) {
  const auto v = prescribe("ulrr-a", "first");
  EXPECT_TRUE(deliveries().wait_changes(0ms));
  const auto changes = deliveries().take_changes();
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].id, v.id);
  EXPECT_EQ(changes[0].version, v.version);
  EXPECT_EQ(changes[0].device_id, "ulrr-a");
  EXPECT_TRUE(changes[0].active);
  // Taken once: the link is not handed the same change again.
  EXPECT_TRUE(deliveries().take_changes().empty());
}

TEST_F(DeliveriesTest, OneTargetPerDeviceTheNewestWins) {
  prescribe("ulrr-a", "first");
  const auto a2 = prescribe("ulrr-a", "second");
  const auto b1 = prescribe("ulrr-b", "other device");
  auto changes = deliveries().take_changes();
  ASSERT_EQ(changes.size(), 2u);
  std::sort(changes.begin(), changes.end(),
            [](const auto& x, const auto& y) { return x.device_id < y.device_id; });
  EXPECT_EQ(changes[0].device_id, "ulrr-a");
  EXPECT_EQ(changes[0].id, a2.id);
  EXPECT_EQ(changes[0].version, a2.version);
  EXPECT_EQ(changes[1].device_id, "ulrr-b");
  EXPECT_EQ(changes[1].id, b1.id);
}

TEST_F(DeliveriesTest, ARevocationIsHandedOverAsAnInactiveVersion) {
  const auto v = prescribe("ulrr-a", "first");
  (void)deliveries().take_changes();
  auto r = core_->prescriptions().revoke(local_, v.id, std::nullopt, "done");
  ASSERT_TRUE(r) << r.error().message;
  const auto changes = deliveries().take_changes();
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].id, v.id);
  EXPECT_EQ(changes[0].version, r->version);
  EXPECT_FALSE(changes[0].active);
}

TEST_F(DeliveriesTest, ARefusalHandsOverTheVersionInForce) {
  const auto v1 = prescribe("ulrr-a", "first");
  deliveries().on_ack({"ulrr-a", v1.id, v1.version, true, "", 1});
  const auto v2 = prescribe("ulrr-a", "second");
  (void)deliveries().take_changes();
  deliveries().on_ack({"ulrr-a", v2.id, v2.version, false, "out of range", 2});
  const auto changes = deliveries().take_changes();
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].id, v1.id);
  EXPECT_EQ(changes[0].version, v1.version);
  // The full scan agrees with what was handed over.
  const auto all = deliveries().publication_targets();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].version, v1.version);
}

TEST_F(DeliveriesTest, AnAcknowledgementFromTheWrongDeviceChangesNothing) {
  const auto v = prescribe("ulrr-a", "first");
  (void)deliveries().take_changes();
  deliveries().on_ack({"ulrr-b", v.id, v.version, false, "not mine", 1});
  EXPECT_TRUE(deliveries().take_changes().empty());
}

// The service's log lines go through device/core/log.hpp: a problem is a
// warning (journald's priority under systemd), stamped once, by the log.
TEST_F(DeliveriesTest, AnAcknowledgementOfAnUnknownPrescriptionIsAWarningStampedOnce) {
  testing::internal::CaptureStderr();
  deliveries().on_ack({"ulrr-a", "rx-none", 1, true, "", 1});
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("warning: acknowledgement from ulrr-a for unknown prescription rx-none"), std::string::npos)
      << err;
  const std::regex stamp("[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}");
  EXPECT_EQ(std::distance(std::sregex_iterator(err.begin(), err.end(), stamp), std::sregex_iterator()), 1) << err;
}

}  // namespace
