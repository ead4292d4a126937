#pragma once
// ClinicCore: the prescription manager's logic between its callers (the
// HTTP API, a local console, the DDS link) and its ClinicStore.
//
//  - Authentication: therapist login (Argon2id), session tokens that expire
//    (idle and absolute), throttling of password guesses (LoginThrottle,
//    services/clinic/throttle.hpp: by account and source, capped back-off).
//  - Authorisation: every call takes the Principal it acts for; only
//    authenticated therapists read or change data, only admins manage
//    therapists; a local console (file access to the database) acts as admin.
//
// Access rule (also in deploy/clinic/README.md, "Who sees which patient"):
//  - A patient is treated by its responsible therapist (Patient::therapist_id)
//    and the therapists of its care team (Patient::care_team). Admins (and a
//    local console) see and change everything.
//  - A therapist sees and changes only the patients they treat: the patient
//    list is filtered; the patient, its identity (each read audited by the
//    store), adherence, prescriptions (list, read, history, validate,
//    prescribe, revoke) and device assignments are refused for the others.
//  - Who treats a patient (therapist_id, care_team) is changed by the
//    responsible therapist or an admin; a care-team member gets 403. A
//    therapist registers patients into their own care (therapist_id: self).
//  - Devices: a therapist sees, assigns and prescribes on unassigned devices
//    and devices assigned to patients they treat; a visible unassigned
//    device's last prescription is shown only if it is for such a patient.
//  - Audit log: a therapist reads entries of their own actions, of their own
//    account, and of the patients they treat and those patients'
//    prescriptions; device entries (which name former patients) are admins'.
//  - A refused patient-, prescription- or device-scoped call is answered
//    kNotFound (404) with the same message as for an id that does not exist
//    ("... does not exist or is not in your care"): patient ids may be
//    chosen at registration (e.g. a record number), so their existence is
//    itself information; a list naming such a patient (prescriptions of
//    patient_id) is empty. Calls on a patient the caller does see but may not
//    make (changing who treats it) are kForbidden (403). Both are audited as
//    "access.denied" (actor, entity, detail {action, status}), identically for
//    an existing and a missing id.
//  - Validation: a prescription is validated against the target device's
//    capabilities (DeviceInfo or built-in defaults) and its own patient
//    limits before anything is stored; failures list every offending field.
//  - Delivery: which version the prescription topic must carry per device
//    (publication_targets), and the bookkeeping of acknowledgements: an
//    accepted version supersedes the older ones, a rejected one leaves the
//    previously accepted version in force (and on the topic).
//  - Live device status from DeviceState and DeviceInfo; adherence from the
//    recorder's session summaries.
//
// Thread safety: every public member is thread-safe. Store access is
// serialised by one mutex; password hashing runs outside it.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/prescription/capabilities.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/store.hpp"
#include "services/clinic/auth.hpp"
#include "services/clinic/throttle.hpp"

namespace rehab::clinic {

namespace rx = rehab::prescription;

struct Principal {
  std::string therapist_id;  // empty for a local console
  rx::Role role = rx::Role::kTherapist;
  std::string local_user;  // set for a local console (--db): acts as admin

  bool is_local() const { return !local_user.empty(); }
  bool is_admin() const { return is_local() || role == rx::Role::kAdmin; }
  // Audit actor: "therapist:<id>" or "local:<user>".
  std::string actor() const { return is_local() ? "local:" + local_user : "therapist:" + therapist_id; }
  // Who issued a prescription version: the therapist id or "local:<user>".
  std::string issuer() const { return is_local() ? actor() : therapist_id; }
};

// A failed call: the error (with its Errc) and, for validation failures,
// every offending field.
struct Failure {
  Error error;
  rx::FieldErrors fields;
};
template <class T>
using Outcome = Expected<T, Failure>;

struct CoreOptions {
  HashCost hash_cost = HashCost::kInteractive;
  std::chrono::seconds session_idle{30 * 60};       // a session unused this long expires
  std::chrono::seconds session_lifetime{12 * 3600};  // and every session after this long
  ThrottleOptions throttle;  // back-off for password guesses (services/clinic/throttle.hpp)
  std::chrono::milliseconds offline_after{3000};  // no DeviceState for this long: offline
  // An online device in a session whose stored samples (the recorder's
  // RecordingProgress) have not advanced for this long is "not recorded".
  std::chrono::milliseconds recording_stale_after{10000};
  std::chrono::seconds last_seen_flush{5};        // how often last-seen times are persisted
};

struct LoginResult {
  std::string token;
  std::int64_t expires_utc_ns = 0;
  rx::Therapist therapist;
};

struct NewPatientRequest {
  std::string id;  // empty: a pseudonym is generated ("P-" + 8 characters)
  std::string alias;
  std::string therapist_id;
  std::optional<rx::PatientIdentity> identity;
};

struct PrescribeRequest {
  std::string patient_id;
  std::string device_id;
  // Empty: the prescription in force on the device for this patient gets a
  // new version, or a new prescription is created when there is none.
  std::string prescription_id;
  std::optional<std::uint32_t> base_version;  // optimistic versioning
  std::optional<nlohmann::json> plan;         // a plan document, or:
  std::string plan_text;                      // a TOML/JSON file's text
  std::string plan_format;                    // "toml" or "json" with plan_text
  bool dry_run = false;                       // validate only
};

// What validation (or a dry run) produced.
struct ValidatedPlan {
  rx::Plan plan;
  rx::DeviceCaps caps;
};

// The latest DeviceState of a device, as received.
struct LiveState {
  std::int64_t received_utc_ns = 0;
  std::uint64_t sequence = 0;
  std::int32_t mode = 0;    // msg::ExerciseMode
  std::int32_t safety = 0;  // msg::SafetyStatus
  std::int32_t fault = 0;   // msg::FaultCode
  std::string session_id;
  std::uint32_t block_index = 0;
  std::uint32_t repetition = 0;
};

// What the recorder last reported of a device (msg::RecordingProgress).
struct RecordingView {
  std::string recorder_id;
  std::uint64_t last_sequence = 0;      // DeviceState sequence of the newest stored sample
  std::int64_t last_sample_utc_ns = 0;  // its device time
  std::int64_t stored_utc_ns = 0;       // when the recorder committed it (the recorder's clock)
  std::int64_t advanced_utc_ns = 0;     // when the stored samples last advanced (this clinic's clock)
};

// Whether a device's session reaches the site database, as far as this
// clinic can tell from the state it receives and the recorder's reports.
enum class RecordingState {
  kOffline,      // no state from the device
  kIdle,         // online, outside a session (nothing to store)
  kPending,      // in a session for less than recording_stale_after, not reported stored yet
  kRecorded,     // the recorder's stored samples advanced within recording_stale_after
  kNotRecorded,  // in a session, and the stored samples did not advance for that long
};
std::string_view to_string(RecordingState s);
// The rule, pure: `session_since_utc_ns` is when this clinic first saw the
// device's current session id; `r` null when no recorder reported the device.
RecordingState recording_state(bool online, const LiveState* live, std::int64_t session_since_utc_ns,
                               const RecordingView* r, std::int64_t now_utc_ns, std::int64_t stale_after_ns);

struct DeviceStatus {
  rx::Device device;
  bool online = false;
  std::optional<LiveState> live;
  std::optional<RecordingView> recording;
  RecordingState recording_state = RecordingState::kOffline;
  std::optional<rx::PrescriptionVersion> target;    // what the topic carries for the device
  std::optional<rx::PrescriptionVersion> in_force;  // the version the device accepted last
};

struct Ack {
  std::string device_id;
  std::string prescription_id;
  std::uint32_t version = 0;
  bool accepted = false;
  std::string reason;
  std::int64_t t_utc_ns = 0;  // the device's time stamp of the acknowledgement
};

class ClinicCore {
 public:
  using Clock = std::function<std::int64_t()>;
  ClinicCore(std::unique_ptr<rx::ClinicStore> store, CoreOptions options = {}, Clock clock = {});
  ~ClinicCore();
  ClinicCore(const ClinicCore&) = delete;
  ClinicCore& operator=(const ClinicCore&) = delete;

  std::int64_t now() const { return clock_(); }
  const LoginThrottle& login_throttle() const { return throttle_; }
  const CoreOptions& options() const { return options_; }
  int schema_version() const;

  // Creates an admin therapist when there is none yet; false when
  // therapists exist already (nothing changes then).
  Result<bool> bootstrap_admin(const std::string& id, const std::string& name, const std::string& password);

  // ---- authentication
  Result<LoginResult> login(const std::string& user, const std::string& password, const std::string& remote);
  Result<Principal> authenticate(const std::string& token);
  Status logout(const std::string& token, const Principal& who);

  // ---- therapists
  Result<rx::Therapist> add_therapist(const Principal& p, const std::string& id, const std::string& name,
                                      rx::Role role, const std::string& password);
  Result<std::vector<rx::Therapist>> therapists(const Principal& p);
  Result<rx::Therapist> therapist(const Principal& p, const std::string& id);
  Result<rx::Therapist> update_therapist(const Principal& p, const rx::TherapistUpdate& u, std::int64_t revision);
  // Own password: current_password required, and its guesses throttled like
  // logins (same counts, `remote` the source); an admin may reset others'.
  Result<rx::Therapist> set_password(const Principal& p, const std::string& id, const std::string& current_password,
                                     const std::string& new_password, const std::string& remote = {});

  // ---- patients
  Result<rx::Patient> add_patient(const Principal& p, const NewPatientRequest& r);
  Result<std::vector<rx::Patient>> patients(const Principal& p);
  Result<rx::Patient> patient(const Principal& p, const std::string& id);
  Result<rx::Patient> update_patient(const Principal& p, const rx::PatientUpdate& u, std::int64_t revision);
  Result<std::optional<rx::PatientIdentity>> identity(const Principal& p, const std::string& patient_id);
  Status set_identity(const Principal& p, const std::string& patient_id, const rx::PatientIdentity& identity);

  // ---- devices
  Result<rx::Device> register_device(const Principal& p, const std::string& id, rx::DeviceModel model,
                                     const std::string& serial);
  Result<std::vector<DeviceStatus>> devices(const Principal& p);
  Result<DeviceStatus> device(const Principal& p, const std::string& id);
  Result<rx::Device> assign_device(const Principal& p, const std::string& device_id, const std::string& patient_id,
                                   std::optional<std::int64_t> revision);
  Result<rx::DeviceCaps> device_caps(const Principal& p, const std::string& device_id);

  // ---- prescriptions
  Outcome<ValidatedPlan> validate(const Principal& p, const PrescribeRequest& r);
  Outcome<rx::PrescriptionVersion> prescribe(const Principal& p, const PrescribeRequest& r);
  Result<rx::PrescriptionVersion> revoke(const Principal& p, const std::string& id,
                                         std::optional<std::uint32_t> base_version, const std::string& reason);
  Result<rx::PrescriptionVersion> prescription(const Principal& p, const std::string& id,
                                               std::optional<std::uint32_t> version);
  Result<std::vector<rx::PrescriptionVersion>> history(const Principal& p, const std::string& id);
  Result<std::vector<rx::PrescriptionVersion>> prescriptions(const Principal& p, const rx::PrescriptionFilter& f);
  // Sessions done against sessions prescribed over the last `days` days.
  Result<nlohmann::json> adherence(const Principal& p, const std::string& patient_id, int days);
  Result<std::vector<rx::AuditEntry>> audit(const Principal& p, const rx::AuditFilter& f);

  // ---- the DDS link
  void on_device_info(const rx::DeviceInfoUpdate& u);
  void on_device_state(const std::string& device_id, const LiveState& s);
  // A RecordingProgress report (advanced_utc_ns is set here).
  void on_recording_progress(const std::string& device_id, RecordingView r);
  void on_ack(const Ack& a);
  void on_session(const rx::SessionRecord& s);
  // The version each device's prescription instance must carry now.
  std::vector<rx::PrescriptionVersion> publication_targets();
  // The link wrote v to the topic.
  void mark_published(const rx::PrescriptionVersion& v, std::int64_t t_utc_ns);
  void flush_last_seen();
  void set_link_state(bool up, const std::string& detail);
  // Bumped by every change that may alter publication targets.
  std::uint64_t generation() const;
  // Waits until generation() != seen or the timeout passes.
  bool wait_generation(std::uint64_t seen, std::chrono::milliseconds timeout);
  nlohmann::json health();

 private:
  Status require_admin(const Principal& p) const;
  // ---- access, with store_mutex_ held (the rule: header comment above).
  static bool treats(const Principal& p, const rx::Patient& pt);
  // Audits a refused call ("access.denied", with `action`) and returns its error.
  Error deny_locked(const Principal& p, const std::string& type, const std::string& id, const std::string& action,
                    rx::Errc code, const std::string& message);
  // The patient, device or prescription when p may see it; else kNotFound,
  // one message for "missing" and "not yours", audited for non-admins.
  Result<rx::Patient> patient_locked(const Principal& p, const std::string& id, const std::string& action);
  Result<rx::Device> device_locked(const Principal& p, const std::string& id, const std::string& action);
  Result<rx::PrescriptionVersion> prescription_locked(const Principal& p, const std::string& id,
                                                      std::optional<std::uint32_t> version, const std::string& action);
  // Ids of the patients p treats; nullopt for an admin (every patient).
  Result<std::optional<std::set<std::string>>> treated_locked(const Principal& p);
  Status prescribe_access_locked(const Principal& p, const PrescribeRequest& r, const std::string& action);
  rx::ChangeContext ctx(const Principal& p) const { return {p.actor(), clock_()}; }
  rx::ChangeContext system_ctx(const std::string& actor) const { return {actor, clock_()}; }
  void bump();
  // Publication target of one device's versions (issue order); nullopt: none.
  static std::optional<rx::PrescriptionVersion> target_of(const std::vector<rx::PrescriptionVersion>& versions);
  static std::optional<rx::PrescriptionVersion> in_force_of(const std::vector<rx::PrescriptionVersion>& versions);
  void log(const std::string& line) const;

  std::unique_ptr<rx::ClinicStore> store_;
  CoreOptions options_;
  Clock clock_;
  const std::string& dummy_hash();
  std::once_flag dummy_once_;
  std::string dummy_hash_;  // verified for unknown users: same timing as a real one

  mutable std::mutex store_mutex_;

  LoginThrottle throttle_;
  // A refused guess: audited (once per wait) as `action`, answered kThrottled.
  Error throttled(const LoginThrottle::Verdict& v, const std::string& actor, const std::string& action,
                  const std::string& account, const std::string& remote);

  mutable std::mutex live_mutex_;
  std::map<std::string, LiveState> live_;
  std::map<std::string, std::int64_t> session_since_;  // device -> when its current session id was first seen
  std::map<std::string, RecordingView> recording_;
  // Whether a device's last state is recent enough to call it online; live_mutex_ held.
  bool online_locked(const LiveState& l, std::int64_t now) const;
  // recording_state() of one device from the maps above; live_mutex_ held.
  RecordingState recording_state_locked(const std::string& device_id, bool online, const LiveState* live,
                                        std::int64_t now) const;
  std::map<std::string, std::int64_t> seen_pending_;  // device -> last seen, not yet persisted
  std::int64_t last_flush_utc_ns_ = 0;
  bool link_up_ = false;
  std::string link_detail_ = "not started";

  mutable std::mutex gen_mutex_;
  std::condition_variable gen_cv_;
  std::uint64_t generation_ = 0;
};

// Identifier rules: 1..max characters of [A-Za-z0-9._-], starting with a
// letter or digit. what names the field in the message.
Status check_id(const std::string& id, std::size_t max, const std::string& what);
// Free text: at most max bytes of valid UTF-8 without control characters
// (newlines allowed when multiline).
Status check_text(const std::string& s, std::size_t max, const std::string& what, bool multiline = false);

}  // namespace rehab::clinic
