#pragma once
// The display's picture of one device, built from its DDS topics, and the
// JSON messages the page renders (docs/patient-display.md, "Protocol").
//
// Inputs: DeviceInfo, DeviceState (every sample, for the score), SessionEvent,
// FaultEvent, Prescription and the liveliness of the state writer. Samples
// of other devices are ignored. Outputs:
//  - hello: device, plan (blocks with their target paths), settings; sent
//    when a page connects and whenever it changes (revision counter);
//  - frame: the latest state with the session's progress, the score and the
//    active faults; 60 per second while state flows, 4 per second otherwise
//    (then flagged stale);
//  - events: one per session or fault event, for the page's announcements.
//
// Conventions read from the IDL (confirm with the device service):
// DeviceState.repetition and SessionEvent(REPETITION).repetition count the
// repetitions completed in the current block; block_index is 0-based.
//
// Score: time on target within the current block while it runs. ULRR:
// distance of the handle to the moving reference (passive and assisted
// blocks) or to the drawn path (cooperative blocks) within tolerance_m.
// SPINDLE: angle between the handle's rotation and the reference rotation
// within tolerance_rad. Time comes from DeviceState.timestamp.mono_ns
// (the device's clock), each step capped at 100 ms so a gap counts little.
//
// Thread safety: none; the bridge serialises access. Not real-time code.
#include <array>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "device.h"
#include "prescription.h"
#include "device/display/path.hpp"
#include "session.h"

namespace rehab::display {

struct ModelOptions {
  std::string device_id;
  double tolerance_m = 0.015;          // ULRR: 15 mm from the target
  double tolerance_rad = 0.13962634;   // SPINDLE: 8 deg from the target rotation
  std::int64_t stale_after_ns = 300'000'000;  // no state for this long: stale
  std::int64_t finished_shown_ns = 30LL * 60 * 1'000'000'000;  // "session complete" shown this long
  std::size_t max_events = 64;         // undelivered announcements kept
  // BCP 47 tag the page speaks when the prescription names no language (or
  // a malformed one): the device's configuration (rehab-display --language).
  std::string language = "en";
};

enum class Phase : std::uint8_t { kNoSession, kRunning, kPaused, kRest, kComplete, kStopped, kAborted };
std::string_view to_string(Phase p);

struct ActiveFault {
  msg::FaultCode code = msg::FAULT_NONE;
  msg::FaultSeverity severity = msg::FAULT_SEVERITY_INFO;
  std::uint32_t axis = 0xFFFFFFFFU;  // 0..2 or none
  double measured_si = 0.0;
  double limit_si = 0.0;
  std::string message;
  std::int64_t utc_ns = 0;
};

// Everything one frame message carries (plain data: JSON-encoded by encode_frame).
struct Frame {
  std::uint64_t hello_revision = 0;
  bool have_state = false;
  bool stale = false;
  bool device_alive = false;
  std::uint64_t sequence = 0;
  std::int64_t state_utc_ns = 0;
  double age_ms = 0.0;            // bridge clock minus state timestamp, when encoded
  msg::DeviceModel model = msg::DEVICE_MODEL_UNKNOWN;
  msg::ExerciseMode mode = msg::EXERCISE_MODE_IDLE;
  msg::SafetyStatus safety = msg::SAFETY_OK;
  msg::FaultCode active_fault = msg::FAULT_NONE;
  std::array<double, 3> position_m{};        // ULRR handle x, y, lift z
  std::array<double, 3> reference_si{};      // controller's task reference (IDL layout)
  std::array<double, 3> pose{};              // SPINDLE x, y, phi_rad
  std::array<double, 4> orientation_wxyz{1, 0, 0, 0};
  std::array<double, 4> reference_wxyz{1, 0, 0, 0};  // SPINDLE reference rotation
  std::array<double, 3> force_N{};

  // Session progress.
  std::string session_id;
  Phase phase = Phase::kNoSession;
  std::uint32_t block_index = 0;
  std::uint32_t blocks_total = 0;
  std::uint32_t reps_done = 0;
  std::uint32_t reps_total = 0;    // 0: a timed block
  double block_elapsed_s = 0.0;
  double block_duration_s = 0.0;   // timed blocks
  double rest_left_s = 0.0;
  double rest_total_s = 0.0;
  std::string detail;              // of the last STOP / ABORT event

  // Score.
  bool scoring = false;            // the current sample counts
  bool on_target = false;
  double error_si = 0.0;           // m (ULRR) or rad (SPINDLE)
  double on_target_s = 0.0;
  double scored_s = 0.0;

  std::vector<ActiveFault> faults;  // active ones, oldest first
};

// JSON of a frame: {"t":"frame", ...} (docs/patient-display.md).
std::string encode_frame(const Frame& f);

class DisplayModel {
 public:
  explicit DisplayModel(ModelOptions opt);

  // Each returns false when the sample is not for this device (ignored).
  bool on_info(const msg::DeviceInfo& info);
  bool on_state(const msg::DeviceState& s, std::int64_t rx_mono_ns);
  bool on_session_event(const msg::SessionEvent& e);
  bool on_fault(const msg::FaultEvent& e);
  bool on_prescription(const msg::Prescription& p);
  void on_device_alive(bool alive);

  // hello message and its revision (incremented on every change).
  std::string hello_json() const;
  std::uint64_t hello_revision() const { return hello_revision_; }
  // The frame at this moment (bridge clocks).
  Frame frame(std::int64_t now_mono_ns, std::int64_t now_utc_ns) const;
  // Announcements not yet taken, oldest first.
  std::vector<std::string> take_events();

  const std::string& device_id() const { return opt_.device_id; }
  const ModelOptions& options() const { return opt_; }
  std::string session_id() const { return session_id_; }
  bool have_state() const { return have_state_; }
  std::uint64_t states_received() const { return states_; }
  std::uint64_t states_lost() const { return lost_; }  // sequence-number gaps

 private:
  const msg::ExerciseBlock* block(std::uint32_t index) const;
  void start_block(std::uint32_t index, std::int64_t utc_ns);
  void score(const msg::DeviceState& s);
  void push_event(std::string json);

  ModelOptions opt_;
  std::uint64_t hello_revision_ = 1;

  std::optional<msg::DeviceInfo> info_;
  std::optional<msg::Prescription> prescription_;
  std::vector<std::vector<Point2>> paths_;  // per block of the prescription

  bool have_state_ = false;
  msg::DeviceState state_;
  std::int64_t state_rx_mono_ns_ = 0;
  std::uint64_t states_ = 0;
  std::uint64_t lost_ = 0;
  bool alive_ = false;

  std::string session_id_;
  Phase phase_ = Phase::kNoSession;
  Phase phase_before_pause_ = Phase::kRunning;
  std::uint32_t block_index_ = 0;
  std::uint32_t reps_done_ = 0;
  std::int64_t block_start_utc_ns_ = 0;
  std::int64_t paused_ns_ = 0;         // paused time within the block
  std::int64_t pause_start_utc_ns_ = 0;
  std::int64_t rest_start_utc_ns_ = 0;
  double rest_total_s_ = 0.0;
  std::int64_t finished_utc_ns_ = 0;
  std::string detail_;

  std::int64_t last_scored_mono_ns_ = 0;
  bool have_last_scored_ = false;  // last_scored_mono_ns_ is valid
  bool scoring_ = false;
  bool on_target_ = false;
  double error_si_ = 0.0;
  double on_target_s_ = 0.0;
  double scored_s_ = 0.0;

  std::vector<ActiveFault> faults_;
  std::deque<std::string> events_;
};

}  // namespace rehab::display
