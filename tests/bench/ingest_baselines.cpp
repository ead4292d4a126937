// bench_recorder_ingest's storage ceilings, from memory (no DDS, no queue):
// plain SQLite with the recorder's schema and INSERT, and the store alone
// (SessionStore::write) in each sample format (ingest_common.hpp).
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "clinic/recording/sqlite_store.hpp"
#include "tests/bench/ingest_common.hpp"

namespace rehab::bench::ingest {

std::uint64_t db_bytes_after_checkpoint(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) == SQLITE_OK) {
    sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr);
  }
  sqlite3_close(db);
  std::error_code ec;
  std::uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) size = 0;
  const auto wal = std::filesystem::file_size(path + "-wal", ec);
  return size + (ec ? 0 : wal);
}

std::uint64_t empty_db_bytes(const std::string& path) {
  { auto s = recording::SqliteStore::open(path); }
  return db_bytes_after_checkpoint(path);
}

namespace {

bool exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::fprintf(stderr, "bench: %s: %s\n", sql, err ? err : "?");
    sqlite3_free(err);
    return false;
  }
  return true;
}

}  // namespace

Baseline plain_sqlite(const std::string& path, int devices, std::size_t rows, std::size_t txn_rows) {
  Baseline b;
  {
    auto store = recording::SqliteStore::open(path);
    if (!store) {
      std::fprintf(stderr, "bench: %s\n", store.error().message.c_str());
      return b;
    }
    recording::WriteBatch wb;
    for (int d = 0; d < devices; ++d) {
      recording::RecordedSession r;
      r.key = {device_name(d), session_name(d)};
      r.started_utc_ns = utc_now_ns();
      wb.sessions.push_back(r);
    }
    if (auto st = (*store)->write(wb); !st) {
      std::fprintf(stderr, "bench: %s\n", st.error().message.c_str());
      return b;
    }
  }
  const std::uint64_t empty = db_bytes_after_checkpoint(path);
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) return b;
  exec(db, "PRAGMA journal_mode=WAL");
  exec(db, "PRAGMA synchronous=NORMAL");
  exec(db, "PRAGMA foreign_keys=ON");
  std::vector<std::int64_t> refs;
  {
    sqlite3_stmt* q = nullptr;
    sqlite3_prepare_v2(db, "SELECT id FROM sessions ORDER BY id", -1, &q, nullptr);
    while (sqlite3_step(q) == SQLITE_ROW) refs.push_back(sqlite3_column_int64(q, 0));
    sqlite3_finalize(q);
  }
  if (refs.empty()) return b;
  // Rows in memory first (the state as the recorder has it after conversion).
  struct Row {
    std::int64_t ref, seq, t_utc, t_mono;
    double v[9][3];
    double kappa;
  };
  std::vector<Row> data(rows);
  for (std::size_t i = 0; i < rows; ++i) {
    const auto d = i % refs.size();
    const auto seq = static_cast<std::int64_t>(i / refs.size() + 1);
    Row& r = data[i];
    r.ref = refs[d];
    r.seq = seq;
    r.t_utc = 1'760'000'000'000'000'000 + seq * 1'000'000;
    r.t_mono = seq * 1'000'000;
    const double t = static_cast<double>(seq) * 1e-3;
    for (int g = 0; g < 9; ++g)
      for (int a = 0; a < 3; ++a) r.v[g][a] = std::sin(t + 0.1 * g + 0.01 * a + static_cast<double>(d));
    r.kappa = 1.5;
  }
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db,
                     "INSERT INTO state_samples (session_ref, seq, cycle, t_utc_ns, t_mono_ns, block_index, repetition, "
                     "mode, safety, fault, joint_position, joint_velocity, joint_effort, joint_reference, task_position, "
                     "task_velocity, task_reference, force, torque, condition_number, loop_overruns) "
                     "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                     -1, &st, nullptr);
  const auto t0 = clk::now();
  const double c0 = self_cpu_s();
  std::size_t i = 0;
  bool ok = true;
  while (i < rows && ok) {
    ok = exec(db, "BEGIN");
    for (std::size_t k = 0; k < txn_rows && i < rows && ok; ++k, ++i) {
      const Row& r = data[i];
      int c = 0;
      sqlite3_bind_int64(st, ++c, r.ref);
      sqlite3_bind_int64(st, ++c, r.seq);
      sqlite3_bind_int64(st, ++c, r.seq);
      sqlite3_bind_int64(st, ++c, r.t_utc);
      sqlite3_bind_int64(st, ++c, r.t_mono);
      sqlite3_bind_int64(st, ++c, 0);
      sqlite3_bind_int64(st, ++c, 0);
      sqlite3_bind_int64(st, ++c, 2);
      sqlite3_bind_int64(st, ++c, 0);
      sqlite3_bind_int64(st, ++c, 0);
      for (const auto& g : r.v) sqlite3_bind_blob(st, ++c, g, sizeof g, SQLITE_STATIC);
      sqlite3_bind_double(st, ++c, r.kappa);
      sqlite3_bind_int64(st, ++c, 0);
      ok = sqlite3_step(st) == SQLITE_DONE;
      sqlite3_reset(st);
    }
    ok = ok && exec(db, "COMMIT");
  }
  const double dt = seconds_since(t0), cpu = self_cpu_s() - c0;
  sqlite3_finalize(st);
  sqlite3_close(db);
  if (!ok) {
    std::fprintf(stderr, "bench: baseline insert failed\n");
    return b;
  }
  b.rows = rows;
  b.rows_per_s = static_cast<double>(rows) / dt;
  b.cpu_us_per_row = cpu / static_cast<double>(rows) * 1e6;
  b.bytes_per_row = static_cast<double>(db_bytes_after_checkpoint(path) - empty) / static_cast<double>(rows);
  return b;
}

std::vector<recording::WriteBatch> sample_commits(const Traces& traces, int first, int count, std::size_t per_device) {
  std::vector<recording::WriteBatch> commits;
  for (std::size_t from = 0; from < per_device; from += 50) {
    recording::WriteBatch c;
    for (std::size_t i = from; i < std::min(per_device, from + 50); ++i) {
      for (int d = first; d < first + count; ++d) {
        control::StateSample x;
        fill_sample(x, traces, i + 1, d, static_cast<std::int64_t>(i) * 1'000'000);
        recording::StateSample r;
        r.device_id.assign(device_name(d));
        r.session_id.assign(session_name(d));
        r.sequence = x.sequence_number;
        r.cycle = x.cycle;
        r.t_utc_ns = x.stamp_utc_ns;
        r.t_mono_ns = x.stamp_mono_ns;
        r.joint_position_si = x.joint_position_si;
        r.joint_velocity_si = x.joint_velocity_si;
        r.joint_effort_si = x.joint_effort_si;
        r.joint_reference_si = x.joint_reference_si;
        const bool spindle = model_of(d) == msg::DEVICE_MODEL_SPINDLE;
        r.task_position_si = spindle ? spindle_task(x.pose_x, x.pose_y, x.pose_phi_rad) : x.position_m;
        r.task_velocity_si = spindle ? x.angular_velocity_rad_s : x.linear_velocity_m_s;
        r.task_reference_si = x.reference_task_si;
        r.force_N = x.force_N;
        r.torque_Nm = x.torque_Nm;
        r.mode = static_cast<std::int32_t>(x.mode);
        r.condition_number = x.condition_number;
        c.samples.push_back(r);
      }
    }
    commits.push_back(std::move(c));
  }
  return commits;
}

StoreBaseline store_baseline(const std::string& path, const Traces& traces, int devices, std::size_t samples,
                             recording::SampleFormat format) {
  StoreBaseline b;
  recording::SqliteOptions o;
  o.sample_format = format;
  auto opened = recording::SqliteStore::open(path, o);
  if (!opened) {
    std::fprintf(stderr, "bench: %s\n", opened.error().message.c_str());
    return b;
  }
  auto& store = **opened;
  recording::WriteBatch wb;
  for (int d = 0; d < devices; ++d) {
    recording::DeviceInfoRecord info;
    info.device_id = device_name(d);
    info.model = model_of(d) == msg::DEVICE_MODEL_ULRR ? recording::DeviceModel::kUlrr : recording::DeviceModel::kSpindle;
    wb.device_infos.push_back(info);
    recording::RecordedSession r;
    r.key = {device_name(d), session_name(d)};
    r.started_utc_ns = utc_now_ns();
    wb.sessions.push_back(r);
  }
  if (!store.write(wb)) return b;
  opened->reset();
  const std::uint64_t empty = db_bytes_after_checkpoint(path);
  opened = recording::SqliteStore::open(path, o);
  if (!opened) return b;
  auto& s2 = **opened;
  const auto per_device = samples / static_cast<std::size_t>(devices);
  const auto commits = sample_commits(traces, 0, devices, per_device);
  const double c0 = self_cpu_s();
  for (const auto& c : commits) {
    if (auto st = s2.write(c); !st) {
      std::fprintf(stderr, "bench: %s\n", st.error().message.c_str());
      return b;
    }
  }
  b.samples = per_device * static_cast<std::size_t>(devices);
  b.cpu_us_per_sample = (self_cpu_s() - c0) / static_cast<double>(b.samples) * 1e6;
  opened->reset();
  b.bytes_per_device_hour =
      static_cast<double>(db_bytes_after_checkpoint(path) - empty) / static_cast<double>(b.samples) * 3.6e6;
  return b;
}


}  // namespace rehab::bench::ingest
