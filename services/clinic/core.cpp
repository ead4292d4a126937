#include "services/clinic/core.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "device/core/clock.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::size_t kMaxCareTeam = 32;

Failure failure(Error e) { return Failure{std::move(e), {}}; }
tl::unexpected<Failure> fail_outcome(Errc c, std::string m, rx::FieldErrors f = {}) {
  return tl::unexpected<Failure>(Failure{Error{rx::make_error_code(c), std::move(m)}, std::move(f)});
}

bool valid_utf8(const std::string& s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    if (c < 0x80) {
      n = 0;
    } else if ((c & 0xE0) == 0xC0 && c >= 0xC2) {
      n = 1;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2;
    } else if ((c & 0xF8) == 0xF0 && c <= 0xF4) {
      n = 3;
    } else {
      return false;
    }
    if (n > 0 && i + n >= s.size()) return false;  // truncated sequence
    for (std::size_t k = 1; k <= n; ++k)
      if ((static_cast<unsigned char>(s[i + k]) & 0xC0) != 0x80) return false;
    i += n + 1;
  }
  return true;
}

}  // namespace

Status check_id(const std::string& id, std::size_t max, const std::string& what) {
  if (id.empty()) return rx::fail(Errc::kInvalid, what + " is required");
  if (id.size() > max)
    return rx::fail(Errc::kInvalid, what + " '" + id.substr(0, max) + "...' is longer than " + std::to_string(max) +
                                        " characters");
  auto ok_char = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '-';
  };
  const bool first_ok = (id[0] >= 'a' && id[0] <= 'z') || (id[0] >= 'A' && id[0] <= 'Z') || (id[0] >= '0' && id[0] <= '9');
  if (!first_ok || !std::all_of(id.begin(), id.end(), ok_char))
    return rx::fail(Errc::kInvalid, what + " '" + id +
                                        "' may only hold letters, digits, '.', '_' and '-' and must start with a "
                                        "letter or digit");
  return {};
}

Status check_text(const std::string& s, std::size_t max, const std::string& what, bool multiline) {
  if (s.size() > max)
    return rx::fail(Errc::kInvalid, what + " is " + std::to_string(s.size()) + " bytes long (at most " +
                                        std::to_string(max) + ")");
  if (!valid_utf8(s)) return rx::fail(Errc::kInvalid, what + " is not valid UTF-8");
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if ((u < 0x20 && !(multiline && (c == '\n' || c == '\t'))) || u == 0x7F)
      return rx::fail(Errc::kInvalid, what + " contains a control character");
  }
  return {};
}

ClinicCore::ClinicCore(std::unique_ptr<rx::ClinicStore> store, CoreOptions options, Clock clock)
    : store_(std::move(store)),
      options_(options),
      clock_(clock ? std::move(clock) : Clock(&utc_ns)),
      throttle_(options.throttle) {
  if (!init_crypto()) log("libsodium failed to initialise: logins will fail");
}

const std::string& ClinicCore::dummy_hash() {
  // A hash with the configured cost, verified when the user is unknown, so
  // a login attempt takes as long whether or not the account exists. Made
  // on first use: a local console never needs it.
  std::call_once(dummy_once_, [this] {
    auto h = hash_password(new_token(), options_.hash_cost);
    if (h) dummy_hash_ = *h;
  });
  return dummy_hash_;
}

ClinicCore::~ClinicCore() = default;

int ClinicCore::schema_version() const {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return store_->schema_version();
}

void ClinicCore::log(const std::string& line) const {
  std::fprintf(stderr, "rehab-clinic %s: %s\n", rx::format_utc(clock_()).c_str(), line.c_str());
}

void ClinicCore::bump() {
  {
    std::lock_guard<std::mutex> lock(gen_mutex_);
    ++generation_;
  }
  gen_cv_.notify_all();
}

std::uint64_t ClinicCore::generation() const {
  std::lock_guard<std::mutex> lock(gen_mutex_);
  return generation_;
}

bool ClinicCore::wait_generation(std::uint64_t seen, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(gen_mutex_);
  return gen_cv_.wait_for(lock, timeout, [&] { return generation_ != seen; });
}

Status ClinicCore::require_admin(const Principal& p) const {
  if (!p.is_admin()) return rx::fail(Errc::kForbidden, "only an admin may do this (you are " + p.actor() + ")");
  return {};
}

Result<bool> ClinicCore::bootstrap_admin(const std::string& id, const std::string& name, const std::string& password) {
  if (auto ok = check_id(id, 64, "therapist id"); !ok) return tl::unexpected(ok.error());
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto n = store_->therapist_count();
    if (!n) return tl::unexpected(n.error());
    if (*n > 0) return false;
  }
  if (auto ok = check_password_rules(password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  auto h = hash_password(password, options_.hash_cost);
  if (!h) return tl::unexpected(h.error());
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto t = store_->add_therapist({id, name.empty() ? id : name, rx::Role::kAdmin, *h}, system_ctx("system:bootstrap"));
  if (!t) return tl::unexpected(t.error());
  return true;
}

// ---------------------------------------------------------------- authentication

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

Error ClinicCore::throttled(const LoginThrottle::Verdict& v, const std::string& actor, const std::string& action,
                            const std::string& account, const std::string& remote) {
  if (v.audit) {
    std::lock_guard<std::mutex> lock(store_mutex_);
    (void)store_->append_audit({0, clock_(), actor, action, "therapist", account,
                                json({{"remote", remote},
                                      {"source", LoginThrottle::source_key(remote)},
                                      {"limit", std::string(to_string(v.scope))},
                                      {"retry_after_s", (v.retry_after_ns + kNsPerS - 1) / kNsPerS},
                                      {"refused_unaudited_before", v.unaudited_before}})
                                    .dump()});
  }
  return Error{rx::make_error_code(Errc::kThrottled), wait_message(v, account)};
}

Result<LoginResult> ClinicCore::login(const std::string& user, const std::string& password, const std::string& remote) {
  if (user.empty() || password.empty()) return rx::fail(Errc::kInvalid, "user and password are required");
  const std::string key = user.substr(0, 64);
  // The throttle decides before the password is checked (no Argon2id for a refused guess).
  if (auto v = throttle_.begin(key, remote, clock_()); !v.allowed)
    return tl::unexpected(throttled(v, "anonymous", "login.throttled", key, remote));
  std::string hash;
  std::optional<rx::Therapist> who;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto h = store_->password_hash(key);
    if (h) {
      hash = *h;
      auto t = store_->therapist(key);
      if (t) who = *t;
    } else if (rx::kind(h.error()) != Errc::kNotFound) {
      throttle_.finish(key, remote, LoginThrottle::Outcome::kAbandoned, clock_());
      return tl::unexpected(h.error());
    }
  }
  // Outside the lock: Argon2id takes its time by design.
  const bool ok = verify_password(who ? hash : dummy_hash(), password) && who.has_value();
  if (!ok) {
    const auto after = throttle_.finish(key, remote, LoginThrottle::Outcome::kFailure, clock_());
    json detail = {{"remote", remote}, {"locked", !after.allowed}};
    if (!after.allowed) {
      detail["limit"] = std::string(to_string(after.scope));
      detail["retry_after_s"] = (after.retry_after_ns + kNsPerS - 1) / kNsPerS;
    }
    if (after.unaudited_before > 0) detail["refused_unaudited_before"] = after.unaudited_before;
    {
      std::lock_guard<std::mutex> lock(store_mutex_);
      (void)store_->append_audit({0, clock_(), "anonymous", "login.failed", "therapist", key, detail.dump()});
    }
    if (!after.allowed)
      return rx::fail(Errc::kThrottled, "invalid user name or password; " + wait_message(after, key));
    return rx::fail(Errc::kUnauthorized, "invalid user name or password");
  }
  throttle_.finish(key, remote, LoginThrottle::Outcome::kSuccess, clock_());
  if (!who->active) {
    std::lock_guard<std::mutex> lock(store_mutex_);
    (void)store_->append_audit({0, clock_(), "anonymous", "login.refused", "therapist", key,
                                json({{"remote", remote}, {"reason", "disabled"}}).dump()});
    return rx::fail(Errc::kForbidden, "the account '" + key + "' is disabled");
  }
  LoginResult r;
  r.token = new_token();
  r.therapist = *who;
  const std::int64_t now = clock_();
  rx::AuthSession s{token_hash(r.token), key, now, now + options_.session_lifetime.count() * kNsPerS, now,
                    options_.session_idle.count() * kNsPerS};
  r.expires_utc_ns = s.expires_utc_ns;
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto st = store_->create_auth_session(s, {"therapist:" + key, now}); !st) return tl::unexpected(st.error());
  return r;
}

Result<Principal> ClinicCore::authenticate(const std::string& token) {
  if (token.empty())
    return rx::fail(Errc::kUnauthorized, "log in first: this request needs a session token (Authorization: Bearer ...)");
  if (token.size() != 64 || token.find_first_not_of("0123456789abcdef") != std::string::npos)
    return rx::fail(Errc::kUnauthorized, "the session token is malformed: log in again");
  const std::string h = token_hash(token);
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto s = store_->auth_session(h);
  if (!s) return tl::unexpected(s.error());
  if (!*s) return rx::fail(Errc::kUnauthorized, "the session is unknown or has ended: log in again");
  const std::int64_t now = clock_();
  const rx::AuthSession& a = **s;
  if (now >= a.expires_utc_ns || now >= a.last_used_utc_ns + a.idle_timeout_ns) {
    (void)store_->delete_auth_session(h, {"system:expiry", now});
    return rx::fail(Errc::kUnauthorized, "the session expired: log in again");
  }
  auto t = store_->therapist(a.therapist_id);
  if (!t) return rx::fail(Errc::kUnauthorized, "the session's therapist no longer exists: log in again");
  if (!t->active) return rx::fail(Errc::kForbidden, "the account '" + t->id + "' is disabled");
  if (now - a.last_used_utc_ns > 10 * kNsPerS) (void)store_->touch_auth_session(h, now);
  return Principal{t->id, t->role, {}};
}

Status ClinicCore::logout(const std::string& token, const Principal& who) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return store_->delete_auth_session(token_hash(token), ctx(who));
}

// ---------------------------------------------------------------- therapists

Result<rx::Therapist> ClinicCore::add_therapist(const Principal& p, const std::string& id, const std::string& name,
                                                rx::Role role, const std::string& password) {
  if (auto ok = require_admin(p); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_id(id, 64, "therapist id"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_text(name, 128, "name"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_password_rules(password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  auto h = hash_password(password, options_.hash_cost);
  if (!h) return tl::unexpected(h.error());
  std::lock_guard<std::mutex> lock(store_mutex_);
  return store_->add_therapist({id, name.empty() ? id : name, role, *h}, ctx(p));
}

Result<std::vector<rx::Therapist>> ClinicCore::therapists(const Principal&) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return store_->therapists();
}

Result<rx::Therapist> ClinicCore::therapist(const Principal&, const std::string& id) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return store_->therapist(id);
}

Result<rx::Therapist> ClinicCore::update_therapist(const Principal& p, const rx::TherapistUpdate& u,
                                                   std::int64_t revision) {
  const bool self = !p.is_local() && p.therapist_id == u.id;
  if (!p.is_admin() && !(self && !u.role && !u.active && !u.password_hash))
    return rx::fail(Errc::kForbidden, "only an admin may change another therapist's account, role or status");
  if (u.name)
    if (auto ok = check_text(*u.name, 128, "name"); !ok) return tl::unexpected(ok.error());
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto cur = store_->therapist(u.id);
  if (!cur) return cur;
  const bool loses_admin = cur->role == rx::Role::kAdmin && cur->active &&
                           ((u.role && *u.role != rx::Role::kAdmin) || (u.active && !*u.active));
  if (loses_admin) {
    auto all = store_->therapists();
    if (!all) return tl::unexpected(all.error());
    const auto admins = std::count_if(all->begin(), all->end(), [](const rx::Therapist& t) {
      return t.active && t.role == rx::Role::kAdmin;
    });
    if (admins <= 1) return rx::fail(Errc::kConflict, "at least one active admin must remain");
  }
  return store_->update_therapist(u, revision, ctx(p));
}

Result<rx::Therapist> ClinicCore::set_password(const Principal& p, const std::string& id,
                                               const std::string& current_password, const std::string& new_password,
                                               const std::string& remote) {
  const bool self = !p.is_local() && p.therapist_id == id;
  if (!self && !p.is_admin()) return rx::fail(Errc::kForbidden, "only an admin may set another therapist's password");
  if (auto ok = check_password_rules(new_password); !ok) return rx::fail(Errc::kInvalid, ok.error().message);
  // Guessing the current password with a borrowed session is guessing a
  // login: the same throttle, the same counts.
  if (self)
    if (auto v = throttle_.begin(id, remote, clock_()); !v.allowed)
      return tl::unexpected(throttled(v, p.actor(), "password.throttled", id, remote));
  auto give_up = [&] {
    if (self) throttle_.finish(id, remote, LoginThrottle::Outcome::kAbandoned, clock_());
  };
  std::string old_hash;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto h = store_->password_hash(id);
    if (!h) {
      give_up();
      return tl::unexpected(h.error());
    }
    old_hash = *h;
  }
  if (self) {
    if (current_password.empty() || !verify_password(old_hash, current_password)) {
      const auto after = throttle_.finish(id, remote, LoginThrottle::Outcome::kFailure, clock_());
      json detail = {{"remote", remote}, {"locked", !after.allowed}};
      if (!after.allowed) {
        detail["limit"] = std::string(to_string(after.scope));
        detail["retry_after_s"] = (after.retry_after_ns + kNsPerS - 1) / kNsPerS;
      }
      {
        std::lock_guard<std::mutex> lock(store_mutex_);
        (void)store_->append_audit({0, clock_(), p.actor(), "password.failed", "therapist", id, detail.dump()});
      }
      if (!after.allowed) return rx::fail(Errc::kThrottled, "the current password is wrong; " + wait_message(after, id));
      return rx::fail(Errc::kUnauthorized, "the current password is wrong");
    }
    throttle_.finish(id, remote, LoginThrottle::Outcome::kSuccess, clock_());
  }
  auto h = hash_password(new_password, options_.hash_cost);
  if (!h) return tl::unexpected(h.error());
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto cur = store_->therapist(id);
  if (!cur) return cur;
  rx::TherapistUpdate u;
  u.id = id;
  u.password_hash = *h;
  return store_->update_therapist(u, cur->revision, ctx(p));
}

// ---------------------------------------------------------------- access

bool ClinicCore::treats(const Principal& p, const rx::Patient& pt) {
  if (p.is_admin()) return true;
  if (p.therapist_id.empty()) return false;
  return pt.therapist_id == p.therapist_id ||
         std::find(pt.care_team.begin(), pt.care_team.end(), p.therapist_id) != pt.care_team.end();
}

Error ClinicCore::deny_locked(const Principal& p, const std::string& type, const std::string& id,
                              const std::string& action, Errc code, const std::string& message) {
  (void)store_->append_audit({0, clock_(), p.actor(), "access.denied", type, id,
                              json({{"action", action}, {"status", code == Errc::kNotFound ? 404 : 403}}).dump()});
  return Error{rx::make_error_code(code), message};
}

Result<rx::Patient> ClinicCore::patient_locked(const Principal& p, const std::string& id, const std::string& action) {
  auto pt = store_->patient(id);
  if (p.is_admin()) return pt;
  if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return pt;
  if (pt && treats(p, *pt)) return pt;
  const std::string message = "patient " + id + " does not exist or is not in your care";
  // Nothing can exist under a malformed id: not worth an audit entry.
  if (!check_id(id, 64, "patient id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny_locked(p, "patient", id, action, Errc::kNotFound, message));
}

Result<rx::Device> ClinicCore::device_locked(const Principal& p, const std::string& id, const std::string& action) {
  auto d = store_->device(id);
  if (p.is_admin()) return d;
  if (!d && rx::kind(d.error()) != Errc::kNotFound) return d;
  if (d && d->assigned_patient_id.empty()) return d;
  if (d) {
    auto pt = store_->patient(d->assigned_patient_id);
    if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return tl::unexpected(pt.error());
    if (pt && treats(p, *pt)) return d;
  }
  const std::string message = "device " + id + " does not exist or is assigned to a patient not in your care";
  if (!check_id(id, 32, "device id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny_locked(p, "device", id, action, Errc::kNotFound, message));
}

Result<rx::PrescriptionVersion> ClinicCore::prescription_locked(const Principal& p, const std::string& id,
                                                                std::optional<std::uint32_t> version,
                                                                const std::string& action) {
  if (p.is_admin()) return store_->prescription(id, version);
  const std::string message = "prescription " + id + " does not exist or is not for a patient in your care";
  auto latest = store_->prescription(id, std::nullopt);
  if (!latest && rx::kind(latest.error()) != Errc::kNotFound) return latest;
  if (latest) {
    auto pt = store_->patient(latest->patient_id);
    if (!pt && rx::kind(pt.error()) != Errc::kNotFound) return tl::unexpected(pt.error());
    if (pt && treats(p, *pt)) return version ? store_->prescription(id, version) : latest;
  }
  if (!check_id(id, 64, "prescription id")) return rx::fail(Errc::kNotFound, message);
  return tl::unexpected(deny_locked(p, "prescription", id, action, Errc::kNotFound, message));
}

Result<std::optional<std::set<std::string>>> ClinicCore::treated_locked(const Principal& p) {
  if (p.is_admin()) return std::optional<std::set<std::string>>();
  auto all = store_->patients();
  if (!all) return tl::unexpected(all.error());
  std::set<std::string> mine;
  for (const auto& pt : *all)
    if (treats(p, pt)) mine.insert(pt.id);
  return std::optional<std::set<std::string>>(std::move(mine));
}

Status ClinicCore::prescribe_access_locked(const Principal& p, const PrescribeRequest& r, const std::string& action) {
  if (p.is_admin()) return {};
  if (auto ok = check_id(r.patient_id, 64, "patient id"); !ok) return ok;
  if (auto ok = check_id(r.device_id, 32, "device id"); !ok) return ok;
  if (auto pt = patient_locked(p, r.patient_id, action); !pt) return tl::unexpected(pt.error());
  if (auto d = device_locked(p, r.device_id, action); !d) return tl::unexpected(d.error());
  if (!r.prescription_id.empty())
    if (auto v = prescription_locked(p, r.prescription_id, std::nullopt, action); !v) return tl::unexpected(v.error());
  return {};
}

// ---------------------------------------------------------------- patients

Result<rx::Patient> ClinicCore::add_patient(const Principal& p, const NewPatientRequest& r) {
  if (!r.id.empty())
    if (auto ok = check_id(r.id, 64, "patient id"); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_text(r.alias, 128, "alias"); !ok) return tl::unexpected(ok.error());
  if (!r.therapist_id.empty())
    if (auto ok = check_id(r.therapist_id, 64, "therapist id"); !ok) return tl::unexpected(ok.error());
  if (r.identity) {
    const auto& i = *r.identity;
    for (const auto& [v, what] : {std::pair{&i.full_name, "full_name"}, std::pair{&i.record_number, "record_number"},
                                  std::pair{&i.contact, "contact"}})
      if (auto ok = check_text(*v, 256, what); !ok) return tl::unexpected(ok.error());
    if (!i.birth_date.empty())
      if (auto problem = rx::birth_date_problem(i.birth_date, clock_())) return rx::fail(Errc::kInvalid, *problem);
  }
  rx::Patient pt;
  pt.alias = r.alias;
  pt.therapist_id = r.therapist_id;
  std::lock_guard<std::mutex> lock(store_mutex_);
  // A therapist registers patients into their own care.
  if (!p.is_admin()) {
    if (pt.therapist_id.empty()) pt.therapist_id = p.therapist_id;
    if (pt.therapist_id != p.therapist_id)
      return tl::unexpected(deny_locked(p, "therapist", pt.therapist_id, "patient.create", Errc::kForbidden,
                                        "a therapist registers patients into their own care: therapist_id must be " +
                                            p.therapist_id + " (or left out); an admin may name another therapist"));
  }
  for (int attempt = 0;; ++attempt) {
    pt.id = r.id.empty() ? "P-" + random_code(8) : r.id;
    auto out = store_->add_patient(pt, r.identity, ctx(p));
    if (out || !r.id.empty() || rx::kind(out.error()) != Errc::kConflict || attempt >= 4) return out;
  }
}

Result<std::vector<rx::Patient>> ClinicCore::patients(const Principal& p) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto all = store_->patients();
  if (!all || p.is_admin()) return all;
  std::vector<rx::Patient> mine;
  for (auto& pt : *all)
    if (treats(p, pt)) mine.push_back(std::move(pt));
  return mine;
}

Result<rx::Patient> ClinicCore::patient(const Principal& p, const std::string& id) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return patient_locked(p, id, "patient.read");
}

Result<rx::Patient> ClinicCore::update_patient(const Principal& p, const rx::PatientUpdate& u, std::int64_t revision) {
  if (u.alias)
    if (auto ok = check_text(*u.alias, 128, "alias"); !ok) return tl::unexpected(ok.error());
  if (u.therapist_id && !u.therapist_id->empty())
    if (auto ok = check_id(*u.therapist_id, 64, "therapist id"); !ok) return tl::unexpected(ok.error());
  std::optional<std::vector<std::string>> team;
  if (u.care_team) {
    if (u.care_team->size() > kMaxCareTeam)
      return rx::fail(Errc::kInvalid, "a care team has at most " + std::to_string(kMaxCareTeam) + " therapists");
    for (const auto& t : *u.care_team)
      if (auto ok = check_id(t, 64, "care_team therapist id"); !ok) return tl::unexpected(ok.error());
    team = *u.care_team;
    std::sort(team->begin(), team->end());
    team->erase(std::unique(team->begin(), team->end()), team->end());
  }
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto cur = patient_locked(p, u.id, "patient.update");
  if (!cur) return cur;
  // Who treats the patient is changed by the responsible therapist or an admin.
  const bool hands_over = u.therapist_id && *u.therapist_id != cur->therapist_id;
  const bool changes_team = team && *team != cur->care_team;
  if (!p.is_admin() && (hands_over || changes_team) && cur->therapist_id != p.therapist_id)
    return tl::unexpected(deny_locked(p, "patient", u.id, hands_over ? "patient.handover" : "patient.care_team",
                                      Errc::kForbidden,
                                      "only patient " + u.id + "'s responsible therapist (" +
                                          (cur->therapist_id.empty() ? std::string("none") : cur->therapist_id) +
                                          ") or an admin may change who treats the patient"));
  return store_->update_patient(u, revision, ctx(p));
}

Result<std::optional<rx::PatientIdentity>> ClinicCore::identity(const Principal& p, const std::string& patient_id) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto pt = patient_locked(p, patient_id, "patient.identity.read"); !pt) return tl::unexpected(pt.error());
  return store_->read_identity(patient_id, ctx(p));  // audited by the store
}

Status ClinicCore::set_identity(const Principal& p, const std::string& patient_id, const rx::PatientIdentity& i) {
  for (const auto& [v, what] : {std::pair{&i.full_name, "full_name"}, std::pair{&i.record_number, "record_number"},
                                std::pair{&i.contact, "contact"}})
    if (auto ok = check_text(*v, 256, what); !ok) return ok;
  if (!i.birth_date.empty())
    if (auto problem = rx::birth_date_problem(i.birth_date, clock_())) return rx::fail(Errc::kInvalid, *problem);
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto pt = patient_locked(p, patient_id, "patient.identity.set"); !pt) return tl::unexpected(pt.error());
  return store_->set_identity(patient_id, i, ctx(p));
}

// ---------------------------------------------------------------- devices

Result<rx::Device> ClinicCore::register_device(const Principal& p, const std::string& id, rx::DeviceModel model,
                                               const std::string& serial) {
  if (auto ok = check_id(id, 32, "device id"); !ok) return tl::unexpected(ok.error());
  if (model == rx::DeviceModel::kUnknown) return rx::fail(Errc::kInvalid, "device model is required (spindle or ulrr)");
  if (auto ok = check_text(serial, 64, "serial"); !ok) return tl::unexpected(ok.error());
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto d = store_->register_device({id, model, serial}, ctx(p));
  if (d) bump();
  return d;
}

Result<std::vector<DeviceStatus>> ClinicCore::devices(const Principal& p) {
  std::vector<DeviceStatus> out;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto mine = treated_locked(p);
    if (!mine) return tl::unexpected(mine.error());
    // A therapist sees unassigned devices and those of patients in their care.
    auto visible = [&](const std::string& patient_id) {
      return !*mine || (*mine)->count(patient_id) > 0;
    };
    auto ds = store_->devices();
    if (!ds) return tl::unexpected(ds.error());
    for (auto& d : *ds) {
      if (!d.assigned_patient_id.empty() && !visible(d.assigned_patient_id)) continue;
      DeviceStatus s;
      auto versions = store_->device_versions(d.id);
      if (!versions) return tl::unexpected(versions.error());
      s.target = target_of(*versions);
      s.in_force = in_force_of(*versions);
      // An unassigned device's last prescription may be another therapist's patient's.
      if (s.target && !visible(s.target->patient_id)) s.target.reset();
      if (s.in_force && !visible(s.in_force->patient_id)) s.in_force.reset();
      s.device = std::move(d);
      out.push_back(std::move(s));
    }
  }
  const std::int64_t now = clock_();
  std::lock_guard<std::mutex> lock(live_mutex_);
  for (auto& s : out) {
    if (auto it = live_.find(s.device.id); it != live_.end()) s.live = it->second;
    const std::int64_t seen = s.live ? std::max(s.live->received_utc_ns, s.device.last_seen_utc_ns)
                                     : s.device.last_seen_utc_ns;
    if (s.live) s.device.last_seen_utc_ns = seen;
    s.online = s.live && online_locked(*s.live, now);
    if (auto r = recording_.find(s.device.id); r != recording_.end()) s.recording = r->second;
    s.recording_state = recording_state_locked(s.device.id, s.online, s.live ? &*s.live : nullptr, now);
  }
  return out;
}

Result<DeviceStatus> ClinicCore::device(const Principal& p, const std::string& id) {
  auto all = devices(p);
  if (!all) return tl::unexpected(all.error());
  for (auto& d : *all)
    if (d.device.id == id) return std::move(d);
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto d = device_locked(p, id, "device.read"); !d) return tl::unexpected(d.error());
  return rx::fail(Errc::kNotFound, "device " + id + " does not exist");  // removed meanwhile
}

Result<rx::Device> ClinicCore::assign_device(const Principal& p, const std::string& device_id,
                                             const std::string& patient_id, std::optional<std::int64_t> revision) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (!p.is_admin()) {
    if (auto d = device_locked(p, device_id, "device.assign"); !d) return d;
    if (!patient_id.empty())
      if (auto pt = patient_locked(p, patient_id, "device.assign"); !pt) return tl::unexpected(pt.error());
  }
  return store_->assign_device(device_id, patient_id, revision, ctx(p));
}

Result<rx::DeviceCaps> ClinicCore::device_caps(const Principal& p, const std::string& device_id) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto d = device_locked(p, device_id, "device.schema");
  if (!d) return tl::unexpected(d.error());
  return rx::device_caps(*d);
}

// ---------------------------------------------------------------- prescriptions

namespace {
struct Validation {
  rx::Plan plan;
  rx::DeviceCaps caps;
  rx::Device device;
};

// With the store lock held.
Outcome<Validation> validate_locked(rx::ClinicStore& store, const PrescribeRequest& r, std::int64_t now) {
  if (auto ok = check_id(r.patient_id, 64, "patient id"); !ok) return tl::unexpected(failure(ok.error()));
  if (auto ok = check_id(r.device_id, 32, "device id"); !ok) return tl::unexpected(failure(ok.error()));
  auto patient = store.patient(r.patient_id);
  if (!patient) return tl::unexpected(failure(patient.error()));
  auto device = store.device(r.device_id);
  if (!device) return tl::unexpected(failure(device.error()));
  if (!device->assigned_patient_id.empty() && device->assigned_patient_id != r.patient_id)
    return fail_outcome(Errc::kConflict, "device " + r.device_id + " is assigned to patient " +
                                             device->assigned_patient_id + ", not " + r.patient_id);
  json doc;
  if (!r.plan_text.empty()) {
    if (r.plan) return fail_outcome(Errc::kInvalid, "give either a plan document or a plan file's text, not both");
    auto fmt = rx::parse_plan_format(r.plan_format);
    if (!fmt)
      return fail_outcome(Errc::kInvalid, "plan_format must be \"toml\" or \"json\", got \"" + r.plan_format + "\"");
    auto d = rx::read_plan_document(r.plan_text, *fmt);
    if (!d)
      return fail_outcome(Errc::kValidation, "the plan file is malformed: " + d.error().front().message, d.error());
    doc = std::move(*d);
  } else if (r.plan) {
    doc = *r.plan;
  } else {
    return fail_outcome(Errc::kInvalid, "a plan is required (plan, or plan_text with plan_format)");
  }
  rx::DeviceCaps caps = rx::device_caps(*device);
  auto check = rx::check_plan(doc, caps, now);
  if (!check.ok()) {
    const auto n = check.errors.size();
    // The message is built before the errors are moved into the failure.
    std::string message = "the prescription for device " + r.device_id + " (" +
                          std::string(rx::to_string(caps.model)) + ", limits: " + caps.source + ") fails validation: " +
                          std::to_string(n) + (n == 1 ? " problem: " : " problems; first: ") +
                          rx::describe({check.errors.front()});
    return fail_outcome(Errc::kValidation, std::move(message), std::move(check.errors));
  }
  return Validation{std::move(*check.plan), std::move(caps), std::move(*device)};
}
}  // namespace

Outcome<ValidatedPlan> ClinicCore::validate(const Principal& p, const PrescribeRequest& r) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto ok = prescribe_access_locked(p, r, "prescription.validate"); !ok) return tl::unexpected(failure(ok.error()));
  auto v = validate_locked(*store_, r, clock_());
  if (!v) return tl::unexpected(v.error());
  return ValidatedPlan{std::move(v->plan), std::move(v->caps)};
}

Outcome<rx::PrescriptionVersion> ClinicCore::prescribe(const Principal& p, const PrescribeRequest& r) {
  if (!r.prescription_id.empty())
    if (auto ok = check_id(r.prescription_id, 64, "prescription id"); !ok) return tl::unexpected(failure(ok.error()));
  if (r.plan_text.size() > rx::kMaxPlanBytes)
    return fail_outcome(Errc::kInvalid, "the plan file is larger than " + std::to_string(rx::kMaxPlanBytes) + " bytes");
  std::unique_lock<std::mutex> lock(store_mutex_);
  if (auto ok = prescribe_access_locked(p, r, "prescription.issue"); !ok) return tl::unexpected(failure(ok.error()));
  // Validation and storing happen under one lock: nothing in this process
  // changes the device's capabilities in between.
  auto v = validate_locked(*store_, r, clock_());
  if (!v) return tl::unexpected(v.error());
  rx::NewVersion nv;
  nv.prescription_id = r.prescription_id;
  nv.base_version = r.base_version;
  if (nv.prescription_id.empty()) {
    // A plan for a patient and device that already have a prescription in
    // force continues it as a new version.
    auto existing = store_->prescriptions({r.patient_id, r.device_id});
    if (!existing) return tl::unexpected(failure(existing.error()));
    for (const auto& e : *existing)
      if (e.active) {
        nv.prescription_id = e.id;
        break;
      }
    if (nv.prescription_id.empty() && r.base_version)
      return fail_outcome(Errc::kConflict, "base_version " + std::to_string(*r.base_version) + " given, but patient " +
                                               r.patient_id + " has no prescription in force on device " + r.device_id);
  }
  nv.new_id = "RX-" + random_code(10);
  nv.patient_id = r.patient_id;
  nv.device_id = r.device_id;
  nv.therapist_id = p.issuer();
  nv.plan = std::move(v->plan);
  if (!r.plan_text.empty()) {
    nv.source_format = r.plan_format;
    nv.source_text = r.plan_text;
  } else {
    nv.source_format = "json";
    nv.source_text = r.plan->dump(2);
  }
  auto out = store_->issue(nv, ctx(p));
  lock.unlock();
  if (!out) return tl::unexpected(failure(out.error()));
  bump();
  return std::move(*out);
}

Result<rx::PrescriptionVersion> ClinicCore::revoke(const Principal& p, const std::string& id,
                                                   std::optional<std::uint32_t> base_version, const std::string& reason) {
  if (auto ok = check_text(reason, 255, "reason"); !ok) return tl::unexpected(ok.error());
  std::unique_lock<std::mutex> lock(store_mutex_);
  if (auto v = prescription_locked(p, id, std::nullopt, "prescription.revoke"); !v) return v;
  auto out = store_->revoke(id, base_version, p.issuer(), reason, ctx(p));
  lock.unlock();
  if (out) bump();
  return out;
}

Result<rx::PrescriptionVersion> ClinicCore::prescription(const Principal& p, const std::string& id,
                                                         std::optional<std::uint32_t> version) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  return prescription_locked(p, id, version, "prescription.read");
}

Result<std::vector<rx::PrescriptionVersion>> ClinicCore::history(const Principal& p, const std::string& id) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (auto v = prescription_locked(p, id, std::nullopt, "prescription.read"); !v) return tl::unexpected(v.error());
  return store_->history(id);
}

Result<std::vector<rx::PrescriptionVersion>> ClinicCore::prescriptions(const Principal& p,
                                                                       const rx::PrescriptionFilter& f) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto mine = treated_locked(p);
  if (!mine) return tl::unexpected(mine.error());
  if (*mine && f.patient_id && (*mine)->count(*f.patient_id) == 0) {
    // Listing another therapist's patient's prescriptions: nothing, as for a
    // patient that does not exist, and the attempt is audited.
    if (check_id(*f.patient_id, 64, "patient id"))
      (void)deny_locked(p, "patient", *f.patient_id, "prescription.list", Errc::kNotFound, "");
    return std::vector<rx::PrescriptionVersion>{};
  }
  auto all = store_->prescriptions(f);
  if (!all || !*mine) return all;
  std::vector<rx::PrescriptionVersion> out;
  for (auto& v : *all)
    if ((*mine)->count(v.patient_id) > 0) out.push_back(std::move(v));
  return out;
}

Result<json> ClinicCore::adherence(const Principal& p, const std::string& patient_id, int days) {
  if (days < 1 || days > 366) return rx::fail(Errc::kInvalid, "days must lie in 1..366, got " + std::to_string(days));
  const std::int64_t now = clock_();
  const std::int64_t to = rx::day_start(now) + rx::kNsPerDay;
  const std::int64_t from = to - static_cast<std::int64_t>(days) * rx::kNsPerDay;
  std::vector<rx::PrescriptionVersion> in_force;
  std::vector<rx::SessionRecord> sessions;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto pt = patient_locked(p, patient_id, "patient.adherence");
    if (!pt) return tl::unexpected(pt.error());
    auto rxs = store_->prescriptions({patient_id, std::nullopt});
    if (!rxs) return tl::unexpected(rxs.error());
    for (auto& v : *rxs)
      if (v.active) in_force.push_back(std::move(v));
    auto s = store_->sessions(patient_id, from, to);
    if (!s) return tl::unexpected(s.error());
    sessions = std::move(*s);
  }
  double expected = 0.0;
  json per_rx = json::array();
  std::vector<std::uint32_t> per_day_limit(static_cast<std::size_t>(days), 0);
  for (const auto& v : in_force) {
    const auto& sc = v.plan.schedule;
    const std::int64_t start = std::max(from, sc.start_utc_ns);
    const std::int64_t end = sc.end_utc_ns == 0 ? to : std::min(to, sc.end_utc_ns);
    const double active_days = end > start ? static_cast<double>(end - start) / static_cast<double>(rx::kNsPerDay) : 0.0;
    const double exp = sc.sessions_per_week * active_days / 7.0;
    expected += exp;
    for (int d = 0; d < days; ++d) {
      const std::int64_t day = from + d * rx::kNsPerDay;
      if (day + rx::kNsPerDay > sc.start_utc_ns && (sc.end_utc_ns == 0 || day < sc.end_utc_ns))
        per_day_limit[static_cast<std::size_t>(d)] += sc.sessions_per_day;
    }
    per_rx.push_back({{"prescription_id", v.id},
                      {"version", v.version},
                      {"device_id", v.device_id},
                      {"sessions_per_day", sc.sessions_per_day},
                      {"sessions_per_week", sc.sessions_per_week},
                      {"start_date", rx::format_date(sc.start_utc_ns)},
                      {"expected_sessions", std::round(exp * 10) / 10}});
  }
  int completed = 0, partial = 0;
  json day_rows = json::array();
  for (int d = 0; d < days; ++d) {
    const std::int64_t day = from + d * rx::kNsPerDay;
    int c = 0, pa = 0;
    for (const auto& s : sessions)
      if (s.started_utc_ns >= day && s.started_utc_ns < day + rx::kNsPerDay) (s.completed ? c : pa)++;
    completed += c;
    partial += pa;
    const auto limit = per_day_limit[static_cast<std::size_t>(d)];
    day_rows.push_back({{"date", rx::format_date(day)},
                        {"completed", c},
                        {"partial", pa},
                        {"sessions_per_day", limit},
                        {"over_daily_limit", limit > 0 && static_cast<std::uint32_t>(c + pa) > limit}});
  }
  json out = {{"patient_id", patient_id},
              {"days", days},
              {"from_date", rx::format_date(from)},
              {"to_date", rx::format_date(to - 1)},
              {"prescriptions", per_rx},
              {"expected_sessions", std::round(expected * 10) / 10},
              {"completed_sessions", completed},
              {"partial_sessions", partial},
              {"per_day", day_rows}};
  out["adherence_percent"] =
      expected > 0 ? json(std::min(100.0, std::round(1000.0 * completed / expected) / 10.0)) : json(nullptr);
  json ss = json::array();
  for (const auto& s : sessions) ss.push_back(rx::to_json(s));
  out["sessions"] = ss;
  return out;
}

Result<std::vector<rx::AuditEntry>> ClinicCore::audit(const Principal& p, const rx::AuditFilter& f) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  if (p.is_admin()) return store_->audit(f);
  // A therapist reads their own actions, what happened to their own account,
  // and the entries of the patients in their care and of those patients'
  // prescriptions. Device entries are admins' (a device's history names the
  // patients it served before).
  auto mine = treated_locked(p);
  if (!mine) return tl::unexpected(mine.error());
  rx::AuditScope scope;
  scope.actors.push_back(p.actor());
  scope.entities.emplace_back("therapist", p.therapist_id);
  for (const auto& id : **mine) scope.entities.emplace_back("patient", id);
  auto rxs = store_->prescriptions({});
  if (!rxs) return tl::unexpected(rxs.error());
  for (const auto& v : *rxs)
    if ((*mine)->count(v.patient_id) > 0) scope.entities.emplace_back("prescription", v.id);
  rx::AuditFilter scoped = f;
  scoped.scope = std::move(scope);
  return store_->audit(scoped);
}

// ---------------------------------------------------------------- delivery

std::optional<rx::PrescriptionVersion> ClinicCore::in_force_of(const std::vector<rx::PrescriptionVersion>& versions) {
  for (auto it = versions.rbegin(); it != versions.rend(); ++it)
    if (it->delivery == rx::Delivery::kAccepted) return *it;
  return std::nullopt;
}

std::optional<rx::PrescriptionVersion> ClinicCore::target_of(const std::vector<rx::PrescriptionVersion>& versions) {
  if (versions.empty()) return std::nullopt;
  // The newest version, unless the device refused it: then the one it
  // accepted last stays on the topic (a late joiner must get what is in force).
  if (versions.back().delivery != rx::Delivery::kRejected) return versions.back();
  return in_force_of(versions);
}

std::vector<rx::PrescriptionVersion> ClinicCore::publication_targets() {
  std::vector<rx::PrescriptionVersion> out;
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto ds = store_->devices();
  if (!ds) {
    log("cannot read devices: " + ds.error().message);
    return out;
  }
  for (const auto& d : *ds) {
    auto versions = store_->device_versions(d.id);
    if (!versions) {
      log("cannot read prescriptions of device " + d.id + ": " + versions.error().message);
      continue;
    }
    if (auto t = target_of(*versions)) out.push_back(std::move(*t));
  }
  return out;
}

void ClinicCore::mark_published(const rx::PrescriptionVersion& v, std::int64_t t_utc_ns) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto cur = store_->prescription(v.id, v.version);
  if (!cur) return;
  if (cur->delivery == rx::Delivery::kPending || cur->published_utc_ns == 0) {
    const auto state = cur->delivery == rx::Delivery::kPending ? rx::Delivery::kPublished : cur->delivery;
    if (auto ok = store_->set_delivery(v.id, v.version, state, cur->delivery_reason, t_utc_ns, 0,
                                       system_ctx("system:dds"));
        !ok)
      log("cannot record the publication of " + v.id + " v" + std::to_string(v.version) + ": " + ok.error().message);
  }
}

void ClinicCore::on_ack(const Ack& a) {
  const std::string actor = "device:" + a.device_id;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto v = store_->prescription(a.prescription_id, a.version);
    if (!v) {
      log("acknowledgement from " + a.device_id + " for unknown prescription " + a.prescription_id + " v" +
          std::to_string(a.version) + " ignored");
      (void)store_->append_audit({0, clock_(), actor, "prescription.ack.unknown", "prescription", a.prescription_id,
                                  json({{"version", a.version}, {"accepted", a.accepted}}).dump()});
      return;
    }
    if (v->device_id != a.device_id) {
      log("acknowledgement from " + a.device_id + " for " + a.prescription_id + " (a prescription of device " +
          v->device_id + ") ignored");
      (void)store_->append_audit({0, clock_(), actor, "prescription.ack.mismatch", "prescription", a.prescription_id,
                                  json({{"version", a.version}, {"device_id", v->device_id}}).dump()});
      return;
    }
    const rx::ChangeContext c = system_ctx(actor);
    if (a.accepted) {
      if (v->delivery != rx::Delivery::kAccepted || v->acked_utc_ns != a.t_utc_ns)
        (void)store_->set_delivery(v->id, v->version, rx::Delivery::kAccepted, "", 0, a.t_utc_ns, c);
      // Older versions of the device are no longer in force.
      auto all = store_->device_versions(a.device_id);
      if (all) {
        for (const auto& w : *all) {
          if (w.issue_seq >= v->issue_seq) continue;
          if (w.delivery == rx::Delivery::kAccepted || w.delivery == rx::Delivery::kPublished ||
              w.delivery == rx::Delivery::kPending)
            (void)store_->set_delivery(w.id, w.version, rx::Delivery::kSuperseded, "", 0, 0, c);
        }
      }
    } else {
      const std::string reason = a.reason.empty() ? "rejected without a reason" : a.reason;
      if (v->delivery != rx::Delivery::kRejected || v->delivery_reason != reason)
        (void)store_->set_delivery(v->id, v->version, rx::Delivery::kRejected, reason, 0, a.t_utc_ns, c);
      log("device " + a.device_id + " rejected " + v->id + " v" + std::to_string(v->version) + ": " + reason);
    }
  }
  bump();
}

void ClinicCore::on_device_info(const rx::DeviceInfoUpdate& u) {
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    auto d = store_->apply_device_info(u, system_ctx("device:" + u.id));
    if (!d) {
      log("cannot store DeviceInfo of " + u.id + ": " + d.error().message);
      return;
    }
  }
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    auto& l = live_[u.id];
    l.received_utc_ns = std::max(l.received_utc_ns, u.received_utc_ns);
  }
  bump();
}

void ClinicCore::on_device_state(const std::string& device_id, const LiveState& s) {
  std::lock_guard<std::mutex> lock(live_mutex_);
  auto it = live_.find(device_id);
  if (it == live_.end() || it->second.session_id != s.session_id) session_since_[device_id] = s.received_utc_ns;
  live_[device_id] = s;
  seen_pending_[device_id] = s.received_utc_ns;
}

void ClinicCore::on_recording_progress(const std::string& device_id, RecordingView r) {
  const std::int64_t now = clock_();
  std::lock_guard<std::mutex> lock(live_mutex_);
  auto it = recording_.find(device_id);
  // Several recorders (multi-site) may report one device: the newest stored sample counts.
  if (it != recording_.end() && r.last_sequence <= it->second.last_sequence &&
      it->second.last_sample_utc_ns >= r.last_sample_utc_ns)
    return;
  r.advanced_utc_ns = now;
  recording_[device_id] = std::move(r);
}

bool ClinicCore::online_locked(const LiveState& l, std::int64_t now) const {
  return now - l.received_utc_ns < options_.offline_after.count() * 1'000'000;
}

RecordingState ClinicCore::recording_state_locked(const std::string& device_id, bool online, const LiveState* live,
                                                  std::int64_t now) const {
  const auto r = recording_.find(device_id);
  const auto since = session_since_.find(device_id);
  return recording_state(online, live, since == session_since_.end() ? now : since->second,
                         r == recording_.end() ? nullptr : &r->second, now,
                         options_.recording_stale_after.count() * 1'000'000);
}

std::string_view to_string(RecordingState s) {
  switch (s) {
    case RecordingState::kOffline: return "offline";
    case RecordingState::kIdle: return "idle";
    case RecordingState::kPending: return "pending";
    case RecordingState::kRecorded: return "recorded";
    case RecordingState::kNotRecorded: return "not_recorded";
  }
  return "unknown";
}

RecordingState recording_state(bool online, const LiveState* live, std::int64_t session_since_utc_ns,
                               const RecordingView* r, std::int64_t now_utc_ns, std::int64_t stale_after_ns) {
  if (!online || live == nullptr) return RecordingState::kOffline;
  if (live->session_id.empty()) return RecordingState::kIdle;
  if (r != nullptr && now_utc_ns - r->advanced_utc_ns < stale_after_ns) return RecordingState::kRecorded;
  if (now_utc_ns - session_since_utc_ns < stale_after_ns) return RecordingState::kPending;
  return RecordingState::kNotRecorded;
}

void ClinicCore::on_session(const rx::SessionRecord& s) {
  std::lock_guard<std::mutex> lock(store_mutex_);
  auto r = store_->record_session(s);
  if (!r) log("cannot store session " + s.session_id + " of " + s.device_id + ": " + r.error().message);
}

void ClinicCore::flush_last_seen() {
  const std::int64_t now = clock_();
  std::map<std::string, std::int64_t> pending;
  {
    std::lock_guard<std::mutex> lock(live_mutex_);
    if (now - last_flush_utc_ns_ < options_.last_seen_flush.count() * kNsPerS) return;
    last_flush_utc_ns_ = now;
    pending.swap(seen_pending_);
  }
  std::lock_guard<std::mutex> lock(store_mutex_);
  for (const auto& [id, t] : pending) (void)store_->record_device_seen(id, t);
  (void)store_->purge_auth_sessions(now);
}

void ClinicCore::set_link_state(bool up, const std::string& detail) {
  std::lock_guard<std::mutex> lock(live_mutex_);
  link_up_ = up;
  link_detail_ = detail;
}

json ClinicCore::health() {
  const std::int64_t now = clock_();
  std::lock_guard<std::mutex> lock(live_mutex_);
  int online = 0, not_recorded = 0;
  for (const auto& [id, l] : live_) {
    const bool on = online_locked(l, now);
    if (on) ++online;
    if (recording_state_locked(id, on, &l, now) == RecordingState::kNotRecorded) ++not_recorded;
  }
  // devices_not_recorded > 0: a session is running whose samples the site
  // database does not get (monitoring alerts on it).
  return {{"status", "ok"},
          {"service", "rehab-clinic"},
          {"time_utc", rx::format_utc(now)},
          {"dds", {{"up", link_up_}, {"detail", link_detail_}}},
          {"devices_online", online},
          {"devices_not_recorded", not_recorded}};
}

}  // namespace rehab::clinic
