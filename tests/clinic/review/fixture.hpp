#pragma once
// A small site database for the review tests: patient P-001 with three ULRR
// circle sessions on three days (tracking error shrinking), one SPINDLE session
// of patient P-002 with a fault and a gap, and the same session id "S-dup" on
// two devices.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>

#include "clinic/recording/recorder_core.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "clinic/recording/summaries.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::review::test {

using namespace rehab::recording;

inline constexpr std::int64_t kDay = 86'400'000'000'000;
inline constexpr std::int64_t kT0 = 1'760'000'000'000'000'000;  // 2025-10-09T08:53:20Z


// tests/support/temp_dir.hpp, under the names these tests use.
struct TempDir : rehab::testing::TempDir {
  TempDir() : rehab::testing::TempDir("rehab-review") {}
};
using rehab::testing::read_all;

struct SessionSpec {
  std::string device;
  std::string session;
  std::string patient;
  DeviceModel model;
  std::int64_t start;
  double error_m;       // constant tracking offset in x
  int blocks = 2;
  int samples_per_block = 2000;  // at 500 Hz
  bool with_gap = false;
  bool with_fault = false;
};

inline StateSample make_sample(const SessionSpec& sp, std::uint64_t seq, std::uint32_t block, std::int64_t t) {
  StateSample s;
  s.device_id.assign(sp.device);
  s.session_id.assign(sp.session);
  s.sequence = seq;
  s.cycle = seq;
  s.t_utc_ns = t;
  s.t_mono_ns = t - sp.start;
  const double ts = static_cast<double>(t - sp.start) * 1e-9;
  const double w = 2 * 3.141592653589793 / 4.0;
  if (sp.model == DeviceModel::kSpindle) {
    const double a = 0.3 * std::sin(w * ts), b = 0.2 * std::cos(w * ts);
    s.task_reference_si = {std::sin(b), -std::sin(a), 0.1 * std::sin(2 * w * ts)};
    s.task_position_si = {std::sin(b + sp.error_m), -std::sin(a), 0.1 * std::sin(2 * w * ts)};
    s.task_velocity_si = {0.3 * w * std::cos(w * ts), -0.2 * w * std::sin(w * ts), 0.2 * w * std::cos(2 * w * ts)};
  } else {
    s.task_reference_si = {0.1 * std::sin(w * ts), 0.28 + 0.1 * std::cos(w * ts), 0.0};
    s.task_position_si = {s.task_reference_si[0] + sp.error_m, s.task_reference_si[1], 0.0};
    s.task_velocity_si = {0.1 * w * std::cos(w * ts), -0.1 * w * std::sin(w * ts), 0.0};
  }
  s.joint_position_si = {0.9 + 0.3 * std::sin(w * ts), 2.1 + 0.2 * std::cos(w * ts), 0.02};
  s.joint_reference_si = s.joint_position_si;
  s.force_N = {2.0 * std::sin(w * ts), 1.0, 0.5};
  s.torque_Nm = {0, 0, 0.05};
  s.mode = 2;
  s.block_index = block;
  s.condition_number = 2.0;
  return s;
}

inline void record_session(RecorderCore& core, const SessionSpec& sp) {
  auto ev = [&](EventKind k, std::int64_t t, std::uint32_t block, std::uint32_t rep = 0) {
    SessionEventRecord e;
    e.device_id = sp.device;
    e.session_id = sp.session;
    e.kind = k;
    e.t_utc_ns = t;
    e.event_sequence = static_cast<std::uint64_t>(t - sp.start) + static_cast<std::uint64_t>(k);
    e.patient_id = sp.patient;
    e.prescription_id = "RX-" + sp.patient;
    e.prescription_version = 1;
    e.block_index = block;
    e.repetition = rep;
    e.mode = 2;
    core.on_event(e);
  };
  DeviceInfoRecord info;
  info.device_id = sp.device;
  info.model = sp.model;
  info.serial = "SN-" + sp.device;
  core.on_device_info(info);
  const std::int64_t dt = 2'000'000;  // 500 Hz
  std::int64_t t = sp.start;
  std::uint64_t seq = 1;
  ev(EventKind::kStart, t, 0);
  for (int b = 0; b < sp.blocks; ++b) {
    const auto bi = static_cast<std::uint32_t>(b);
    ev(EventKind::kBlockStart, t, bi);
    for (int i = 0; i < sp.samples_per_block; ++i) {
      const bool lost = sp.with_gap && b == 0 && i >= 500 && i < 525;
      if (!lost) core.on_sample(make_sample(sp, seq, bi, t));
      if (i > 0 && i % 1000 == 0) ev(EventKind::kRepetition, t, bi, static_cast<std::uint32_t>(i / 1000));
      if (sp.with_fault && b == 0 && i == 700) {
        FaultRecord f;
        f.device_id = sp.device;
        f.fault_sequence = 1;
        f.t_utc_ns = t;
        f.code = 5;
        f.severity = 2;
        f.active = true;
        f.measured_si = 42.0;
        f.limit_si = 40.0;
        f.message = "handle force 42 N > 40 N";
        core.on_fault(f);
      }
      ++seq;
      t += dt;
    }
    ev(EventKind::kBlockEnd, t - dt, bi);
  }
  ev(EventKind::kStop, t - dt, static_cast<std::uint32_t>(sp.blocks - 1));
}

// Fills a store with the fixture sessions (with stored summaries for all but
// the last P-001 session, so both the stored and the computed path are
// exercised). Any backend: the PostgreSQL tool test fills a PgStore.
inline void fill_fixture(SessionStore& store) {
  RecorderCore core(store);
  const SessionSpec specs[] = {
      {"ulrr-1", "S-100", "P-001", DeviceModel::kUlrr, kT0, 0.004},
      {"ulrr-1", "S-101", "P-001", DeviceModel::kUlrr, kT0 + kDay, 0.002},
      {"ulrr-1", "S-102", "P-001", DeviceModel::kUlrr, kT0 + 2 * kDay, 0.001},
      {"spindle-1", "S-200", "P-002", DeviceModel::kSpindle, kT0 + kDay / 2, 0.02, 1, 3000, true, true},
      {"ulrr-1", "S-dup", "P-003", DeviceModel::kUlrr, kT0 + 3 * kDay, 0.001, 1, 500},
      {"ulrr-2", "S-dup", "P-003", DeviceModel::kUlrr, kT0 + 3 * kDay, 0.001, 1, 500},
  };
  for (const auto& sp : specs) {
    record_session(core, sp);
    auto st = store.write(core.prepare_batch());
    if (!st) throw std::runtime_error(st.error().message);
    core.batch_written();
  }
  for (const char* id : {"S-100", "S-101", "S-200"}) {
    auto s = store.sessions_with_id(id);
    auto rows = compute_summaries(store, s->front(), kT0 + 10 * kDay);
    WriteBatch w;
    w.summaries = *rows;
    if (auto st = store.write(w); !st) throw std::runtime_error(st.error().message);
  }
}

// Builds the fixture database at path (SQLite).
inline void build_fixture(const std::string& path) {
  auto opened = SqliteStore::open(path);
  if (!opened) throw std::runtime_error(opened.error().message);
  fill_fixture(**opened);
}

}  // namespace rehab::review::test
