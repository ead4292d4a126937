// Password guesses: LoginThrottle's rule alone (per account and source,
// per source, per account; exponential back-off with caps; parallel
// attempts; bounded tables), then ClinicCore with the injected clock: an
// attacked account still logs in from a clean address, a spraying source is
// refused before the password is checked, a password change's current
// password is throttled like a login, and throttled attempts are audited.
#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/service/core.hpp"
#include "clinic/service/throttle.hpp"

namespace rehab::clinic {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using Outcome = LoginThrottle::Outcome;

constexpr std::int64_t kS = 1'000'000'000;
constexpr std::int64_t kT0 = 1'741'000'000'000'000'000;

// A distinct IPv4 address per i.
std::string ip4(int i) {
  return std::to_string(10 + i / 65536) + "." + std::to_string((i / 256) % 256) + "." + std::to_string(i % 256) + ".7";
}

ThrottleOptions small() {
  ThrottleOptions o;
  o.pair_free = 3;
  o.source_free = 6;
  o.account_free = 10;
  o.base = std::chrono::seconds(1);
  o.pair_cap = std::chrono::seconds(60);
  o.source_cap = std::chrono::seconds(120);
  o.account_cap = std::chrono::seconds(30);
  o.memory = std::chrono::seconds(600);
  return o;
}

// One guess: begin, and when allowed, a failure. Returns begin's verdict.
LoginThrottle::Verdict fail_once(LoginThrottle& t, const std::string& account, const std::string& source,
                                 std::int64_t now) {
  auto v = t.begin(account, source, now);
  if (v.allowed) t.finish(account, source, Outcome::kFailure, now);
  return v;
}

TEST(LoginThrottleRule, PairBackOffDoublesIsCappedAndNeverLocksForGood) {
  ThrottleOptions o = small();
  o.source_free = 1000;  // the pair's rule alone
  o.account_free = 1000;
  LoginThrottle t(o);
  std::int64_t now = kT0;
  for (int i = 0; i < 2; ++i) ASSERT_TRUE(fail_once(t, "alice", "192.0.2.1", now).allowed);
  // The third failure starts a 1 s wait.
  ASSERT_TRUE(t.begin("alice", "192.0.2.1", now).allowed);
  auto after = t.finish("alice", "192.0.2.1", Outcome::kFailure, now);
  EXPECT_FALSE(after.allowed);
  EXPECT_EQ(after.scope, ThrottleScope::kPair);
  EXPECT_EQ(after.retry_after_ns, 1 * kS);
  auto v = t.begin("alice", "192.0.2.1", now + kS / 2);
  EXPECT_FALSE(v.allowed);
  EXPECT_EQ(v.retry_after_ns, kS / 2);
  // Refused attempts do not count and do not extend the wait.
  for (int i = 0; i < 10; ++i) EXPECT_FALSE(t.begin("alice", "192.0.2.1", now + kS / 2).allowed);
  // Then 2 s, 4 s, 8 s, ... up to the 60 s cap, each from the last failure.
  std::int64_t wait = 1 * kS;
  for (int n = 4; n <= 16; ++n) {
    EXPECT_FALSE(t.begin("alice", "192.0.2.1", now + wait - 1).allowed) << "failure " << n;
    now += wait;
    ASSERT_TRUE(t.begin("alice", "192.0.2.1", now).allowed) << "failure " << n;
    after = t.finish("alice", "192.0.2.1", Outcome::kFailure, now);
    wait = std::min(wait * 2, 60 * kS);
    EXPECT_FALSE(after.allowed);
    EXPECT_EQ(after.retry_after_ns, wait) << "failure " << n;
  }
  // Capped: 60 s after the last failure the next guess is checked again.
  EXPECT_FALSE(t.begin("alice", "192.0.2.1", now + 60 * kS - 1).allowed);
  ASSERT_TRUE(t.begin("alice", "192.0.2.1", now + 60 * kS).allowed);
  // A success resets the pair: two free failures again, the third starts at 1 s.
  t.finish("alice", "192.0.2.1", Outcome::kSuccess, now + 60 * kS);
  for (int i = 0; i < 2; ++i) EXPECT_TRUE(fail_once(t, "alice", "192.0.2.1", now + 61 * kS).allowed);
  ASSERT_TRUE(t.begin("alice", "192.0.2.1", now + 61 * kS).allowed);
  EXPECT_EQ(t.finish("alice", "192.0.2.1", Outcome::kFailure, now + 61 * kS).retry_after_ns, 1 * kS);
}

TEST(LoginThrottleRule, ASuccessDoesNotBuyASourceMoreGuessesOnOtherAccounts) {
  LoginThrottle t(small());
  for (int i = 0; i < 5; ++i) fail_once(t, "user" + std::to_string(i), "203.0.113.9", kT0);
  // The attacker logs into an account of its own from the same address...
  ASSERT_TRUE(t.begin("mallory", "203.0.113.9", kT0).allowed);
  t.finish("mallory", "203.0.113.9", Outcome::kSuccess, kT0);
  // ... and the sixth failure still starts the source's wait.
  fail_once(t, "user5", "203.0.113.9", kT0);
  EXPECT_EQ(t.begin("user6", "203.0.113.9", kT0).scope, ThrottleScope::kSource);
}

TEST(LoginThrottleRule, AnAttackedAccountHoldsBackFailingSourcesOnlyUpToItsCap) {
  LoginThrottle t(small());
  std::int64_t now = kT0;
  // 40 sources fail once each: 40 failures on alice, none of them over its pair or source budget.
  for (int i = 0; i < 40; ++i) ASSERT_TRUE(fail_once(t, "alice", ip4(i), now).allowed) << i;
  // A source that failed recently waits (the account's back-off, capped at 30 s)...
  auto v = t.begin("alice", ip4(0), now + kS);
  EXPECT_FALSE(v.allowed);
  EXPECT_EQ(v.scope, ThrottleScope::kAccount);
  EXPECT_LE(v.retry_after_ns, 30 * kS);
  // ... a source without failures does not: the owner logs in from her workstation.
  v = t.begin("alice", "192.0.2.200", now + kS);
  EXPECT_TRUE(v.allowed);
  t.finish("alice", "192.0.2.200", Outcome::kSuccess, now + kS);
  // The attack goes on from fresh sources; a source that failed once is
  // still let through 30 s after its own failure: no indefinite lock-out.
  for (int i = 40; i < 70; ++i) fail_once(t, "alice", ip4(i), now + 20 * kS);
  EXPECT_FALSE(t.begin("alice", ip4(0), now + 29 * kS).allowed);
  EXPECT_TRUE(t.begin("alice", ip4(0), now + 30 * kS).allowed);
  // Other accounts are not affected for clean or failing sources.
  EXPECT_TRUE(t.begin("bob", ip4(1), now + kS).allowed);
}

TEST(LoginThrottleRule, ASourceSprayingAccountsIsRefusedForAll) {
  LoginThrottle t(small());
  const std::int64_t now = kT0;
  for (int i = 0; i < 6; ++i) ASSERT_TRUE(fail_once(t, "user" + std::to_string(i), "203.0.113.9", now).allowed);
  auto v = t.begin("alice", "203.0.113.9", now);
  EXPECT_FALSE(v.allowed);
  EXPECT_EQ(v.scope, ThrottleScope::kSource);
  // The first refusal of a wait was announced with the failure that started it;
  // later ones are counted, not audited one by one.
  EXPECT_FALSE(v.audit);
  EXPECT_FALSE(t.begin("alice", "203.0.113.9", now).audit);
  // A new wait (after the next failure) is reported with the refusals counted meanwhile.
  ASSERT_TRUE(t.begin("alice", "203.0.113.9", now + kS).allowed);
  auto after = t.finish("alice", "203.0.113.9", Outcome::kFailure, now + kS);
  EXPECT_FALSE(after.allowed);
  EXPECT_EQ(after.unaudited_before, 2u);
  EXPECT_TRUE(t.begin("alice", "198.51.100.1", now + kS).allowed);  // another source is not affected
}

TEST(LoginThrottleRule, ParallelAttemptsGetNoMoreGuessesThanSequentialOnes) {
  LoginThrottle t(small());
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(t.begin("alice", "192.0.2.1", kT0).allowed);
  auto v = t.begin("alice", "192.0.2.1", kT0);
  EXPECT_FALSE(v.allowed);
  EXPECT_EQ(v.scope, ThrottleScope::kPair);
  for (int i = 0; i < 3; ++i) t.finish("alice", "192.0.2.1", Outcome::kFailure, kT0);
  EXPECT_FALSE(t.begin("alice", "192.0.2.1", kT0).allowed);  // three failures: now the wait
}

TEST(LoginThrottleRule, TablesStayBoundedUnderManySources) {
  ThrottleOptions o = small();
  o.max_entries = 100;
  LoginThrottle t(o);
  for (int i = 0; i < 20000; ++i) fail_once(t, "user" + std::to_string(i % 5000), ip4(i), kT0 + std::int64_t{i} * 1'000'000);
  EXPECT_LE(t.size(), 3u * 100u);
  // Forgotten failures are dropped first: after the memory, the tables empty as they are used.
  for (int i = 0; i < 150; ++i) {
    auto v = t.begin("late" + std::to_string(i), ip4(100000 + i), kT0 + 3600 * kS);
    ASSERT_TRUE(v.allowed);
    t.finish("late" + std::to_string(i), ip4(100000 + i), Outcome::kSuccess, kT0 + 3600 * kS);
  }
  EXPECT_LE(t.size(), 3u * 100u);
}

TEST(LoginThrottleRule, SourcesAreAddressesIpv6PerSlash64) {
  EXPECT_EQ(LoginThrottle::source_key("192.0.2.1"), "192.0.2.1");
  EXPECT_EQ(LoginThrottle::source_key("::ffff:192.0.2.1"), "192.0.2.1");
  EXPECT_EQ(LoginThrottle::source_key("2001:db8:1:2:aaaa::1"), "2001:db8:1:2::/64");
  EXPECT_EQ(LoginThrottle::source_key("[2001:db8:1:2:bbbb::9]"), "2001:db8:1:2::/64");
  EXPECT_EQ(LoginThrottle::source_key("::1"), "::1");
  EXPECT_EQ(LoginThrottle::source_key(""), "unknown");
  LoginThrottle t(small());
  for (int i = 0; i < 6; ++i)
    fail_once(t, "user" + std::to_string(i), "2001:db8:1:2::" + std::to_string(100 + i), kT0);
  EXPECT_FALSE(t.begin("alice", "2001:db8:1:2:ffff::1", kT0).allowed);  // the same /64
  EXPECT_TRUE(t.begin("alice", "2001:db8:1:3::1", kT0).allowed);
}

// ---------------------------------------------------------------- ClinicCore

class Throttled : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-login-throttle-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;  // the default throttle
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_; });
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
    ASSERT_TRUE(core_->directory().add_therapist(admin(), "alice", "Alice", rx::Role::kTherapist, "alice password 1"));
  }
  void TearDown() override {
    core_.reset();
    fs::remove_all(dir_);
  }
  static Principal admin() { return Principal{"", rx::Role::kAdmin, "root"}; }
  rx::Errc login_errc(const std::string& user, const std::string& pw, const std::string& remote) {
    auto r = core_->auth().login(user, pw, remote);
    return r ? rx::Errc::kOk : rx::kind(r.error());
  }
  int audited(const std::string& action) {
    rx::AuditFilter f;
    f.limit = 10000;
    auto a = core_->directory().audit(admin(), f);
    int n = 0;
    for (const auto& e : *a) n += e.action == action;
    return n;
  }

  fs::path dir_;
  std::int64_t now_ = kT0;
  std::unique_ptr<ClinicCore> core_;
};

TEST_F(Throttled, TheRightPasswordFromACleanAddressLogsInWhileTheAccountIsAttacked) {
  // An attacker guesses alice's password from many addresses, three times each.
  for (int i = 0; i < 12; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NE(login_errc("alice", "guess " + std::to_string(k), ip4(i)), rx::Errc::kOk);
  // Alice, from her own workstation, with her password: logged in.
  auto r = core_->auth().login("alice", "alice password 1", "192.0.2.50");
  ASSERT_TRUE(r) << r.error().message;
  // An address that just failed on alice waits, with a message saying why.
  r = core_->auth().login("alice", "alice password 1", ip4(3));
  ASSERT_FALSE(r);
  EXPECT_EQ(rx::kind(r.error()), rx::Errc::kThrottled);
  EXPECT_THAT(r.error().message, HasSubstr("several addresses"));
  // ... but not for longer than the account cap (5 min).
  now_ += 5 * 60 * kS;
  EXPECT_EQ(login_errc("alice", "alice password 1", ip4(3)), rx::Errc::kOk);
}

TEST_F(Throttled, ASprayingAddressIsRefusedBeforeThePasswordIsCheckedAndAudited) {
  const std::string attacker = "203.0.113.66";
  for (int i = 0; i < 20; ++i) login_errc("user" + std::to_string(i), "wrong password", attacker);
  // Over its budget: refused even with alice's right password, before it is checked.
  auto r = core_->auth().login("alice", "alice password 1", attacker);
  ASSERT_FALSE(r);
  EXPECT_EQ(rx::kind(r.error()), rx::Errc::kThrottled);
  EXPECT_THAT(r.error().message, HasSubstr("from this address"));
  for (int i = 0; i < 5; ++i) EXPECT_EQ(login_errc("alice", "guess", attacker), rx::Errc::kThrottled);
  EXPECT_EQ(audited("login.failed"), 20);
  // The wait was announced with the failure that started it (locked: true);
  // its refusals are counted into the next audited entry, not logged one by one.
  now_ += 2 * kS;
  EXPECT_EQ(login_errc("alice", "guess", attacker), rx::Errc::kThrottled);  // fails, next wait
  rx::AuditFilter f;
  f.entity_id = "alice";
  auto a = core_->directory().audit(admin(), f);
  ASSERT_FALSE(a->empty());
  EXPECT_EQ(a->front().action, "login.failed");
  const auto d = nlohmann::json::parse(a->front().detail);
  EXPECT_EQ(d["locked"], true);
  EXPECT_EQ(d["limit"], "source");
  EXPECT_EQ(d["refused_unaudited_before"], 6);
  // Alice elsewhere is not affected.
  EXPECT_EQ(login_errc("alice", "alice password 1", "192.0.2.50"), rx::Errc::kOk);
}

TEST_F(Throttled, ARefusedAttemptIsAuditedOncePerWait) {
  const std::string src = "192.0.2.77";
  for (int i = 0; i < 5; ++i) login_errc("alice", "wrong password", src);  // the fifth starts a 1 s wait
  // Refusals in a wait that a failure announced (login.failed, locked) are counted, not logged.
  for (int i = 0; i < 4; ++i) EXPECT_EQ(login_errc("alice", "alice password 1", src), rx::Errc::kThrottled);
  EXPECT_EQ(audited("login.throttled"), 0);
  now_ += 1 * kS;
  EXPECT_EQ(login_errc("alice", "wrong password", src), rx::Errc::kThrottled);  // the sixth: a 2 s wait
  rx::AuditFilter f;
  f.entity_id = "alice";
  auto a = core_->directory().audit(admin(), f);
  ASSERT_FALSE(a->empty());
  EXPECT_EQ(nlohmann::json::parse(a->front().detail)["refused_unaudited_before"], 4);
  // A wait no failure announced: alice is under attack (ten failures) and
  // an address that just failed on another account tries her. Audited once.
  for (int i = 0; i < 4; ++i) login_errc("alice", "wrong password", ip4(i));
  login_errc("bob", "wrong password", "192.0.2.78");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(login_errc("alice", "alice password 1", "192.0.2.78"), rx::Errc::kThrottled);
  EXPECT_EQ(audited("login.throttled"), 1);
  a = core_->directory().audit(admin(), f);
  ASSERT_EQ(a->front().action, "login.throttled");
  const auto d = nlohmann::json::parse(a->front().detail);
  EXPECT_EQ(d["limit"], "account");
  EXPECT_EQ(d["remote"], "192.0.2.78");
}

TEST_F(Throttled, GuessingTheCurrentPasswordInAPasswordChangeIsThrottled) {
  auto s = core_->auth().login("alice", "alice password 1", "192.0.2.50");
  ASSERT_TRUE(s);
  auto who = core_->auth().authenticate(s->token);
  ASSERT_TRUE(who);
  int wrong = 0, throttled = 0;
  for (int i = 0; i < 8; ++i) {
    auto r = core_->auth().set_password(*who, "alice", "guess " + std::to_string(i), "a new password 1");
    ASSERT_FALSE(r);
    (rx::kind(r.error()) == rx::Errc::kThrottled ? throttled : wrong)++;
  }
  EXPECT_EQ(wrong, 4);
  EXPECT_EQ(throttled, 4);
  // Refused before it is checked, even with the right current password.
  auto r = core_->auth().set_password(*who, "alice", "alice password 1", "a new password 1");
  ASSERT_FALSE(r);
  EXPECT_EQ(rx::kind(r.error()), rx::Errc::kThrottled);
  EXPECT_GE(audited("password.failed"), 5);
  // After the wait, the right current password works.
  now_ += 15 * 60 * kS;
  s = core_->auth().login("alice", "alice password 1", "192.0.2.50");
  ASSERT_TRUE(s);
  who = core_->auth().authenticate(s->token);
  r = core_->auth().set_password(*who, "alice", "alice password 1", "a new password 1");
  EXPECT_TRUE(r) << r.error().message;
}

}  // namespace
}  // namespace rehab::clinic
