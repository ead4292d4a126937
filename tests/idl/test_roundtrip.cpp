// Every platform topic type survives a CDR round trip through the
// serializer fastddsgen generated for it, with non-default values in every
// kind of field (keys, bounded strings, arrays, sequences, nested structs).
#include <gtest/gtest.h>

#include <fastdds/rtps/common/SerializedPayload.h>
#include <fastdds/rtps/common/InstanceHandle.h>

#include "calibrationPubSubTypes.h"
#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "state_batchPubSubTypes.h"

namespace rehab::msg {
namespace {

template <class PubSub, class T>
T round_trip(const T& in) {
  PubSub type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(
      type.getSerializedSizeProvider(const_cast<T*>(&in))());
  EXPECT_TRUE(type.serialize(const_cast<T*>(&in), &payload));
  EXPECT_GT(payload.length, 0u);
  T out;
  EXPECT_TRUE(type.deserialize(&payload, &out));
  return out;
}

template <class PubSub, class T>
eprosima::fastrtps::rtps::InstanceHandle_t key_of(const T& in) {
  PubSub type;
  eprosima::fastrtps::rtps::InstanceHandle_t h;
  EXPECT_TRUE(type.getKey(const_cast<T*>(&in), &h, false));
  return h;
}

Stamp stamp(long long t) {
  Stamp s;
  s.utc_ns(t);
  s.mono_ns(t / 3);
  return s;
}

ExerciseBlock sample_block() {
  ExerciseBlock b;
  b.mode(EXERCISE_MODE_ADMITTANCE);
  b.trajectory(TRAJECTORY_EIGHT);
  b.adl_task(ADL_SCREWDRIVER);
  b.path_size_m(0.2);
  b.path_speed_m_s(0.1);
  b.spring_stiffness_N_m(20.0);
  b.admittance_inertia_kgm2(0.01);
  b.admittance_damping_Nms_rad(0.2);
  b.admittance_stiffness_Nm_rad(1.5);
  b.assist_gain(0.5);
  b.repetitions(10);
  b.rest_s(30.0);
  return b;
}

TEST(IdlRoundTrip, DeviceInfo) {
  DeviceInfo in;
  in.device_id("spindle-007");
  in.model(DEVICE_MODEL_SPINDLE);
  in.serial("SN-1");
  in.software_version("0.1.0");
  in.hardware_backend("sim");
  in.spindle().gamma2_rad(1.2566);
  in.ulrr().l3_m(0.385);
  in.joint_limits()[2].position_si().upper_si(1.5);
  in.joint_limits()[1].max_effort_si(7.54);
  in.calibration_version(3);
  in.calibration_offsets_si({0.01, -0.02, 0.03});
  in.started(stamp(123456789));
  const DeviceInfo out = round_trip<DeviceInfoPubSubType>(in);
  EXPECT_EQ(out, in);
  EXPECT_EQ(out.device_id().to_string(), "spindle-007");
}

TEST(IdlRoundTrip, DeviceStateKeyedByDevice) {
  DeviceState in;
  in.device_id("ulrr-1");
  in.sequence_number(1ull << 40);
  in.cycle(77);
  in.timestamp(stamp(42));
  in.joint_position_si({0.1, -0.2, 0.3});
  in.orientation_wxyz({1.0, 0.0, 0.0, 0.0});
  in.force_N({1.0, 2.0, 3.0});
  in.mode(EXERCISE_MODE_COOPERATIVE_SPRING);
  in.safety(SAFETY_PROTECTIVE_STOP);
  in.active_fault(FAULT_SINGULARITY);
  in.session_id("s-1");
  in.loop_period_error_ns(-1234);
  EXPECT_EQ(round_trip<DeviceStatePubSubType>(in), in);

  DeviceState other = in;
  other.sequence_number(5);
  EXPECT_EQ(key_of<DeviceStatePubSubType>(in), key_of<DeviceStatePubSubType>(other));
  other.device_id("ulrr-2");
  EXPECT_NE(key_of<DeviceStatePubSubType>(in), key_of<DeviceStatePubSubType>(other));
}

// A full batch (the IDL bound, STATE_BATCH_MAX_SAMPLES) with a distinct value in every
// field of every sample, so a field the serializer dropped, swapped or
// shifted between samples shows; keyed by the device like DeviceState.
TEST(IdlRoundTrip, DeviceStateBatchFullAndKeyedByDevice) {
  DeviceStateBatch in;
  in.device_id("spindle-007");
  in.model(DEVICE_MODEL_SPINDLE);
  in.session_id("spindle-007-20261214T001500Z-3");
  in.batch_sequence(1ull << 33);
  const int full = static_cast<int>(STATE_BATCH_MAX_SAMPLES);
  for (int k = 0; k < full; ++k) {
    const double v = 0.001 * k;
    StateBatchSample s;
    s.sequence_number(1000 + static_cast<unsigned long long>(k));
    s.cycle(2000 + static_cast<unsigned long long>(k));
    s.timestamp(stamp(1'760'000'000'000'000'000 + k));
    s.joint_position_si({0.1 + v, 0.2 + v, 0.3 + v});
    s.joint_velocity_si({1.1 + v, 1.2 + v, 1.3 + v});
    s.joint_effort_si({2.1 + v, 2.2 + v, 2.3 + v});
    s.joint_reference_si({3.1 + v, 3.2 + v, 3.3 + v});
    s.pose_x(0.01 + v);
    s.pose_y(-0.02 - v);
    s.pose_phi_rad(0.5 + v);
    s.angular_velocity_rad_s({4.1 + v, 4.2 + v, 4.3 + v});
    s.position_m({5.1 + v, 5.2 + v, 5.3 + v});
    s.linear_velocity_m_s({6.1 + v, 6.2 + v, 6.3 + v});
    s.reference_task_si({7.1 + v, 7.2 + v, 7.3 + v});
    s.force_N({8.1 + v, 8.2 + v, 8.3 + v});
    s.torque_Nm({9.1 + v, 9.2 + v, 9.3 + v});
    s.mode(k % 2 ? EXERCISE_MODE_ADMITTANCE : EXERCISE_MODE_PROTECTIVE_STOP);
    s.safety(k % 2 ? SAFETY_WARNING : SAFETY_FAULT);
    s.active_fault(k % 2 ? FAULT_NONE : FAULT_HARDWARE_FAULT);
    s.block_index(static_cast<std::uint32_t>(k));
    s.repetition(static_cast<std::uint32_t>(100 + k));
    s.condition_number(1.5 + v);
    s.loop_overruns(static_cast<unsigned long long>(k) << 34);
    in.samples().push_back(s);
  }
  const DeviceStateBatch out = round_trip<DeviceStateBatchPubSubType>(in);
  EXPECT_EQ(out, in);
  ASSERT_EQ(out.samples().size(), std::size_t{STATE_BATCH_MAX_SAMPLES});
  EXPECT_EQ(out.samples()[63].sequence_number(), 1063u);
  EXPECT_EQ(out.samples()[63].torque_Nm()[2], 9.3 + 0.001 * 63);
  EXPECT_EQ(out.samples()[7].loop_overruns(), 7ull << 34);

  DeviceStateBatch other;
  other.device_id("spindle-007");
  other.batch_sequence(3);
  EXPECT_EQ(key_of<DeviceStateBatchPubSubType>(in), key_of<DeviceStateBatchPubSubType>(other));
  other.device_id("spindle-008");
  EXPECT_NE(key_of<DeviceStateBatchPubSubType>(in), key_of<DeviceStateBatchPubSubType>(other));
  // The batch carries only what the recorder stores: fewer bytes than the same samples as DeviceState.
  DeviceStateBatchPubSubType bt;
  DeviceStatePubSubType st;
  DeviceState one;
  EXPECT_LT(bt.getSerializedSizeProvider(&in)(), static_cast<std::uint32_t>(full) * st.getSerializedSizeProvider(&one)());
  // One UDP datagram: below Fast DDS's 64000-byte message limit, so never fragmented by DDS.
  EXPECT_LT(bt.getSerializedSizeProvider(&in)(), 64000u);
}

TEST(IdlRoundTrip, FaultEventAndCommandAndHeartbeat) {
  FaultEvent f;
  f.device_id("d");
  f.fault_sequence(9);
  f.code(FAULT_CLINIC_LINK_LOST);
  f.severity(FAULT_SEVERITY_PROTECTIVE_STOP);
  f.active(true);
  f.measured_si(0.31);
  f.limit_si(0.25);
  f.message("clinic heartbeat missing for 310 ms (deadline 250 ms)");
  EXPECT_EQ(round_trip<FaultEventPubSubType>(f), f);

  ExerciseCommand c;
  c.device_id("d");
  c.command_sequence(4);
  c.kind(COMMAND_SET_MODE);
  c.issuer("display");
  c.block(sample_block());
  c.calibration_version(2);
  EXPECT_EQ(round_trip<ExerciseCommandPubSubType>(c), c);

  Heartbeat h;
  h.participant_id("clinic-a");
  h.role("clinic");
  h.heartbeat_sequence(17);
  EXPECT_EQ(round_trip<HeartbeatPubSubType>(h), h);
}

TEST(IdlRoundTrip, PrescriptionWithBlocksAndAck) {
  Prescription p;
  p.device_id("spindle-1");
  p.prescription_id("rx-1");
  p.version(2);
  p.patient_id("P-0001");
  p.therapist_id("T-01");
  p.active(true);
  p.limits().rom_si()[0].lower_si(-0.5);
  p.limits().max_force_N(40.0);
  p.session_schedule().sessions_per_week(5);
  for (int i = 0; i < 3; ++i) p.blocks().push_back(sample_block());
  p.blocks()[1].mode(EXERCISE_MODE_PASSIVE_TRAJECTORY);
  p.notes("start gently");
  p.language("zh-Hans");  // the patient's page at home
  const Prescription out = round_trip<PrescriptionPubSubType>(p);
  EXPECT_EQ(out, p);
  EXPECT_EQ(out.language(), "zh-Hans");
  ASSERT_EQ(out.blocks().size(), 3u);
  EXPECT_EQ(out.blocks()[1].mode(), EXERCISE_MODE_PASSIVE_TRAJECTORY);

  PrescriptionAck a;
  a.device_id("spindle-1");
  a.prescription_id("rx-1");
  a.version(2);
  a.status(ACK_REJECTED);
  a.reject_reason("block 2: path_speed_m_s 0.5 above device maximum 0.3");
  EXPECT_EQ(round_trip<PrescriptionAckPubSubType>(a), a);
}

TEST(IdlRoundTrip, SessionEventAndSummary) {
  SessionEvent e;
  e.device_id("d");
  e.session_id("s");
  e.event_sequence(3);
  e.kind(SESSION_EVENT_REPETITION);
  e.block_index(1);
  e.repetition(4);
  e.state_sequence_number(1000);
  e.detail("rep 4 of 10");
  EXPECT_EQ(round_trip<SessionEventPubSubType>(e), e);

  SessionSummary s;
  s.session_id("s");
  s.device_id("d");
  s.completed(true);
  s.samples_recorded(60000);
  s.samples_lost(2);
  s.gaps(1);
  s.session_metrics().sparc(-1.6);
  s.session_metrics().range_si()[2].upper_si(0.7);
  MovementMetrics m;
  m.block_index(0);
  m.tracking_md_si({0.0008, 0.0009, 0.0});
  m.velocity_peaks(12);
  s.block_metrics().push_back(m);
  EXPECT_EQ(round_trip<SessionSummaryPubSubType>(s), s);
}

TEST(IdlRoundTrip, MocapAndCalibration) {
  MocapSample m;
  m.source_id("vicon");
  m.device_id("spindle-1");
  m.frame(100);
  Marker mk;
  mk.name("handle_top");
  mk.position_m({0.1, 0.2, 0.3});
  mk.visible(true);
  m.markers().push_back(mk);
  mk.visible(false);
  m.markers().push_back(mk);
  m.pose_valid(true);
  m.phi_rad(0.5);
  EXPECT_EQ(round_trip<MocapSamplePubSubType>(m), m);

  CalibrationRequest r;
  r.device_id("spindle-1");
  r.request_id("cal-1");
  r.model(DEVICE_MODEL_SPINDLE);
  r.capture_duration_s(20.0);
  r.run_excitation(true);
  EXPECT_EQ(round_trip<CalibrationRequestPubSubType>(r), r);

  CalibrationResult c;
  c.device_id("spindle-1");
  c.request_id("cal-1");
  c.calibration_version(4);
  c.status(CALIBRATION_REFUSED);
  c.message("no motion about axis 3: offset 3 not identifiable");
  c.offsets_si({0.01, 0.02, 0.03});
  c.frame_rotation_wxyz({1, 0, 0, 0});
  c.termination("CONVERGENCE");
  EXPECT_EQ(round_trip<CalibrationResultPubSubType>(c), c);
}

}  // namespace
}  // namespace rehab::msg
