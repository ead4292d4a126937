#include "device/service/state_batcher.hpp"

#include <algorithm>
#include <cstdint>

#include "idl/contract/ids.hpp"

namespace rehab::device {

Status validate(const StateBatchOptions& o) {
  if (o.max_samples < 1 || o.max_samples > kMaxStateBatchSamples)
    return error("--state-batch " + std::to_string(o.max_samples) + " is outside 1.." +
                 std::to_string(kMaxStateBatchSamples) + " samples per message");
  if (o.max_age_ns < 1'000'000 || o.max_age_ns > 100'000'000)
    return error("state batch age limit " + std::to_string(o.max_age_ns / 1'000'000) +
                 " ms is outside 1..100 ms (a kill -9 may lose at most 200 ms)");
  return {};
}

namespace {
// The fields DeviceState and StateBatchSample share: same names, same units
// (idl/state_batch.idl copies them from idl/device.idl).
template <class Message>
void copy_shared_fields(const control::StateSample& s, Message& m) noexcept {
  m.sequence_number(s.sequence_number);
  m.cycle(s.cycle);
  m.timestamp().utc_ns(s.stamp_utc_ns);
  m.timestamp().mono_ns(s.stamp_mono_ns);
  m.joint_position_si(s.joint_position_si);
  m.joint_velocity_si(s.joint_velocity_si);
  m.joint_effort_si(s.joint_effort_si);
  m.joint_reference_si(s.joint_reference_si);
  m.pose_x(s.pose_x);
  m.pose_y(s.pose_y);
  m.pose_phi_rad(s.pose_phi_rad);
  m.angular_velocity_rad_s(s.angular_velocity_rad_s);
  m.position_m(s.position_m);
  m.linear_velocity_m_s(s.linear_velocity_m_s);
  m.reference_task_si(s.reference_task_si);
  m.force_N(s.force_N);
  m.torque_Nm(s.torque_Nm);
  m.mode(static_cast<msg::ExerciseMode>(s.mode));
  m.safety(static_cast<msg::SafetyStatus>(s.safety));
  m.active_fault(static_cast<msg::FaultCode>(s.active_fault));
  m.block_index(s.block_index);
  m.repetition(s.repetition);
  m.condition_number(s.condition_number);
  m.loop_overruns(s.loop_overruns);
}
}  // namespace

void to_batch_sample(const control::StateSample& s, msg::StateBatchSample& m) noexcept { copy_shared_fields(s, m); }

void to_device_state(const control::StateSample& s, msg::DeviceState& m) noexcept {
  copy_shared_fields(s, m);
  // Only the per-sample topic carries these (displays, diagnostics).
  m.orientation_wxyz(s.orientation_wxyz);
  m.tracking_md_si(s.tracking_md_si);
  m.tracking_rmsd_si(s.tracking_rmsd_si);
  m.fk_residual(s.fk_residual);
  m.loop_period_error_ns(
      static_cast<std::int32_t>(std::clamp<std::int64_t>(s.loop_period_error_ns, INT32_MIN, INT32_MAX)));
}

Result<StateBatcher> StateBatcher::create(std::string_view device_id, msg::DeviceModel model, StateBatchOptions opt) {
  if (auto v = validate(opt); !v) return tl::unexpected(v.error());
  if (!contract::id_length_ok(device_id, contract::kDeviceIdMaxLength))
    return error("state batcher: device id '" + std::string(device_id) + "' must be 1.." +
                 std::to_string(contract::kDeviceIdMaxLength) + " characters");
  StateBatcher b;
  b.opt_ = opt;
  b.batch_.device_id(std::string(device_id));
  b.batch_.model(model);
  b.batch_.samples().reserve(kMaxStateBatchSamples);
  b.session_id_.reserve(64);  // EntityId bound: assign() never allocates later
  return b;
}

}  // namespace rehab::device
