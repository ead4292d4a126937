#pragma once
// The clinic's DDS side: one thread that
//  - publishes each device's active prescription (topic rehab/prescription,
//    profile "prescription": reliable, transient-local, keep-last 1 per
//    device key), so a device that connects later receives it; the target
//    per device is handed over by the core when it changes (Deliveries:
//    a new version, a revocation, a refusal; written at once, without a
//    scan of the devices), and every reconcile_period all devices' targets
//    are re-checked (Deliveries::publication_targets: changes made by another
//    process on the same database, failed writes; also after a restart: a
//    new writer republishes all);
//    one writer per device in its partition "device/<id>" (least privilege,
//    docs/deployment.md section 2), made when the device first has a target;
//  - consumes PrescriptionAck (accepted / rejected with reason), DeviceInfo
//    (model, limits, calibration: the device record), DeviceStatus (live
//    status, last seen: the device's low-rate summary of its state, at 2 Hz
//    and on a change; the clinic reads no full-rate DeviceState or
//    DeviceStateBatch) through partition "device/*", dropping samples whose
//    device id is not their writer's partition, and SessionSummary
//    (adherence) and RecordingProgress (what the site database holds of
//    each device: ClinicCore flags a running session that is not recorded)
//    from partition "recorder";
//  - calibration (Calibrations, clinic/service/calibrations.hpp): writes the
//    CalibrationRequests therapists start and their accepts (an
//    ExerciseCommand COMMAND_ACCEPT_CALIBRATION) through one request and one
//    command writer per device, made with its prescription writer, each once
//    a reader matched (at most 5 s, else reported undelivered); reads
//    CalibrationProgress, CalibrationResult and the devices' FaultEvent
//    notices (a refused calibration's reason) through "device/*";
//  - publishes a Heartbeat (role "clinic", partition "clinic") every
//    heartbeat_period for the devices' clinic-link watchdog;
//  - recovers a device that is matched but silent (device_silence) by
//    recreating its readers, on this thread.
// Nothing here runs in a listener callback: readers are polled.
//
// Thread safety: start() and the destructor from one thread; stats() from any.
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "clinic/service/core.hpp"
#include "device/dds/dds.hpp"

namespace rehab::clinic {

struct DdsLinkOptions {
  dds::ParticipantOptions participant{.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "rehab-clinic"};
  std::string participant_id = "clinic";  // Heartbeat.participant_id
  std::chrono::milliseconds heartbeat_period{100};
  std::chrono::milliseconds reconcile_period{1000};
  std::chrono::milliseconds poll_period{10};
  // A home whose DeviceStatus writer is matched but that sent no status for
  // device_silence (dds::SilenceLadder): the link recreates its
  // DeviceStatus reader, then every device reader (status, info,
  // acknowledgements), again after 2x, 4x ... up to device_recovery_max,
  // while the writer stays matched; each step is audited and the device
  // shows "silent" (Fleet::on_link_silent). 0: off. Like offline_after, it
  // assumes the devices' status period (--status-period-ms, 500 ms) is well
  // below it: a device set to write its status less often is taken for
  // silent between two statuses (a reader recreation, harmless).
  std::chrono::milliseconds device_silence{5000};
  std::chrono::milliseconds device_recovery_max{60000};
};

struct DdsLinkStats {
  std::uint64_t heartbeats = 0;
  std::uint64_t prescriptions_written = 0;
  std::uint64_t write_failures = 0;
  std::uint64_t acks = 0;
  std::uint64_t device_infos = 0;
  std::uint64_t device_statuses = 0;
  std::uint64_t session_summaries = 0;
  std::uint64_t recording_progress = 0;
  std::uint64_t reader_recreations = 0;  // silent-device recovery steps (device readers recreated)
  std::uint64_t devices_recovered = 0;   // silent devices heard again after a step
};

class DdsLink {
 public:
  static Result<std::unique_ptr<DdsLink>> start(ClinicCore& core, const DdsLinkOptions& options);
  ~DdsLink();
  DdsLink(const DdsLink&) = delete;
  DdsLink& operator=(const DdsLink&) = delete;

  DdsLinkStats stats() const;
  // Devices' prescription readers matched by the per-device writers.
  int matched_devices() const;

 private:
  struct Impl;
  explicit DdsLink(std::unique_ptr<Impl> impl);
  void run();

  std::unique_ptr<Impl> impl_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace rehab::clinic
