#pragma once
// LoginThrottle: back-off for password guesses (logins, and the current
// password of a password change), by account and by source address.
//
// The rule (also in deploy/clinic/README.md, "Login throttling"):
//  - Failures are counted per (account, source), per source and per
//    account. A count is forgotten `memory` after its last failure.
//  - Pair: after pair_free failures from one source on one account, that
//    source waits base * 2^(n - pair_free) after its last failure (at most
//    pair_cap) before it may try that account again.
//  - Source: likewise after source_free failures from one source on any
//    accounts (at most source_cap), for every account.
//  - Account: after account_free failures on one account from all sources
//    together, a source that failed recently (on any account) waits
//    base * 2^(n - account_free) after its own last failure (at most
//    account_cap) before it may try that account. A source without recent
//    failures is not held back: the owner logs in from her workstation
//    while an attacker sprays from elsewhere, and nobody can lock an
//    account out by failing on it; the longest anyone who fails waits is a cap.
//  - Waits are checked before the password: a refused attempt costs no
//    Argon2id, does not count as a failure and does not extend any wait.
//  - A success resets its pair only: logging into one's own account buys no
//    further guesses on other accounts from that source.
//  - Attempts in progress count: at most max(1, free - failures) per pair
//    and per source at once, so parallel requests get no more guesses than
//    sequential ones.
//  - Memory: each of the three tables holds at most max_entries records.
//    When one is full, records whose failures are forgotten go first, then
//    the eighth with the oldest last failure (never one with an attempt in
//    progress).
//  - Sources: the peer address as the HTTP server reports it; IPv6 counts
//    per /64 (one host usually owns a whole /64), IPv4-mapped IPv6 as IPv4.
//
// Times are the caller's clock (ns since 1970). Thread-safe: one mutex,
// held only for map operations.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>
#include <unordered_map>

namespace rehab::clinic {

struct ThrottleOptions {
  int pair_free = 5;      // failures of one source on one account before its back-off
  int source_free = 20;   // failures of one source on any accounts before its back-off
  int account_free = 10;  // failures on one account from all sources before failing sources wait
  std::chrono::milliseconds base{1000};  // the first wait; doubles per further failure
  std::chrono::seconds pair_cap{15 * 60};
  std::chrono::seconds source_cap{15 * 60};
  std::chrono::seconds account_cap{5 * 60};
  std::chrono::seconds memory{3600};  // failures are forgotten this long after the last one (at least the caps)
  std::size_t max_entries = 10000;    // per table
};

enum class ThrottleScope { kNone, kPair, kSource, kAccount };
std::string_view to_string(ThrottleScope s);

class LoginThrottle {
 public:
  struct Verdict {
    bool allowed = true;
    ThrottleScope scope = ThrottleScope::kNone;
    std::int64_t retry_after_ns = 0;
    // Refused: the first refusal of this wait, worth an audit entry; later
    // refusals of the same wait are only counted (unaudited) and reported
    // with the next audited one, so a blocked attacker cannot flood the log.
    bool audit = false;
    std::uint64_t unaudited_before = 0;
  };
  enum class Outcome { kSuccess, kFailure, kAbandoned };

  explicit LoginThrottle(ThrottleOptions o = {});

  // Before checking a password. Allowed: one attempt is reserved, to be
  // reported with finish() whatever happens.
  Verdict begin(const std::string& account, std::string_view remote, std::int64_t now);
  // The outcome of an allowed attempt (kAbandoned: the password was not
  // checked, e.g. the store failed). For a failure, the returned verdict is
  // refused when that failure starts a wait for this pair or source.
  Verdict finish(const std::string& account, std::string_view remote, Outcome outcome, std::int64_t now);

  // Records held in all three tables (memory bound: 3 * max_entries).
  std::size_t size() const;
  const ThrottleOptions& options() const { return o_; }
  // The source a remote address counts as (see the rule above).
  static std::string source_key(std::string_view remote);

 private:
  struct Rec {
    int failures = 0;
    int pending = 0;
    std::int64_t last_failure = 0;
    // End of the last wait an audit entry was asked for (the account's wait
    // of a failing source is kept on the source's record, apart).
    std::int64_t audited_wait = -1;
    std::int64_t audited_account_wait = -1;
    std::uint64_t unaudited = 0;
  };
  using Table = std::unordered_map<std::string, Rec>;

  std::int64_t wait_ns(int failures, int free, std::chrono::seconds cap) const;
  void forget(Rec& r, std::int64_t now) const;
  Rec& touch(Table& t, const std::string& key, std::int64_t now);
  void make_room(Table& t, std::int64_t now);
  static void drop_if_idle(Table& t, const std::string& key);
  static std::string pair_key(const std::string& account, const std::string& source);
  Verdict refuse(Rec& r, ThrottleScope scope, std::int64_t wait_end, std::int64_t now) const;
  static void reset(Rec& r);

  ThrottleOptions o_;
  mutable std::mutex mutex_;
  Table pairs_, sources_, accounts_;
};

}  // namespace rehab::clinic
