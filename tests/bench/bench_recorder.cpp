// bench_recorder: storage ceiling vs. the recorder's ingestion path.
//
//   bench_recorder [--rows N] [--devices D] [--seconds S] [--dir DIR]
//
// 1. plain SQLite: N state-sample rows from memory into the same table layout
//    (prepared statement, 20000-row transactions, WAL, synchronous=NORMAL):
//    the ceiling of this disk and schema.
// 2. SessionStore::write: the same rows through the store (batches of 20000,
//    foreign keys, session upserts).
// 3. Recorder, as fast as possible: one producer thread pushes N samples of D
//    devices (retrying when the queue is full); rows/s until all committed.
// 4. Recorder at rate: D devices at 1 kHz for S seconds, paced in real time;
//    reports dropped samples (target: 0) and queue high water.
// Then the bytes stored per device-hour at 1 kHz (database size after a
// checkpoint / rows * 3.6e6).
// The full DDS benchmark (N simulated devices publishing over DDS into
// rehab-recorder in a network namespace) needs services/recorder; see
// docs/recorder.md.
#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "clinic/recording/recorder.hpp"
#include "clinic/recording/sqlite_store.hpp"

using namespace rehab::recording;
using clk = std::chrono::steady_clock;

namespace {

constexpr std::int64_t kT0 = 1'760'000'000'000'000'000;

StateSample make(int device, std::uint64_t seq) {
  StateSample s;
  s.device_id.assign("dev-" + std::to_string(device));
  s.session_id.assign("bench-" + std::to_string(device));
  s.sequence = seq;
  s.cycle = seq;
  s.t_utc_ns = kT0 + static_cast<std::int64_t>(seq) * 1'000'000;
  s.t_mono_ns = static_cast<std::int64_t>(seq) * 1'000'000;
  const double t = static_cast<double>(seq) * 1e-3;
  for (std::size_t i = 0; i < 3; ++i) {
    const double a = std::sin(t + static_cast<double>(i));
    s.joint_position_si[i] = a;
    s.joint_velocity_si[i] = a * 0.5;
    s.joint_effort_si[i] = a * 2;
    s.joint_reference_si[i] = a + 1e-4;
    s.task_position_si[i] = 0.1 * a;
    s.task_velocity_si[i] = 0.05 * a;
    s.task_reference_si[i] = 0.1 * a + 1e-4;
    s.force_N[i] = 3 * a;
    s.torque_Nm[i] = 0.1 * a;
  }
  s.mode = 2;
  s.condition_number = 1.5;
  return s;
}

double seconds_since(clk::time_point t0) { return std::chrono::duration<double>(clk::now() - t0).count(); }

// CPU time of the whole process (all threads): on a shared machine wall time
// depends on the load, CPU time per row much less.
double cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::uint64_t db_bytes(const std::string& path) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  std::error_code ec;
  auto size = std::filesystem::file_size(path, ec);
  auto wal = std::filesystem::file_size(path + "-wal", ec);
  return size + (ec ? 0 : wal);
}

// packed: all 27 doubles in one BLOB and 16 KiB pages (a layout alternative).
void plain_sqlite(const std::string& path, const std::vector<StateSample>& rows, bool packed) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  if (packed) {
    sqlite3_exec(db,
                 "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;"
                 "CREATE TABLE state_samples (session_ref INTEGER NOT NULL, seq INTEGER NOT NULL, cycle INTEGER NOT NULL,"
                 " t_utc_ns INTEGER NOT NULL, t_mono_ns INTEGER NOT NULL, block_index INTEGER NOT NULL,"
                 " repetition INTEGER NOT NULL, mode INTEGER NOT NULL, safety INTEGER NOT NULL, fault INTEGER NOT NULL,"
                 " v BLOB, condition_number REAL, loop_overruns INTEGER NOT NULL);"
                 "CREATE INDEX state_samples_by_session_time ON state_samples(session_ref, t_utc_ns);",
                 nullptr, nullptr, nullptr);
  } else {
  sqlite3_exec(db,
               "PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;"
               "CREATE TABLE state_samples (session_ref INTEGER NOT NULL, seq INTEGER NOT NULL, cycle INTEGER NOT NULL,"
               " t_utc_ns INTEGER NOT NULL, t_mono_ns INTEGER NOT NULL, block_index INTEGER NOT NULL,"
               " repetition INTEGER NOT NULL, mode INTEGER NOT NULL, safety INTEGER NOT NULL, fault INTEGER NOT NULL,"
               " joint_position BLOB, joint_velocity BLOB, joint_effort BLOB, joint_reference BLOB, task_position BLOB,"
               " task_velocity BLOB, task_reference BLOB, force BLOB, torque BLOB, condition_number REAL,"
               " loop_overruns INTEGER NOT NULL);"
               "CREATE INDEX state_samples_by_session_time ON state_samples(session_ref, t_utc_ns);",
               nullptr, nullptr, nullptr);
  }
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db,
                     packed ? "INSERT INTO state_samples VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)"
                            : "INSERT INTO state_samples VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                     -1, &st, nullptr);
  double packed_values[27];
  const auto t0 = clk::now();
  const double c0 = cpu_s();
  std::size_t i = 0;
  while (i < rows.size()) {
    sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr);
    for (std::size_t k = 0; k < 20000 && i < rows.size(); ++k, ++i) {
      const auto& s = rows[i];
      int c = 0;
      sqlite3_bind_int64(st, ++c, s.device_id.view().back());  // a session ref per device
      sqlite3_bind_int64(st, ++c, static_cast<std::int64_t>(s.sequence));
      sqlite3_bind_int64(st, ++c, static_cast<std::int64_t>(s.cycle));
      sqlite3_bind_int64(st, ++c, s.t_utc_ns);
      sqlite3_bind_int64(st, ++c, s.t_mono_ns);
      sqlite3_bind_int64(st, ++c, s.block_index);
      sqlite3_bind_int64(st, ++c, s.repetition);
      sqlite3_bind_int64(st, ++c, s.mode);
      sqlite3_bind_int64(st, ++c, s.safety);
      sqlite3_bind_int64(st, ++c, s.active_fault);
      int g = 0;
      for (const auto* a : {&s.joint_position_si, &s.joint_velocity_si, &s.joint_effort_si, &s.joint_reference_si,
                            &s.task_position_si, &s.task_velocity_si, &s.task_reference_si, &s.force_N, &s.torque_Nm}) {
        if (packed) {
          std::memcpy(packed_values + 3 * g++, a->data(), sizeof(*a));
        } else {
          sqlite3_bind_blob(st, ++c, a->data(), sizeof(*a), SQLITE_STATIC);
        }
      }
      if (packed) sqlite3_bind_blob(st, ++c, packed_values, sizeof packed_values, SQLITE_STATIC);
      sqlite3_bind_double(st, ++c, s.condition_number);
      sqlite3_bind_int64(st, ++c, static_cast<std::int64_t>(s.loop_overruns));
      sqlite3_step(st);
      sqlite3_reset(st);
    }
    sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  }
  const double dt = seconds_since(t0), cpu = cpu_s() - c0;
  sqlite3_finalize(st);
  sqlite3_close(db);
  const double n = static_cast<double>(rows.size());
  std::printf("%-22s%9zu rows  %7.3f s  %10.0f rows/s  %5.2f us CPU/row  %6.1f bytes/row\n",
              packed ? "plain sqlite, packed" : "plain sqlite", rows.size(), dt, n / dt, cpu / n * 1e6,
              static_cast<double>(db_bytes(path)) / n);
}

void store_write(const std::string& path, const std::vector<StateSample>& rows, int devices) {
  auto store = SqliteStore::open(path);
  if (!store) {
    std::fprintf(stderr, "%s\n", store.error().message.c_str());
    return;
  }
  WriteBatch b;
  for (int d = 0; d < devices; ++d) {
    RecordedSession r;
    r.key = {"dev-" + std::to_string(d), "bench-" + std::to_string(d)};
    r.started_utc_ns = kT0;
    b.sessions.push_back(r);
  }
  const auto t0 = clk::now();
  const double c0 = cpu_s();
  std::size_t i = 0;
  while (i < rows.size()) {
    b.samples.assign(rows.begin() + static_cast<std::ptrdiff_t>(i),
                     rows.begin() + static_cast<std::ptrdiff_t>(std::min(rows.size(), i + 20000)));
    i += b.samples.size();
    if (auto st = (*store)->write(b); !st) {
      std::fprintf(stderr, "%s\n", st.error().message.c_str());
      return;
    }
  }
  const double dt = seconds_since(t0), cpu = cpu_s() - c0;
  const double n = static_cast<double>(rows.size());
  std::printf("%-22s%9zu rows  %7.3f s  %10.0f rows/s  %5.2f us CPU/row\n", "SessionStore::write", rows.size(), dt,
              n / dt, cpu / n * 1e6);
}

Recorder::StoreFactory factory(const std::string& path) {
  return [path]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    auto s = SqliteStore::open(path);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<SessionStore>(std::move(*s));
  };
}

void recorder_max(const std::string& path, const std::vector<StateSample>& rows) {
  RecorderOptions o;
  o.summaries = false;
  auto rec = Recorder::start(factory(path), o);
  if (!rec) return;
  const auto t0 = clk::now();
  const double c0 = cpu_s();
  std::uint64_t retries = 0;
  for (const auto& s : rows) {
    while (!(*rec)->push(s)) {
      ++retries;
      std::this_thread::yield();
    }
  }
  (*rec)->flush(std::chrono::minutes(10));
  const double dt = seconds_since(t0), cpu = cpu_s() - c0;
  const auto st = (*rec)->stats();
  (*rec)->stop();
  const double n = static_cast<double>(rows.size());
  std::printf("%-22s%9zu rows  %7.3f s  %10.0f rows/s  %5.2f us CPU/row (incl. producer spin)  batches %llu\n",
              "Recorder, max rate", rows.size(), dt, n / dt, cpu / n * 1e6,
              static_cast<unsigned long long>(st.batches_written));
  (void)retries;
}

void recorder_at_rate(const std::string& path, int devices, double seconds) {
  RecorderOptions o;
  o.summaries = false;
  auto rec = Recorder::start(factory(path), o);
  if (!rec) return;
  const auto t0 = clk::now();
  const auto ticks = static_cast<std::uint64_t>(seconds * 1000);
  std::uint64_t pushed = 0;
  for (std::uint64_t tick = 1; tick <= ticks; ++tick) {
    for (int d = 0; d < devices; ++d) {
      (*rec)->push(make(d, tick));
      ++pushed;
    }
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(tick));
  }
  (*rec)->flush(std::chrono::minutes(10));
  const double dt = seconds_since(t0);
  const auto st = (*rec)->stats();
  (*rec)->stop();
  std::printf("Recorder at %d x 1 kHz %8llu rows  %7.3f s  %10.0f rows/s  dropped %llu, queue high water %zu\n",
              devices, static_cast<unsigned long long>(pushed), dt, static_cast<double>(pushed) / dt,
              static_cast<unsigned long long>(st.samples_dropped), st.queue_high_water);
  const auto bytes = db_bytes(path);
  const double stored = static_cast<double>(st.core.samples_batched);
  std::printf("bytes stored: %.1f per sample, %.2f GB per device-hour at 1 kHz\n", static_cast<double>(bytes) / stored,
              static_cast<double>(bytes) / stored * 3.6e6 / 1e9);
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t rows = 1'000'000;
  int devices = 100;
  double seconds = 10;
  std::string dir = std::filesystem::temp_directory_path() / ("bench-recorder-" + std::to_string(getpid()));
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--rows") rows = std::stoull(argv[i + 1]);
    else if (a == "--devices") devices = std::stoi(argv[i + 1]);
    else if (a == "--seconds") seconds = std::stod(argv[i + 1]);
    else if (a == "--dir") dir = argv[i + 1];
    else {
      std::fprintf(stderr, "usage: bench_recorder [--rows N] [--devices D] [--seconds S] [--dir DIR]\n");
      return 1;
    }
  }
  if (devices < 1 || devices > 9999 || rows < 1) {
    std::fprintf(stderr, "bench_recorder: --devices must be 1..9999 and --rows positive\n");
    return 1;
  }
  std::filesystem::create_directories(dir);
  std::vector<StateSample> data;
  data.reserve(rows);
  for (std::uint64_t seq = 1; data.size() < rows; ++seq) {
    for (int d = 0; d < devices && data.size() < rows; ++d) data.push_back(make(d, seq));
  }
  std::printf("bench_recorder: %zu rows of %zu bytes in memory, %d devices, db in %s\n", rows, sizeof(StateSample),
              devices, dir.c_str());
  plain_sqlite(dir + "/plain.db", data, false);
  plain_sqlite(dir + "/packed.db", data, true);
  store_write(dir + "/store.db", data, devices);
  recorder_max(dir + "/recorder.db", data);
  recorder_at_rate(dir + "/rate.db", devices, seconds);
  std::filesystem::remove_all(dir);
  return 0;
}
