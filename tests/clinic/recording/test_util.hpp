#pragma once
// Helpers shared by the recording tests: temporary directories, synthetic
// samples and events, file hashes.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "clinic/recording/records.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::recording::test {


// tests/support/temp_dir.hpp, under the names these tests use.
struct TempDir : rehab::testing::TempDir {
  TempDir() : rehab::testing::TempDir("rehab-rec") {}
};
using rehab::testing::read_all;

// The sequence numbers of a session as stored, in the store's order (a
// failed read fails the test, naming why, and returns what was read).
inline std::vector<std::uint64_t> stored_sequences(SessionStore& store, const SessionIdentity& key) {
  std::vector<std::uint64_t> out;
  auto st = store.for_each_sample(key, {}, [&](const StateSample& x) {
    out.push_back(x.sequence);
    return true;
  });
  EXPECT_TRUE(st) << st.error().message;
  return out;
}

// After a run of samples 1..n of a device's session S1 ended by a stop:
// one session row (continued, never a second), no sample stored twice,
// stored + lost = the range, nothing stored inside a gap and the gaps' count
// = the lost count. Sets *record and *seqs for the caller's own checks (on
// a fatal failure they may be incomplete: wrap in ASSERT_NO_FATAL_FAILURE).
inline void expect_stored_once(SessionStore& reader, const std::string& device, std::uint64_t n,
                               RecordedSession* record, std::vector<std::uint64_t>* seqs) {
  SessionFilter f;
  f.device_id = device;
  auto all = reader.sessions(f);
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 1u) << "one session row, continued";
  const auto& s = (*all)[0].record;
  *record = s;
  EXPECT_EQ(s.end_reason, EndReason::kStopped);
  *seqs = stored_sequences(reader, {device, "S1"});
  for (std::size_t i = 1; i < seqs->size(); ++i) ASSERT_LT((*seqs)[i - 1], (*seqs)[i]) << "no sample stored twice";
  EXPECT_EQ(seqs->size(), s.samples_recorded);
  EXPECT_EQ(s.samples_recorded + s.samples_lost, n) << "stored + lost = the sequence range 1.." << n;
  auto gaps = reader.gaps({device, "S1"});
  ASSERT_TRUE(gaps);
  std::uint64_t in_gaps = 0;
  for (const auto& g : *gaps) {
    in_gaps += g.count;
    const auto lo = std::lower_bound(seqs->begin(), seqs->end(), g.first_missing);
    EXPECT_TRUE(lo == seqs->end() || *lo >= g.first_missing + g.count)
        << "gap " << g.first_missing << "+" << g.count << " holds stored sample " << *lo;
  }
  EXPECT_EQ(in_gaps, s.samples_lost);
}

inline void write_all(const std::string& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << data;
}

constexpr std::int64_t kT0 = 1'760'000'000'000'000'000;  // 2025-10-09, UTC ns

// A ULRR-like sample on a circle of radius 0.1 m around (0, 0.28), 1 kHz.
inline StateSample sample(const std::string& device, const std::string& session, std::uint64_t seq,
                          std::uint32_t block = 0) {
  StateSample s;
  s.device_id.assign(device);
  s.session_id.assign(session);
  s.sequence = seq;
  s.cycle = seq * 2;
  s.t_utc_ns = kT0 + static_cast<std::int64_t>(seq) * 1'000'000;
  s.t_mono_ns = static_cast<std::int64_t>(seq) * 1'000'000 + 17;
  const double t = static_cast<double>(seq) * 1e-3;
  const double w = 2 * 3.141592653589793 / 4.0;  // one circle every 4 s
  s.task_reference_si = {0.1 * std::sin(w * t), 0.28 + 0.1 * std::cos(w * t), 0.05};
  s.task_position_si = {s.task_reference_si[0] + 0.001, s.task_reference_si[1] - 0.0005, 0.05};
  s.task_velocity_si = {0.1 * w * std::cos(w * t), -0.1 * w * std::sin(w * t), 0.0};
  s.joint_position_si = {0.5 + 0.1 * std::sin(w * t), 2.2 - 0.1 * std::cos(w * t), 0.05};
  s.joint_velocity_si = {0.01, -0.02, 0.0};
  s.joint_effort_si = {1.5, -0.7, 12.0};
  s.joint_reference_si = s.joint_position_si;
  s.force_N = {1.0 + 0.5 * std::sin(w * t), -2.0, 0.25};
  s.torque_Nm = {0.0, 0.0, 0.01};
  s.mode = 2;  // passive trajectory
  s.block_index = block;
  s.repetition = static_cast<std::uint32_t>(t / 4.0);
  s.condition_number = 1.7;
  s.loop_overruns = seq / 1000;
  return s;
}

inline SessionEventRecord event(const std::string& device, const std::string& session, EventKind kind,
                                std::uint64_t at_seq, std::uint32_t block = 0, std::uint32_t rep = 0) {
  SessionEventRecord e;
  e.device_id = device;
  e.session_id = session;
  e.event_sequence = at_seq * 10 + static_cast<std::uint64_t>(kind);
  e.t_utc_ns = kT0 + static_cast<std::int64_t>(at_seq) * 1'000'000;
  e.kind = kind;
  e.patient_id = "P-001";
  e.prescription_id = "RX-7";
  e.prescription_version = 2;
  e.block_index = block;
  e.repetition = rep;
  e.mode = 2;
  e.state_sequence = at_seq;
  return e;
}

inline std::unique_ptr<SqliteStore> open_store(const std::string& path, bool read_only = false,
                                               SampleFormat format = SampleFormat::kBlocks) {
  SqliteOptions o;
  o.read_only = read_only;
  o.sample_format = format;
  auto s = SqliteStore::open(path, o);
  if (!s) throw std::runtime_error(s.error().message);
  return std::move(*s);
}

}  // namespace rehab::recording::test
