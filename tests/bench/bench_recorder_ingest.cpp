// bench_recorder_ingest: N simulated devices publishing their full state at
// 1 kHz over DDS into one rehab-recorder process.
// DDS code: run only inside deploy/netns-exec (tests/bench/run_bench_recorder_ingest.sh).
//
//   bench_recorder_ingest [--devices 1,10,25,50,100] [--seconds 60] [--publishers K]
//                         [--batch 40] [--recorder PATH] [--dir DIR] [--baseline-rows N]
//                         [--keep] [--settle-s 3] [--require-zero-loss] [--formats rows,blocks]
//                         [--pg URI [--recorders R]] [--builds LABEL=PATH,...]
//
// --batch N (2..64, default rehab-device's: 40): each device publishes DeviceStateBatch
// messages of N samples on rehab/device_state_batch through the device
// service's own StateBatcher (device/service/state_batcher.hpp), as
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
// 3. --pg URI: also the PostgreSQL insert ceiling (PgStore::write from
//    memory, commits of 50 per device, by 1 and by 2 group writers in
//    parallel), and the points record into PostgreSQL (a site of their own
//    per point); --recorders R > 1 starts R rehab-recorder --share-devices,
//    which divide the devices (each receives them all over DDS).
// Counters: published = written by the publishers (DataWriter::write true);
// received = recorder_runs.samples_received; stored = sessions.samples_recorded.
// CPU: publisher processes' own getrusage over the publishing window; the
// recorder's /proc/PID/stat utime+stime over the same window (start of the
// first publisher to the end of the last), and of that its summariser thread
// (rec-summaries: the metrics of the sessions, which all end at the window's
// end), both inside the window and to its end (until it sleeps again).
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

#include <pqxx/pqxx>

#include "clinic/recording/pg_store.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "devicePubSubTypes.h"
#include "tests/bench/sim_session.hpp"
#include "device/dds/dds.hpp"
#include "device/service/state_batcher.hpp"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"
#include "tests/bench/ingest_common.hpp"

using namespace rehab;
using namespace rehab::bench::ingest;
using namespace std::chrono_literals;

namespace {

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
  std::string build;    // the rehab-recorder's label (--builds)
  double load_avg = 0;  // 1-minute load average at the end of the point
  bool ok = false;
  std::string error;
  double window_s = 0;
  unsigned long long offered = 0, published = 0, failed = 0, skipped = 0, late_ticks = 0, messages = 0;
  double max_late_ms = 0;
  unsigned long long received = 0, stored = 0, lost = 0, gaps = 0, dropped = 0, idle = 0, sessions = 0;
  long long unaccounted = 0;  // published - stored - lost: neither stored nor recorded as a gap
  double pub_cpu_s = 0, rec_cpu_s = 0, rec_total_cpu_s = 0;
  // Of rec_cpu_s, the summariser thread's (rec-summaries: the metrics of the
  // blocks and sessions that ended, which here all end at the window's end);
  // negative when the recorder does not name its threads.
  double rec_summaries_cpu_s = -1;
  double rec_summaries_total_cpu_s = -1;  // the summaries of every session of the point, window or not
  long rec_peak_rss_kb = 0;              // getrusage ru_maxrss of the recorder process
  unsigned long long queue_high_water = 0;  // the recorder's queue, from its last log line
  double bytes_per_device_hour = 0;
  int recorders = 1;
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

std::string with_site(const std::string& uri, const std::string& site) {
  return uri + (uri.find('?') == std::string::npos ? "?" : "&") + "site=" + site;
}

// The PostgreSQL insert ceiling: PgStore::write of the simulated devices'
// samples from memory, commits of 50 per device, by `writers` group members
// in parallel (each its share of the devices, as --share-devices recorders
// write), on a fresh site. Wall-clock samples/s and this process's CPU.
struct PgCeiling {
  double samples_per_s = 0, cpu_us_per_sample = 0;
  std::size_t samples = 0;
  std::string error;
};
PgCeiling pg_ceiling(const std::string& uri, const Traces& traces, int devices, std::size_t samples, int writers,
                     recording::SampleFormat format) {
  PgCeiling out;
  const std::string site = "bench-ceiling-" + std::to_string(getpid()) + "-" + std::to_string(writers) + "-" +
                           (format == recording::SampleFormat::kRows ? "rows" : "blocks");
  const auto per_device = samples / static_cast<std::size_t>(devices);
  std::vector<std::unique_ptr<recording::PgStore>> stores;
  std::vector<std::vector<recording::WriteBatch>> commits;
  for (int w = 0; w < writers; ++w) {
    recording::PgOptions o;
    o.sample_format = format;
    o.group = recording::PgGroupOptions{"bench-writer-" + std::to_string(w), std::chrono::milliseconds(10000)};
    auto st = recording::PgStore::open(with_site(uri, site), o);
    if (!st) {
      out.error = st.error().message;
      return out;
    }
    const int first = devices * w / writers, count = devices * (w + 1) / writers - first;
    recording::WriteBatch wb;
    for (int d = first; d < first + count; ++d) {
      if (auto c = (*st)->group()->claim(device_name(d)); !c || !*c) {
        out.error = "cannot claim " + device_name(d);
        return out;
      }
      recording::DeviceInfoRecord info;
      info.device_id = device_name(d);
      info.model = model_of(d) == msg::DEVICE_MODEL_ULRR ? recording::DeviceModel::kUlrr : recording::DeviceModel::kSpindle;
      wb.device_infos.push_back(info);
      recording::RecordedSession rs;
      rs.key = {device_name(d), session_name(d)};
      rs.started_utc_ns = utc_now_ns();
      wb.sessions.push_back(rs);
    }
    if (auto w_st = (*st)->write(wb); !w_st) {
      out.error = w_st.error().message;
      return out;
    }
    stores.push_back(std::move(*st));
    commits.push_back(sample_commits(traces, first, count, per_device));
  }
  std::vector<std::string> errors(static_cast<std::size_t>(writers));
  const double c0 = self_cpu_s();
  const auto t0 = clk::now();
  std::vector<std::thread> threads;
  for (int w = 0; w < writers; ++w) {
    threads.emplace_back([&, w] {
      for (const auto& c : commits[static_cast<std::size_t>(w)]) {
        if (auto st = stores[static_cast<std::size_t>(w)]->write(c); !st) {
          errors[static_cast<std::size_t>(w)] = st.error().message;
          return;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  const double wall = seconds_since(t0);
  for (const auto& e : errors)
    if (!e.empty()) out.error = e;
  out.samples = per_device * static_cast<std::size_t>(devices);
  out.samples_per_s = static_cast<double>(out.samples) / wall;
  out.cpu_us_per_sample = (self_cpu_s() - c0) / static_cast<double>(out.samples) * 1e6;
  return out;
}

RunResult run_point(const std::string& self, const std::string& recorder, const std::string& label,
                    const std::string& dir, int devices, int max_publishers, double seconds, double settle_s,
                    std::uint64_t empty_bytes, int batch, const std::string& format, const std::string& pg,
                    int recorders) {
  RunResult r;
  r.devices = devices;
  r.format = format;
  r.build = label;
  r.recorders = recorders;
  r.publishers = std::min(max_publishers, devices);
  const std::string name = std::to_string(devices) + "-" + format + (label.empty() ? "" : "-" + label);
  const std::string db = pg.empty() ? dir + "/ingest-" + name + ".db"
                                    : with_site(pg, "bench-" + std::to_string(getpid()) + "-" + name + "-" +
                                                        std::to_string(recorders));
  const std::string log = dir + "/ingest-" + name + ".log";
  if (pg.empty()) {
    std::filesystem::remove(db);
    std::filesystem::remove(db + "-wal");
    std::filesystem::remove(db + "-shm");
  }
  std::vector<Child> rec;
  for (int k = 0; k < recorders; ++k) {
    std::vector<std::string> rec_args{recorder, "--db", db, "--stats-s", "5", "--sample-format", format};
    if (batch == 1) rec_args.push_back("--per-sample-state");
    if (recorders > 1) {
      rec_args.insert(rec_args.end(), {"--share-devices", "--recorder-id", "bench-rec-" + std::to_string(k)});
    }
    rec.push_back(spawn(rec_args, log));
    if (rec.back().pid < 0) {
      r.error = "cannot start " + recorder;
      return r;
    }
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
    for (auto& c : rec) kill(c.pid, SIGTERM);
    for (auto& c : pubs) waitpid(c.pid, nullptr, 0);
    for (auto& c : rec) waitpid(c.pid, nullptr, 0);
  };
  auto rec_cpu = [&] {
    double t = 0;
    for (auto& c : rec) t += proc_cpu_s(c.pid);
    return t;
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
  auto rec_summaries_cpu = [&] {
    double t = -1;
    for (auto& c : rec)
      if (const double s = proc_threads_cpu_s(c.pid, "rec-summaries"); s >= 0) t = std::max(t, 0.0) + s;
    return t;
  };
  const double rec_c0 = rec_cpu();
  const double rec_s0 = rec_summaries_cpu();
  const auto t0 = clk::now();
  for (auto& c : pubs) {
    if (write(c.to_child, "g", 1) != 1) r.error = "cannot start a publisher";
  }
  const bool done = wait_for(pubs, "RESULT", std::chrono::seconds(static_cast<long long>(seconds) + 120));
  r.window_s = seconds_since(t0);
  // The window ends when the last publisher has its tail acknowledged: the
  // recorder has received everything by then (and queued it).
  r.rec_cpu_s = rec_cpu() - rec_c0;
  if (const double s1 = rec_summaries_cpu(); s1 >= 0 && rec_s0 >= 0) r.rec_summaries_cpu_s = s1 - rec_s0;
  {
    double la[3] = {0, 0, 0};
    getloadavg(la, 3);
    r.load_avg = la[0];
  }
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
    for (auto& c : rec) kill(c.pid, SIGTERM);
    for (auto& c : rec) waitpid(c.pid, nullptr, 0);
    return r;
  }
  // Let the recorders commit what they have queued, then stop them cleanly.
  std::this_thread::sleep_for(1s);
  // All of the summaries of the sessions that ended (not only what fell into
  // the window): once their thread has used no CPU for a second and sleeps
  // (on a loaded machine a runnable thread can get no CPU for a second; at
  // most 120 s).
  if (r.rec_summaries_cpu_s >= 0) {
    double before = rec_summaries_cpu();
    for (int i = 0; i < 120; ++i) {
      std::this_thread::sleep_for(1s);
      const double now = rec_summaries_cpu();
      bool asleep = true;
      for (auto& c : rec) asleep = asleep && proc_threads_asleep(c.pid, "rec-summaries");
      if (now - before < 0.02 && asleep) break;
      before = now;
    }
    r.rec_summaries_total_cpu_s = before - rec_s0;
  }
  for (auto& c : rec) kill(c.pid, SIGTERM);
  for (auto& c : rec) {
    int st = 0;
    rusage ru{};
    wait4(c.pid, &st, 0, &ru);
    close(c.to_child);
    close(c.from_child);
    r.rec_total_cpu_s += static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    r.rec_peak_rss_kb = std::max(r.rec_peak_rss_kb, ru.ru_maxrss);
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
      r.error = "rehab-recorder exited with status " + std::to_string(st) + " (see " + log + ")";
      return r;
    }
  }
  r.queue_high_water = queue_high_water_from_log(log);
  r.offered = 0;
  const auto per_device_ticks = static_cast<unsigned long long>(std::llround(seconds * 1000.0));
  r.offered = per_device_ticks * static_cast<unsigned long long>(devices);
  if (!pg.empty()) {
    try {
      pqxx::connection c(pg);
      pqxx::nontransaction n(c);
      const std::string site = db.substr(db.rfind("site=") + 5);
      auto q = [&](const std::string& sql) {
        return static_cast<unsigned long long>(
            n.exec_params1("SELECT (" + sql + ")::bigint", site)[0].as<long long>(0));
      };
      const std::string s_ = "SELECT ", w = " FROM rehab_recording.";
      r.sessions = q(s_ + "count(*)" + w + "sessions WHERE site_id = $1");
      r.stored = q(s_ + "coalesce(sum(samples_recorded),0)" + w + "sessions WHERE site_id = $1");
      r.lost = q(s_ + "coalesce(sum(samples_lost),0)" + w + "sessions WHERE site_id = $1");
      r.gaps = q(s_ + "count(*)" + w + "gaps WHERE site_id = $1");
      r.received = q(s_ + "coalesce(sum(samples_received),0)" + w + "recorder_runs WHERE site_id = $1");
      r.dropped = q(s_ + "coalesce(sum(samples_dropped),0)" + w + "recorder_runs WHERE site_id = $1");
      r.idle = q(s_ + "coalesce(sum(samples_idle),0)" + w + "recorder_runs WHERE site_id = $1");
    } catch (const std::exception& e) {
      r.error = std::string("cannot read the results from PostgreSQL: ") + e.what();
      return r;
    }
    r.unaccounted =
        static_cast<long long>(r.published) - static_cast<long long>(r.stored) - static_cast<long long>(r.lost);
    r.ok = true;
    return r;
  }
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
               "                             [--pg URI [--recorders R]]   (PostgreSQL: its insert ceiling, and R recorders\n"
               "                              --share-devices on one site)\n"
               "                             [--builds LABEL=PATH,...]   (each point with each rehab-recorder, e.g. a\n"
               "                              baseline build beside this one; default: --recorder, unlabelled)\n"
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
  std::string pg;
  int recorders = 1;
  std::string build_list;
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
      else if (a == "--pg") pg = next();
      else if (a == "--recorders") recorders = std::stoi(next());
      else if (a == "--builds") build_list = next();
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
  if (recorders < 1 || recorders > 8 || (recorders > 1 && pg.empty())) {
    std::fprintf(stderr, "bench_recorder_ingest: --recorders is 1..8; more than one needs --pg URI (--share-devices)\n");
    return 1;
  }
  // (label, path): each point runs once per recorder build, in this order.
  std::vector<std::pair<std::string, std::string>> builds;
  if (build_list.empty()) builds.emplace_back("", recorder);
  {
    std::stringstream in(build_list);
    std::string item;
    while (std::getline(in, item, ',')) {
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0 || item.find_first_of("/ ") < eq) {
        std::fprintf(stderr, "bench_recorder_ingest: --builds lists LABEL=PATH items, not '%s'\n", item.c_str());
        return 1;
      }
      builds.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    }
  }
  for (const auto& b : builds) {
    if (!std::filesystem::exists(b.second)) {
      std::fprintf(stderr, "bench_recorder_ingest: %s not found (--recorder / --builds)\n", b.second.c_str());
      return 1;
    }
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
      if (!pg.empty()) {
        for (int w : {1, 2}) {
          const auto c = pg_ceiling(pg, traces, 100, baseline_rows, w, fmt);
          if (!c.error.empty())
            std::printf("PostgreSQL ceiling, %s, %d writer(s): failed: %s\n", f.c_str(), w, c.error.c_str());
          else
            std::printf("PostgreSQL ceiling, %s, %d writer(s) in parallel (group members, no site lock): %zu samples "
                        "of 100 simulated devices, commits of 50 per device: %.0f samples/s, %.2f us client CPU/sample\n",
                        f.c_str(), w, c.samples, c.samples_per_s, c.cpu_us_per_sample);
          std::fflush(stdout);
        }
      }
    }
  }
  // The baselines' memory back to the system: each recorder is forked from
  // this process, and its peak RSS would count pages it inherited.
  malloc_trim(0);
  std::vector<RunResult> results;
  for (int n : points) for (const auto& format : formats) for (const auto& [label, path] : builds) {
    auto r = run_point(self, path, label, dir, n, publishers, seconds, settle_s, empty_bytes, batch, format, pg,
                       recorders);
    const std::string what = format + (label.empty() ? "" : " " + label);
    if (r.ok && recorders > 1)
      std::printf("N=%d %s: %d recorders --share-devices on PostgreSQL: %.1f devices per recorder\n", n, what.c_str(),
                  recorders, static_cast<double>(n) / recorders);
    char summaries[64] = "not named";
    if (r.rec_summaries_cpu_s >= 0)
      std::snprintf(summaries, sizeof summaries, "%.1f s, all of them %.1f s", r.rec_summaries_cpu_s,
                    r.rec_summaries_total_cpu_s);
    if (!r.ok) std::printf("N=%d %s: %s\n", n, what.c_str(), r.error.c_str());
    else
      std::printf("N=%d %s: published %llu of %llu (failed %llu, skipped %llu ticks), stored %llu, lost %llu in %llu gaps, "
                  "recorder dropped %llu (queue high water %llu), unaccounted %lld; %llu messages; CPU publishers "
                  "%.1f s, recorder %.1f s in %.1f s (summaries %s), recorder peak RSS %.0f MB; load average %.1f\n",
                  n, what.c_str(), r.published, r.offered, r.failed, r.skipped, r.stored, r.lost, r.gaps, r.dropped,
                  r.queue_high_water, r.unaccounted, r.messages, r.pub_cpu_s, r.rec_cpu_s, r.window_s,
                  summaries,
                  static_cast<double>(r.rec_peak_rss_kb) / 1024.0, r.load_avg);
    std::fflush(stdout);
    results.push_back(r);
  }

  std::printf("\n| devices | format | recorder | load average | batch | publishers | offered/s | published | stored | lost (gaps) | recorder dropped "
              "(queue max) | unaccounted | stored/s | %% of SQLite ceiling | CPU publishers | CPU recorder | recorder "
              "us/sample | of which summaries | without summaries: CPU, us/sample | recorder peak RSS | GB per device-hour |\n"
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : results) {
    if (!r.ok) {
      std::printf("| %d | %s | %s | | %d | failed: %s |\n", r.devices, r.format.c_str(), r.build.c_str(), r.publishers,
                  r.error.c_str());
      continue;
    }
    const double stored_rate = static_cast<double>(r.stored) / seconds;
    // The summaries' share apart: all sessions end at the window's end here,
    // so how much of their metrics falls inside the window is a matter of
    // timing, and their cost per sample grows as the blocks get shorter.
    const double per_sample = r.stored ? 1e6 / static_cast<double>(r.stored) : 0.0;
    char summaries[64] = "n/a", rest[64] = "n/a";
    if (r.rec_summaries_cpu_s >= 0) {
      std::snprintf(summaries, sizeof summaries, "%.1f us/sample (all: %.1f)", r.rec_summaries_cpu_s * per_sample,
                    r.rec_summaries_total_cpu_s * per_sample);
      std::snprintf(rest, sizeof rest, "%.0f %% of a core, %.1f", 100.0 * (r.rec_cpu_s - r.rec_summaries_cpu_s) / r.window_s,
                    (r.rec_cpu_s - r.rec_summaries_cpu_s) * per_sample);
    }
    std::printf("| %d | %s | %s | %.1f | %d | %d | %d | %llu | %llu | %llu (%llu) | %llu (%llu) | %lld | %.0f | %.1f %% | %.0f %% of a "
                "core | %.0f %% of a core | %.1f | %s | %s | %.0f MB | %.3f |\n",
                r.devices, r.format.c_str(), r.build.c_str(), r.load_avg, batch, r.publishers, r.devices * 1000, r.published, r.stored, r.lost, r.gaps, r.dropped,
                r.queue_high_water, r.unaccounted, stored_rate, base.rows_per_s > 0 ? 100.0 * stored_rate / base.rows_per_s : 0.0,
                100.0 * r.pub_cpu_s / seconds, 100.0 * r.rec_cpu_s / r.window_s,
                r.stored ? r.rec_cpu_s / static_cast<double>(r.stored) * 1e6 : 0.0, summaries, rest,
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