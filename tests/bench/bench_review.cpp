// bench_review: rehab-review on a long session, per storage format.
//
//   bench_review [--minutes 30] [--models spindle,ulrr] [--formats blocks,rows]
//                [--review PATH] [--dir DIR] [--runs 3] [--keep]
//
// For each model and format: a site database with one session of that many
// minutes at 1 kHz, recorded through RecorderCore into SqliteStore directly
// (no DDS: the samples come from the device's controller on its simulation,
// tests/bench/sim_session.hpp, repeated; commits of 50 samples, the
// recorder's 50 ms at 1 kHz; six exercise blocks; summaries stored as the
// recorder's summariser does). Then, each timed as a whole process (wall
// and CPU, best of --runs):
//   rehab-review show S --json           stored summaries (the normal case)
//   rehab-review show S --json           no summaries: metrics from the samples
//   rehab-review report S --out F.html
//   rehab-review export S --csv F / --mcap F   and the file sizes per session hour
// and the database size per device-hour.
#include <sqlite3.h>
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "clinic/recording/recorder_core.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "clinic/recording/summaries.hpp"
#include "tests/bench/sim_session.hpp"

using namespace rehab;
using namespace rehab::recording;
using clk = std::chrono::steady_clock;

namespace {

constexpr std::int64_t kT0 = 1'760'000'000'000'000'000;

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) v.push_back(item);
  }
  return v;
}

// The controller's sample as the recorder stores it (clinic/recorder/convert.cpp).
StateSample to_record(const control::StateSample& c, bool spindle, const std::string& device, const std::string& session) {
  StateSample r;
  r.device_id.assign(device);
  r.session_id.assign(session);
  r.joint_position_si = c.joint_position_si;
  r.joint_velocity_si = c.joint_velocity_si;
  r.joint_effort_si = c.joint_effort_si;
  r.joint_reference_si = c.joint_reference_si;
  if (spindle) {
    const double s = std::hypot(c.pose_x, c.pose_y);
    const double psi = std::asin(std::min(1.0, s));
    r.task_position_si = s < 1e-12 ? Axes{-c.pose_y, c.pose_x, c.pose_phi_rad}
                                   : Axes{-c.pose_y * psi / s, c.pose_x * psi / s, c.pose_phi_rad};
    r.task_velocity_si = c.angular_velocity_rad_s;
  } else {
    r.task_position_si = c.position_m;
    r.task_velocity_si = c.linear_velocity_m_s;
  }
  r.task_reference_si = c.reference_task_si;
  r.force_N = c.force_N;
  r.torque_Nm = c.torque_Nm;
  r.mode = static_cast<std::int32_t>(c.mode);
  r.safety = static_cast<std::int32_t>(c.safety);
  r.active_fault = static_cast<std::int32_t>(c.active_fault);
  r.condition_number = c.condition_number;
  r.loop_overruns = c.loop_overruns;
  return r;
}

struct Db {
  std::string path, device, session;
  std::uint64_t samples = 0;
  double seconds = 0, bytes_per_device_hour = 0, write_cpu_us_per_sample = 0;
};

double cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::uint64_t db_bytes(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) == SQLITE_OK)
    sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  std::error_code ec;
  const auto n = std::filesystem::file_size(path, ec);
  return ec ? 0 : n;
}

bool record(Db& d, hardware::DeviceModel m, SampleFormat format, double minutes,
            const std::vector<control::StateSample>& trace) {
  SqliteOptions o;
  o.sample_format = format;
  std::filesystem::remove(d.path);
  auto opened = SqliteStore::open(d.path, o);
  if (!opened) {
    std::fprintf(stderr, "bench_review: %s\n", opened.error().message.c_str());
    return false;
  }
  auto& store = **opened;
  const std::uint64_t empty = db_bytes(d.path);
  RecorderCore core(store);
  const bool spindle = m == hardware::DeviceModel::kSpindle;
  std::uint64_t event_seq = 0;
  auto ev = [&](EventKind k, std::int64_t t, std::uint32_t block, std::uint64_t state_seq) {
    SessionEventRecord e;
    e.device_id = d.device;
    e.session_id = d.session;
    e.kind = k;
    e.t_utc_ns = t;
    e.event_sequence = ++event_seq;
    e.patient_id = "P-bench";
    e.prescription_id = "RX-bench";
    e.prescription_version = 1;
    e.block_index = block;
    e.mode = 2;
    e.state_sequence = state_seq;
    core.on_event(e);
  };
  double write_cpu = 0;
  auto commit = [&]() -> bool {
    const auto& b = core.prepare_batch();
    const double w0 = cpu_s();
    auto st = store.write(b);
    write_cpu += cpu_s() - w0;
    if (!st) {
      std::fprintf(stderr, "bench_review: %s\n", st.error().message.c_str());
      return false;
    }
    for (const auto& job : core.batch_written()) {
      auto s = store.session(job.key);
      if (!s || !*s) continue;
      auto sums = compute_summaries(store, **s, kT0);
      if (!sums) continue;
      WriteBatch w;
      w.summaries = std::move(*sums);
      if (!store.write(w)) return false;
    }
    return true;
  };
  DeviceInfoRecord info;
  info.device_id = d.device;
  info.model = spindle ? DeviceModel::kSpindle : DeviceModel::kUlrr;
  info.serial = "bench";
  core.on_device_info(info);
  d.samples = static_cast<std::uint64_t>(minutes * 60'000.0);
  const std::uint64_t per_block = d.samples / 6;
  ev(EventKind::kStart, kT0, 0, 0);
  std::uint32_t block = 0;
  ev(EventKind::kBlockStart, kT0, 0, 1);
  for (std::uint64_t i = 0; i < d.samples; ++i) {
    const auto t = kT0 + static_cast<std::int64_t>(i) * 1'000'000 + static_cast<std::int64_t>((i * 7919) % 40'000);
    if (i > 0 && i % per_block == 0 && block < 5) {
      ev(EventKind::kBlockEnd, t - 1, block, i);
      ++block;
      ev(EventKind::kBlockStart, t, block, i + 1);
    }
    auto s = to_record(trace[i % trace.size()], spindle, d.device, d.session);
    s.sequence = i + 1;
    s.cycle = i + 1;
    s.t_mono_ns = 5'000'000'000 + static_cast<std::int64_t>(i) * 1'000'000;
    s.t_utc_ns = t;
    s.block_index = block;
    core.on_sample(s);
    if ((i + 1) % 50 == 0 && !commit()) return false;
  }
  const auto t_end = kT0 + static_cast<std::int64_t>(d.samples) * 1'000'000;
  ev(EventKind::kBlockEnd, t_end, block, d.samples);
  ev(EventKind::kStop, t_end, block, d.samples);
  if (!commit()) return false;
  // The session's summary job comes after the late-sample grace: one more batch.
  if (!commit()) return false;
  d.write_cpu_us_per_sample = write_cpu / static_cast<double>(d.samples) * 1e6;
  d.seconds = static_cast<double>(d.samples) / 1000.0;
  opened->reset();
  d.bytes_per_device_hour =
      static_cast<double>(db_bytes(d.path) - empty) / static_cast<double>(d.samples) * 3.6e6;
  return true;
}

struct Timing {
  double wall_s = 1e9, cpu_s = 1e9;
  int code = -1;
};

Timing run(const std::vector<std::string>& argv, int runs) {
  Timing best;
  for (int k = 0; k < runs; ++k) {
    const auto t0 = clk::now();
    const pid_t pid = fork();
    if (pid == 0) {
      const int null = open("/dev/null", O_WRONLY);
      if (null >= 0) dup2(null, STDOUT_FILENO);
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
    int st = 0;
    rusage ru{};
    wait4(pid, &st, 0, &ru);
    const double wall = std::chrono::duration<double>(clk::now() - t0).count();
    const double cpu = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                       1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    best.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128;
    best.wall_s = std::min(best.wall_s, wall);
    best.cpu_s = std::min(best.cpu_s, cpu);
  }
  return best;
}

double file_mb_per_hour(const std::string& path, double seconds) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(path, ec);
  return ec ? 0.0 : static_cast<double>(n) / 1e6 * 3600.0 / seconds;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  double minutes = 30;
  std::vector<std::string> models{"spindle", "ulrr"}, formats{"blocks", "rows"};
  const std::string self = std::filesystem::canonical("/proc/self/exe").string();
  std::string review = (std::filesystem::path(self).parent_path().parent_path() / "bin" / "rehab-review").string();
  std::string dir = (std::filesystem::temp_directory_path() / ("bench-review-" + std::to_string(getpid()))).string();
  int runs = 3;
  bool keep = false;
  for (std::size_t i = 0; i < args.size(); ++i) {
    auto next = [&]() -> std::string {
      if (i + 1 >= args.size()) {
        std::fprintf(stderr, "bench_review: %s needs a value\n", args[i].c_str());
        std::exit(1);
      }
      return args[++i];
    };
    if (args[i] == "--minutes") minutes = std::stod(next());
    else if (args[i] == "--models") models = split(next());
    else if (args[i] == "--formats") formats = split(next());
    else if (args[i] == "--review") review = next();
    else if (args[i] == "--dir") dir = next();
    else if (args[i] == "--runs") runs = std::stoi(next());
    else if (args[i] == "--keep") keep = true;
    else {
      std::fprintf(stderr,
                   "usage: bench_review [--minutes 30] [--models spindle,ulrr] [--formats blocks,rows] "
                   "[--review PATH] [--dir DIR] [--runs 3] [--keep]\n");
      return 1;
    }
  }
  if (minutes <= 0 || runs < 1 || !std::filesystem::exists(review)) {
    std::fprintf(stderr, "bench_review: --minutes > 0, --runs >= 1, and %s must exist (--review PATH)\n",
                 review.c_str());
    return 1;
  }
  std::filesystem::create_directories(dir);
  double load[3] = {0, 0, 0};
  getloadavg(load, 3);
  std::printf("bench_review: %.0f-minute sessions at 1 kHz, %s, load average %.2f %.2f %.2f, dir %s\n", minutes,
              review.c_str(), load[0], load[1], load[2], dir.c_str());
  std::printf("\n| model | format | samples | DB MB per device-hour | SessionStore::write CPU us/sample | show (stored metrics) | "
              "show (metrics from samples) | report | export --csv | export --mcap | CSV MB per session hour | "
              "MCAP MB per session hour |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  bool ok = true;
  for (const auto& model : models) {
    const auto m = model == "ulrr" ? hardware::DeviceModel::kUlrr : hardware::DeviceModel::kSpindle;
    const auto trace = bench::simulate_session(m, 60.0);
    if (trace.empty()) {
      std::fprintf(stderr, "bench_review: the simulation produced no samples\n");
      return 2;
    }
    for (const auto& format : formats) {
      Db d;
      d.path = dir + "/" + model + "-" + format + ".db";
      d.device = model + "-1";
      d.session = "S-" + model;
      const auto f = format == "rows" ? SampleFormat::kRows : SampleFormat::kBlocks;
      if (!record(d, m, f, minutes, trace)) return 2;
      const auto spec = d.device + "/" + d.session;
      const auto show = run({review, "show", spec, "--db", d.path, "--json"}, runs);
      // The same without stored summaries: the metrics are computed from every sample.
      const auto bare = dir + "/" + model + "-" + format + "-no-summaries.db";
      std::filesystem::copy_file(d.path, bare, std::filesystem::copy_options::overwrite_existing);
      {
        sqlite3* h = nullptr;
        sqlite3_open(bare.c_str(), &h);
        sqlite3_exec(h, "DELETE FROM summaries", nullptr, nullptr, nullptr);
        sqlite3_close(h);
      }
      const auto computed = run({review, "show", spec, "--db", bare, "--json"}, runs);
      const auto html = dir + "/" + model + "-" + format + ".html";
      const auto report = run({review, "report", spec, "--db", d.path, "--out", html}, runs);
      const auto csv = dir + "/" + model + "-" + format + ".csv";
      const auto mcap = dir + "/" + model + "-" + format + ".mcap";
      const auto csv_t = run({review, "export", spec, "--db", d.path, "--csv", csv}, 1);
      const auto mcap_t = run({review, "export", spec, "--db", d.path, "--mcap", mcap}, 1);
      const bool good = show.code == 0 && computed.code == 0 && report.code == 0 && csv_t.code == 0 && mcap_t.code == 0;
      ok = ok && good;
      auto cell = [](const Timing& t) {
        char b[64];
        std::snprintf(b, sizeof b, "%.2f s (CPU %.2f s)%s", t.wall_s, t.cpu_s, t.code == 0 ? "" : " FAILED");
        return std::string(b);
      };
      std::printf("| %s | %s | %llu | %.1f | %.2f | %s | %s | %s | %s | %s | %.0f | %.0f |\n", model.c_str(),
                  format.c_str(), static_cast<unsigned long long>(d.samples), d.bytes_per_device_hour / 1e6,
                  d.write_cpu_us_per_sample, cell(show).c_str(), cell(computed).c_str(), cell(report).c_str(),
                  cell(csv_t).c_str(), cell(mcap_t).c_str(), file_mb_per_hour(csv, d.seconds),
                  file_mb_per_hour(mcap, d.seconds));
      std::fflush(stdout);
    }
  }
  getloadavg(load, 3);
  std::printf("load average at the end: %.2f %.2f %.2f\n", load[0], load[1], load[2]);
  if (!keep && ok) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  return ok ? 0 : 3;
}
