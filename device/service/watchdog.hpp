#pragma once
// Liveness of the device service's DDS side, for its supervisor.
//
// Why: Fast DDS 2.9.1 (Debian) can deadlock inside a writer when a remote
// reader goes away while the flow-controller thread sends
// (docs/deployment.md section 9). The process stays alive and the real-time
// loop and its safety supervisor go on (the clinic-link deadline brings the
// robot to a protective stop), but nothing is published or received again.
// The watchdog watches a progress counter (DeviceState samples written) and:
//  * while it advances, tells systemd so (sd_notify "WATCHDOG=1", when the
//    unit has WatchdogSec=; "READY=1" once at the first progress, Type=notify);
//  * when it stops advancing for stall_s after having advanced once (start-up
//    is not judged), calls on_stall once (the service
//    asks for a clean stop: hold, then idle) and stops the WATCHDOG=1
//    pings, so systemd kills and restarts the service if it does not exit;
//  * if the process is still alive exit_grace_s after on_stall (a shutdown
//    that waits on the deadlocked thread), ends it with _exit(kStalledExitCode).
//
// Thread safety: progress() and on_stall() are called from the watchdog's
// own thread. Not real-time: never call from the control loop.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "device/core/result.hpp"

namespace rehab::device {

inline constexpr int kStalledExitCode = 75;  // EX_TEMPFAIL: restart me (device/cli/options.hpp)

struct WatchdogOptions {
  double stall_s = 5.0;         // no progress this long: stalled (> 0)
  double check_period_s = 0.5;  // how often progress is read (> 0, < stall_s)
  double exit_grace_s = 5.0;    // after on_stall: _exit if still running (0: never)
};

// Options checked with a message naming the bad value.
Status validate(const WatchdogOptions& o);

// sd_notify(3) without libsystemd: one datagram to $NOTIFY_SOCKET (a path or
// an abstract "@name"). False when there is no socket or the send failed.
bool sd_notify_message(const std::string& message);

class PublishWatchdog {
 public:
  // Throws std::invalid_argument on bad options (set-up only; check validate() first).
  PublishWatchdog(std::function<std::uint64_t()> progress, std::function<void()> on_stall, WatchdogOptions o = {});
  ~PublishWatchdog();  // stops and joins the thread
  PublishWatchdog(const PublishWatchdog&) = delete;
  PublishWatchdog& operator=(const PublishWatchdog&) = delete;

  bool stalled() const noexcept { return stalled_.load(); }
  std::uint64_t pings() const noexcept { return pings_.load(); }  // WATCHDOG=1 sent (or due, without systemd)

 private:
  void run();
  std::function<std::uint64_t()> progress_;
  std::function<void()> on_stall_;
  WatchdogOptions o_;
  std::atomic<bool> stalled_{false};
  std::atomic<std::uint64_t> pings_{0};
  std::mutex m_;
  std::condition_variable cv_;
  bool quit_ = false;
  std::thread thread_;
};

}  // namespace rehab::device
