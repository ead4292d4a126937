#include "device/dds/fastdds_log.hpp"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <iostream>
#include <memory>
#include <sstream>

#include <fastdds/dds/log/Log.hpp>

#include "device/core/log.hpp"

namespace rehab::dds {

namespace fdds = eprosima::fastdds::dds;

namespace {
// The wedged receive thread's signature (TCPTransportInterface::read_body).
constexpr const char* kEmptyReadPrefix = "Bad RTCP body size: 0 ";
// How long the service's own shutdown may take once the transport is wedged.
constexpr auto kHardExitAfter = std::chrono::seconds(30);

std::atomic<bool> g_wedged{false};

// Fast DDS's severities as journald's.
log::Level level_of(fdds::Log::Kind k) {
  switch (k) {
    case fdds::Log::Kind::Error: return log::Level::kError;
    case fdds::Log::Kind::Warning: return log::Level::kWarning;
    default: return log::Level::kInfo;
  }
}

void on_wedged() {
  g_wedged.store(true);
  log::error("rehab-dds: Fast DDS TCP transport wedged: a receive thread loops on a closed link after losing the "
             "message framing (Fast DDS 2.9.1 bug, docs/deployment.md section 7); stopping this service (exit code "
             "75) for its supervisor to restart it");
  // The service's own shutdown path (it flushes what it holds) ...
  ::kill(::getpid(), SIGTERM);
  // ... with a bound: the wedged thread may hold up more than the teardown.
  std::thread([] {
    std::this_thread::sleep_for(kHardExitAfter);
    log::error("rehab-dds: the service did not stop within %lld s of the transport fault; exiting",
               static_cast<long long>(kHardExitAfter.count()));
    ::_exit(kExitTransportFault);
  }).detach();
}

class BoundedConsumer final : public fdds::LogConsumer {
 public:
  void Consume(const fdds::Log::Entry& e) override {
    const auto d = limiter_.consider(e.context.category != nullptr ? e.context.category : "", e.message,
                                     LogLimiter::Clock::now());
    // Through the program's log (device/core/log.hpp): the entry's severity
    // reaches journald, and the log adds the timestamp only off the journal.
    if (!d.preface.empty()) {
      std::istringstream lines(d.preface);
      for (std::string l; std::getline(lines, l);) log::write(log::Level::kWarning, l);
    }
    if (d.print) {
      std::ostringstream os;
      print_header(os, e, false);
      print_message(os, e, false);
      print_context(os, e, false);
      log::write(level_of(e.kind), os.str());
    }
    if (d.wedged_now) on_wedged();
  }

 private:
  LogLimiter limiter_;
};
}  // namespace

LogLimiter::Decision LogLimiter::consider(const std::string& category, const std::string& message,
                                          Clock::time_point now) {
  Decision d;
  if (!wedged_ && message.rfind(kEmptyReadPrefix, 0) == 0) {
    if (now - wedge_window_ >= std::chrono::seconds(1)) {
      wedge_window_ = now;
      wedge_count_ = 0;
    }
    if (++wedge_count_ >= kWedgeRate) {
      wedged_ = true;
      d.wedged_now = true;
    }
  }
  auto& w = windows_[category];
  if (w.printed == 0 && w.suppressed == 0) w.start = now;
  if (now - w.start >= kWindow) {
    if (w.suppressed > 0)
      d.preface = "rehab-dds: " + std::to_string(w.suppressed) + " more Fast DDS log entries of category " +
                  category + " suppressed in " + std::to_string(kWindow.count()) + " s";
    w = Window{now, 0, 0};
  }
  if (w.printed < kBudget) {
    ++w.printed;
    d.print = true;
    if (w.printed == kBudget)
      d.preface += std::string(d.preface.empty() ? "" : "\n") + "rehab-dds: Fast DDS log category " + category +
                   " reached " + std::to_string(kBudget) + " entries in " + std::to_string(kWindow.count()) +
                   " s; further ones are counted, not printed";
  } else {
    ++w.suppressed;
    ++suppressed_total_;
  }
  return d;
}

void install_fastdds_log() {
  static std::once_flag once;
  std::call_once(once, [] {
    fdds::Log::ClearConsumers();
    fdds::Log::RegisterConsumer(std::make_unique<BoundedConsumer>());
    // Fast DDS drops entries below its own verbosity before any consumer
    // sees them, and its default (Error) hides its warnings: --log-level
    // debug shows them too (bounded like the rest). Only ever raised, so a
    // program that chose a verbosity itself keeps it.
    if (log::enabled(log::Level::kDebug)) fdds::Log::SetVerbosity(fdds::Log::Kind::Warning);
  });
}

bool transport_wedged() { return g_wedged.load(); }

TeardownDeadline::TeardownDeadline(std::chrono::milliseconds limit, std::string what, int exit_code) {
  thread_ = std::thread([this, limit, what = std::move(what), exit_code] {
    std::unique_lock<std::mutex> lock(m_);
    if (cv_.wait_for(lock, limit, [this] { return done_; })) return;
    log::error("rehab-dds: %s did not finish within %lld ms%s; exiting with code %d", what.c_str(),
               static_cast<long long>(limit.count()), g_wedged.load() ? " (the TCP transport is wedged)" : "",
               exit_code);
    ::_exit(exit_code);
  });
}

TeardownDeadline::~TeardownDeadline() {
  {
    std::lock_guard<std::mutex> lock(m_);
    done_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

}  // namespace rehab::dds
