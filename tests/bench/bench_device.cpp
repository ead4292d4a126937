// Loop period error of rehab-device at 1 kHz: publishing full DeviceState at
// 1 kHz over DDS to a subscriber in another process, against a baseline
// with DDS publishing disabled, in the same run.
//
//   bench_device [--seconds 60] [--device spindle|ulrr] [--spin-us N] [--rt-cpu C]   (inside deploy/netns-exec)
//   bench_device --role subscriber --seconds S             (spawned by the above)
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include "device/core/clock.hpp"
#include "rehab/msg/devicePubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/service/device_service.hpp"

namespace {

int g_rt_cpu = -1;  // --rt-cpu: the control thread's CPU, the rest of the process elsewhere

double cpu_s() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

int subscriber(double seconds) {
  rehab::dds::ParticipantOptions po;
  po.name = "bench-device-subscriber";
  auto p = rehab::dds::Participant::create(po);
  if (!p) return 1;
  // The device publishes in its partition (permissions model), as a clinic reader sees it.
  auto r = (*p)->reader<rehab::msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state",
                                                           {.partitions = {rehab::dds::partition::kAllDevices}});
  if (!r) return 1;
  std::uint64_t n = 0, gaps = 0, last = 0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    (*r)->wait(std::chrono::milliseconds(50));
    (*r)->take([&](const rehab::msg::DeviceState& s, const auto&) {
      if (n > 0 && s.sequence_number() != last + 1) ++gaps;
      last = s.sequence_number();
      ++n;
    });
  }
  std::printf("subscriber: %llu samples, %llu sequence gaps\n", static_cast<unsigned long long>(n),
              static_cast<unsigned long long>(gaps));
  return 0;
}

struct Result {
  double p50_us, p99_us, max_us, mean_us;
  unsigned long long overruns, cycles, written, dropped;
  double cpu_share, rt_cpu_share;
};

Result run(rehab::hardware::DeviceModel m, double seconds, bool dds, std::int64_t spin_ns) {
  rehab::device::ServiceOptions o;
  o.rt_spin_ns = spin_ns;
  o.rt_cpu = g_rt_cpu;
  o.model = m;
  o.id = dds ? "bench-dds" : "bench-base";
  o.rate_hz = 1000.0;
  o.state_rate_hz = 1000.0;
  o.duration_s = seconds;
  o.dds_publish_state = dds;
  o.quiet = true;
  auto s = rehab::device::DeviceService::create(o);
  if (!s) {
    std::fprintf(stderr, "bench_device: %s\n", s.error().message.c_str());
    std::exit(1);
  }
  const double c0 = cpu_s();
  const auto t0 = std::chrono::steady_clock::now();
  (void)(*s)->run();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto st = (*s)->loop_stats();
  Result r{};
  r.p50_us = static_cast<double>(st.wake_error.quantile_ns(0.50)) * 1e-3;
  r.p99_us = static_cast<double>(st.wake_error.quantile_ns(0.99)) * 1e-3;
  r.max_us = static_cast<double>(st.wake_error.max_ns()) * 1e-3;
  r.mean_us = st.wake_error.mean_ns() * 1e-3;
  r.overruns = st.overruns;
  r.cycles = st.cycles;
  r.written = (*s)->states_written();
  r.dropped = (*s)->states_dropped();
  r.cpu_share = (cpu_s() - c0) / wall;
  r.rt_cpu_share = (*s)->control_thread_cpu_s() / wall;
  return r;
}

void print(const char* name, const Result& r) {
  std::printf("%-22s p50 %6.1f us  p99 %7.1f us  max %8.1f us  mean %6.1f us  overruns %llu / %llu cycles  "
              "state written %llu dropped %llu  CPU %.1f %% of one core (control thread %.1f %%)\n",
              name, r.p50_us, r.p99_us, r.max_us, r.mean_us, r.overruns, r.cycles, r.written, r.dropped,
              100.0 * r.cpu_share, 100.0 * r.rt_cpu_share);
}

// One DDS run with a subscriber process alive for its whole length.
Result run_dds(const char* argv0, rehab::hardware::DeviceModel m, double seconds, std::int64_t spin_ns) {
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string s = std::to_string(seconds + 6.0);
    execl("/proc/self/exe", argv0, "--role", "subscriber", "--seconds", s.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const Result r = run(m, seconds, true, spin_ns);
  int status = 0;
  waitpid(pid, &status, 0);
  return r;
}

void cost(const Result& base, const Result& dds) {
  std::printf("  p99 cost of publishing: %+.1f us (%+.1f %% of the baseline p99)\n", dds.p99_us - base.p99_us,
              base.p99_us > 0 ? 100.0 * (dds.p99_us - base.p99_us) / base.p99_us : 0.0);
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 60.0;
  int spin_us = 0, rt_cpu = -1;
  std::string role = "main", device = "spindle";
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seconds")) seconds = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--role")) role = argv[i + 1];
    else if (!std::strcmp(argv[i], "--device")) device = argv[i + 1];
    else if (!std::strcmp(argv[i], "--spin-us")) spin_us = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--rt-cpu")) rt_cpu = std::atoi(argv[i + 1]);
  }
  if (rt_cpu >= 0 && role == "main") {
    // The control thread alone on rt_cpu; DDS, the publisher and the
    // subscriber process (forked from here) on the others.
    if (auto r = rehab::control::reserve_cpu_for_control(rt_cpu); !r) {
      std::fprintf(stderr, "bench_device: %s\n", r.error().message.c_str());
      return 1;
    }
    g_rt_cpu = rt_cpu;
  }
  if (role == "subscriber") return subscriber(seconds);
  const auto model = device == "ulrr" ? rehab::hardware::DeviceModel::kUlrr : rehab::hardware::DeviceModel::kSpindle;
  std::printf("bench_device: %s, 1 kHz loop, full DeviceState at 1 kHz, %.0f s per run\n", device.c_str(), seconds);
  const Result base = run(model, seconds, false, 0);
  print("baseline (no DDS)", base);
  const Result dds = run_dds(argv[0], model, seconds, 0);
  print("DDS to a subscriber", dds);
  cost(base, dds);
  if (spin_us > 0) {
    // The same two runs with the hybrid wait (sleep, then poll the last
    // spin_us of each period): rehab-device --rt-spin-us.
    const std::int64_t spin_ns = static_cast<std::int64_t>(spin_us) * 1000;
    std::printf("with --rt-spin-us %d:\n", spin_us);
    const Result sbase = run(model, seconds, false, spin_ns);
    print("baseline, spin", sbase);
    const Result sdds = run_dds(argv[0], model, seconds, spin_ns);
    print("DDS, spin", sdds);
    cost(sbase, sdds);
  }
  return 0;
}
