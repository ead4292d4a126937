// rehab-device --model spindle|ulrr --hardware sim|canopen --device-id ID [--can-if IF] [--can-torque]
//   [--can-capture FILE [--can-capture-format pcap|candump]] [--rate-hz N]
//   [--state-rate-hz N] [--config FILE] [--dds-domain N] [--dds-profile NAME] [--state-dir DIR]
//   [--duration-s S] [--rt require|try|none] [--rt-priority P] [--rt-cpu C] [--rt-spin-us N]
//   [--publisher-priority P] [--publisher-spin-us N] [--publisher-lead-us N]
//   [--calibration-max-change-deg D] [--calibration-max-change-mm M]
//   [--calibration-max-stddev-deg D] [--calibration-max-stddev-mm M] [--publish-stall-s S]
// Exit codes (device/cli/options.hpp): 64 a bad option or configuration value
// (one line on stderr); 1 the service could not start or failed; 75 a DDS
// side that stops publishing (watchdog.hpp: clean stop) or a DDS transport
// fault; 70 an exception out of main (one line on stderr).
#include <algorithm>
#include <csignal>
#include <memory>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "device/service/device_service.hpp"
#include "device/service/watchdog.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

namespace {
rehab::device::DeviceService* g_service = nullptr;
extern "C" void on_signal(int) {
  if (g_service != nullptr) g_service->stop();
}
}  // namespace

static int run_main(int argc, char** argv) {
  CLI::App app{"rehab-device: owns one rehabilitation robot (simulated or real)"};
  app.set_version_flag("--version", rehab::version::line("rehab-device"));
  rehab::cli::Style style(app, "rehab-device", rehab::log::Style::kService,
                          "  1   the service could not start, or failed while running\n");
  std::string device, hardware = "sim", id, config, profile = "rehab_local", state_dir, rt = "try";
  double rate = 0.0, state_rate = 0.0, duration = 0.0;
  int prio = 80, cpu = -1, spin_us = 0;
  std::uint64_t seed = 1;
  int domain = 0;
  style.model(app, device, true, {"--device"});
  std::string can_if;
  app.add_option("--hardware", hardware, "hardware backend: sim or canopen")->check(CLI::IsMember({"sim", "canopen"}));
  app.add_option("--can-if", can_if, "CAN interface for --hardware canopen: virtual (simulated CiA 402 drives) or a SocketCAN name");
  bool can_torque = false;
  std::string can_capture, can_capture_format = "pcap";
  app.add_option("--can-capture", can_capture,
                 "--hardware canopen: write every frame of the bus, with its time, to FILE (written off the "
                 "control thread)");
  app.add_option("--can-capture-format", can_capture_format,
                 "pcap (LINKTYPE_CAN_SOCKETCAN, for Wireshark / tshark) or candump (a log canplayer replays)")
      ->check(CLI::IsMember({"pcap", "candump"}));
  app.add_flag("--can-torque", can_torque,
               "--hardware canopen: drive every joint in cyclic synchronous torque (mode 10) instead of the bus "
               "file's position mode; the controller then sends torques");
  style.device_id(app, id, "device id (1..32 characters)", true, {"--id"});
  app.add_option("--rate-hz", rate, "control-loop rate (default 1000, or [control] rate_hz)")->check(CLI::Range(10.0, 10000.0));
  std::size_t state_batch = 40;
  double info_period = 30.0;
  app.add_option("--info-period-s", info_period,
                 "DeviceInfo again every this many seconds, for a clinic or recorder that lost it (0: at start and "
                 "on a change only)")
      ->default_val(30.0)
      ->check(CLI::Range(0.0, 3600.0));
  double clinic_silence = 5.0, clinic_recovery_max = 60.0;
  app.add_option("--clinic-silence-s", clinic_silence,
                 "the clinic's heartbeat writer matched and no heartbeat this long: recreate the clinic's readers, "
                 "then the participant, with doubling back-off (0: off)")
      ->capture_default_str()->check(CLI::Range(0.0, 3600.0));
  app.add_option("--clinic-recovery-max-s", clinic_recovery_max,
                 "longest back-off between two recovery steps of a silent clinic link (at least --clinic-silence-s)")
      ->capture_default_str()->check(CLI::Range(0.01, 86400.0));
  std::int64_t status_period_ms = 500;
  app.add_option("--status-period-ms", status_period_ms,
                 "DeviceStatus (the clinic's view) at least this often while the loop runs; it also goes out "
                 "at once when mode, safety, fault, session or block change")
      ->capture_default_str()->check(CLI::Range(10, 60000));
  app.add_option("--state-batch", state_batch,
                 "state samples per DeviceStateBatch message for the recorder (1..64; a partial batch goes out "
                 "40 ms after its first sample; fewer samples per message cost the recorder more CPU)")
      ->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--state-rate-hz", state_rate, "DeviceState rate, up to the loop rate (default 100)")
      ->check(CLI::Range(0.1, 10000.0));
  app.add_option("--config", config, "TOML configuration file")->check(CLI::ExistingFile);
  style.dds_domain(app, domain);
  style.dds_profile(app, profile);
  app.add_option("--state-dir", state_dir, "directory for persistent state (calibration)");
  app.add_option("--duration-s", duration, "run this long, then shut down (0: until SIGINT/SIGTERM)")
      ->check(CLI::Range(0.0, 1e7));
  app.add_option("--rt", rt, "real-time policy: require, try or none")->check(CLI::IsMember({"require", "try", "none"}));
  app.add_option("--rt-priority", prio, "SCHED_FIFO priority")->check(CLI::Range(1, 99));
  app.add_option("--rt-cpu", cpu, "pin the control thread to this CPU and keep the process's other threads off it (-1: no)")
      ->check(CLI::Range(-1, 1023));
  app.add_option("--rt-spin-us", spin_us,
                 "poll the clock for the last N us of each period instead of sleeping (cuts wake-up latency, "
                 "costs about N/period of a CPU; 0: sleep only)")
      ->check(CLI::Range(0, 900));
  int publisher_prio = -1;
  app.add_option("--publisher-priority", publisher_prio,
                 "SCHED_FIFO priority of the DDS publisher thread, below --rt-priority (-1: --rt-priority - 10; "
                 "0: normal scheduling)")
      ->capture_default_str()->check(CLI::Range(-1, 98));
  int publisher_spin_us = 200;
  app.add_option("--publisher-spin-us", publisher_spin_us,
                 "the DDS publisher thread wakes with each state sample's tick and polls for it for up to N us "
                 "(0: it waits to be woken by the control thread)")
      ->capture_default_str()->check(CLI::Range(0, 900));
  int publisher_lead_us = 0;
  app.add_option("--publisher-lead-us", publisher_lead_us,
                 "with --publisher-spin-us: the publisher thread wakes N us before each state sample's tick "
                 "(shortens the hand-off's tail; costs N us of polling per sample)")
      ->capture_default_str()->check(CLI::Range(0, 500));
  app.add_option("--seed", seed, "simulation seed");
  double stall_s = 5.0;
  app.add_option("--publish-stall-s", stall_s,
                 "stop (exit 75) when no DeviceState was published for this long; at least 3 state periods "
                 "(0: no watchdog)")
      ->capture_default_str()->check(CLI::Range(0.0, 3600.0));
  rehab::device::CalibrationLimits cal_lim;
  double cal_change_deg = cal_lim.max_change_rad * 180.0 / 3.14159265358979323846;
  double cal_change_mm = cal_lim.max_change_m * 1e3;
  double cal_sd_deg = cal_lim.max_stddev_rad * 180.0 / 3.14159265358979323846;
  double cal_sd_mm = cal_lim.max_stddev_m * 1e3;
  app.add_option("--calibration-max-change-deg", cal_change_deg,
                 "refuse a calibration that changes an angle offset by more (0: no bound)")
      ->capture_default_str()->check(CLI::Range(0.0, 360.0));
  app.add_option("--calibration-max-change-mm", cal_change_mm,
                 "refuse a calibration that changes the ULRR lift offset by more (0: no bound)")
      ->capture_default_str()->check(CLI::Range(0.0, 1000.0));
  app.add_option("--calibration-max-stddev-deg", cal_sd_deg,
                 "refuse a calibration whose angle offsets are less certain (0: no bound)")
      ->capture_default_str()->check(CLI::Range(0.0, 360.0));
  app.add_option("--calibration-max-stddev-mm", cal_sd_mm,
                 "refuse a calibration whose lift offset is less certain (0: no bound)")
      ->capture_default_str()->check(CLI::Range(0.0, 1000.0));
  if (auto rc = style.parse(argc, argv)) return *rc;
  rehab::device::ServiceOptions opt;
  opt.model = *rehab::device::parse_model(device);
  opt.hardware = hardware;
  if (!can_if.empty() && hardware != "canopen") {
    return style.usage_error("--can-if needs --hardware canopen");
  }
  if (can_torque && hardware != "canopen") {
    return style.usage_error("--can-torque needs --hardware canopen");
  }
  if (!can_capture.empty() && hardware != "canopen") {
    return style.usage_error("--can-capture needs --hardware canopen");
  }
  opt.can_interface = can_if;
  opt.can_torque = can_torque;
  opt.can_capture = can_capture;
  opt.can_capture_candump = can_capture_format == "candump";
  opt.id = id;
  opt.rate_hz = rate;
  opt.state_rate_hz = state_rate;
  opt.state_batch = state_batch;
  opt.info_period_s = info_period;
  opt.clinic_silence_s = clinic_silence;
  opt.clinic_recovery_max_s = clinic_recovery_max;
  opt.status_period_ms = status_period_ms;
  opt.config_file = config;
  opt.dds_domain = domain;
  opt.dds_profile = profile;
  opt.state_dir = state_dir;
  opt.duration_s = duration;
  opt.rt_policy = rt == "require" ? rehab::control::RtPolicy::kRequire
                                  : (rt == "none" ? rehab::control::RtPolicy::kNone : rehab::control::RtPolicy::kTry);
  opt.rt_priority = prio;
  opt.rt_cpu = cpu;
  opt.rt_spin_ns = static_cast<std::int64_t>(spin_us) * 1000;
  opt.publisher_priority = publisher_prio;
  opt.publisher_spin_ns = static_cast<std::int64_t>(publisher_spin_us) * 1000;
  opt.publisher_lead_ns = static_cast<std::int64_t>(publisher_lead_us) * 1000;
  opt.seed = seed;
  opt.calibration_limits.max_change_rad = cal_change_deg * 3.14159265358979323846 / 180.0;
  opt.calibration_limits.max_change_m = cal_change_mm * 1e-3;
  opt.calibration_limits.max_stddev_rad = cal_sd_deg * 3.14159265358979323846 / 180.0;
  opt.calibration_limits.max_stddev_m = cal_sd_mm * 1e-3;
  if (cpu >= 0) {
    // Before any thread exists: DDS and the publisher inherit "not this CPU".
    if (auto r = rehab::control::reserve_cpu_for_control(cpu); !r) {
      return style.usage_error("--rt-cpu " + std::to_string(cpu) + ": " + r.error().message);
    }
  }
  auto svc = rehab::device::DeviceService::create(opt);
  if (!svc) {
    return style.usage_error(svc.error().message);
  }
  g_service = svc->get();
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::unique_ptr<rehab::device::PublishWatchdog> watchdog;
  if (stall_s > 0.0) {
    rehab::device::WatchdogOptions wo;
    // A slow state rate must not look like a stall: at least 3 periods.
    wo.stall_s = std::max(stall_s, state_rate > 0.0 ? 3.0 / state_rate : 0.0);
    wo.check_period_s = std::min(0.5, wo.stall_s / 4.0);
    rehab::device::DeviceService* s = svc->get();
    watchdog = std::make_unique<rehab::device::PublishWatchdog>(
        [s] { return s->states_written(); },
        [s, t = wo.stall_s] {
          rehab::log::error("no DeviceState published for %.1f s (DDS side stalled): stopping", t);
          s->stop();
        },
        wo);
  }
  auto r = (*svc)->run();
  const bool stalled = watchdog && watchdog->stalled();
  watchdog.reset();
  g_service = nullptr;
  if (!r) {
    rehab::log::error("%s", r.error().message.c_str());
    return rehab::cli::kFailed;
  }
  return stalled ? rehab::device::kStalledExitCode : 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-device", [&] { return run_main(argc, argv); });
}
