#include "clinic/service/throttle.hpp"

#include <algorithm>
#include <array>
#include <vector>

#include <arpa/inet.h>

namespace rehab::clinic {

namespace {
constexpr std::size_t kMaxKey = 64;  // account names and sources are cut to this (bounded records)
constexpr std::int64_t kInFlightRetryNs = 1'000'000'000;

std::int64_t ns(std::chrono::nanoseconds d) { return static_cast<std::int64_t>(d.count()); }
}  // namespace

std::string_view to_string(ThrottleScope s) {
  switch (s) {
    case ThrottleScope::kNone: return "none";
    case ThrottleScope::kPair: return "account_and_source";
    case ThrottleScope::kSource: return "source";
    case ThrottleScope::kAccount: return "account";
  }
  return "unknown";
}

LoginThrottle::LoginThrottle(ThrottleOptions o) : o_(o) {
  // A wait must not outlive the failures it is computed from.
  o_.memory = std::max({o_.memory, o_.pair_cap, o_.source_cap, o_.account_cap});
  o_.max_entries = std::max<std::size_t>(o_.max_entries, 8);
  o_.base = std::max(o_.base, std::chrono::milliseconds(1));
}

std::string LoginThrottle::source_key(std::string_view remote) {
  std::string r(remote.substr(0, kMaxKey));
  if (r.size() > 2 && r.front() == '[' && r.back() == ']') r = r.substr(1, r.size() - 2);
  if (r.empty()) return "unknown";
  std::array<unsigned char, 16> a{};
  if (inet_pton(AF_INET6, r.c_str(), a.data()) != 1) return r;  // IPv4 (or not an address): as given
  static constexpr std::array<unsigned char, 12> kV4Mapped{0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
  char text[INET6_ADDRSTRLEN] = {};
  if (std::equal(kV4Mapped.begin(), kV4Mapped.end(), a.begin())) {
    inet_ntop(AF_INET, a.data() + 12, text, sizeof text);
    return text;
  }
  static constexpr std::array<unsigned char, 16> kLoopback{0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
  if (a == kLoopback) return "::1";
  std::fill(a.begin() + 8, a.end(), 0);
  inet_ntop(AF_INET6, a.data(), text, sizeof text);
  return std::string(text) + "/64";
}

std::string LoginThrottle::pair_key(const std::string& account, const std::string& source) {
  return account.substr(0, kMaxKey) + '\x1f' + source;
}

std::int64_t LoginThrottle::wait_ns(int failures, int free, std::chrono::seconds cap) const {
  if (failures < free || failures <= 0) return 0;
  const int doublings = failures - std::max(free, 1);
  const std::int64_t cap_ns = ns(cap);
  std::int64_t w = ns(o_.base);
  for (int i = 0; i < doublings && w < cap_ns; ++i) w *= 2;
  return std::min(w, cap_ns);
}

void LoginThrottle::forget(Rec& r, std::int64_t now) const {
  if (r.failures > 0 && now - r.last_failure >= ns(o_.memory)) reset(r);
}

void LoginThrottle::reset(Rec& r) {
  const int pending = r.pending;
  r = Rec{};
  r.pending = pending;
}

void LoginThrottle::make_room(Table& t, std::int64_t now) {
  for (auto it = t.begin(); it != t.end();) {
    Rec& r = it->second;
    forget(r, now);
    it = (r.pending == 0 && r.failures == 0) ? t.erase(it) : std::next(it);
  }
  if (t.size() < o_.max_entries) return;
  // Still full of live failures: the eighth with the oldest last failure goes.
  std::vector<std::pair<std::int64_t, Table::iterator>> idle;
  idle.reserve(t.size());
  for (auto it = t.begin(); it != t.end(); ++it)
    if (it->second.pending == 0) idle.emplace_back(it->second.last_failure, it);
  const std::size_t n = std::min(idle.size(), std::max<std::size_t>(1, o_.max_entries / 8));
  if (n < idle.size())
    std::nth_element(idle.begin(), idle.begin() + static_cast<std::ptrdiff_t>(n), idle.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t i = 0; i < n; ++i) t.erase(idle[i].second);
}

LoginThrottle::Rec& LoginThrottle::touch(Table& t, const std::string& key, std::int64_t now) {
  auto it = t.find(key);
  if (it == t.end()) {
    if (t.size() >= o_.max_entries) make_room(t, now);
    it = t.emplace(key, Rec{}).first;
  }
  forget(it->second, now);
  return it->second;
}

void LoginThrottle::drop_if_idle(Table& t, const std::string& key) {
  auto it = t.find(key);
  if (it != t.end() && it->second.pending == 0 && it->second.failures == 0) t.erase(it);
}

LoginThrottle::Verdict LoginThrottle::refuse(Rec& r, ThrottleScope scope, std::int64_t wait_end,
                                             std::int64_t now) const {
  Verdict v;
  v.allowed = false;
  v.scope = scope;
  v.retry_after_ns = std::max<std::int64_t>(wait_end - now, 1);
  std::int64_t& audited = scope == ThrottleScope::kAccount ? r.audited_account_wait : r.audited_wait;
  if (audited != wait_end) {
    v.audit = true;
    v.unaudited_before = r.unaudited;
    r.unaudited = 0;
    audited = wait_end;
  } else {
    ++r.unaudited;
  }
  return v;
}

LoginThrottle::Verdict LoginThrottle::begin(const std::string& account, std::string_view remote, std::int64_t now) {
  const std::string source = source_key(remote);
  const std::string pk = pair_key(account, source);
  std::lock_guard<std::mutex> lock(mutex_);
  Rec& s = touch(sources_, source, now);
  Rec& p = touch(pairs_, pk, now);
  auto finish_refusal = [&](Verdict v) {
    drop_if_idle(pairs_, pk);
    drop_if_idle(sources_, source);
    return v;
  };
  // Waits that this source earned itself, on any account or on this one.
  if (const std::int64_t end = s.last_failure + wait_ns(s.failures, o_.source_free, o_.source_cap);
      s.failures > 0 && now < end)
    return finish_refusal(refuse(s, ThrottleScope::kSource, end, now));
  if (const std::int64_t end = p.last_failure + wait_ns(p.failures, o_.pair_free, o_.pair_cap);
      p.failures > 0 && now < end)
    return finish_refusal(refuse(p, ThrottleScope::kPair, end, now));
  // An account under attack: sources that failed recently wait; clean ones do not.
  if (auto a = accounts_.find(account.substr(0, kMaxKey)); a != accounts_.end() && s.failures > 0) {
    forget(a->second, now);
    const std::int64_t end = s.last_failure + wait_ns(a->second.failures, o_.account_free, o_.account_cap);
    if (a->second.failures > 0 && now < end) return finish_refusal(refuse(s, ThrottleScope::kAccount, end, now));
  }
  // Parallel attempts: no more at once than failures are still free.
  if (p.pending >= std::max(1, o_.pair_free - p.failures))
    return finish_refusal(refuse(p, ThrottleScope::kPair, p.last_failure + kInFlightRetryNs, now));
  if (s.pending >= std::max(1, o_.source_free - s.failures))
    return finish_refusal(refuse(s, ThrottleScope::kSource, s.last_failure + kInFlightRetryNs, now));
  ++p.pending;
  ++s.pending;
  return {};
}

LoginThrottle::Verdict LoginThrottle::finish(const std::string& account, std::string_view remote, Outcome outcome,
                                             std::int64_t now) {
  const std::string source = source_key(remote);
  const std::string pk = pair_key(account, source);
  std::lock_guard<std::mutex> lock(mutex_);
  Rec& s = touch(sources_, source, now);
  Rec& p = touch(pairs_, pk, now);
  s.pending = std::max(0, s.pending - 1);
  p.pending = std::max(0, p.pending - 1);
  Verdict v;
  if (outcome == Outcome::kFailure) {
    for (Rec* r : {&s, &p}) {
      ++r->failures;
      r->last_failure = now;
    }
    Rec& a = touch(accounts_, account.substr(0, kMaxKey), now);
    ++a.failures;
    a.last_failure = now;
    // Refusals not audited so far are reported with this failure.
    v.unaudited_before = s.unaudited + p.unaudited;
    s.unaudited = p.unaudited = 0;
    // Does this failure start a wait (the longest of the three)? The caller
    // audits it with the failure, so its first refusal is not audited again.
    const std::int64_t ws = wait_ns(s.failures, o_.source_free, o_.source_cap);
    const std::int64_t wp = wait_ns(p.failures, o_.pair_free, o_.pair_cap);
    const std::int64_t wa = wait_ns(a.failures, o_.account_free, o_.account_cap);
    if (ws > 0) s.audited_wait = now + ws;
    if (wp > 0) p.audited_wait = now + wp;
    if (wa > 0) s.audited_account_wait = now + wa;
    const std::int64_t w = std::max({ws, wp, wa});
    if (w > 0) {
      v.allowed = false;
      v.retry_after_ns = w;
      v.scope = w == ws ? ThrottleScope::kSource : w == wp ? ThrottleScope::kPair : ThrottleScope::kAccount;
    }
  } else if (outcome == Outcome::kSuccess) {
    reset(p);
  }
  drop_if_idle(pairs_, pk);
  drop_if_idle(sources_, source);
  return v;
}

std::size_t LoginThrottle::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return pairs_.size() + sources_.size() + accounts_.size();
}

}  // namespace rehab::clinic
