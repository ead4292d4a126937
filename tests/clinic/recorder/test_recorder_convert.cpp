// DDS types <-> recorder records (no network).
#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include <nlohmann/json.hpp>

#include "clinic/recording/recorder_core.hpp"
#include "clinic/recorder/convert.hpp"
#include "clinic/recorder/state_sources.hpp"
#include "tests/clinic/recording/test_util.hpp"

using namespace rehab;
using namespace rehab::recorder;

TEST(RecorderConvert, UlrrStateKeepsEveryStoredField) {
  msg::DeviceState s;
  s.device_id("ulrr-1");
  s.session_id("S-1");
  s.sequence_number(42);
  s.cycle(84);
  s.timestamp().utc_ns(1'760'000'000'000'000'000);
  s.timestamp().mono_ns(123);
  s.joint_position_si({0.1, 0.2, 0.03});
  s.position_m({0.05, 0.3, 0.02});
  s.linear_velocity_m_s({0.1, -0.1, 0.0});
  s.reference_task_si({0.051, 0.299, 0.02});
  s.force_N({1, 2, 3});
  s.torque_Nm({0.1, 0.2, 0.3});
  s.pose_x(9.0);  // SPINDLE fields must not leak into a ULRR record
  s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  s.block_index(3);
  s.repetition(7);
  auto r = to_record(s, recording::DeviceModel::kUlrr);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->device_id.view(), "ulrr-1");
  EXPECT_EQ(r->session_id.view(), "S-1");
  EXPECT_EQ(r->sequence, 42u);
  EXPECT_EQ(r->t_utc_ns, 1'760'000'000'000'000'000);
  EXPECT_EQ(r->task_position_si, (recording::Axes{0.05, 0.3, 0.02}));
  EXPECT_EQ(r->task_velocity_si, (recording::Axes{0.1, -0.1, 0.0}));
  EXPECT_EQ(r->task_reference_si, (recording::Axes{0.051, 0.299, 0.02}));
  EXPECT_EQ(r->force_N, (recording::Axes{1, 2, 3}));
  EXPECT_EQ(r->mode, 2);
  EXPECT_EQ(r->block_index, 3u);
  EXPECT_EQ(r->repetition, 7u);
}

TEST(RecorderConvert, SpindleStateUsesTaskCoordinatesAndAngularVelocity) {
  msg::DeviceState s;
  s.device_id("spindle-1");
  s.pose_x(0.1);
  s.pose_y(-0.2);
  s.pose_phi_rad(0.5);
  s.orientation_wxyz({1, 0, 0, 0});
  s.angular_velocity_rad_s({0.3, 0.2, 0.1});
  s.position_m({7, 7, 7});
  for (auto model : {recording::DeviceModel::kSpindle, recording::DeviceModel::kUnknown}) {
    auto r = to_record(s, model);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->task_position_si, spindle_task_from_pose(0.1, -0.2, 0.5));
    EXPECT_NEAR(r->task_position_si[0], 0.2 * std::asin(std::hypot(0.1, 0.2)) / std::hypot(0.1, 0.2), 1e-12);
    EXPECT_EQ(r->task_velocity_si, (recording::Axes{0.3, 0.2, 0.1}));
  }
}

TEST(RecorderConvert, EventsFaultsAndPrescriptions) {
  msg::SessionEvent e;
  e.device_id("d");
  e.session_id("S");
  e.kind(msg::SESSION_EVENT_BLOCK_END);
  e.block_index(2);
  e.patient_id("P-1");
  e.state_sequence_number(99);
  const auto re = to_record(e);
  EXPECT_EQ(re.kind, recording::EventKind::kBlockEnd);
  EXPECT_EQ(re.block_index, 2u);
  EXPECT_EQ(re.state_sequence, 99u);
  EXPECT_EQ(re.patient_id, "P-1");
  msg::FaultEvent f;
  f.device_id("d");
  f.code(msg::FAULT_HANDLE_FORCE_LIMIT);
  f.active(true);
  f.message("too much force");
  const auto rf = to_record(f);
  EXPECT_EQ(rf.code, static_cast<int>(msg::FAULT_HANDLE_FORCE_LIMIT));
  EXPECT_TRUE(rf.active);
  EXPECT_EQ(rf.message, "too much force");
  msg::Prescription p;
  p.device_id("d");
  p.prescription_id("RX");
  p.version(3);
  p.patient_id("P-1");
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_COOPERATIVE_SPRING);
  b.spring_stiffness_N_m(20.0);
  p.blocks().push_back(b);
  const auto rp = to_record(p, 5);
  EXPECT_EQ(rp.version, 3u);
  const auto body = nlohmann::json::parse(rp.body_json);
  ASSERT_EQ(body["blocks"].size(), 1u);
  EXPECT_EQ(body["blocks"][0]["spring_stiffness_N_m"], 20.0);
}

TEST(RecorderConvert, SummaryCarriesSessionAndBlockMetrics) {
  recording::SessionInfo s;
  s.record.key = {"d", "S"};
  s.record.patient_id = "P-1";
  s.record.end_reason = recording::EndReason::kStopped;
  s.record.blocks_completed = 2;
  s.record.samples_lost = 5;
  s.record.gaps = 1;
  std::vector<recording::SummaryRecord> rows(3);
  rows[0].metrics.block_index = 0;
  rows[1].metrics.block_index = 1;
  rows[2].metrics.block_index = metrics::kWholeSession;
  rows[2].metrics.tracking_md_si = {0.001, 0.002, 0.0};
  rows[2].metrics.min_si = {-0.1, 0.2, 0};
  rows[2].metrics.max_si = {0.1, 0.4, 0};
  const auto m = to_summary(s, rows, 2);
  EXPECT_TRUE(m.completed());
  EXPECT_EQ(m.block_metrics().size(), 2u);
  EXPECT_EQ(m.session_metrics().block_index(), metrics::kWholeSession);
  EXPECT_DOUBLE_EQ(m.session_metrics().tracking_md_si()[1], 0.002);
  EXPECT_DOUBLE_EQ(m.session_metrics().range_si()[1].upper_si(), 0.4);
  EXPECT_EQ(m.samples_lost(), 5u);
  EXPECT_FALSE(to_summary(s, rows, 3).completed()) << "3 blocks prescribed, 2 done";
}

// The SPINDLE position is stored in the task coordinates of the reference
// (a_x, a_y, phi), not as the pose (x, y, phi): with x = a_y sinc|a| and
// y = -a_x sinc|a| (device/control/task_space.hpp) a 35 deg tilt about base X
// would otherwise read as a 35 deg tracking error.
TEST(RecorderConvert, SpindlePoseBecomesTaskCoordinates) {
  for (const auto& a : {std::array<double, 2>{0.61, 0.0}, {0.0, -0.7}, {0.3, 0.4}, {1e-9, 0.0}, {0.0, 0.0}}) {
    const double n = std::hypot(a[0], a[1]);
    const double sinc = n > 0.0 ? std::sin(n) / n : 1.0;
    const double x = a[1] * sinc, y = -a[0] * sinc;
    const auto q = spindle_task_from_pose(x, y, 0.25);
    EXPECT_NEAR(q[0], a[0], 1e-12);
    EXPECT_NEAR(q[1], a[1], 1e-12);
    EXPECT_DOUBLE_EQ(q[2], 0.25);
  }
  msg::DeviceState s;
  s.device_id("sp-1");
  s.session_id("S-2");
  s.orientation_wxyz({1.0, 0.0, 0.0, 0.0});
  const double tilt = 0.61;  // about base X: Z' leans towards -Y
  s.pose_x(0.0);
  s.pose_y(-std::sin(tilt));
  s.pose_phi_rad(0.1);
  s.reference_task_si({tilt, 0.0, 0.1});
  const auto r = to_record(s, recording::DeviceModel::kSpindle);
  ASSERT_TRUE(r);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(r->task_position_si[i], r->task_reference_si[i], 1e-12) << i;
}

// ---- DeviceStateBatch (idl/state_batch.idl) ----

namespace {

msg::StateBatchSample batch_sample(std::uint64_t seq) {
  msg::StateBatchSample s;
  const double v = static_cast<double>(seq);
  s.sequence_number(seq);
  s.cycle(seq * 2);
  s.timestamp().utc_ns(1'760'000'000'000'000'000 + static_cast<long long>(seq) * 1'000'000);
  s.timestamp().mono_ns(static_cast<long long>(seq) * 1'000'000);
  s.joint_position_si({v, 0.1, 0.2});
  s.joint_velocity_si({0.3, v, 0.4});
  s.joint_effort_si({0.5, 0.6, v});
  s.joint_reference_si({v, v, 0.7});
  s.pose_x(0.1);
  s.pose_y(-0.2);
  s.pose_phi_rad(0.5);
  s.angular_velocity_rad_s({0.3, 0.2, 0.1});
  s.position_m({0.05, 0.3, v});
  s.linear_velocity_m_s({0.1, -0.1, 0.0});
  s.reference_task_si({0.051, 0.299, 0.02});
  s.force_N({1, 2, v});
  s.torque_Nm({0.1, 0.2, 0.3});
  s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  s.safety(msg::SAFETY_WARNING);
  s.active_fault(msg::FAULT_SINGULARITY);
  s.block_index(3);
  s.repetition(static_cast<std::uint32_t>(seq / 10));
  s.condition_number(1.7);
  s.loop_overruns(seq / 4);
  return s;
}

// A batch of the given sequence numbers (a missing number is a sample the device did not get out).
msg::DeviceStateBatch batch(const std::string& device, const std::string& session, msg::DeviceModel model,
                            std::initializer_list<std::uint64_t> seqs) {
  msg::DeviceStateBatch b;
  b.device_id(device);
  b.session_id(session);
  b.model(model);
  for (auto q : seqs) b.samples().push_back(batch_sample(q));
  return b;
}

}  // namespace

TEST(RecorderConvert, BatchUnpacksEverySampleInOrderWithEveryStoredField) {
  std::vector<recording::StateSample> out;
  ASSERT_TRUE(to_records(batch("ulrr-1", "S-1", msg::DEVICE_MODEL_ULRR, {41, 42, 43}),
                         recording::DeviceModel::kUnknown, out));
  ASSERT_EQ(out.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(out[i].sequence, 41 + i);
  const auto& r = out[1];
  EXPECT_EQ(r.device_id.view(), "ulrr-1");
  EXPECT_EQ(r.session_id.view(), "S-1");
  EXPECT_EQ(r.cycle, 84u);
  EXPECT_EQ(r.t_utc_ns, 1'760'000'000'000'000'000 + 42'000'000);
  EXPECT_EQ(r.t_mono_ns, 42'000'000);
  EXPECT_EQ(r.joint_position_si, (recording::Axes{42, 0.1, 0.2}));
  EXPECT_EQ(r.joint_velocity_si, (recording::Axes{0.3, 42, 0.4}));
  EXPECT_EQ(r.joint_effort_si, (recording::Axes{0.5, 0.6, 42}));
  EXPECT_EQ(r.joint_reference_si, (recording::Axes{42, 42, 0.7}));
  EXPECT_EQ(r.task_position_si, (recording::Axes{0.05, 0.3, 42}));  // ULRR: the handle point
  EXPECT_EQ(r.task_velocity_si, (recording::Axes{0.1, -0.1, 0.0}));
  EXPECT_EQ(r.task_reference_si, (recording::Axes{0.051, 0.299, 0.02}));
  EXPECT_EQ(r.force_N, (recording::Axes{1, 2, 42}));
  EXPECT_EQ(r.torque_Nm, (recording::Axes{0.1, 0.2, 0.3}));
  EXPECT_EQ(r.mode, msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  EXPECT_EQ(r.safety, msg::SAFETY_WARNING);
  EXPECT_EQ(r.active_fault, msg::FAULT_SINGULARITY);
  EXPECT_EQ(r.block_index, 3u);
  EXPECT_EQ(r.repetition, 4u);
  EXPECT_EQ(r.condition_number, 1.7);
  EXPECT_EQ(r.loop_overruns, 10u);

  // The same sample as a DeviceState gives the same record (one conversion, two topics).
  msg::DeviceState d;
  d.device_id("ulrr-1");
  d.session_id("S-1");
  const auto bs = batch_sample(42);
  d.sequence_number(bs.sequence_number());
  d.cycle(bs.cycle());
  d.timestamp(bs.timestamp());
  d.joint_position_si(bs.joint_position_si());
  d.joint_velocity_si(bs.joint_velocity_si());
  d.joint_effort_si(bs.joint_effort_si());
  d.joint_reference_si(bs.joint_reference_si());
  d.position_m(bs.position_m());
  d.linear_velocity_m_s(bs.linear_velocity_m_s());
  d.reference_task_si(bs.reference_task_si());
  d.force_N(bs.force_N());
  d.torque_Nm(bs.torque_Nm());
  d.mode(bs.mode());
  d.safety(bs.safety());
  d.active_fault(bs.active_fault());
  d.block_index(bs.block_index());
  d.repetition(bs.repetition());
  d.condition_number(bs.condition_number());
  d.loop_overruns(bs.loop_overruns());
  const auto single = to_record(d, recording::DeviceModel::kUlrr);
  ASSERT_TRUE(single);
  const auto fields = [](const recording::StateSample& x) {
    return std::tuple(x.device_id.str(), x.session_id.str(), x.sequence, x.cycle, x.t_utc_ns, x.t_mono_ns,
                      x.joint_position_si, x.joint_velocity_si, x.joint_effort_si, x.joint_reference_si,
                      x.task_position_si, x.task_velocity_si, x.task_reference_si, x.force_N, x.torque_Nm, x.mode,
                      x.safety, x.active_fault, x.block_index, x.repetition, x.condition_number, x.loop_overruns);
  };
  EXPECT_EQ(fields(*single), fields(r));
}

TEST(RecorderConvert, BatchTaskLayoutFollowsItsModelElseTheDeviceInfo) {
  std::vector<recording::StateSample> out;
  ASSERT_TRUE(to_records(batch("spindle-1", "", msg::DEVICE_MODEL_SPINDLE, {1}), recording::DeviceModel::kUlrr, out));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].task_position_si, spindle_task_from_pose(0.1, -0.2, 0.5));
  EXPECT_EQ(out[0].task_velocity_si, (recording::Axes{0.3, 0.2, 0.1}));
  EXPECT_TRUE(out[0].session_id.empty());
  ASSERT_TRUE(to_records(batch("spindle-1", "", msg::DEVICE_MODEL_UNKNOWN, {2}), recording::DeviceModel::kSpindle, out));
  ASSERT_EQ(out.size(), 1u);  // cleared first
  EXPECT_EQ(out[0].task_position_si, spindle_task_from_pose(0.1, -0.2, 0.5));
  ASSERT_TRUE(to_records(batch("d", "", msg::DEVICE_MODEL_UNKNOWN, {3}), recording::DeviceModel::kUnknown, out));
  EXPECT_EQ(out[0].task_position_si, (recording::Axes{0.05, 0.3, 3}));
}

TEST(RecorderConvert, BatchBeyondItsBoundIsRefusedWhole) {
  std::vector<recording::StateSample> out;
  auto b = batch("d", "S", msg::DEVICE_MODEL_ULRR, {1, 2});
  b.samples().push_back(batch_sample(3));
  ASSERT_TRUE(to_records(b, recording::DeviceModel::kUnknown, out));
  EXPECT_EQ(out.size(), 3u);
  // A full batch (the IDL bound) is taken whole, one sample more is refused.
  for (std::uint64_t q = 4; q <= msg::STATE_BATCH_MAX_SAMPLES; ++q) b.samples().push_back(batch_sample(q));
  ASSERT_TRUE(to_records(b, recording::DeviceModel::kUnknown, out));
  ASSERT_EQ(out.size(), std::size_t{msg::STATE_BATCH_MAX_SAMPLES});
  EXPECT_EQ(out.back().sequence, msg::STATE_BATCH_MAX_SAMPLES);
  b.samples().push_back(batch_sample(msg::STATE_BATCH_MAX_SAMPLES + 1));
  EXPECT_FALSE(to_records(b, recording::DeviceModel::kUnknown, out));
  EXPECT_TRUE(out.empty());
}

// Unpacked batches feed the recorder's gap detection sample by sample: a
// sample missing inside a batch and a whole batch missing between two are
// both stored as gaps with their first missing number and count.
TEST(RecorderConvert, GapsInsideAndBetweenBatchesAreRecorded) {
  using namespace rehab::recording;
  test::TempDir dir;
  auto store = test::open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(test::event("ulrr-1", "S-1", EventKind::kStart, 1));
  std::vector<StateSample> out;
  std::uint64_t stored = 0;
  auto feed = [&](const msg::DeviceStateBatch& b) {
    ASSERT_TRUE(to_records(b, DeviceModel::kUnknown, out));
    for (const auto& s : out) core.on_sample(s);
    stored += out.size();
  };
  feed(batch("ulrr-1", "S-1", msg::DEVICE_MODEL_ULRR, {1, 2, 3, 4, 6, 7, 8, 9, 10}));  // 5 lost inside
  // 11..20: a whole batch lost between two
  feed(batch("ulrr-1", "S-1", msg::DEVICE_MODEL_ULRR, {21, 22, 23, 24, 25, 26, 27, 28, 29, 30}));
  feed(batch("ulrr-1", "S-1", msg::DEVICE_MODEL_ULRR, {30, 31}));  // a re-delivered sample at the seam
  ASSERT_TRUE(store->write(core.prepare_batch()));
  core.batch_written();
  auto gaps = store->gaps({"ulrr-1", "S-1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 2u);
  EXPECT_EQ((*gaps)[0].first_missing, 5u);
  EXPECT_EQ((*gaps)[0].count, 1u);
  EXPECT_EQ((*gaps)[0].before_utc_ns, batch_sample(4).timestamp().utc_ns());
  EXPECT_EQ((*gaps)[0].after_utc_ns, batch_sample(6).timestamp().utc_ns());
  EXPECT_EQ((*gaps)[1].first_missing, 11u);
  EXPECT_EQ((*gaps)[1].count, 10u);
  auto s = store->session({"ulrr-1", "S-1"});
  ASSERT_TRUE(s && *s);
  EXPECT_EQ((*s)->record.samples_recorded, stored - 1);  // the duplicate once
  EXPECT_EQ((*s)->record.samples_lost, 11u);
  EXPECT_EQ((*s)->record.gaps, 2u);
  EXPECT_EQ(core.counters().duplicates, 1u);
}

// ---- StateSources (clinic/recorder/state_sources.hpp, --per-sample-state) ----

TEST(RecorderStateSources, PerSampleUntilTheFirstBatchThenOnlyBatchesWithoutStoringTwice) {
  StateSources src;
  std::vector<std::uint64_t> stored;
  auto single = [&](std::uint64_t q) { return src.single("d1", q, [&] { stored.push_back(q); }); };
  auto batch = [&](std::initializer_list<std::uint64_t> seqs) {
    src.batch("d1", [&](bool handover, std::uint64_t last_single) {
      for (auto q : seqs)
        if (!handover || q > last_single) stored.push_back(q);
    });
  };
  EXPECT_TRUE(single(1));
  EXPECT_TRUE(single(2));
  EXPECT_TRUE(single(3));
  EXPECT_FALSE(src.sends_batches("d1"));
  batch({1, 2, 3, 4, 5});  // overlaps what came per sample: 1..3 skipped
  EXPECT_TRUE(src.sends_batches("d1"));
  EXPECT_FALSE(single(6));  // ignored from now on
  batch({6, 7});
  batch({1, 2});  // the device restarted its counter: no longer a hand-over, stored (the core records the reset)
  EXPECT_EQ(stored, (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 6, 7, 1, 2}));
  // Another device only per sample: unaffected.
  EXPECT_TRUE(src.single("d2", 9, [] {}));
  EXPECT_FALSE(src.sends_batches("d2"));
}

TEST(RecorderStateSources, ABatchFirstDeviceNeverTakesPerSampleState) {
  StateSources src;
  bool handover = true;
  src.batch("d1", [&](bool h, std::uint64_t) { handover = h; });
  EXPECT_FALSE(handover);
  EXPECT_FALSE(src.single("d1", 1, [] { ADD_FAILURE() << "stored a per-sample sample of a batch device"; }));
}
