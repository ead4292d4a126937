#include "clinic/service/authentication.hpp"

#include <optional>
#include <utility>

#include "clinic/service/checks.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {
constexpr std::int64_t kNsPerS = 1'000'000'000;
}  // namespace

Authentication::Authentication(ServiceContext& c) : c_(c), throttle_(c.options().throttle) {
  if (!init_crypto()) c_.log("libsodium failed to initialise: logins will fail", rehab::log::Level::kError);
}

const std::string& Authentication::dummy_hash() {
  // Made on first use: a local console never needs it.
  std::call_once(dummy_once_, [this] {
    auto h = hash_password(new_token(), c_.options().hash_cost);
    if (h) dummy_hash_ = *h;
  });
  return dummy_hash_;
}

Result<bool> Authentication::bootstrap_admin(const std::string& id, const std::string& name, const std::string& password) {
  if (auto ok = check_id(id, contract::kEntityIdMaxLength, "therapist id"); !ok) return tl::unexpected(ok.error());
  {
    auto lock = c_.lock();
    auto n = c_.store().therapist_count();
    if (!n) return tl::unexpected(n.error());
    if (*n > 0) return false;
  }
  if (auto ok = check_password_rules(password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  auto h = hash_password(password, c_.options().hash_cost);
  if (!h) return tl::unexpected(h.error());
  auto lock = c_.lock();
  auto t = c_.store().add_therapist({id, name.empty() ? id : name, rx::Role::kAdmin, *h}, c_.system_ctx("system:bootstrap"));
  if (!t) return tl::unexpected(t.error());
  return true;
}



namespace {
std::string seconds_text(std::int64_t ns) { return std::to_string((ns + kNsPerS - 1) / kNsPerS) + " s"; }

std::string wait_message(const LoginThrottle::Verdict& v, const std::string& account) {
  switch (v.scope) {
    case ThrottleScope::kSource:
      return "too many failed password attempts from this address: try again in " + seconds_text(v.retry_after_ns);
    case ThrottleScope::kAccount:
      return "too many failed password attempts for '" + account +
             "' from several addresses, and this address failed recently: try again in " +
             seconds_text(v.retry_after_ns);
    default:
      return "too many failed password attempts for '" + account + "' from this address: try again in " +
             seconds_text(v.retry_after_ns);
  }
}
}  // namespace

Error Authentication::throttled(const LoginThrottle::Verdict& v, const std::string& actor, const std::string& action,
                            const std::string& account, const std::string& remote) {
  if (v.audit) {
    auto lock = c_.lock();
    (void)c_.store().append_audit({0, c_.now(), actor, action, "therapist", account,
                                json({{"remote", remote},
                                      {"source", LoginThrottle::source_key(remote)},
                                      {"limit", std::string(to_string(v.scope))},
                                      {"retry_after_s", (v.retry_after_ns + kNsPerS - 1) / kNsPerS},
                                      {"refused_unaudited_before", v.unaudited_before}})
                                    .dump()});
  }
  return Error{rx::make_error_code(Errc::kThrottled), wait_message(v, account)};
}

Result<LoginResult> Authentication::login(const std::string& user, const std::string& password, const std::string& remote) {
  if (user.empty() || password.empty()) return rx::fail(Errc::kInvalid, "user and password are required");
  const std::string key = user.substr(0, 64);
  // The throttle decides before the password is checked (no Argon2id for a refused guess).
  if (auto v = throttle_.begin(key, remote, c_.now()); !v.allowed)
    return tl::unexpected(throttled(v, "anonymous", "login.throttled", key, remote));
  std::string hash;
  std::optional<rx::Therapist> who;
  {
    auto lock = c_.lock();
    auto h = c_.store().password_hash(key);
    if (h) {
      hash = *h;
      auto t = c_.store().therapist(key);
      if (t) who = *t;
    } else if (rx::kind(h.error()) != Errc::kNotFound) {
      throttle_.finish(key, remote, LoginThrottle::Outcome::kAbandoned, c_.now());
      return tl::unexpected(h.error());
    }
  }
  // Outside the lock: Argon2id takes its time by design.
  const bool ok = verify_password(who ? hash : dummy_hash(), password) && who.has_value();
  if (!ok) {
    const auto after = throttle_.finish(key, remote, LoginThrottle::Outcome::kFailure, c_.now());
    json detail = {{"remote", remote}, {"locked", !after.allowed}};
    if (!after.allowed) {
      detail["limit"] = std::string(to_string(after.scope));
      detail["retry_after_s"] = (after.retry_after_ns + kNsPerS - 1) / kNsPerS;
    }
    if (after.unaudited_before > 0) detail["refused_unaudited_before"] = after.unaudited_before;
    {
      auto lock = c_.lock();
      (void)c_.store().append_audit({0, c_.now(), "anonymous", "login.failed", "therapist", key, detail.dump()});
    }
    if (!after.allowed)
      return rx::fail(Errc::kThrottled, "invalid user name or password; " + wait_message(after, key));
    return rx::fail(Errc::kUnauthorized, "invalid user name or password");
  }
  throttle_.finish(key, remote, LoginThrottle::Outcome::kSuccess, c_.now());
  if (!who->active) {
    auto lock = c_.lock();
    (void)c_.store().append_audit({0, c_.now(), "anonymous", "login.refused", "therapist", key,
                                json({{"remote", remote}, {"reason", "disabled"}}).dump()});
    return rx::fail(Errc::kForbidden, "the account '" + key + "' is disabled");
  }
  LoginResult r;
  r.token = new_token();
  r.therapist = *who;
  const std::int64_t now = c_.now();
  rx::AuthSession s{token_hash(r.token), key, now, now + c_.options().session_lifetime.count() * kNsPerS, now,
                    c_.options().session_idle.count() * kNsPerS};
  r.expires_utc_ns = s.expires_utc_ns;
  auto lock = c_.lock();
  if (auto st = c_.store().create_auth_session(s, {"therapist:" + key, now}); !st) return tl::unexpected(st.error());
  return r;
}

Result<Principal> Authentication::authenticate(const std::string& token) {
  if (token.empty())
    return rx::fail(Errc::kUnauthorized, "log in first: this request needs a session token (Authorization: Bearer ...)");
  if (token.size() != 64 || token.find_first_not_of("0123456789abcdef") != std::string::npos)
    return rx::fail(Errc::kUnauthorized, "the session token is malformed: log in again");
  const std::string h = token_hash(token);
  auto lock = c_.lock();
  auto s = c_.store().auth_session(h);
  if (!s) return tl::unexpected(s.error());
  if (!*s) return rx::fail(Errc::kUnauthorized, "the session is unknown or has ended: log in again");
  const std::int64_t now = c_.now();
  const rx::AuthSession& a = **s;
  if (now >= a.expires_utc_ns || now >= a.last_used_utc_ns + a.idle_timeout_ns) {
    (void)c_.store().delete_auth_session(h, {"system:expiry", now});
    return rx::fail(Errc::kUnauthorized, "the session expired: log in again");
  }
  auto t = c_.store().therapist(a.therapist_id);
  if (!t) return rx::fail(Errc::kUnauthorized, "the session's therapist no longer exists: log in again");
  if (!t->active) return rx::fail(Errc::kForbidden, "the account '" + t->id + "' is disabled");
  if (now - a.last_used_utc_ns > 10 * kNsPerS) (void)c_.store().touch_auth_session(h, now);
  return Principal{t->id, t->role, {}};
}

Status Authentication::logout(const std::string& token, const Principal& who) {
  auto lock = c_.lock();
  return c_.store().delete_auth_session(token_hash(token), c_.ctx(who));
}

Result<rx::Therapist> Authentication::set_password(const Principal& p, const std::string& id,
                                               const std::string& current_password, const std::string& new_password,
                                               const std::string& remote) {
  const bool self = !p.is_local() && p.therapist_id == id;
  if (!self && !p.is_admin()) return rx::fail(Errc::kForbidden, "only an admin may set another therapist's password");
  if (auto ok = check_password_rules(new_password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  // Guessing the current password with a borrowed session is guessing a
  // login: the same throttle, the same counts.
  if (self)
    if (auto v = throttle_.begin(id, remote, c_.now()); !v.allowed)
      return tl::unexpected(throttled(v, p.actor(), "password.throttled", id, remote));
  auto give_up = [&] {
    if (self) throttle_.finish(id, remote, LoginThrottle::Outcome::kAbandoned, c_.now());
  };
  std::string old_hash;
  {
    auto lock = c_.lock();
    auto h = c_.store().password_hash(id);
    if (!h) {
      give_up();
      return tl::unexpected(h.error());
    }
    old_hash = *h;
  }
  if (self) {
    if (current_password.empty() || !verify_password(old_hash, current_password)) {
      const auto after = throttle_.finish(id, remote, LoginThrottle::Outcome::kFailure, c_.now());
      json detail = {{"remote", remote}, {"locked", !after.allowed}};
      if (!after.allowed) {
        detail["limit"] = std::string(to_string(after.scope));
        detail["retry_after_s"] = (after.retry_after_ns + kNsPerS - 1) / kNsPerS;
      }
      {
        auto lock = c_.lock();
        (void)c_.store().append_audit({0, c_.now(), p.actor(), "password.failed", "therapist", id, detail.dump()});
      }
      if (!after.allowed) return rx::fail(Errc::kThrottled, "the current password is wrong; " + wait_message(after, id));
      return rx::fail(Errc::kUnauthorized, "the current password is wrong");
    }
    throttle_.finish(id, remote, LoginThrottle::Outcome::kSuccess, c_.now());
  }
  auto h = hash_password(new_password, c_.options().hash_cost);
  if (!h) return tl::unexpected(h.error());
  auto lock = c_.lock();
  auto cur = c_.store().therapist(id);
  if (!cur) return cur;
  rx::TherapistUpdate u;
  u.id = id;
  u.password_hash = *h;
  return c_.store().update_therapist(u, cur->revision, c_.ctx(p));
}


}  // namespace rehab::clinic
