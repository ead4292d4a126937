#pragma once
// Internal to bench_recorder_ingest (bench_recorder_ingest.cpp: the runs and
// main; ingest_publisher.cpp: the publisher processes; ingest_baselines.cpp:
// the storage ceilings from memory): what the simulated devices publish, and
// the clocks and CPU counters all three read.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "clinic/recording/store.hpp"
#include "devicePubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "tests/bench/sim_session.hpp"

namespace rehab::bench::ingest {

using clk = std::chrono::steady_clock;

inline double seconds_since(clk::time_point t0) { return std::chrono::duration<double>(clk::now() - t0).count(); }

inline double self_cpu_s() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

// utime + stime of another process (all threads), from /proc.
inline double proc_cpu_s(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(f, line)) return 0;
  const auto rp = line.rfind(')');  // the command name may contain spaces
  if (rp == std::string::npos) return 0;
  std::istringstream in(line.substr(rp + 2));
  std::string field;
  unsigned long long ut = 0, st = 0;
  for (int i = 3; i <= 15 && in >> field; ++i) {
    if (i == 14) ut = std::stoull(field);
    if (i == 15) st = std::stoull(field);
  }
  return static_cast<double>(ut + st) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Calls visit(fields) for each thread of process pid whose name (comm) is
// `name`, with its /proc/PID/task/TID/stat fields after the command's ')'
// (the state first).
template <class Visit>
void for_each_named_thread(pid_t pid, const std::string& name, Visit&& visit) {
  std::error_code ec;
  for (const auto& t : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream c(t.path() / "comm");
    std::string comm;
    if (!std::getline(c, comm) || comm != name) continue;
    std::ifstream f(t.path() / "stat");
    std::string line;
    if (!std::getline(f, line)) continue;
    const auto rp = line.rfind(')');
    if (rp == std::string::npos || rp + 2 >= line.size()) continue;
    visit(line.substr(rp + 2));
  }
}

// Whether every thread of a process named `name` is asleep (state S or D):
// waiting for work, not runnable and starved.
inline bool proc_threads_asleep(pid_t pid, const std::string& name) {
  bool asleep = true;
  for_each_named_thread(pid, name, [&](const std::string& fields) {
    if (fields[0] != 'S' && fields[0] != 'D') asleep = false;
  });
  return asleep;
}

// utime + stime of the threads of a process named `name`, in seconds; a
// negative value when it has no such thread (a build that does not name its
// threads).
inline double proc_threads_cpu_s(pid_t pid, const std::string& name) {
  double total = -1;
  for_each_named_thread(pid, name, [&](const std::string& fields) {
    std::istringstream in(fields);
    std::string field;
    unsigned long long ut = 0, st = 0;
    for (int i = 3; i <= 15 && in >> field; ++i) {
      if (i == 14) ut = std::stoull(field);
      if (i == 15) st = std::stoull(field);
    }
    total = std::max(total, 0.0) + static_cast<double>(ut + st) / static_cast<double>(sysconf(_SC_CLK_TCK));
  });
  return total;
}

inline std::string device_name(int i) {
  char b[32];
  std::snprintf(b, sizeof b, "bench-dev-%03d", i);
  return b;
}
inline std::string session_name(int i) { return "S-" + device_name(i); }

inline std::int64_t utc_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
inline std::int64_t mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// What the simulated devices publish: the device's own controller on its
// simulation (sim_session.hpp), one trace per model computed before the run
// and replayed from an offset per device: encoder counts, the drive's
// velocity observer, F/T noise, a patient following ADL profiles (SPINDLE)
// or circles and squares (ULRR). Even devices are SPINDLEs, odd ones ULRRs.
struct Traces {
  std::vector<control::StateSample> spindle, ulrr;
  const std::vector<control::StateSample>& of(int device) const { return device % 2 ? ulrr : spindle; }
};
inline msg::DeviceModel model_of(int device) { return device % 2 ? msg::DEVICE_MODEL_ULRR : msg::DEVICE_MODEL_SPINDLE; }

// SPINDLE's pose as the recorder stores it (clinic/recorder/convert.cpp).
inline recording::Axes spindle_task(double x, double y, double phi) {
  const double s = std::hypot(x, y);
  if (s < 1e-12) return {-y, x, phi};
  const double psi = std::asin(std::min(1.0, s));
  return {-y * psi / s, x * psi / s, phi};
}

// Sample seq of a device: the trace from the device's offset, stamped as a
// device does (monotonic: the cycle's scheduled time; UTC: read now).
inline void fill_sample(control::StateSample& c, const Traces& traces, std::uint64_t seq, int device,
                 std::int64_t scheduled_mono_ns) {
  const auto& t = traces.of(device);
  c = t[(static_cast<std::size_t>(device) * 7919 + seq) % t.size()];
  c.sequence_number = seq;
  c.cycle = seq;
  c.stamp_mono_ns = scheduled_mono_ns;
  c.stamp_utc_ns = utc_now_ns();
  c.session_number = 1;
  // One exercise block for the whole run, as the publishers' events say
  // (the trace's own blocks would start a new block in the recorder, and its
  // metrics, every few seconds of the replay).
  c.block_index = 0;
  c.repetition = 0;
}

inline msg::SessionEvent session_event(int device, msg::SessionEventKind k, std::uint64_t ev_seq, std::uint64_t state_seq) {
  msg::SessionEvent e;
  e.device_id(device_name(device));
  e.session_id(session_name(device));
  e.event_sequence(ev_seq);
  e.timestamp().utc_ns(utc_now_ns());
  e.timestamp().mono_ns(mono_now_ns());
  e.kind(k);
  e.patient_id("P-" + device_name(device));
  e.prescription_id("RX-bench");
  e.prescription_version(1);
  e.block_index(0);
  e.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  e.state_sequence_number(state_seq);
  return e;
}


// ---------------------------------------------------------------- the parts

// Child process: devices [first, first + count). Protocol on stdout/stdin:
// prints "READY" once every writer matched the recorder, waits for one byte
// on stdin, publishes for `seconds`, prints "RESULT ..." and exits.
int publisher_main(int first, int count, double seconds, int batch);

struct Baseline {
  double rows_per_s = 0, cpu_us_per_row = 0, bytes_per_row = 0;
  std::size_t rows = 0;
};
// The size of a database file and its WAL after a checkpoint.
std::uint64_t db_bytes_after_checkpoint(const std::string& path);
// The size of a database SqliteStore creates, before any row.
std::uint64_t empty_db_bytes(const std::string& path);
// The recorder's own schema and INSERT (clinic/recording/sqlite_write.cpp),
// rows prepared in memory: what SQLite alone can do on this disk.
Baseline plain_sqlite(const std::string& path, int devices, std::size_t rows, std::size_t txn_rows);

// The recorder's store alone, from memory: SessionStore::write of the
// simulated devices' samples (the publishers' traces), one commit per 50
// samples of each device (the recorder's 50 ms at 1 kHz), in either format.
struct StoreBaseline {
  double cpu_us_per_sample = 0, bytes_per_device_hour = 0;
  std::size_t samples = 0;
};
StoreBaseline store_baseline(const std::string& path, const Traces& traces, int devices, std::size_t samples,
                             recording::SampleFormat format);
// The samples of devices first..first+count-1, per_device each, in commits
// of 50 per device (the recorder's 50 ms at 1 kHz); sessions not included.
std::vector<recording::WriteBatch> sample_commits(const Traces& traces, int first, int count, std::size_t per_device);

}  // namespace rehab::bench::ingest
