#include "device/service/watchdog.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include "device/core/log.hpp"

namespace rehab::device {

Status validate(const WatchdogOptions& o) {
  if (!(o.stall_s > 0.0)) return error("watchdog stall time must be > 0 s, got " + std::to_string(o.stall_s));
  if (!(o.check_period_s > 0.0) || o.check_period_s >= o.stall_s)
    return error("watchdog check period must be > 0 s and shorter than the stall time (" + std::to_string(o.stall_s) +
                 " s), got " + std::to_string(o.check_period_s));
  if (!(o.exit_grace_s >= 0.0)) return error("watchdog exit grace must be >= 0 s, got " + std::to_string(o.exit_grace_s));
  return {};
}

bool sd_notify_message(const std::string& message) {
  const char* path = std::getenv("NOTIFY_SOCKET");
  if (path == nullptr || path[0] == '\0') return false;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::size_t n = std::strlen(path);
  if (n >= sizeof(addr.sun_path)) return false;
  std::memcpy(addr.sun_path, path, n);
  if (addr.sun_path[0] == '@') addr.sun_path[0] = '\0';  // abstract namespace
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + n);
  const ssize_t sent = ::sendto(fd, message.data(), message.size(), MSG_NOSIGNAL, reinterpret_cast<sockaddr*>(&addr), len);
  ::close(fd);
  return sent == static_cast<ssize_t>(message.size());
}

PublishWatchdog::PublishWatchdog(std::function<std::uint64_t()> progress, std::function<void()> on_stall,
                                 WatchdogOptions o)
    : progress_(std::move(progress)), on_stall_(std::move(on_stall)), o_(o) {
  if (auto v = validate(o_); !v) throw std::invalid_argument(v.error().message);
  thread_ = std::thread([this] { run(); });
}

PublishWatchdog::~PublishWatchdog() {
  {
    std::lock_guard<std::mutex> l(m_);
    quit_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void PublishWatchdog::run() {
  using clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(o_.check_period_s));
  const auto stall = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(o_.stall_s));
  const auto grace = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(o_.exit_grace_s));
  std::uint64_t last = progress_();
  auto last_change = clock::now();
  bool ready = false;
  clock::time_point stalled_at{};
  std::unique_lock<std::mutex> l(m_);
  while (!quit_) {
    cv_.wait_for(l, period, [this] { return quit_; });
    if (quit_) break;
    const auto now = clock::now();
    const std::uint64_t p = progress_();
    if (p != last) {
      last = p;
      last_change = now;
      if (!ready) {
        sd_notify_message("READY=1");
        ready = true;
      }
      if (!stalled_.load()) {
        sd_notify_message("WATCHDOG=1");
        pings_.fetch_add(1);
      }
      continue;
    }
    // Only after the first progress: start-up (drives booting, tare) may take
    // longer than stall_s; systemd's start timeout covers a missing READY=1.
    if (ready && !stalled_.load() && now - last_change >= stall) {
      stalled_.store(true);
      stalled_at = now;
      sd_notify_message("STATUS=DDS publishing stalled");
      l.unlock();
      if (on_stall_) on_stall_();
      l.lock();
    } else if (stalled_.load() && o_.exit_grace_s > 0.0 && now - stalled_at >= grace) {
      rehab::log::error("still running %.1f s after the publishing stall: exiting (code %d)", o_.exit_grace_s,
                        kStalledExitCode);
      std::_Exit(kStalledExitCode);
    }
  }
}

}  // namespace rehab::device
