#pragma once
// The clinic service's vocabulary: who calls (Principal), what a failed call
// returns (Failure, Outcome), the service's options and the request and
// status types its parts (clinic/service/core.hpp) exchange with their
// callers: the HTTP API (clinic/api), a local console and the DDS link
// (clinic/dds). Plain values, no locking.
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "clinic/prescription/capabilities.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/store.hpp"
#include "clinic/service/passwords.hpp"
#include "clinic/service/throttle.hpp"
#include "device/core/civil_zone.hpp"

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
  ThrottleOptions throttle;  // back-off for password guesses (clinic/service/throttle.hpp)
  std::chrono::milliseconds offline_after{3000};  // no DeviceStatus for this long: offline
  // An online device in a session whose stored samples (the recorder's
  // RecordingProgress) have not advanced for this long is "not recorded".
  std::chrono::milliseconds recording_stale_after{10000};
  std::chrono::seconds last_seen_flush{5};        // how often last-seen times are persisted
  // The clinic's zone: the calendar days of patients without a time_zone of
  // their own (adherence, sessions_per_day/week) and the offsets shown.
  TimeZone time_zone;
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
  std::string time_zone = {};  // IANA name; "": the clinic's
  std::string language = {};   // BCP 47 tag of the patient's page at home; "": the display's own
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

// The latest DeviceStatus of a device (idl/device_status.idl), as received.
struct LiveState {
  std::int64_t received_utc_ns = 0;
  std::uint64_t sequence = 0;  // DeviceState sequence number of the newest state sample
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
  // Not online, and its DeviceStatus writer matched while silent: the DDS
  // link is recovering it (Fleet::on_link_silent). Offline otherwise.
  bool silent = false;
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

}  // namespace rehab::clinic
