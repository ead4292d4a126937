// PublishWatchdog: READY=1 and WATCHDOG=1 to $NOTIFY_SOCKET while the DDS side
// makes progress, on_stall once when it stops, no pings after that, nothing
// judged before the first progress; options refused with a message.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "device/service/watchdog.hpp"

using namespace std::chrono_literals;
using rehab::device::PublishWatchdog;
using rehab::device::WatchdogOptions;

namespace {

// A datagram socket standing in for systemd's notify socket.
class NotifySocket {
 public:
  NotifySocket() {
    path_ = "/tmp/rehab-notify-" + std::to_string(getpid()) + ".sock";
    ::unlink(path_.c_str());
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    path_.copy(a.sun_path, sizeof(a.sun_path) - 1);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    ::setenv("NOTIFY_SOCKET", path_.c_str(), 1);
  }
  ~NotifySocket() {
    ::unsetenv("NOTIFY_SOCKET");
    ::close(fd_);
    ::unlink(path_.c_str());
  }
  std::vector<std::string> drain() {
    std::vector<std::string> out;
    char buf[256];
    ssize_t n;
    while ((n = ::recv(fd_, buf, sizeof(buf), 0)) > 0) out.emplace_back(buf, static_cast<std::size_t>(n));
    return out;
  }

 private:
  std::string path_;
  int fd_ = -1;
};

template <class F>
bool eventually(F f, std::chrono::milliseconds limit = 5000ms) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (f()) return true;
    std::this_thread::sleep_for(5ms);
  }
  return f();
}

WatchdogOptions fast() {
  WatchdogOptions o;
  o.stall_s = 0.2;
  o.check_period_s = 0.02;
  o.exit_grace_s = 0.0;  // never _exit in a test
  return o;
}

}  // namespace

TEST(Watchdog, PingsWhileProgressingThenStallsOnceAndStopsPinging) {
  NotifySocket sock;
  std::atomic<std::uint64_t> written{0};
  std::atomic<int> stalls{0};
  std::atomic<bool> publishing{true};
  std::thread publisher([&] {
    while (publishing) {
      written.fetch_add(1);
      std::this_thread::sleep_for(5ms);
    }
  });
  PublishWatchdog wd([&] { return written.load(); }, [&] { stalls.fetch_add(1); }, fast());
  ASSERT_TRUE(eventually([&] { return wd.pings() >= 5; }));
  auto msgs = sock.drain();
  ASSERT_FALSE(msgs.empty());
  EXPECT_EQ(msgs.front(), "READY=1");
  std::size_t pings = 0;
  for (const auto& m : msgs) pings += m == "WATCHDOG=1";
  EXPECT_GE(pings, 4u);
  EXPECT_FALSE(wd.stalled());
  EXPECT_EQ(stalls.load(), 0);

  publishing = false;  // the DDS thread is stuck from here on
  publisher.join();
  ASSERT_TRUE(eventually([&] { return stalls.load() == 1; })) << "on_stall was not called";
  EXPECT_TRUE(wd.stalled());
  sock.drain();
  const auto pings_at_stall = wd.pings();
  std::this_thread::sleep_for(200ms);  // ten more checks
  for (const auto& m : sock.drain()) EXPECT_NE(m, "WATCHDOG=1") << "no pings once stalled";
  written.fetch_add(1);  // progress after the stall does not un-latch it
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(wd.pings(), pings_at_stall);
  EXPECT_EQ(stalls.load(), 1) << "on_stall is called once";
}

TEST(Watchdog, StartUpIsNotJudged) {
  std::atomic<int> stalls{0};
  {
    PublishWatchdog wd([] { return std::uint64_t{0}; }, [&] { stalls.fetch_add(1); }, fast());
    std::this_thread::sleep_for(600ms);  // three stall times without a first sample
    EXPECT_FALSE(wd.stalled());
  }
  EXPECT_EQ(stalls.load(), 0);
}

TEST(Watchdog, WithoutSystemdNothingIsSentAndNothingFails) {
  ::unsetenv("NOTIFY_SOCKET");
  EXPECT_FALSE(rehab::device::sd_notify_message("READY=1"));
}

TEST(Watchdog, BadOptionsAreRefusedWithTheValue) {
  WatchdogOptions o = fast();
  o.stall_s = 0.0;
  auto v = rehab::device::validate(o);
  ASSERT_FALSE(v);
  EXPECT_NE(v.error().message.find("stall time"), std::string::npos) << v.error().message;
  o = fast();
  o.check_period_s = 0.5;  // not shorter than the stall time
  v = rehab::device::validate(o);
  ASSERT_FALSE(v);
  EXPECT_NE(v.error().message.find("check period"), std::string::npos) << v.error().message;
  EXPECT_THROW(PublishWatchdog([] { return std::uint64_t{0}; }, [] {}, o), std::invalid_argument);
}
