#pragma once
// Authentication: therapist login (Argon2id, clinic/service/passwords.hpp),
// session tokens that expire (idle and absolute), password changes, and the
// throttling of password guesses (LoginThrottle, clinic/service/throttle.hpp:
// by account and source, capped back-off). Every failed or refused guess is
// audited.
//
// Thread safety: every public member is thread-safe; password hashing runs
// outside the store lock.
#include <mutex>
#include <string>

#include "clinic/service/context.hpp"

namespace rehab::clinic {

class Authentication {
 public:
  explicit Authentication(ServiceContext& c);
  Authentication(const Authentication&) = delete;
  Authentication& operator=(const Authentication&) = delete;

  const LoginThrottle& login_throttle() const { return throttle_; }

  // Creates an admin therapist when there is none yet; false when
  // therapists exist already (nothing changes then).
  Result<bool> bootstrap_admin(const std::string& id, const std::string& name, const std::string& password);
  // `remote`: the peer address (throttling by source, audit).
  Result<LoginResult> login(const std::string& user, const std::string& password, const std::string& remote);
  Result<Principal> authenticate(const std::string& token);
  Status logout(const std::string& token, const Principal& who);
  // Own password: current_password required, and its guesses throttled like
  // logins (same counts, `remote` the source); an admin may reset others'.
  Result<rx::Therapist> set_password(const Principal& p, const std::string& id, const std::string& current_password,
                                     const std::string& new_password, const std::string& remote = {});

 private:
  // A refused guess: audited (once per wait) as `action`, answered kThrottled.
  Error throttled(const LoginThrottle::Verdict& v, const std::string& actor, const std::string& action,
                  const std::string& account, const std::string& remote);
  // A hash with the configured cost, verified when the user is unknown, so
  // a login attempt takes as long whether or not the account exists.
  const std::string& dummy_hash();

  ServiceContext& c_;
  LoginThrottle throttle_;
  std::once_flag dummy_once_;
  std::string dummy_hash_;
};

}  // namespace rehab::clinic
