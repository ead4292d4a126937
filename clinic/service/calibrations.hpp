#pragma once
// Calibrations: a calibration as a job a therapist starts and decides.
// The latest calibration of each device, from the request to what the
// device made of it:
//   start (a therapist)  -> the DDS link writes a CalibrationRequest
//   progress             <- CalibrationProgress of rehab-calibrate serve
//   result               <- CalibrationResult (offsets, standard deviations, residual)
//   accept / reject      (a therapist; accept -> COMMAND_ACCEPT_CALIBRATION)
//   applied / refused    <- the device: DeviceInfo's calibration version, or
//                           its FaultEvent notice "calibration version N refused: ..."
// Every step is in the audit log (entity "device", actions calibration.*;
// deploy/clinic/README.md, "Calibration"). What is kept is in memory only:
// the latest job per device (a restarted clinic shows a device's last
// CalibrationResult again, transient-local, but not the decision on it;
// the audit log keeps that).
//
// Access: the device rule of core.hpp (a therapist calibrates unassigned
// devices and those of the patients they treat); a refused call is the
// same 404 as for a missing device, audited.
//
// Thread safety: every public member is thread-safe. Lock order: the store
// lock (ServiceContext) before jobs_mutex_, never the other way.
#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "clinic/service/context.hpp"
#include "clinic/service/fleet.hpp"
#include "idl/contract/enums.hpp"

namespace rehab::clinic {

// Where a device's latest calibration stands.
enum class CalibrationState {
  kSending,        // started here, not yet written to DDS
  kRequested,      // request written, the service has not answered yet
  kQueued,         // the service serves another request first
  kPreparing,      // the service waits for the device's DeviceInfo
  kCapturing,
  kFitting,
  kSucceeded,      // a result to accept or reject
  kFailed,         // the fit failed (bad data, solver), with the service's message
  kRefused,        // the fit refused: parameters not identifiable
  kAccepted,       // accepted; the command is on its way to the device
  kApplied,        // the device reports the calibration's version
  kDeviceRefused,  // the device refused it (its reason)
  kRejected,       // a therapist rejected the result
  kUndelivered,    // the request or the accept could not be delivered (no reader)
};
std::string_view to_string(CalibrationState s);
// Whether the service may still be working on it.
bool running(CalibrationState s);

struct CalibrationParams {
  double capture_duration_s = 20.0;  // s, [kMinCaptureS, kMaxCaptureS]
  bool run_excitation = true;        // drive the device through the excitation
  bool fit_time_offset = false;
};
inline constexpr double kMinCaptureS = 1.0;    // rehab-calibrate serve's bounds
inline constexpr double kMaxCaptureS = 600.0;

struct CalibrationProgressView {
  std::string request_id;
  contract::CalibrationPhase phase = contract::CalibrationPhase::kQueued;
  double seconds_captured = 0.0;
  double seconds_needed = 0.0;
  bool excitation_running = false;
  std::uint32_t device_samples = 0;
  std::uint32_t mocap_samples = 0;
};

struct CalibrationResultView {
  std::string request_id;
  std::uint32_t version = 0;  // what the device applies on accept
  contract::CalibrationStatus status = contract::CalibrationStatus::kFailed;
  std::string message;
  std::array<double, 3> offsets_si{};  // rad, or m for the ULRR lift (third)
  std::array<double, 3> offsets_stddev_si{};
  std::array<double, 3> rms_before_si{};  // per motor
  std::array<double, 3> rms_after_si{};   // the post-fit residual
  std::uint32_t samples = 0;
  std::uint32_t outliers = 0;
  std::uint32_t iterations = 0;
  std::string termination;
};

// The latest calibration of a device.
struct CalibrationJob {
  std::string device_id;
  contract::DeviceModel model = contract::DeviceModel::kUnknown;
  std::string request_id;
  std::string requested_by;  // audit actor; empty for a request from elsewhere (rehab-cal-request)
  std::int64_t requested_utc_ns = 0;
  CalibrationParams params;
  CalibrationState state = CalibrationState::kSending;
  std::optional<CalibrationProgressView> progress;
  std::optional<CalibrationResultView> result;
  std::string decided_by;  // accept / reject
  std::int64_t decided_utc_ns = 0;
  std::string reason;      // the rejection's, the device's refusal, or why it was not delivered
  std::int64_t updated_utc_ns = 0;  // the last change of any of the above
};

// What the DDS link is to write.
struct CalibrationOutgoing {
  enum class Kind { kRequest, kAccept } kind = Kind::kRequest;
  std::string device_id;
  std::string request_id;
  contract::DeviceModel model = contract::DeviceModel::kUnknown;
  CalibrationParams params;
  std::string requested_by;  // CalibrationRequest.requested_by (<= 32 characters)
  std::uint32_t version = 0;  // kAccept: the result's calibration version
};

class Calibrations {
 public:
  Calibrations(ServiceContext& c, Fleet& fleet) : c_(c), fleet_(fleet) {}
  Calibrations(const Calibrations&) = delete;
  Calibrations& operator=(const Calibrations&) = delete;

  // Starts a calibration of an online device outside a session: 503 without
  // a DDS link, 409 when one is running or the device is offline or in a
  // session, 400 for a duration out of range.
  Result<CalibrationJob> start(const Principal& p, const std::string& device_id, const CalibrationParams& params);
  // The device's latest calibration; 404 when it has none.
  Result<CalibrationJob> latest(const Principal& p, const std::string& device_id);
  // Accept (a succeeded result, or one the device refused: to retry) or
  // reject (a succeeded result) the device's latest calibration, named by
  // its request id: 404 for another id, 409 in another state.
  Result<CalibrationJob> accept(const Principal& p, const std::string& device_id, const std::string& request_id);
  Result<CalibrationJob> reject(const Principal& p, const std::string& device_id, const std::string& request_id,
                                const std::string& reason);

  // ---- the DDS link
  void set_link(bool up);
  std::vector<CalibrationOutgoing> take_outgoing();
  void on_sent(const CalibrationOutgoing& o);
  void on_undelivered(const CalibrationOutgoing& o, const std::string& why);
  void on_progress(const std::string& device_id, const CalibrationProgressView& v);
  void on_result(const std::string& device_id, const CalibrationResultView& r);
  // DeviceInfo's calibration version.
  void on_device_calibration(const std::string& device_id, std::uint32_t version);
  // A FaultEvent notice of the device (code NONE): "calibration version N refused: why".
  void on_device_notice(const std::string& device_id, const std::string& message);

 private:
  // The device when p may see it (fleet rule), audited like every device call.
  Result<DeviceStatus> visible(const Principal& p, const std::string& device_id, const std::string& action);
  void audit(const std::string& actor, const std::string& action, const std::string& device_id,
             const nlohmann::json& detail);
  // The job of a request the link reports, made when it came from elsewhere; jobs_mutex_ held.
  CalibrationJob& job_for_locked(const std::string& device_id, const std::string& request_id);
  // The device's latest job when it is request_id's (a decision names it), else kNotFound; jobs_mutex_ held.
  Result<CalibrationJob*> latest_locked(const std::string& device_id, const std::string& request_id);
  // The device's accepted job whose result is calibration `version` (what the
  // device's apply or refusal answers), else nullptr. Caller holds jobs_mutex_.
  CalibrationJob* awaiting_device_locked(const std::string& device_id, std::uint32_t version);

  ServiceContext& c_;
  Fleet& fleet_;
  std::mutex jobs_mutex_;
  bool link_up_ = false;
  std::map<std::string, CalibrationJob> jobs_;  // device id -> its latest calibration
  std::vector<CalibrationOutgoing> outgoing_;
};

}  // namespace rehab::clinic
