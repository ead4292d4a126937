#pragma once
// Conversions between the clinic's domain records and the DDS topic types
// (idl/*.idl). Both sides are SI; enumerations share their numeric values
// (checked at compile time in idl_convert.cpp). Strings are bounded in the
// IDL: every id is validated to fit before it is stored, so to_idl() never
// truncates an id; notes are at most 512 bytes by validation.
#include <cstdint>

#include "clinic/prescription/domain.hpp"
#include "clinic/prescription/store.hpp"
#include "clinic/service/calibrations.hpp"
#include "clinic/service/types.hpp"
#include "device/core/result.hpp"
#include "calibrationPubSubTypes.h"
#include "calibration_progressPubSubTypes.h"
#include "devicePubSubTypes.h"
#include "device_statusPubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "recordingPubSubTypes.h"
#include "sessionPubSubTypes.h"

namespace rehab::clinic {

msg::Prescription to_idl(const rx::PrescriptionVersion& v);
// The plan carried by a Prescription sample (a device's view; used by tests
// and fake devices). Fails on values outside the IDL enumerations.
Result<rx::Plan> plan_from_idl(const msg::Prescription& p, rx::DeviceModel model);

rx::DeviceInfoUpdate from_idl(const msg::DeviceInfo& m, std::int64_t received_utc_ns);
LiveState from_idl(const msg::DeviceStatus& m, std::int64_t received_utc_ns);
Ack from_idl(const msg::PrescriptionAck& m);
rx::SessionReport from_idl(const msg::SessionSummary& m, std::int64_t received_utc_ns);
// advanced_utc_ns is left 0: ClinicCore sets it.
RecordingView from_idl(const msg::RecordingProgress& m);
CalibrationProgressView from_idl(const msg::CalibrationProgress& m);
CalibrationResultView from_idl(const msg::CalibrationResult& m);
// The request a therapist started (o.kind kRequest), stamped now.
msg::CalibrationRequest calibration_request_to_idl(const CalibrationOutgoing& o);
// COMMAND_ACCEPT_CALIBRATION of o.version (o.kind kAccept), stamped now.
msg::ExerciseCommand calibration_accept_to_idl(const CalibrationOutgoing& o);

}  // namespace rehab::clinic
