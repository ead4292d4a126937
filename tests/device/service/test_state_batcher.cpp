// StateBatcher (device/service/state_batcher.hpp): full batches, partial
// batches on age, one session per batch, sequence continuity, option bounds,
// and no allocation while batching. No DDS: emit is a plain callback.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "device/service/state_batcher.hpp"

using rehab::testing::allocations;  // every operator new of this binary (tests/support/alloc_counter.hpp)

using namespace rehab;
using rehab::device::StateBatcher;
using rehab::device::StateBatchOptions;
using rehab::device::kMaxStateBatchSamples;

namespace {

constexpr std::int64_t kMs = 1'000'000;

// The sample the controller would publish at sequence `seq` (1 kHz).
control::StateSample state(std::uint64_t seq, std::uint64_t session_number = 1) {
  control::StateSample s;
  s.sequence_number = seq;
  s.cycle = 2 * seq;
  s.stamp_mono_ns = static_cast<std::int64_t>(seq) * kMs;
  s.stamp_utc_ns = 1'760'000'000'000'000'000 + static_cast<std::int64_t>(seq) * kMs;
  const double v = static_cast<double>(seq);
  s.joint_position_si = {v, v + 0.1, v + 0.2};
  s.pose_x = 0.001 * v;
  s.position_m = {0.5, 0.25, -v};
  s.force_N = {1.0, 2.0, v};
  s.torque_Nm = {0.0, -v, 0.0};
  s.mode = control::Mode::kAdmittance;
  s.safety = control::SafetyStatus::kWarning;
  s.session_number = session_number;
  s.block_index = 2;
  s.repetition = static_cast<std::uint32_t>(seq / 100);
  s.loop_overruns = seq / 7;
  return s;
}

// What emit received: copies of every batch, in order.
struct Sink {
  std::vector<msg::DeviceStateBatch> batches;
  void operator()(const msg::DeviceStateBatch& b) { batches.push_back(b); }
  std::vector<std::uint64_t> sequences() const {
    std::vector<std::uint64_t> v;
    for (const auto& b : batches)
      for (const auto& s : b.samples()) v.push_back(s.sequence_number());
    return v;
  }
};

StateBatcher make(std::size_t n, std::int64_t age_ns = 20 * kMs) {
  auto b = StateBatcher::create("spindle-1", msg::DEVICE_MODEL_SPINDLE, StateBatchOptions{n, age_ns});
  EXPECT_TRUE(b) << (b ? "" : b.error().message);
  return std::move(*b);
}

}  // namespace

TEST(StateBatcher, FullBatchGoesOutWithEveryStoredField) {
  auto b = make(10);
  Sink sink;
  for (std::uint64_t q = 1; q <= 9; ++q) b.add(state(q), "S-1", sink);
  EXPECT_TRUE(sink.batches.empty());
  EXPECT_EQ(b.pending(), 9u);
  b.add(state(10), "S-1", sink);
  ASSERT_EQ(sink.batches.size(), 1u);
  EXPECT_EQ(b.pending(), 0u);
  const auto& m = sink.batches[0];
  EXPECT_EQ(m.device_id().to_string(), "spindle-1");
  EXPECT_EQ(m.model(), msg::DEVICE_MODEL_SPINDLE);
  EXPECT_EQ(m.session_id().to_string(), "S-1");
  EXPECT_EQ(m.batch_sequence(), 1u);
  ASSERT_EQ(m.samples().size(), 10u);
  const auto& s = m.samples()[6];  // state(7)
  EXPECT_EQ(s.sequence_number(), 7u);
  EXPECT_EQ(s.cycle(), 14u);
  EXPECT_EQ(s.timestamp().mono_ns(), 7 * kMs);
  EXPECT_EQ(s.timestamp().utc_ns(), 1'760'000'000'000'000'000 + 7 * kMs);
  EXPECT_EQ(s.joint_position_si(), (std::array<double, 3>{7.0, 7.1, 7.2}));
  EXPECT_DOUBLE_EQ(s.pose_x(), 0.007);
  EXPECT_EQ(s.position_m(), (std::array<double, 3>{0.5, 0.25, -7.0}));
  EXPECT_EQ(s.force_N(), (std::array<double, 3>{1.0, 2.0, 7.0}));
  EXPECT_EQ(s.torque_Nm(), (std::array<double, 3>{0.0, -7.0, 0.0}));
  EXPECT_EQ(s.mode(), msg::EXERCISE_MODE_ADMITTANCE);
  EXPECT_EQ(s.safety(), msg::SAFETY_WARNING);
  EXPECT_EQ(s.block_index(), 2u);
  EXPECT_EQ(s.loop_overruns(), 1u);
  EXPECT_EQ(b.batches(), 1u);
  EXPECT_EQ(b.samples_sent(), 10u);
}

// The per-sample topic carries the same values as the batch, plus the fields
// only displays use; the loop period error saturates instead of wrapping.
TEST(StateBatcher, DeviceStateCarriesTheSampleAndClampsThePeriodError) {
  control::StateSample s = state(7);
  s.orientation_wxyz = {0.5, 0.5, -0.5, 0.5};
  s.tracking_md_si = {1e-3, 2e-3, 3e-3};
  s.tracking_rmsd_si = {4e-3, 5e-3, 6e-3};
  s.fk_residual = 1e-10;
  s.loop_period_error_ns = 5'000'000'000;  // 5 s: beyond int32 ns
  msg::DeviceState m;
  m.device_id("spindle-1");
  m.session_id("S-1");
  device::to_device_state(s, m);
  EXPECT_EQ(m.device_id().to_string(), "spindle-1");  // left to the publisher
  EXPECT_EQ(m.session_id().to_string(), "S-1");
  EXPECT_EQ(m.sequence_number(), 7u);
  EXPECT_EQ(m.cycle(), 14u);
  EXPECT_EQ(m.timestamp().mono_ns(), 7 * kMs);
  EXPECT_EQ(m.timestamp().utc_ns(), 1'760'000'000'000'000'000 + 7 * kMs);
  EXPECT_EQ(m.joint_position_si(), (std::array<double, 3>{7.0, 7.1, 7.2}));
  EXPECT_EQ(m.position_m(), (std::array<double, 3>{0.5, 0.25, -7.0}));
  EXPECT_EQ(m.torque_Nm(), (std::array<double, 3>{0.0, -7.0, 0.0}));
  EXPECT_EQ(m.orientation_wxyz(), (std::array<double, 4>{0.5, 0.5, -0.5, 0.5}));
  EXPECT_EQ(m.tracking_rmsd_si(), (std::array<double, 3>{4e-3, 5e-3, 6e-3}));
  EXPECT_DOUBLE_EQ(m.fk_residual(), 1e-10);
  EXPECT_EQ(m.mode(), msg::EXERCISE_MODE_ADMITTANCE);
  EXPECT_EQ(m.repetition(), 0u);
  EXPECT_EQ(m.loop_overruns(), 1u);
  EXPECT_EQ(m.loop_period_error_ns(), INT32_MAX);
  s.loop_period_error_ns = -5'000'000'000;
  device::to_device_state(s, m);
  EXPECT_EQ(m.loop_period_error_ns(), INT32_MIN);
}

TEST(StateBatcher, PartialBatchGoesOutOnceItsOldestSampleReachesTheAgeLimit) {
  auto b = make(10, 20 * kMs);
  Sink sink;
  b.add(state(100), "S-1", sink);  // read at 100 ms
  b.add(state(101), "S-1", sink);
  EXPECT_EQ(b.due_mono_ns(), 120 * kMs);
  EXPECT_FALSE(b.flush_due(119 * kMs, sink));
  EXPECT_TRUE(sink.batches.empty());
  EXPECT_TRUE(b.flush_due(120 * kMs, sink));
  ASSERT_EQ(sink.batches.size(), 1u);
  EXPECT_EQ(sink.batches[0].samples().size(), 2u);
  // Nothing pending: nothing to send, however late.
  EXPECT_FALSE(b.flush_due(10'000 * kMs, sink));
  EXPECT_EQ(b.due_mono_ns(), std::numeric_limits<std::int64_t>::max());
  // The age runs from the oldest sample of the new batch.
  b.add(state(200), "S-1", sink);
  EXPECT_FALSE(b.flush_due(219 * kMs, sink));
  EXPECT_TRUE(b.flush_due(220 * kMs, sink));
  EXPECT_EQ(sink.batches.size(), 2u);
}

TEST(StateBatcher, SequenceIsContinuousAcrossBatchesAndFlushes) {
  auto b = make(kMaxStateBatchSamples);
  Sink sink;
  std::uint64_t q = 1;
  for (; q <= 1000; ++q) {
    b.add(state(q), "S-1", sink);
    if (q % 37 == 0) b.flush_due(static_cast<std::int64_t>(q) * kMs + 20 * kMs, sink);  // an odd partial now and then
  }
  b.flush(sink);
  const auto seqs = sink.sequences();
  ASSERT_EQ(seqs.size(), 1000u);
  for (std::size_t i = 0; i < seqs.size(); ++i) ASSERT_EQ(seqs[i], i + 1) << "at " << i;
  for (std::size_t i = 0; i < sink.batches.size(); ++i) {
    EXPECT_EQ(sink.batches[i].batch_sequence(), i + 1);
    EXPECT_GE(sink.batches[i].samples().size(), 1u);
    EXPECT_LE(sink.batches[i].samples().size(), kMaxStateBatchSamples);
  }
  EXPECT_EQ(b.samples_sent(), 1000u);
}

// rehab-device's defaults at 1 kHz, its publisher thread checking the age
// every millisecond: every batch goes out full (the age limit does not cut
// the default batch short, or the recorder would receive more messages than
// the batch size says): the age limit spans a full default batch.
TEST(StateBatcher, DefaultBatchFillsAt1kHzBeforeItsAgeLimit) {
  const StateBatchOptions d;
  ASSERT_TRUE(device::validate(d));
  auto b = StateBatcher::create("spindle-1", msg::DEVICE_MODEL_SPINDLE, d);
  ASSERT_TRUE(b);
  Sink sink;
  const std::uint64_t n = 20 * d.max_samples;
  for (std::uint64_t q = 1; q <= n; ++q) {
    b->add(state(q), "S-1", sink);
    (void)b->flush_due(state(q).stamp_mono_ns, sink);
  }
  ASSERT_EQ(sink.batches.size(), 20u);
  for (const auto& batch : sink.batches) EXPECT_EQ(batch.samples().size(), d.max_samples);
  EXPECT_LE(static_cast<std::int64_t>(d.max_samples) * kMs, d.max_age_ns);
}

// The IDL bound is a valid batch: 64 samples in one message.
TEST(StateBatcher, ABatchOfTheIdlBoundGoesOutWhole) {
  auto b = make(kMaxStateBatchSamples, 100 * kMs);
  Sink sink;
  for (std::uint64_t q = 1; q <= kMaxStateBatchSamples; ++q) b.add(state(q), "S-1", sink);
  ASSERT_EQ(sink.batches.size(), 1u);
  ASSERT_EQ(sink.batches[0].samples().size(), kMaxStateBatchSamples);
  EXPECT_EQ(sink.batches[0].samples().back().sequence_number(), kMaxStateBatchSamples);
}

TEST(StateBatcher, ABatchNeverSpansTwoSessions) {
  auto b = make(10);
  Sink sink;
  b.add(state(1, 0), "", sink);  // idle
  b.add(state(2, 0), "", sink);
  b.add(state(3, 1), "S-1", sink);  // session 1 starts: the idle samples go out first
  ASSERT_EQ(sink.batches.size(), 1u);
  EXPECT_EQ(sink.batches[0].session_id().to_string(), "");
  EXPECT_EQ(sink.batches[0].samples().size(), 2u);
  b.add(state(4, 1), "S-1", sink);
  b.add(state(5, 2), "S-2", sink);
  ASSERT_EQ(sink.batches.size(), 2u);
  EXPECT_EQ(sink.batches[1].session_id().to_string(), "S-1");
  EXPECT_EQ(sink.batches[1].samples().size(), 2u);
  b.flush(sink);
  ASSERT_EQ(sink.batches.size(), 3u);
  EXPECT_EQ(sink.batches[2].session_id().to_string(), "S-2");
  EXPECT_EQ(sink.batches[2].samples()[0].sequence_number(), 5u);
}

TEST(StateBatcher, OneSamplePerBatchWhenAskedFor) {
  auto b = make(1);
  Sink sink;
  b.add(state(1), "S-1", sink);
  b.add(state(2), "S-1", sink);
  ASSERT_EQ(sink.batches.size(), 2u);
  EXPECT_EQ(sink.batches[1].samples().size(), 1u);
  EXPECT_EQ(sink.batches[1].samples()[0].sequence_number(), 2u);
}

TEST(StateBatcher, RefusesOptionsOutsideTheirBounds) {
  for (std::size_t n : {std::size_t{0}, std::size_t{65}, std::size_t{1000}}) {
    auto b = StateBatcher::create("d", msg::DEVICE_MODEL_ULRR, StateBatchOptions{n, 20 * kMs});
    ASSERT_FALSE(b) << n;
    EXPECT_NE(b.error().message.find("--state-batch " + std::to_string(n)), std::string::npos) << b.error().message;
    EXPECT_NE(b.error().message.find("1..64"), std::string::npos) << b.error().message;
  }
  EXPECT_FALSE(StateBatcher::create("d", msg::DEVICE_MODEL_ULRR, StateBatchOptions{10, 0}));
  EXPECT_FALSE(StateBatcher::create("d", msg::DEVICE_MODEL_ULRR, StateBatchOptions{10, 101 * kMs}));
  EXPECT_FALSE(StateBatcher::create("", msg::DEVICE_MODEL_ULRR, StateBatchOptions{}));
  // The device id's bound is the IDL's DeviceId (string<32>), as everywhere else.
  EXPECT_FALSE(StateBatcher::create(std::string(33, 'x'), msg::DEVICE_MODEL_ULRR, StateBatchOptions{}));
  EXPECT_TRUE(StateBatcher::create(std::string(32, 'x'), msg::DEVICE_MODEL_ULRR, StateBatchOptions{64, kMs}));
}

// The publisher thread batches 1000 samples a second: after create(),
// adding, ageing, flushing and changing sessions allocate nothing.
TEST(StateBatcher, BatchingAllocatesNothing) {
  auto b = make(10);
  std::uint64_t emitted = 0, samples = 0;
  auto count = [&](const msg::DeviceStateBatch& m) {
    ++emitted;
    samples += m.samples().size();
  };
  const std::string s1(63, 'a'), s2 = "S-2";  // the longest session id, then a short one
  const auto before = allocations();
  for (std::uint64_t q = 1; q <= 5000; ++q) {
    b.add(state(q, q < 2500 ? 1 : 2), q < 2500 ? std::string_view(s1) : std::string_view(s2), count);
    (void)b.flush_due(static_cast<std::int64_t>(q) * kMs + (q % 3 == 0 ? 20 * kMs : 0), count);
  }
  (void)b.flush(count);
  EXPECT_EQ(allocations() - before, 0u);
  EXPECT_EQ(samples, 5000u);
  EXPECT_GT(emitted, 500u);
}
