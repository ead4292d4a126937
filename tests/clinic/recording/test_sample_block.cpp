// Sample blocks (clinic/recording/sample_block.hpp): exact where they must
// be, within half a quantum where quantised, and damaged blocks refused.
#include "clinic/recording/sample_block.hpp"

#include <gtest/gtest.h>
#include <zstd.h>

#include <array>
#include <bit>
#include <cmath>
#include <limits>
#include <random>
#include <span>

#include "device/sim/sim_params.hpp"

using namespace rehab::recording;

namespace {

double& column(StateSample& s, std::size_t c) {
  Axes* g[] = {&s.joint_position_si, &s.joint_velocity_si, &s.joint_effort_si,
               &s.joint_reference_si, &s.task_position_si,  &s.task_velocity_si,
               &s.task_reference_si,  &s.force_N,           &s.torque_Nm};
  return c == kDoubleColumns - 1 ? s.condition_number : (*g[c / 3])[c % 3];
}
double column(const StateSample& s, std::size_t c) { return column(const_cast<StateSample&>(s), c); }
std::uint64_t bits(double d) { return std::bit_cast<std::uint64_t>(d); }

void expect_same_ints(const StateSample& a, const StateSample& e, std::size_t i) {
  EXPECT_EQ(a.sequence, e.sequence) << i;
  EXPECT_EQ(a.cycle, e.cycle) << i;
  EXPECT_EQ(a.t_utc_ns, e.t_utc_ns) << i;
  EXPECT_EQ(a.t_mono_ns, e.t_mono_ns) << i;
  EXPECT_EQ(a.mode, e.mode) << i;
  EXPECT_EQ(a.safety, e.safety) << i;
  EXPECT_EQ(a.active_fault, e.active_fault) << i;
  EXPECT_EQ(a.block_index, e.block_index) << i;
  EXPECT_EQ(a.repetition, e.repetition) << i;
  EXPECT_EQ(a.loop_overruns, e.loop_overruns) << i;
}

// Arbitrary bit patterns: NaNs with payloads, infinities, subnormals, -0.0,
// extreme integers. What a lossless block must give back unchanged.
std::vector<StateSample> arbitrary(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<StateSample> v(n);
  const double specials[] = {0.0, -0.0, std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(),
                             std::bit_cast<double>(0x7FF0000000000001ull), std::bit_cast<double>(0xFFF8DEADBEEF0000ull),
                             std::numeric_limits<double>::denorm_min(), -1e-310, std::numeric_limits<double>::max()};
  for (std::size_t i = 0; i < n; ++i) {
    auto& s = v[i];
    s.sequence = rng();
    s.cycle = i % 7 == 0 ? std::numeric_limits<std::uint64_t>::max() : rng();
    s.t_mono_ns = static_cast<std::int64_t>(rng());
    s.t_utc_ns = i % 5 == 0 ? std::numeric_limits<std::int64_t>::min() : static_cast<std::int64_t>(rng());
    s.mode = static_cast<std::int32_t>(rng());
    s.safety = i % 3 == 0 ? std::numeric_limits<std::int32_t>::min() : static_cast<std::int32_t>(rng());
    s.active_fault = static_cast<std::int32_t>(rng());
    s.block_index = static_cast<std::uint32_t>(rng());
    s.repetition = std::numeric_limits<std::uint32_t>::max();
    s.loop_overruns = rng();
    for (std::size_t c = 0; c < kDoubleColumns; ++c) {
      const auto r = rng();
      column(s, c) = r % 4 == 0 ? specials[r % std::size(specials)] : std::bit_cast<double>(rng());
    }
  }
  return v;
}

// Smooth motion with sensor noise, in the ranges a device reports.
std::vector<StateSample> realistic(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<StateSample> v(n);
  const double step = 2 * 3.141592653589793 / 16384;
  for (std::size_t i = 0; i < n; ++i) {
    auto& s = v[i];
    const double t = static_cast<double>(i) * 1e-3;
    s.sequence = 1000 + i;
    s.cycle = 2000 + i;
    s.t_mono_ns = 5'000'000'000 + static_cast<std::int64_t>(i) * 1'000'000;
    s.t_utc_ns = 1'760'000'000'000'000'000 + s.t_mono_ns + static_cast<std::int64_t>(rng() % 20'000);
    s.mode = 2;
    s.block_index = static_cast<std::uint32_t>(i / 300);
    s.repetition = static_cast<std::uint32_t>(i / 100);
    for (std::size_t c = 0; c < kDoubleColumns; ++c) {
      const double k = 1.0 + 0.1 * static_cast<double>(c);
      column(s, c) = 0.3 * k * std::sin(1.5 * t + 0.2 * static_cast<double>(c)) + 1e-3 * noise(rng);
    }
    for (auto& q : s.joint_position_si) q = std::round(q / step) * step;  // encoder counts
    s.joint_position_si[2] += 0.25;                                     // with an offset
    s.condition_number = 1.2 + 0.1 * std::sin(t);
  }
  return v;
}

std::vector<StateSample> round_trip(const std::vector<StateSample>& in, const BlockPolicy& p) {
  auto block = encode_block(in, p);
  EXPECT_TRUE(block) << (block ? "" : block.error().message);
  if (!block) return {};
  EXPECT_EQ(*block_sample_count(*block), in.size());
  std::vector<StateSample> out;
  DeviceKey d;
  EntityKey s;
  d.assign("dev-1");
  s.assign("S1");
  auto st = decode_block(*block, d, s, out);
  EXPECT_TRUE(st) << (st ? "" : st.error().message);
  EXPECT_EQ(out.size(), in.size());
  for (const auto& x : out) {
    EXPECT_EQ(x.device_id.view(), "dev-1");
    EXPECT_EQ(x.session_id.view(), "S1");
  }
  return out;
}

}  // namespace

TEST(SampleBlock, LosslessBlocksGiveBackEveryBit) {
  for (const std::size_t n : {1u, 2u, 3u, 17u, 50u, 1000u}) {
    for (const auto& in : {arbitrary(n, n), realistic(n, n)}) {
      const auto out = round_trip(in, lossless_policy());
      ASSERT_EQ(out.size(), in.size());
      for (std::size_t i = 0; i < n; ++i) {
        expect_same_ints(out[i], in[i], i);
        for (std::size_t c = 0; c < kDoubleColumns; ++c)
          EXPECT_EQ(bits(column(out[i], c)), bits(column(in[i], c))) << "n " << n << " sample " << i << " column " << c;
      }
    }
  }
}

TEST(SampleBlock, SensorPoliciesKeepEncoderCountsExactAndTheRestWithinHalfAQuantum) {
  for (const auto model : {DeviceModel::kSpindle, DeviceModel::kUlrr}) {
    const auto policy = sensor_policy(model);
    for (std::size_t c = 0; c < 3; ++c) EXPECT_TRUE(policy.columns[c].exact);
    for (std::size_t c = 3; c < kDoubleColumns; ++c) EXPECT_FALSE(policy.columns[c].exact) << c;
    for (const std::size_t n : {1u, 2u, 50u, 1000u}) {
      auto in = realistic(n, 7 * n);
      if (n > 10) {
        in[3].force_N = {std::nan(""), -INFINITY, -0.0};  // kept exact in a quantised column
        in[4].torque_Nm[0] = std::ldexp(3.0, -12);           // on the torque grid: exact
        in[5].task_velocity_si[1] = 1e300;                    // beyond the quantised range: exact
      }
      const auto out = round_trip(in, policy);
      ASSERT_EQ(out.size(), in.size());
      double worst = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        expect_same_ints(out[i], in[i], i);
        for (std::size_t c = 0; c < kDoubleColumns; ++c) {
          const double a = column(out[i], c), e = column(in[i], c);
          if (policy.columns[c].exact || !std::isfinite(e) || (e == 0.0 && std::signbit(e)) || std::fabs(e) > 1e9) {
            EXPECT_EQ(bits(a), bits(e)) << "sample " << i << " column " << c;
          } else {
            EXPECT_LE(std::fabs(a - e), max_error(policy.columns[c])) << "sample " << i << " column " << c;
            worst = std::max(worst, std::fabs(a - e) / max_error(policy.columns[c]));
          }
        }
      }
      if (n > 10) {
        EXPECT_EQ(out[4].torque_Nm[0], std::ldexp(3.0, -12));
        EXPECT_GT(worst, 0.0) << "quantised columns are quantised";
      }
    }
  }
}

// The quanta of sample_block.cpp against the sensors of the simulated
// devices (device/sim/sim_params.cpp): positions and references at most the
// finest encoder step, velocities at most one count per second, forces and
// torques at most the F/T sensors' resolution (data sheets named there:
// ATI Mini45 1/16 N and 1/752 Nm; SRI M3703C 1/5000 of 200 N and 10 Nm).
TEST(SampleBlock, QuantaAreAtOrBelowTheResolutionOfTheDevicesSensors) {
  using rehab::hardware::DeviceModel;
  using rehab::hardware::JointKind;
  struct Ft {
    double force_N, torque_Nm;
  };
  for (const auto m : {DeviceModel::kSpindle, DeviceModel::kUlrr}) {
    const auto sim = rehab::sim::default_sim_params(m);
    const auto p = sensor_policy(static_cast<rehab::recording::DeviceModel>(static_cast<int>(m)));
    const Ft ft = m == DeviceModel::kSpindle ? Ft{1.0 / 16, 1.0 / 752} : Ft{200.0 / 5000, 10.0 / 5000};
    auto q = [&](std::size_t c) { return 2 * max_error(p.columns[c]); };
    double finest_rad = 1e9, finest_m = 1e9;
    for (const auto& j : sim.joints) {
      (j.kind == JointKind::kPrismatic ? finest_m : finest_rad) =
          std::min(j.kind == JointKind::kPrismatic ? finest_m : finest_rad, j.encoder_step_si());
    }
    for (std::size_t i = 0; i < 3; ++i) {
      const double step = sim.joints[i].encoder_step_si();
      ASSERT_GT(step, 0.0);
      EXPECT_LE(q(3 + i), step / 1.0) << "joint velocity " << i << ": one count per second";
      EXPECT_LE(q(9 + i), step) << "joint reference " << i;
      const double task = m == DeviceModel::kSpindle ? finest_rad : finest_m;
      EXPECT_LE(q(12 + i), task) << "task position " << i;
      EXPECT_LE(q(15 + i), task) << "task velocity " << i << ": one count per second";
      EXPECT_LE(q(18 + i), task) << "task reference " << i;
      EXPECT_LE(q(21 + i), ft.force_N) << "force " << i;
      EXPECT_LE(q(24 + i), ft.torque_Nm) << "torque " << i;
    }
  }
}

TEST(SampleBlock, DamagedBlocksAreRefusedAndLeaveTheOutputAlone) {
  const auto in = realistic(200, 3);
  auto block = encode_block(in, sensor_policy(DeviceModel::kUlrr));
  ASSERT_TRUE(block);
  const std::vector<StateSample> sentinel(1);
  DeviceKey d;
  EntityKey s;
  auto refused = [&](const std::string& b, const std::string& why) {
    std::vector<StateSample> out = sentinel;
    auto st = decode_block(b, d, s, out);
    EXPECT_FALSE(st) << why;
    if (!st) {
      EXPECT_EQ(st.error().message.rfind("sample block: ", 0), 0u) << st.error().message;
      EXPECT_EQ(st.error().message.find('\n'), std::string::npos);
    }
    EXPECT_EQ(out.size(), 1u) << why;
  };
  for (std::size_t len = 0; len < block->size(); ++len) refused(block->substr(0, len), "truncated to " + std::to_string(len));
  for (std::size_t i = 0; i < block->size(); ++i) {
    for (const int bit : {0, 3, 7}) {
      auto b = *block;
      b[i] = static_cast<char>(b[i] ^ (1 << bit));
      refused(b, "byte " + std::to_string(i) + " bit " + std::to_string(bit));
    }
  }
  refused(*block + "x", "trailing byte");
  auto v2 = *block;
  v2[2] = 2;
  std::vector<StateSample> out;
  auto st = decode_block(v2, d, s, out);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("version 2"), std::string::npos) << st.error().message;
  EXPECT_FALSE(encode_block({}, lossless_policy()));
}

// A payload damaged behind a valid checksum (what only a crafted or buggy
// writer produces; the checksum catches damage on disk): every column is
// bounds-checked, so the block is refused with an error or decoded into
// other values, never read out of bounds (also run under ASan/UBSan in the
// sanitizer build); a short payload is always refused.
TEST(SampleBlock, PayloadsDamagedBehindAValidChecksumNeverReadOutOfBounds) {
  const auto in = realistic(300, 5);
  auto block = encode_block(in, sensor_policy(DeviceModel::kUlrr));
  ASSERT_TRUE(block);
  // The payload behind the header: magic, version, n, raw size (varints < 2 bytes each here).
  auto varint_len = [](const std::string& b, std::size_t at) {
    std::size_t n = 0;
    while (static_cast<unsigned char>(b[at + n]) & 0x80) ++n;
    return n + 1;
  };
  std::size_t at = 3;
  at += varint_len(*block, at);
  const std::size_t raw_at = at;
  at += varint_len(*block, at);
  std::uint64_t raw_size = 0;
  for (std::size_t i = raw_at, shift = 0; i < at; ++i, shift += 7)
    raw_size |= static_cast<std::uint64_t>(static_cast<unsigned char>((*block)[i]) & 0x7F) << shift;
  std::string payload(raw_size, '\0');
  ASSERT_EQ(ZSTD_decompress(payload.data(), payload.size(), block->data() + at, block->size() - at), raw_size);
  std::mt19937_64 rng(11);
  std::size_t refused = 0;
  ZSTD_CCtx* z = ZSTD_createCCtx();
  ZSTD_CCtx_setParameter(z, ZSTD_c_checksumFlag, 1);
  for (int trial = 0; trial < 3000; ++trial) {
    std::string p = payload;
    for (int k = 0; k < 1 + trial % 4; ++k) p[rng() % p.size()] = static_cast<char>(rng());
    const bool truncated = trial % 5 == 0;
    if (truncated) p.resize(rng() % p.size());
    std::string b = block->substr(0, 3);
    b.push_back(static_cast<char>((in.size() & 0x7F) | 0x80));
    b.push_back(static_cast<char>(in.size() >> 7));
    for (std::uint64_t v = p.size(); ; v >>= 7) {
      if (v < 0x80) {
        b.push_back(static_cast<char>(v));
        break;
      }
      b.push_back(static_cast<char>((v & 0x7F) | 0x80));
    }
    std::string frame(ZSTD_compressBound(p.size()), '\0');
    frame.resize(ZSTD_compress2(z, frame.data(), frame.size(), p.data(), p.size()));
    b += frame;
    std::vector<StateSample> out;
    auto st = decode_block(b, {}, {}, out);
    if (!st) {
      ++refused;
      EXPECT_TRUE(out.empty());
    } else {
      EXPECT_FALSE(truncated) << "trial " << trial << ": a payload " << p.size() << " bytes short was read";
      EXPECT_EQ(out.size(), in.size());
    }
  }
  ZSTD_freeCCtx(z);
  EXPECT_GE(refused, 600u);
}

namespace {

// Motion built with integer arithmetic and single IEEE operations only (no
// libm, no distribution of the standard library), so that every platform
// builds the same doubles: second-order integer random walks scaled by a
// power of two, joint positions on encoder grids (with and without an
// offset), a few odd values in quantised columns.
std::vector<StateSample> integer_motion(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<StateSample> v(n);
  std::array<std::int64_t, kDoubleColumns> x{}, dx{};
  for (std::size_t c = 0; c < kDoubleColumns; ++c) x[c] = static_cast<std::int64_t>(rng() % 4'000'000) - 2'000'000;
  const double step[3] = {6.283185307179586 / 16384, 6.283185307179586 / 300000, 0.02 / 30000};
  for (std::size_t i = 0; i < n; ++i) {
    auto& s = v[i];
    s.sequence = 7'000 + i + (i > n / 2 ? 3 : 0);  // a gap inside the block
    s.cycle = 9'000 + i;
    s.t_mono_ns = 42'000'000'000 + static_cast<std::int64_t>(i) * 1'000'000 + static_cast<std::int64_t>(rng() % 3'000);
    s.t_utc_ns = 1'766'000'000'000'000'000 + s.t_mono_ns + static_cast<std::int64_t>(rng() % 20'000);
    s.mode = i < n / 3 ? 2 : 3;
    s.safety = i % 97 == 5 ? 1 : 0;
    s.block_index = static_cast<std::uint32_t>(i / 700);
    s.repetition = static_cast<std::uint32_t>(i / 90);
    s.loop_overruns = i / 400;
    for (std::size_t c = 0; c < kDoubleColumns; ++c) {
      dx[c] += static_cast<std::int64_t>(rng() % 201) - 100;
      x[c] += dx[c] / 16 + static_cast<std::int64_t>(rng() % 9) - 4;
      column(s, c) = std::ldexp(static_cast<double>(x[c]), -22 + static_cast<int>(c % 5));
    }
    for (std::size_t j = 0; j < 3; ++j) {
      const double k = static_cast<double>(x[j] / 1024);
      s.joint_position_si[j] = j == 2 ? 0.25 + k * step[j] : k * step[j];
    }
    if (i % 251 == 17) s.force_N = {std::bit_cast<double>(0x7FF8000000000123ull), -INFINITY, -0.0};
    if (i % 333 == 100) s.task_velocity_si[1] = 1e300;
  }
  return v;
}

// The payload inside a block's zstd frame (zstd's own bytes may differ
// between its versions; the payload is this project's format).
std::string payload_of(const std::string& block) {
  std::size_t at = 3;
  for (int field = 0; field < 2; ++field)
    while (static_cast<unsigned char>(block[at++]) & 0x80) {
    }
  const auto size = ZSTD_getFrameContentSize(block.data() + at, block.size() - at);
  std::string p(static_cast<std::size_t>(size), '\0');
  EXPECT_EQ(ZSTD_decompress(p.data(), p.size(), block.data() + at, block.size() - at), p.size());
  return p;
}

std::uint64_t fnv1a(std::string_view s) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (const char c : s) h = (h ^ static_cast<unsigned char>(c)) * 0x100000001b3ull;
  return h;
}

}  // namespace

// The encoder writes exactly the payload it wrote when these hashes were
// taken: any change of its choices (prediction order, bit width, grid or
// ordered, exceptions) changes stored bytes and fails here. A faster encoder
// must write the same bytes; a deliberate format change needs a new version.
TEST(SampleBlock, EncodingIsByteForByteTheFormat) {
  struct Case {
    const char* what;
    std::vector<StateSample> samples;
    BlockPolicy policy;
    std::uint64_t hash;
  };
  const Case cases[] = {
      {"arbitrary 1, lossless", arbitrary(1, 1), lossless_policy(), 0x17faf93eb9dbfafdull},
      {"arbitrary 3, lossless", arbitrary(3, 3), lossless_policy(), 0x441a333e1696e166ull},
      {"arbitrary 50, lossless", arbitrary(50, 50), lossless_policy(), 0x7068117ca0d67b9cull},
      {"arbitrary 700, lossless", arbitrary(700, 700), lossless_policy(), 0x8934c812fc829747ull},
      {"motion 2, SPINDLE", integer_motion(2, 2), sensor_policy(DeviceModel::kSpindle), 0xccf84fb20aeddb7aull},
      {"motion 40, lossless", integer_motion(40, 40), lossless_policy(), 0x21347d32f8802191ull},
      {"motion 50, SPINDLE", integer_motion(50, 51), sensor_policy(DeviceModel::kSpindle), 0x8095b431bef12307ull},
      {"motion 50, ULRR", integer_motion(50, 52), sensor_policy(DeviceModel::kUlrr), 0xd422789d86907975ull},
      {"motion 2000, SPINDLE", integer_motion(2000, 53), sensor_policy(DeviceModel::kSpindle), 0xc8536aa95ec97159ull},
      {"motion 2000, ULRR", integer_motion(2000, 54), sensor_policy(DeviceModel::kUlrr), 0x66eb78a2d092394eull},
      {"motion 2000, lossless", integer_motion(2000, 55), lossless_policy(), 0x4e0cdb3db1760080ull},
  };
  for (const auto& c : cases) {
    auto block = encode_block(c.samples, c.policy);
    ASSERT_TRUE(block) << c.what;
    const auto h = fnv1a(payload_of(*block));
    EXPECT_EQ(h, c.hash) << c.what << ": 0x" << std::hex << h;
    // And it is a block: it decodes to what was encoded (within the quanta).
    std::vector<StateSample> out;
    ASSERT_TRUE(decode_block(*block, {}, {}, out)) << c.what;
    ASSERT_EQ(out.size(), c.samples.size()) << c.what;
    for (std::size_t i = 0; i < out.size(); ++i) expect_same_ints(out[i], c.samples[i], i);
  }
}

// Staging blocks (a store's per-commit blocks, merged soon): the same values
// as the block of the model's policy, bit for bit, so that merging staging
// blocks writes exactly the bytes merging ordinary ones writes.
TEST(SampleBlock, StagingBlocksHoldTheSameValuesAndMergeToTheSameBytes) {
  for (const auto& policy : {lossless_policy(), sensor_policy(DeviceModel::kSpindle), sensor_policy(DeviceModel::kUlrr)}) {
    for (const auto& in : {integer_motion(2000, 61), arbitrary(300, 62), realistic(1000, 63)}) {
      auto staging = policy;
      staging.staging = true;
      staging.zstd_level = -5;
      std::vector<std::string> plain_parts, staging_parts;
      for (std::size_t at = 0; at < in.size(); at += 50) {
        const auto part = std::span<const StateSample>(in).subspan(at, std::min<std::size_t>(50, in.size() - at));
        auto a = encode_block(part, policy);
        auto b = encode_block(part, staging);
        ASSERT_TRUE(a && b);
        std::vector<StateSample> da, db;
        ASSERT_TRUE(decode_block(*a, {}, {}, da));
        ASSERT_TRUE(decode_block(*b, {}, {}, db));
        ASSERT_EQ(da.size(), db.size());
        for (std::size_t i = 0; i < da.size(); ++i) {
          expect_same_ints(db[i], da[i], i);
          for (std::size_t c = 0; c < kDoubleColumns; ++c)
            ASSERT_EQ(bits(column(db[i], c)), bits(column(da[i], c))) << "sample " << at + i << " column " << c;
        }
        plain_parts.push_back(std::move(*a));
        staging_parts.push_back(std::move(*b));
      }
      std::vector<StateSample> scratch;
      auto merged_plain = merge_blocks(plain_parts, policy, scratch);
      auto merged_staging = merge_blocks(staging_parts, policy, scratch);
      ASSERT_TRUE(merged_plain && merged_staging);
      EXPECT_EQ(payload_of(*merged_staging), payload_of(*merged_plain));
      // What BlockWriter merges from memory (the samples it encoded into the
      // staging blocks, not the blocks read back and decoded): the same block.
      auto direct = encode_block(in, policy);
      ASSERT_TRUE(direct);
      EXPECT_EQ(*direct, *merged_staging);
    }
  }
}
