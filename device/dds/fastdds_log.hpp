#pragma once
// Fast DDS's own log, bounded, and the one Fast DDS failure a service cannot
// live with.
//
// Fast DDS 2.9.1's TCP transport can lose its framing on a link (it then
// reads garbage as a message length, "Size of incoming TCP message is bigger
// than buffer capacity"). Its receive thread then tries to drop that many
// bytes and, once the peer has closed the socket, loops forever on empty
// reads, logging "Bad RTCP body size: 0" each time: one core at 100 %, log
// files of gigabytes within minutes, and a participant whose destructor
// joins that thread and never returns (docs/deployment.md section 7).
//
// install_fastdds_log() (called by Participant::create) replaces Fast DDS's
// stdout consumer with one that
//   * writes at most LogLimiter::kBudget entries per category per window
//     through the program's log (device/core/log.hpp: Fast DDS's Error and
//     Warning as journald's error and warning, Info as info) and then says
//     how many it suppressed (Fast DDS's own verbosity stays Error, its
//     default, unless the program's log shows debug: then Warning), and
//   * recognises the wedged receive thread (LogLimiter::kWedgeRate empty
//     reads within a second: a healthy link produces none) and then stops
//     the service the way its supervisor expects: one clear line, SIGTERM to
//     itself (the service's normal, flushing shutdown), and exit code
//     kExitTransportFault (systemd's Restart=on-failure restarts it). A
//     process that is not gone kHardExitAfter later is ended with _exit.
// The destructors of Participant, Writer and Reader bound their teardown the
// same way (TeardownDeadline, kTeardownLimit): Fast DDS 2.9.1 waits there for
// its event thread, which a blocking TCP send to a peer that stopped reading
// can hold for ever (seen at the end of the 50-device load benchmark).
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <thread>

namespace rehab::dds {

// Exit code of a service stopped because its DDS transport failed (wedged
// receive thread, or a participant teardown that did not finish).
inline constexpr int kExitTransportFault = 75;  // EX_TEMPFAIL (sysexits.h): try again
// How long deleting one writer, reader or participant may take.
inline constexpr std::chrono::seconds kTeardownLimit{10};

// The pure decision part of the bounded consumer (no Fast DDS types, so it
// is unit-tested directly). Not thread safe: Fast DDS calls its consumers
// from its single logging thread.
class LogLimiter {
 public:
  static constexpr int kBudget = 20;                        // entries per category per window
  static constexpr std::chrono::seconds kWindow{10};
  static constexpr int kWedgeRate = 1000;                   // empty TCP reads per second
  using Clock = std::chrono::steady_clock;

  struct Decision {
    bool print = false;       // print this entry
    std::string preface;      // printed before it (or alone): a suppression summary
    bool wedged_now = false;  // this entry made the transport count as wedged (once)
  };
  Decision consider(const std::string& category, const std::string& message, Clock::time_point now);

  bool wedged() const { return wedged_; }
  std::uint64_t suppressed_total() const { return suppressed_total_; }

 private:
  struct Window {
    Clock::time_point start{};
    int printed = 0;
    std::uint64_t suppressed = 0;
  };
  std::map<std::string, Window> windows_;
  Clock::time_point wedge_window_{};
  int wedge_count_ = 0;
  bool wedged_ = false;
  std::uint64_t suppressed_total_ = 0;
};

// Installs the bounded consumer once per process (idempotent, thread safe).
void install_fastdds_log();
// True once the consumer has seen the wedged TCP receive thread.
bool transport_wedged();

// Ends the process with `exit_code` (after one line on stderr naming `what`)
// unless disarmed within `limit`. For teardown that a library may never
// finish; RAII: the destructor disarms.
class TeardownDeadline {
 public:
  TeardownDeadline(std::chrono::milliseconds limit, std::string what, int exit_code);
  ~TeardownDeadline();
  TeardownDeadline(const TeardownDeadline&) = delete;
  TeardownDeadline& operator=(const TeardownDeadline&) = delete;

 private:
  std::mutex m_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

}  // namespace rehab::dds
