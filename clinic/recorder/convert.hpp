#pragma once
// DDS types (idl/*.idl) <-> the recorder's plain records (clinic/recording).
// Pure functions, no DDS entities: unit-tested without a network.
#include <optional>
#include <vector>

#include "clinic/recording/recorder.hpp"
#include "clinic/recording/records.hpp"
#include "clinic/recording/store.hpp"
#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "recordingPubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"

namespace rehab::recorder {

// nullopt: an id longer than its IDL bound (cannot happen with a conforming
// writer); counted by the caller, never truncated into another session's id.
// model: from the device's DeviceInfo (kUnknown if not seen yet: then a unit
// orientation quaternion marks a SPINDLE state, anything else a ULRR one).
// SPINDLE task coordinates (a_x, a_y, phi) [rad] of a pose (x, y, phi): the
// chart of device/control/task_space.hpp, in which the device publishes its
// reference. Pure; x^2 + y^2 <= 1.
recording::Axes spindle_task_from_pose(double x, double y, double phi_rad);
std::optional<recording::StateSample> to_record(const msg::DeviceState& s, recording::DeviceModel model);
// The samples of a DeviceStateBatch as records, in the batch's order,
// appended to `out` (cleared first; a vector reused across calls keeps its
// capacity, so unpacking allocates nothing once it has held a full batch,
// msg::STATE_BATCH_MAX_SAMPLES samples).
// The task layout follows the batch's model, else `fallback` (the
// DeviceInfo's); with neither known the ULRR fields (position_m) are stored.
// false (nothing appended): an id or the sample count beyond its IDL bound;
// counted by the caller, never truncated into another session's id.
bool to_records(const msg::DeviceStateBatch& b, recording::DeviceModel fallback,
                std::vector<recording::StateSample>& out);
recording::SessionEventRecord to_record(const msg::SessionEvent& e);
recording::FaultRecord to_record(const msg::FaultEvent& f);
recording::CommandRecord to_record(const msg::ExerciseCommand& c);
recording::PrescriptionRecord to_record(const msg::Prescription& p, std::int64_t seen_utc_ns);
recording::DeviceInfoRecord to_record(const msg::DeviceInfo& d);

msg::MovementMetrics to_msg(const metrics::MovementMetrics& m);
// The session summary published once a session's summaries are stored.
msg::SessionSummary to_summary(const recording::SessionInfo& s, const std::vector<recording::SummaryRecord>& rows,
                               std::uint32_t blocks_prescribed);

// What the store holds of a device, as published (idl/recording.idl).
// recorder_id is cut to its 64-character bound; the device id fits (it
// came from a DeviceId). Monotonic times are this host's (last_sample's and
// stored's are not known: 0).
msg::RecordingProgress to_progress(const recording::StoredProgress& p, const std::string& recorder_id,
                                   std::int64_t now_utc_ns, std::int64_t now_mono_ns);

}  // namespace rehab::recorder
