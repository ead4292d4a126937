// The MCAP export carries what travels on the bus: a simulated device's
// samples go the way they go in the platform (controller sample ->
// DeviceState as rehab-device publishes it; the same sample -> the
// recorder's DeviceStateBatch -> its records -> SqliteStore), then the
// session is exported and each /state message is compared with the
// DeviceState the device published, serialised by the same fastddsgen type.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include <Eigen/Geometry>

#include "clinic/recording/sqlite_store.hpp"
#include "clinic/review/mcap_messages.hpp"
#include "clinic/review/review.hpp"
#include "devicePubSubTypes.h"
#include "fixture.hpp"
#include "mcap_read.hpp"
#include "device/service/state_batcher.hpp"
#include "clinic/recorder/convert.hpp"
#include "tests/bench/sim_session.hpp"

using namespace rehab;
using namespace rehab::review;
using namespace rehab::review::test;

namespace {

std::string serialise(msg::DeviceState& m) {
  msg::DeviceStatePubSubType type;
  eprosima::fastrtps::rtps::SerializedPayload_t p(type.m_typeSize);
  EXPECT_TRUE(type.serialize(&m, &p));
  return std::string(reinterpret_cast<const char*>(p.data), p.length);
}

msg::DeviceState deserialise(const std::string& bytes) {
  msg::DeviceStatePubSubType type;
  eprosima::fastrtps::rtps::SerializedPayload_t p(static_cast<std::uint32_t>(bytes.size()));
  std::memcpy(p.data, bytes.data(), bytes.size());
  p.length = static_cast<std::uint32_t>(bytes.size());
  msg::DeviceState m;
  EXPECT_TRUE(type.deserialize(&p, &m));
  return m;
}

struct Recorded {
  std::vector<msg::DeviceState> published;  // what the device wrote on rehab/device_state
  std::vector<std::string> exported;        // the /state messages of the export
  McapContent mcap;
};

// record_model: the model the store knows the device by (DeviceInfo), which
// picks its block policy; kUnknown stores every double exactly.
Recorded record_and_export(hardware::DeviceModel m, recording::DeviceModel record_model, const std::string& dir) {
  Recorded r;
  const auto trace = bench::simulate_session(m, 1.0);
  EXPECT_GE(trace.size(), 900u);
  const std::string device = m == hardware::DeviceModel::kSpindle ? "spindle-bus" : "ulrr-bus";
  const auto wire_model = m == hardware::DeviceModel::kSpindle ? msg::DEVICE_MODEL_SPINDLE : msg::DEVICE_MODEL_ULRR;
  auto batcher = device::StateBatcher::create(device, wire_model, device::StateBatchOptions{});
  EXPECT_TRUE(batcher);
  recording::WriteBatch batch;
  recording::RecordedSession session;
  session.key = {device, "S-BUS"};
  session.started_utc_ns = trace.front().stamp_utc_ns;
  session.patient_id = "P-BUS";
  batch.sessions.push_back(session);
  if (record_model != recording::DeviceModel::kUnknown) {
    recording::DeviceInfoRecord info;
    info.device_id = device;
    info.model = record_model;
    batch.device_infos.push_back(info);
  }
  std::vector<recording::StateSample> records;
  auto emit = [&](const msg::DeviceStateBatch& b) {
    EXPECT_TRUE(rehab::recorder::to_records(b, recording::DeviceModel::kUnknown, records));
    batch.samples.insert(batch.samples.end(), records.begin(), records.end());
  };
  for (const auto& s : trace) {
    msg::DeviceState d;
    device::to_device_state(s, d);  // as rehab-device's publisher thread
    d.device_id(device);
    d.session_id("S-BUS");
    r.published.push_back(d);
    batcher->add(s, "S-BUS", emit);
  }
  batcher->flush(emit);
  const auto db = dir + "/" + device + ".db";
  {
    auto store = recording::SqliteStore::open(db);
    EXPECT_TRUE(store) << store.error().message;
    EXPECT_TRUE((*store)->write(batch));
  }
  recording::SqliteOptions o;
  o.read_only = true;
  auto store = recording::SqliteStore::open(db, o);
  EXPECT_TRUE(store);
  auto info = resolve_session(**store, "S-BUS");
  EXPECT_TRUE(info);
  // Stored exactly (no DeviceInfo), exported with the device's layout.
  info->model = m == hardware::DeviceModel::kSpindle ? recording::DeviceModel::kSpindle : recording::DeviceModel::kUlrr;
  const auto file = dir + "/" + device + ".mcap";
  auto n = export_mcap(**store, *info, file);
  EXPECT_TRUE(n) << n.error().message;
  const std::string b = read_all(file);
  const std::size_t footer = b.size() - 8 - 29;
  r.mcap = read_mcap(b, le(b, footer + 9, 8) - 13);
  r.exported = r.mcap.messages["/state"];
  return r;
}

}  // namespace

// ULRR, stored exactly: every /state message is byte for byte the
// DeviceState the device published, once the fields the recorder does not
// store (the online tracking error, FK residual, loop period error) are zero.
TEST(ReviewBus, UlrrStateMessagesAreTheBytesTheDevicePublished) {
  TempDir dir;
  auto r = record_and_export(hardware::DeviceModel::kUlrr, recording::DeviceModel::kUnknown, dir.path().string());
  ASSERT_EQ(r.exported.size(), r.published.size());
  for (std::size_t i = 0; i < r.published.size(); ++i) {
    auto d = r.published[i];
    d.tracking_md_si({0.0, 0.0, 0.0});
    d.tracking_rmsd_si({0.0, 0.0, 0.0});
    d.fk_residual(0.0);
    d.loop_period_error_ns(0);
    ASSERT_EQ(r.exported[i], serialise(d)) << "sample " << i;
  }
}

// SPINDLE's pose and orientation are rebuilt from the stored task
// coordinates: the same to the last bits that conversion allows, and the
// rest byte for byte as above.
TEST(ReviewBus, SpindleStateMessagesCarryThePublishedFieldsAndOrientation) {
  TempDir dir;
  auto r = record_and_export(hardware::DeviceModel::kSpindle, recording::DeviceModel::kUnknown, dir.path().string());
  ASSERT_EQ(r.exported.size(), r.published.size());
  double worst_pose = 0.0, worst_q = 0.0;
  for (std::size_t i = 0; i < r.published.size(); ++i) {
    const auto got = deserialise(r.exported[i]);
    auto d = r.published[i];
    worst_pose = std::max({worst_pose, std::fabs(got.pose_x() - d.pose_x()), std::fabs(got.pose_y() - d.pose_y()),
                           std::fabs(got.pose_phi_rad() - d.pose_phi_rad())});
    const Eigen::Quaterniond a(d.orientation_wxyz()[0], d.orientation_wxyz()[1], d.orientation_wxyz()[2],
                               d.orientation_wxyz()[3]);
    const Eigen::Quaterniond b(got.orientation_wxyz()[0], got.orientation_wxyz()[1], got.orientation_wxyz()[2],
                               got.orientation_wxyz()[3]);
    worst_q = std::max(worst_q, a.angularDistance(b));
    // Everything else as published.
    d.pose_x(got.pose_x());
    d.pose_y(got.pose_y());
    d.pose_phi_rad(got.pose_phi_rad());
    d.orientation_wxyz(got.orientation_wxyz());
    d.tracking_md_si({0.0, 0.0, 0.0});
    d.tracking_rmsd_si({0.0, 0.0, 0.0});
    d.fk_residual(0.0);
    d.loop_period_error_ns(0);
    ASSERT_EQ(r.exported[i], serialise(d)) << "sample " << i;
  }
  EXPECT_LT(worst_pose, 1e-12);
  EXPECT_LT(worst_q, 1e-9) << "rad: the platform rotation R = Q2 Q1 of the kinematics";
  // The 3D panel's transform: the same rotation, about the sphere centre.
  ASSERT_EQ(r.mcap.messages["/tf"].size(), r.exported.size());
}

// With the store's SPINDLE and ULRR policies the joint positions stay
// exact and the other fields within their quanta (sample_block.hpp).
TEST(ReviewBus, QuantisedStoresExportJointPositionsExactly) {
  TempDir dir;
  for (const auto m : {hardware::DeviceModel::kSpindle, hardware::DeviceModel::kUlrr}) {
    const auto rm = m == hardware::DeviceModel::kSpindle ? recording::DeviceModel::kSpindle : recording::DeviceModel::kUlrr;
    auto r = record_and_export(m, rm, dir.path().string());
    ASSERT_EQ(r.exported.size(), r.published.size());
    for (std::size_t i = 0; i < r.published.size(); ++i) {
      const auto got = deserialise(r.exported[i]);
      EXPECT_EQ(got.joint_position_si(), r.published[i].joint_position_si()) << i;
      EXPECT_EQ(got.sequence_number(), r.published[i].sequence_number());
      EXPECT_EQ(got.timestamp().utc_ns(), r.published[i].timestamp().utc_ns());
      for (std::size_t k = 0; k < 3; ++k)
        EXPECT_NEAR(got.force_N()[k], r.published[i].force_N()[k], std::ldexp(1.0, -9)) << i;
    }
  }
}
