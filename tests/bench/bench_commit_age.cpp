// bench_commit_age: what a kill -9 of the recorder would lose, without
// killing it. A device's state at RATE Hz arrives in batches every BATCH ms
// (as DDS delivers the device's batched state); a probe thread, at
// irregular instants, reads how old the newest committed sample is
// (now - its device time, Recorder::stored_progress): the samples a kill at
// that instant loses. SQLite store as test_deploy_kill9's; run it quiet and
// beside a CPU load to see what scheduling adds.
//
//   bench_commit_age [--seconds S] [--rate HZ] [--batch-ms MS] [--dir DIR]
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "clinic/recording/recorder.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "device/core/clock.hpp"

using namespace rehab::recording;
using namespace std::chrono_literals;

int main(int argc, char** argv) {
  int seconds = 30, rate = 100, batch_ms = 40;
  std::string dir = std::filesystem::temp_directory_path() / ("rehab-commit-age-" + std::to_string(getpid()));
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seconds")) seconds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--rate")) rate = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--batch-ms")) batch_ms = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--dir")) dir = argv[i + 1];
  }
  std::filesystem::create_directories(dir);
  const std::string db = dir + "/site.db";
  auto rec = Recorder::start([&]() -> rehab::Result<std::unique_ptr<SessionStore>> {
    auto s = SqliteStore::open(db, {});
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<SessionStore>(std::move(*s));
  });
  if (!rec) {
    std::fprintf(stderr, "%s\n", rec.error().message.c_str());
    return 1;
  }
  auto& r = **rec;
  SessionEventRecord start;
  start.device_id = "d1";
  start.session_id = "S1";
  start.kind = EventKind::kStart;
  start.t_utc_ns = rehab::utc_ns();
  r.push(start);
  std::atomic<bool> stop{false};
  std::thread device([&] {
    const auto period = std::chrono::nanoseconds(1'000'000'000 / rate);
    auto next_sample = std::chrono::steady_clock::now();
    auto next_batch = next_sample + std::chrono::milliseconds(batch_ms);
    std::vector<StateSample> batch;
    std::uint64_t seq = 0;
    while (!stop.load()) {
      std::this_thread::sleep_until(std::min(next_sample, next_batch));
      const auto now = std::chrono::steady_clock::now();
      while (next_sample <= now) {
        StateSample s;
        s.device_id.assign("d1");
        s.session_id.assign("S1");
        s.sequence = ++seq;
        s.t_utc_ns = rehab::utc_ns() - std::chrono::duration_cast<std::chrono::nanoseconds>(now - next_sample).count();
        s.t_mono_ns = s.t_utc_ns;
        batch.push_back(s);
        next_sample += period;
      }
      if (now >= next_batch) {
        r.push(std::span<const StateSample>(batch));
        batch.clear();
        next_batch += std::chrono::milliseconds(batch_ms);
      }
    }
  });
  std::vector<double> ages;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> pause_us(3000, 11000);
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  std::this_thread::sleep_for(1s);
  while (std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::microseconds(pause_us(rng)));
    const auto p = r.stored_progress();
    if (p.empty()) continue;
    ages.push_back(static_cast<double>(rehab::utc_ns() - p[0].last_seen_utc_ns) / 1e6);
  }
  stop = true;
  device.join();
  r.stop();
  std::sort(ages.begin(), ages.end());
  auto q = [&](double f) { return ages.empty() ? 0.0 : ages[static_cast<std::size_t>(f * static_cast<double>(ages.size() - 1))]; };
  std::printf("kill -9 loss (ms, newest committed sample's age), %zu probes over %d s, %d Hz in %d ms batches: "
              "p50 %.1f p90 %.1f p99 %.1f p99.9 %.1f max %.1f\n",
              ages.size(), seconds, rate, batch_ms, q(0.5), q(0.9), q(0.99), q(0.999), q(1.0));
  std::filesystem::remove_all(dir);
  return 0;
}
