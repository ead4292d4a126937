// bench_recorder_ingest: N simulated devices publishing their full state at
// 1 kHz over DDS into one rehab-recorder process.
// DDS code: run only inside deploy/netns-exec (tests/bench/run_bench_recorder_ingest.sh).
//
//   bench_recorder_ingest [--devices 1,10,25,50,100] [--seconds 60] [--publishers K]
//                         [--batch 40] [--recorder PATH] [--dir DIR] [--baseline-rows N]
//                         [--keep] [--settle-s 3] [--require-zero-loss] [--formats rows,blocks]
//
// --batch N (2..64, default rehab-device's: 40): each device publishes DeviceStateBatch
// messages of N samples on rehab/device_state_batch through the device
// service's own StateBatcher (services/device/state_batcher.hpp), as
// rehab-device does; the recorder reads that topic. --batch 1: the old
// per-sample path, one DeviceState per sample on rehab/device_state, and the
// recorder runs with --per-sample-state. (A real device publishes both
// topics; the simulated ones publish only what the recorder reads, so the
// generator's CPU on these 2 shared cores stays as small as it can.)
//
// 1. Baseline (the storage ceiling): the same state_samples rows, from memory,
//    into a database created by SqliteStore (same schema, WAL,
//    synchronous=NORMAL, foreign keys on), with the same prepared INSERT, in
//    transactions of the size the recorder commits at 100 devices (50 ms of
//    data: 5000 rows). No DDS, no queue.
// 1b. The store alone from memory (SessionStore::write), the simulated
//    devices' samples in commits of 50 per device, in each storage format.
// 2. For each N and each storage format (--formats: rehab-recorder
//    --sample-format rows, the store before blocks, and blocks, in the same
//    run): a fresh database, one rehab-recorder process, and
//    K = min(--publishers, N) publisher processes (this program with
//    --publish) sharing the N devices. Each device has its own DataWriter
//    (the device_state profile holds one instance per writer, as a real
//    device does), starts a session with START + BLOCK_START session events
//    and DeviceInfo, publishes the samples of its controller on its
//    simulation (sim_session.hpp: SPINDLEs and ULRRs alternately) every 1 ms, and
//    ends with BLOCK_END + STOP. The publishers run on the same 2 cores as
//    the recorder: their CPU is reported so the reader can see who used it.
//    After the run the recorder is stopped with SIGTERM (drain + commit) and
//    the database is read: samples stored, lost (sequence gaps the recorder
//    recorded), dropped by the recorder's queue, and samples published but
//    neither stored nor recorded as lost (would be a silent loss).
// Counters: published = written by the publishers (DataWriter::write true);
// received = recorder_runs.samples_received; stored = sessions.samples_recorded.
// CPU: publisher processes' own getrusage over the publishing window; the
// recorder's /proc/PID/stat utime+stime over the same window (start of the
// first publisher to the end of the last).
#include <fcntl.h>
#include <malloc.h>
#include <poll.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clinic/recording/sqlite_store.hpp"
#include "devicePubSubTypes.h"
#include "tests/bench/sim_session.hpp"
#include "services/dds/dds.hpp"
#include "services/device/state_batcher.hpp"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"

using namespace rehab;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr double kPi = 3.141592653589793;

double seconds_since(clk::time_point t0) { return std::chrono::duration<double>(clk::now() - t0).count(); }

double self_cpu_s() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

// utime + stime of another process (all threads), from /proc.
double proc_cpu_s(pid_t pid) {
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

std::string device_name(int i) {
  char b[32];
  std::snprintf(b, sizeof b, "bench-dev-%03d", i);
  return b;
}
std::string session_name(int i) { return "S-" + device_name(i); }

std::int64_t utc_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
std::int64_t mono_now_ns() {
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
msg::DeviceModel model_of(int device) { return device % 2 ? msg::DEVICE_MODEL_ULRR : msg::DEVICE_MODEL_SPINDLE; }

// SPINDLE's pose as the recorder stores it (services/recorder/convert.cpp).
recording::Axes spindle_task(double x, double y, double phi) {
  const double s = std::hypot(x, y);
  if (s < 1e-12) return {-y, x, phi};
  const double psi = std::asin(std::min(1.0, s));
  return {-y * psi / s, x * psi / s, phi};
}

// Sample seq of a device: the trace from the device's offset, stamped as a
// device does (monotonic: the cycle's scheduled time; UTC: read now).
void fill_sample(control::StateSample& c, const Traces& traces, std::uint64_t seq, int device,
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

msg::SessionEvent session_event(int device, msg::SessionEventKind k, std::uint64_t ev_seq, std::uint64_t state_seq) {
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

// ---------------------------------------------------------------- publisher

// Child process: devices [first, first + count). Protocol on stdout/stdin:
// prints "READY" once every writer matched the recorder, waits for one byte
// on stdin, publishes for `seconds`, prints "RESULT ..." and exits.
int publisher_main(int first, int count, double seconds, int batch) {
  // Before any DDS entity: the recorder's match wait does not include this.
  Traces traces;
  traces.spindle = bench::simulate_session(hardware::DeviceModel::kSpindle, 30.0, 11);
  traces.ulrr = bench::simulate_session(hardware::DeviceModel::kUlrr, 30.0, 12);
  if (traces.spindle.empty() || traces.ulrr.empty()) {
    std::fprintf(stderr, "publisher: the simulation produced no samples\n");
    return 5;
  }
  rehab::dds::ParticipantOptions po;
  po.name = "bench-publisher-" + std::to_string(first);
  auto part = rehab::dds::Participant::create(po);
  if (!part) {
    std::fprintf(stderr, "publisher: %s\n", part.error().message.c_str());
    return 5;
  }
  // As rehab-device: every writer of a device in its own partition
  // "device/<id>" (the recorder reads "device/*" and keeps a sample only
  // when its device id is its writer's partition), so each simulated device
  // has its own info, event and state writers.
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceInfoPubSubType>>> info_w;
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::SessionEventPubSubType>>> event_w;
  for (int d = 0; d < count; ++d) {
    const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_name(first + d))}};
    auto iw = (*part)->writer<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info", own);
    auto ew = (*part)->writer<msg::SessionEventPubSubType>(rehab::dds::topic::kSessionEvent, "session_event", own);
    if (!iw || !ew) {
      std::fprintf(stderr, "publisher: %s\n", !iw ? iw.error().message.c_str() : ew.error().message.c_str());
      return 5;
    }
    info_w.push_back(std::move(*iw));
    event_w.push_back(std::move(*ew));
  }
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceStatePubSubType>>> state_w;
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceStateBatchPubSubType>>> batch_w;
  std::vector<device::StateBatcher> batchers;
  for (int d = 0; d < count; ++d) {
    const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_name(first + d))}};
    if (batch == 1) {
      auto w = (*part)->writer<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
      if (!w) {
        std::fprintf(stderr, "publisher: %s\n", w.error().message.c_str());
        return 5;
      }
      state_w.push_back(std::move(*w));
      continue;
    }
    auto w = (*part)->writer<msg::DeviceStateBatchPubSubType>(rehab::dds::topic::kDeviceStateBatch, "device_state_batch",
                                                              own);
    auto b = device::StateBatcher::create(device_name(first + d), model_of(first + d),
                                          device::StateBatchOptions{static_cast<std::size_t>(batch)});  // rehab-device's age limit
    if (!w || !b) {
      std::fprintf(stderr, "publisher: %s\n", !w ? w.error().message.c_str() : b.error().message.c_str());
      return 5;
    }
    batch_w.push_back(std::move(*w));
    batchers.push_back(std::move(*b));
  }
  const auto match_deadline = clk::now() + 60s;
  auto remaining = [&] { return std::chrono::duration_cast<std::chrono::milliseconds>(match_deadline - clk::now()); };
  for (int d = 0; d < count; ++d) {
    const auto k = static_cast<std::size_t>(d);
    if (!info_w[k]->wait_matched(1, remaining()) || !event_w[k]->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: the recorder's info / event readers did not match in 60 s\n");
      return 6;
    }
  }
  for (auto& w : state_w) {
    if (!w->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: a device_state writer did not match the recorder in 60 s\n");
      return 6;
    }
  }
  for (auto& w : batch_w) {
    if (!w->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: a device_state_batch writer did not match the recorder in 60 s\n");
      return 6;
    }
  }
  std::printf("READY\n");
  std::fflush(stdout);
  char go = 0;
  if (read(STDIN_FILENO, &go, 1) != 1) return 7;

  std::uint64_t ev_seq = 1;
  for (int d = 0; d < count; ++d) {
    msg::DeviceInfo info;
    info.device_id(device_name(first + d));
    info.model(model_of(first + d));
    info.serial("bench");
    info.hardware_backend("sim");
    info.control_rate_hz(1000.0);
    info.state_rate_hz(1000.0);
    const auto k = static_cast<std::size_t>(d);
    info_w[k]->write(info);
    event_w[k]->write(session_event(first + d, msg::SESSION_EVENT_START, ev_seq++, 0));
    event_w[k]->write(session_event(first + d, msg::SESSION_EVENT_BLOCK_START, ev_seq++, 1));
  }
  std::vector<msg::DeviceState> states(static_cast<std::size_t>(count));
  for (int d = 0; d < count; ++d) {
    auto& s = states[static_cast<std::size_t>(d)];
    s.device_id(device_name(first + d));
    s.session_id(session_name(first + d));
    s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
    s.safety(msg::SAFETY_OK);
    s.active_fault(msg::FAULT_NONE);
  }

  const auto ticks = static_cast<std::uint64_t>(std::llround(seconds * 1000.0));
  std::uint64_t published = 0, failed = 0, skipped_ticks = 0, late_ticks = 0;
  double max_late_ms = 0;
  const double c0 = self_cpu_s();
  const auto t0 = clk::now();
  const std::int64_t mono_t0 = mono_now_ns();
  auto next = t0;
  std::uint64_t seq = 0;
  std::uint64_t messages = 0;
  control::StateSample sample;
  std::vector<std::string> sessions;
  for (int d = 0; d < count; ++d) sessions.push_back(session_name(first + d));
  // A batch counts as published sample by sample when write() accepted it.
  std::size_t emitting = 0;  // the device whose batcher is emitting
  auto emit = [&](const msg::DeviceStateBatch& b) {
    ++messages;
    if (batch_w[emitting]->write(b)) {
      published += b.samples().size();
    } else {
      failed += b.samples().size();
    }
  };
  for (std::uint64_t tick = 0; tick < ticks; ++tick) {
    // Like a device's loop, a late tick is caught up (the samples are sent
    // in a burst) unless the publisher is more than 200 ms behind: then the
    // ticks are skipped (counted: this machine could not generate the load).
    const auto now = clk::now();
    const double late_ms = std::chrono::duration<double, std::milli>(now - next).count();
    max_late_ms = std::max(max_late_ms, late_ms);
    if (late_ms > 1.0) ++late_ticks;
    if (late_ms > 200.0) {
      const auto skip = static_cast<std::uint64_t>(late_ms);
      skipped_ticks += std::min(skip, ticks - tick);
      tick += skip;
      next += std::chrono::milliseconds(skip);
      if (tick >= ticks) break;
    }
    ++seq;  // one sequence number per tick and device: a skipped tick is not a lost sample
    for (int d = 0; d < count; ++d) {
      const auto k = static_cast<std::size_t>(d);
      auto& s = states[k];
      fill_sample(sample, traces, seq, first + d, mono_t0 + static_cast<std::int64_t>(tick) * 1'000'000);
      if (batch == 1) {
        device::to_device_state(sample, s);
        ++messages;
        if (state_w[k]->write(s)) {
          ++published;
        } else {
          ++failed;
        }
        continue;
      }
      emitting = k;
      batchers[k].add(sample, sessions[k], emit);
      (void)batchers[k].flush_due(mono_now_ns(), emit);
    }
    next += 1ms;
    std::this_thread::sleep_until(next);
  }
  for (std::size_t k = 0; k < batchers.size(); ++k) {  // the partial batches
    emitting = k;
    (void)batchers[k].flush(emit);
  }
  const double wall = seconds_since(t0), cpu = self_cpu_s() - c0;
  for (int d = 0; d < count; ++d) {
    event_w[static_cast<std::size_t>(d)]->write(session_event(first + d, msg::SESSION_EVENT_BLOCK_END, ev_seq++, seq));
    event_w[static_cast<std::size_t>(d)]->write(session_event(first + d, msg::SESSION_EVENT_STOP, ev_seq++, seq));
  }
  // Reliable delivery of the tail before the writers go away: 10 s for all
  // writers together (an overloaded reader would otherwise hold each for 10 s).
  std::uint64_t unacked_writers = 0;
  const auto ack_deadline = clk::now() + 10s;
  auto ack_wait = [&](auto& w) {
    const auto left = std::max<long long>(
        0, std::chrono::duration_cast<std::chrono::milliseconds>(ack_deadline - clk::now()).count());
    return w->native()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
               static_cast<int32_t>(left / 1000), static_cast<uint32_t>((left % 1000) * 1'000'000))) ==
           eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK;
  };
  for (auto& w : event_w) (void)ack_wait(w);  // the STOP events first: they close the sessions
  for (auto& w : state_w) unacked_writers += ack_wait(w) ? 0 : 1;
  for (auto& w : batch_w) unacked_writers += ack_wait(w) ? 0 : 1;
  std::printf("RESULT published=%llu failed=%llu messages=%llu skipped_ticks=%llu late_ticks=%llu max_late_ms=%.1f "
              "cpu_s=%.3f wall_s=%.3f unacked_writers=%llu\n",
              static_cast<unsigned long long>(published), static_cast<unsigned long long>(failed),
              static_cast<unsigned long long>(messages),
              static_cast<unsigned long long>(skipped_ticks), static_cast<unsigned long long>(late_ticks), max_late_ms,
              cpu, wall, static_cast<unsigned long long>(unacked_writers));
  std::fflush(stdout);
  return 0;
}

// ---------------------------------------------------------------- baseline

struct Baseline {
  double rows_per_s = 0, cpu_us_per_row = 0, bytes_per_row = 0;
  std::size_t rows = 0;
};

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

bool exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::fprintf(stderr, "bench: %s: %s\n", sql, err ? err : "?");
    sqlite3_free(err);
    return false;
  }
  return true;
}

// The recorder's own schema and INSERT (clinic/recording/sqlite_store.cpp),
// rows prepared in memory: what SQLite alone can do on this disk.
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
      recording::SessionRecord r;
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

// The recorder's store alone, from memory: SessionStore::write of the
// simulated devices' samples (the publishers' traces), one commit per 50
// samples of each device (the recorder's 50 ms at 1 kHz), in either format.
struct StoreBaseline {
  double cpu_us_per_sample = 0, bytes_per_device_hour = 0;
  std::size_t samples = 0;
};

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
    recording::SessionRecord r;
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
  std::vector<recording::WriteBatch> commits;
  for (std::size_t from = 0; from < per_device; from += 50) {
    recording::WriteBatch c;
    for (std::size_t i = from; i < std::min(per_device, from + 50); ++i) {
      for (int d = 0; d < devices; ++d) {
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

// ---------------------------------------------------------------- one run

struct Child {
  pid_t pid = -1;
  int to_child = -1, from_child = -1;
  std::string out;  // everything read from its stdout
};

Child spawn(const std::vector<std::string>& argv, const std::string& stderr_file) {
  int in_pipe[2], out_pipe[2];
  if (pipe(in_pipe) != 0 || pipe(out_pipe) != 0) return {};
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(in_pipe[0], STDIN_FILENO);
    dup2(out_pipe[1], STDOUT_FILENO);
    const int fd = open(stderr_file.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) dup2(fd, STDERR_FILENO);
    close(in_pipe[1]);
    close(out_pipe[0]);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  close(in_pipe[0]);
  close(out_pipe[1]);
  Child c;
  c.pid = pid;
  c.to_child = in_pipe[1];
  c.from_child = out_pipe[0];
  return c;
}

// Reads from the children's stdout until each has printed `token` (or timeout).
bool wait_for(std::vector<Child>& cs, const std::string& token, std::chrono::seconds timeout) {
  const auto until = clk::now() + timeout;
  for (auto& c : cs) {
    while (c.out.find(token) == std::string::npos) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - clk::now()).count();
      if (left <= 0) return false;
      pollfd p{c.from_child, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(std::min<long long>(left, 1000))) <= 0) continue;
      char buf[512];
      const auto n = read(c.from_child, buf, sizeof buf);
      if (n <= 0) return false;  // exited
      c.out.append(buf, static_cast<std::size_t>(n));
    }
  }
  return true;
}

unsigned long long field(const std::string& s, const std::string& key) {
  const auto p = s.find(key + "=");
  return p == std::string::npos ? 0 : std::strtoull(s.c_str() + p + key.size() + 1, nullptr, 10);
}
double field_d(const std::string& s, const std::string& key) {
  const auto p = s.find(key + "=");
  return p == std::string::npos ? 0 : std::strtod(s.c_str() + p + key.size() + 1, nullptr);
}

struct RunResult {
  int devices = 0, publishers = 0;
  std::string format;
  bool ok = false;
  std::string error;
  double window_s = 0;
  unsigned long long offered = 0, published = 0, failed = 0, skipped = 0, late_ticks = 0, messages = 0;
  double max_late_ms = 0;
  unsigned long long received = 0, stored = 0, lost = 0, gaps = 0, dropped = 0, idle = 0, sessions = 0;
  long long unaccounted = 0;  // published - stored - lost: neither stored nor recorded as a gap
  double pub_cpu_s = 0, rec_cpu_s = 0, rec_total_cpu_s = 0;
  long rec_peak_rss_kb = 0;              // getrusage ru_maxrss of the recorder process
  unsigned long long queue_high_water = 0;  // the recorder's queue, from its last log line
  double bytes_per_device_hour = 0;
};

long long query_int(sqlite3* db, const char* sql) {
  sqlite3_stmt* q = nullptr;
  long long v = -1;
  if (sqlite3_prepare_v2(db, sql, -1, &q, nullptr) == SQLITE_OK && sqlite3_step(q) == SQLITE_ROW)
    v = sqlite3_column_int64(q, 0);
  sqlite3_finalize(q);
  return v;
}

// The recorder's last "queue high water N" in its log (0 when absent).
unsigned long long queue_high_water_from_log(const std::string& log) {
  std::ifstream in(log);
  std::string line;
  unsigned long long v = 0;
  while (std::getline(in, line)) {
    const auto p = line.find("queue high water ");
    if (p != std::string::npos) v = std::strtoull(line.c_str() + p + 17, nullptr, 10);
  }
  return v;
}

RunResult run_point(const std::string& self, const std::string& recorder, const std::string& dir, int devices,
                    int max_publishers, double seconds, double settle_s, std::uint64_t empty_bytes, int batch,
                    const std::string& format) {
  RunResult r;
  r.devices = devices;
  r.format = format;
  r.publishers = std::min(max_publishers, devices);
  const std::string db = dir + "/ingest-" + std::to_string(devices) + "-" + format + ".db";
  const std::string log = dir + "/ingest-" + std::to_string(devices) + "-" + format + ".log";
  std::filesystem::remove(db);
  std::filesystem::remove(db + "-wal");
  std::filesystem::remove(db + "-shm");
  std::vector<std::string> rec_args{recorder, "--db", db, "--stats-s", "5", "--sample-format", format};
  if (batch == 1) rec_args.push_back("--per-sample-state");
  std::vector<Child> rec{spawn(rec_args, log)};
  if (rec[0].pid < 0) {
    r.error = "cannot start " + recorder;
    return r;
  }
  std::vector<Child> pubs;
  for (int k = 0; k < r.publishers; ++k) {
    const int first = devices * k / r.publishers, last = devices * (k + 1) / r.publishers;
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.3f", seconds);
    pubs.push_back(spawn({self, "--publish", "--first", std::to_string(first), "--count", std::to_string(last - first),
                          "--seconds", secs, "--batch", std::to_string(batch)},
                         log));
  }
  auto kill_all = [&] {
    for (auto& c : pubs) kill(c.pid, SIGKILL);
    kill(rec[0].pid, SIGTERM);
    for (auto& c : pubs) waitpid(c.pid, nullptr, 0);
    waitpid(rec[0].pid, nullptr, 0);
  };
  if (!wait_for(pubs, "READY", 120s)) {
    r.error = "publishers did not match the recorder (see " + log + ")";
    kill_all();
    return r;
  }
  // A writer that sees the recorder's reader is not yet seen by it: until
  // the reader has matched the writer too, samples are lost silently (and
  // the recorder cannot count them: the session's sequence starts at its
  // first sample). Give the reader side time to match before publishing.
  std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
  const double rec_c0 = proc_cpu_s(rec[0].pid);
  const auto t0 = clk::now();
  for (auto& c : pubs) {
    if (write(c.to_child, "g", 1) != 1) r.error = "cannot start a publisher";
  }
  const bool done = wait_for(pubs, "RESULT", std::chrono::seconds(static_cast<long long>(seconds) + 120));
  r.window_s = seconds_since(t0);
  // The window ends when the last publisher has its tail acknowledged: the
  // recorder has received everything by then (and queued it).
  r.rec_cpu_s = proc_cpu_s(rec[0].pid) - rec_c0;
  for (auto& c : pubs) {
    const auto line = c.out.substr(c.out.find("RESULT") == std::string::npos ? c.out.size() : c.out.find("RESULT"));
    r.published += field(line, "published");
    r.failed += field(line, "failed");
    r.messages += field(line, "messages");
    r.skipped += field(line, "skipped_ticks") * 1;
    r.late_ticks += field(line, "late_ticks");
    r.max_late_ms = std::max(r.max_late_ms, field_d(line, "max_late_ms"));
    r.pub_cpu_s += field_d(line, "cpu_s");
  }
  for (auto& c : pubs) {
    int st = 0;
    waitpid(c.pid, &st, 0);
    close(c.to_child);
    close(c.from_child);
  }
  if (!done) {
    r.error = "a publisher did not finish (see " + log + ")";
    kill(rec[0].pid, SIGTERM);
    waitpid(rec[0].pid, nullptr, 0);
    return r;
  }
  // Let the recorder commit what it has queued, then stop it cleanly.
  std::this_thread::sleep_for(1s);
  kill(rec[0].pid, SIGTERM);
  int st = 0;
  rusage ru{};
  wait4(rec[0].pid, &st, 0, &ru);
  close(rec[0].to_child);
  close(rec[0].from_child);
  r.rec_total_cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                      1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  r.rec_peak_rss_kb = ru.ru_maxrss;
  r.queue_high_water = queue_high_water_from_log(log);
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
    r.error = "rehab-recorder exited with status " + std::to_string(st) + " (see " + log + ")";
    return r;
  }
  r.offered = 0;
  const auto per_device_ticks = static_cast<unsigned long long>(std::llround(seconds * 1000.0));
  r.offered = per_device_ticks * static_cast<unsigned long long>(devices);
  sqlite3* h = nullptr;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    r.error = "cannot open " + db;
    return r;
  }
  r.sessions = static_cast<unsigned long long>(query_int(h, "SELECT count(*) FROM sessions"));
  r.stored = static_cast<unsigned long long>(query_int(h, "SELECT coalesce(sum(samples_recorded),0) FROM sessions"));
  r.lost = static_cast<unsigned long long>(query_int(h, "SELECT coalesce(sum(samples_lost),0) FROM sessions"));
  r.gaps = static_cast<unsigned long long>(query_int(h, "SELECT count(*) FROM gaps"));
  r.received = static_cast<unsigned long long>(query_int(h, "SELECT coalesce(sum(samples_received),0) FROM recorder_runs"));
  r.dropped = static_cast<unsigned long long>(query_int(h, "SELECT coalesce(sum(samples_dropped),0) FROM recorder_runs"));
  r.idle = static_cast<unsigned long long>(query_int(h, "SELECT coalesce(sum(samples_idle),0) FROM recorder_runs"));
  sqlite3_close(h);
  r.unaccounted = static_cast<long long>(r.published) - static_cast<long long>(r.stored) - static_cast<long long>(r.lost);
  const auto bytes = db_bytes_after_checkpoint(db);
  if (r.stored > 0 && bytes > empty_bytes) {
    // Per sample stored (state rows + their share of index and the session's
    // other rows), scaled to one device at 1 kHz for an hour.
    r.bytes_per_device_hour = static_cast<double>(bytes - empty_bytes) / static_cast<double>(r.stored) * 3.6e6;
  }
  r.ok = true;
  return r;
}

std::vector<int> parse_list(const std::string& s) {
  std::vector<int> v;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) v.push_back(std::stoi(item));
  }
  return v;
}

void usage() {
  std::fprintf(stderr,
               "usage: bench_recorder_ingest [--devices 1,10,25,50,100] [--seconds 60] [--publishers K] [--batch 1..64]\n"
               "                             [--recorder PATH] [--dir DIR] [--baseline-rows N] [--keep]\n"
               "                             [--formats rows,blocks]   (each device count with each storage format)\n"
               "                             [--settle-s S] [--require-zero-loss]   (exit 3 unless every published sample is stored)\n"
               "       (DDS: run inside deploy/netns-exec)\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (!args.empty() && args[0] == "--publish") {
    int first = 0, count = 1, batch = 10;
    double seconds = 5;
    for (std::size_t i = 1; i + 1 < args.size(); i += 2) {
      if (args[i] == "--first") first = std::stoi(args[i + 1]);
      else if (args[i] == "--count") count = std::stoi(args[i + 1]);
      else if (args[i] == "--seconds") seconds = std::stod(args[i + 1]);
      else if (args[i] == "--batch") batch = std::stoi(args[i + 1]);
    }
    return publisher_main(first, count, seconds, batch);
  }
  std::string device_list = "1,10,25,50,100";
  double seconds = 60;
  int publishers = 2;
  int batch = static_cast<int>(device::StateBatchOptions{}.max_samples);  // rehab-device's --state-batch
  std::string self = std::filesystem::canonical("/proc/self/exe").string();
  std::string recorder = (std::filesystem::path(self).parent_path().parent_path() / "bin" / "rehab-recorder").string();
  std::string dir = (std::filesystem::temp_directory_path() / ("bench-ingest-" + std::to_string(getpid()))).string();
  std::size_t baseline_rows = 1'000'000;
  std::string format_list = "rows,blocks";
  bool keep = false, require_zero_loss = false;
  double settle_s = 3;
  try {
    for (std::size_t i = 0; i < args.size(); ++i) {
      const auto& a = args[i];
      auto next = [&]() -> const std::string& {
        if (i + 1 >= args.size()) throw std::invalid_argument(a + " needs a value");
        return args[++i];
      };
      if (a == "--devices") device_list = next();
      else if (a == "--seconds") seconds = std::stod(next());
      else if (a == "--publishers") publishers = std::stoi(next());
      else if (a == "--batch") batch = std::stoi(next());
      else if (a == "--recorder") recorder = next();
      else if (a == "--dir") dir = next();
      else if (a == "--baseline-rows") baseline_rows = std::stoull(next());
      else if (a == "--formats") format_list = next();
      else if (a == "--keep") keep = true;
      else if (a == "--settle-s") settle_s = std::stod(next());
      else if (a == "--require-zero-loss") require_zero_loss = true;
      else throw std::invalid_argument("unknown option " + a);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_recorder_ingest: %s\n", e.what());
    usage();
    return 1;
  }
  const auto points = parse_list(device_list);
  std::vector<std::string> formats;
  {
    std::stringstream in(format_list);
    std::string f;
    while (std::getline(in, f, ',')) {
      if (f != "rows" && f != "blocks") {
        std::fprintf(stderr, "bench_recorder_ingest: --formats lists rows and/or blocks, not '%s'\n", f.c_str());
        return 1;
      }
      formats.push_back(f);
    }
  }
  if (batch < 1 || batch > static_cast<int>(device::kMaxStateBatchSamples)) {
    std::fprintf(stderr, "bench_recorder_ingest: --batch %d is outside 1..64 samples per message\n", batch);
    return 1;
  }
  if (points.empty() || seconds <= 0 || publishers < 1 ||
      std::any_of(points.begin(), points.end(), [](int n) { return n < 1 || n > 250; })) {
    std::fprintf(stderr, "bench_recorder_ingest: --devices must list 1..250 (reader resource limit 256 instances), "
                         "--seconds > 0, --publishers >= 1\n");
    return 1;
  }
  if (!std::filesystem::exists(recorder)) {
    std::fprintf(stderr, "bench_recorder_ingest: %s not found (--recorder PATH)\n", recorder.c_str());
    return 1;
  }
  if (std::getenv("REHAB_IN_NETNS") == nullptr) {
    std::fprintf(stderr, "bench_recorder_ingest: run inside deploy/netns-exec (DDS traffic must stay private)\n");
    return 1;
  }
  std::filesystem::create_directories(dir);
  double load[3] = {0, 0, 0};
  getloadavg(load, 3);
  std::printf("bench_recorder_ingest: %s devices x 1 kHz for %.0f s, %s, up to %d publisher processes, %ld CPUs, "
              "load average %.2f %.2f %.2f, dir %s\n",
              device_list.c_str(), seconds,
              batch == 1 ? "per-sample DeviceState (--batch 1)"
                         : ("DeviceStateBatch of " + std::to_string(batch) + " samples").c_str(),
              publishers, sysconf(_SC_NPROCESSORS_ONLN), load[0], load[1], load[2], dir.c_str());

  const std::uint64_t empty_bytes = empty_db_bytes(dir + "/empty.db");
  const auto base = plain_sqlite(dir + "/baseline.db", 100, baseline_rows, 5000);
  std::printf("baseline, plain SQLite from memory: %zu rows, 5000-row transactions: %.0f rows/s, %.2f us CPU/row, "
              "%.1f bytes/row = %.2f GB per device-hour\n",
              base.rows, base.rows_per_s, base.cpu_us_per_row, base.bytes_per_row, base.bytes_per_row * 3.6e6 / 1e9);
  std::fflush(stdout);

  // The store alone, from memory, on the simulated devices' samples: each format.
  {
    Traces traces;
    traces.spindle = bench::simulate_session(hardware::DeviceModel::kSpindle, 30.0, 11);
    traces.ulrr = bench::simulate_session(hardware::DeviceModel::kUlrr, 30.0, 12);
    for (const auto& f : formats) {
      const auto fmt = f == "rows" ? recording::SampleFormat::kRows : recording::SampleFormat::kBlocks;
      const auto b = store_baseline(dir + "/store-" + f + ".db", traces, 100, baseline_rows, fmt);
      std::printf("store from memory, %s: %zu samples of 100 simulated devices, commits of 50 per device: %.2f us "
                  "CPU/sample, %.1f MB per device-hour\n",
                  f.c_str(), b.samples, b.cpu_us_per_sample, b.bytes_per_device_hour / 1e6);
      std::fflush(stdout);
    }
  }
  // The baselines' memory back to the system: each recorder is forked from
  // this process, and its peak RSS would count pages it inherited.
  malloc_trim(0);
  std::vector<RunResult> results;
  for (int n : points) for (const auto& format : formats) {
    auto r = run_point(self, recorder, dir, n, publishers, seconds, settle_s, empty_bytes, batch, format);
    if (!r.ok) std::printf("N=%d %s: %s\n", n, format.c_str(), r.error.c_str());
    else
      std::printf("N=%d %s: published %llu of %llu (failed %llu, skipped %llu ticks), stored %llu, lost %llu in %llu gaps, "
                  "recorder dropped %llu (queue high water %llu), unaccounted %lld; %llu messages; CPU publishers "
                  "%.1f s, recorder %.1f s in %.1f s, recorder peak RSS %.0f MB\n",
                  n, format.c_str(), r.published, r.offered, r.failed, r.skipped, r.stored, r.lost, r.gaps, r.dropped,
                  r.queue_high_water, r.unaccounted, r.messages, r.pub_cpu_s, r.rec_cpu_s, r.window_s,
                  static_cast<double>(r.rec_peak_rss_kb) / 1024.0);
    std::fflush(stdout);
    results.push_back(r);
  }

  std::printf("\n| devices | format | batch | publishers | offered/s | published | stored | lost (gaps) | recorder dropped "
              "(queue max) | unaccounted | stored/s | %% of SQLite ceiling | CPU publishers | CPU recorder | recorder "
              "us/sample | recorder peak RSS | GB per device-hour |\n"
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : results) {
    if (!r.ok) {
      std::printf("| %d | %s | %d | failed: %s |\n", r.devices, r.format.c_str(), r.publishers, r.error.c_str());
      continue;
    }
    const double stored_rate = static_cast<double>(r.stored) / seconds;
    std::printf("| %d | %s | %d | %d | %d | %llu | %llu | %llu (%llu) | %llu (%llu) | %lld | %.0f | %.1f %% | %.0f %% of a "
                "core | %.0f %% of a core | %.1f | %.0f MB | %.3f |\n",
                r.devices, r.format.c_str(), batch, r.publishers, r.devices * 1000, r.published, r.stored, r.lost, r.gaps, r.dropped,
                r.queue_high_water, r.unaccounted, stored_rate, base.rows_per_s > 0 ? 100.0 * stored_rate / base.rows_per_s : 0.0,
                100.0 * r.pub_cpu_s / seconds, 100.0 * r.rec_cpu_s / r.window_s,
                r.stored ? r.rec_cpu_s / static_cast<double>(r.stored) * 1e6 : 0.0,
                static_cast<double>(r.rec_peak_rss_kb) / 1024.0, r.bytes_per_device_hour / 1e9);
  }
  std::printf("baseline (plain SQLite, same rows and schema, from memory): %.0f rows/s, %.2f us CPU/row\n",
              base.rows_per_s, base.cpu_us_per_row);
  getloadavg(load, 3);
  std::printf("load average at the end: %.2f %.2f %.2f\n", load[0], load[1], load[2]);
  const bool all_ok = std::all_of(results.begin(), results.end(), [](const RunResult& r) { return r.ok; });
  if (!keep && all_ok) {  // a failed run keeps its logs and databases
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  if (!all_ok) return 2;
  if (require_zero_loss) {
    for (const auto& r : results) {
      if (r.published == 0 || r.failed != 0 || r.stored != r.published || r.lost != 0 || r.dropped != 0 ||
          r.sessions != static_cast<unsigned long long>(r.devices)) {
        std::printf("N=%d: not every published sample was stored (zero loss required)\n", r.devices);
        return 3;
      }
    }
  }
  return 0;
}
