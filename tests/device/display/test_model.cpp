// DisplayModel and the JSON of frames and hello messages (no DDS traffic).
#include "device/display/model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include <nlohmann/json.hpp>

#include "device/kinematics/spindle.hpp"

namespace rehab::display {
namespace {

using nlohmann::json;
constexpr std::int64_t kSec = 1'000'000'000;
constexpr std::int64_t kT0 = 1'700'000'000LL * kSec;  // a plausible UTC time

msg::DeviceInfo info(msg::DeviceModel m, const std::string& id = "dev") {
  msg::DeviceInfo i;
  i.device_id(id);
  i.model(m);
  i.serial("SN-1");
  i.state_rate_hz(500);
  return i;
}

msg::Prescription plan(const std::string& id = "dev") {
  msg::Prescription p;
  p.device_id(id);
  p.prescription_id("rx-1");
  p.version(2);
  p.active(true);
  msg::ExerciseBlock a;
  a.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  a.trajectory(msg::TRAJECTORY_CIRCLE);
  a.repetitions(3);
  a.rest_s(30);
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_COOPERATIVE_SPRING);
  b.trajectory(msg::TRAJECTORY_COOPERATIVE_CIRCLE);
  b.duration_s(60);
  p.blocks({a, b});
  return p;
}

msg::SessionEvent event(msg::SessionEventKind k, std::uint32_t block, std::uint32_t rep, std::int64_t t,
                        const std::string& detail = "") {
  msg::SessionEvent e;
  e.device_id("dev");
  e.session_id("s-1");
  e.kind(k);
  e.block_index(block);
  e.repetition(rep);
  msg::Stamp st;
  st.utc_ns(t);
  st.mono_ns(t - kT0);
  e.timestamp(st);
  e.detail(detail);
  return e;
}

msg::DeviceState state(std::uint64_t seq, std::int64_t t, double x, double y, double rx, double ry) {
  msg::DeviceState s;
  s.device_id("dev");
  s.sequence_number(seq);
  msg::Stamp st;
  st.utc_ns(t);
  st.mono_ns(t - kT0);
  s.timestamp(st);
  s.position_m({x, y, 0.0});
  s.reference_task_si({rx, ry, 0.0});
  s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  s.safety(msg::SAFETY_OK);
  s.session_id("s-1");
  return s;
}

DisplayModel ulrr_model() {
  ModelOptions o;
  o.device_id = "dev";
  DisplayModel m(o);
  m.on_info(info(msg::DEVICE_MODEL_ULRR));
  m.on_prescription(plan());
  return m;
}

TEST(DisplayModel, IgnoresOtherDevices) {
  DisplayModel m = ulrr_model();
  const auto rev = m.hello_revision();
  EXPECT_FALSE(m.on_info(info(msg::DEVICE_MODEL_SPINDLE, "other")));
  EXPECT_FALSE(m.on_prescription(plan("other")));
  auto s = state(1, kT0, 0, 0, 0, 0);
  s.device_id("other");
  EXPECT_FALSE(m.on_state(s, 0));
  EXPECT_EQ(m.hello_revision(), rev);
  EXPECT_FALSE(m.have_state());
}

TEST(DisplayModel, HelloCarriesDeviceAndPlanWithPaths) {
  DisplayModel m = ulrr_model();
  const auto h = json::parse(m.hello_json());
  EXPECT_EQ(h["t"], "hello");
  EXPECT_EQ(h["device"]["model"], "ulrr");
  EXPECT_EQ(h["device"]["serial"], "SN-1");
  EXPECT_EQ(h["plan"]["id"], "rx-1");
  EXPECT_EQ(h["plan"]["version"], 2);
  ASSERT_EQ(h["plan"]["blocks"].size(), 2u);
  const auto& b0 = h["plan"]["blocks"][0];
  EXPECT_EQ(b0["mode"], "passive_trajectory");
  EXPECT_EQ(b0["trajectory"], "circle");
  EXPECT_EQ(b0["repetitions"], 3);
  EXPECT_EQ(b0["rest_s"], 30.0);
  ASSERT_GT(b0["path"].size(), 100u);
  EXPECT_EQ(b0["path"][0][0], 0.0);
  EXPECT_EQ(b0["path"][0][1], 0.22);
  EXPECT_EQ(h["plan"]["blocks"][1]["trajectory"], "cooperative_circle");
  EXPECT_NEAR(h["config"]["tolerance_m"].get<double>(), 0.015, 1e-12);
}

// The page's language: the patient's, with the prescription (canonical
// case); without one, or with one that is not a tag, the display's own.
TEST(DisplayModel, HelloCarriesThePatientsLanguageElseTheDisplays) {
  ModelOptions o;
  o.device_id = "dev";
  o.language = "de";
  DisplayModel m(o);
  auto h = json::parse(m.hello_json());
  EXPECT_EQ(h["language"], json({{"tag", "de"}, {"from", "display"}}));  // no plan yet
  auto p = plan();
  m.on_prescription(p);
  EXPECT_EQ(json::parse(m.hello_json())["language"]["from"], "display");  // a plan without a language
  p.language("ZH-hans");
  const auto rev = m.hello_revision();
  m.on_prescription(p);
  EXPECT_GT(m.hello_revision(), rev);  // the page is told
  h = json::parse(m.hello_json());
  EXPECT_EQ(h["language"], json({{"tag", "zh-Hans"}, {"from", "prescription"}}));
  p.language("not a tag");
  m.on_prescription(p);
  EXPECT_EQ(json::parse(m.hello_json())["language"], json({{"tag", "de"}, {"from", "display"}}));
}

TEST(DisplayModel, FollowsASessionRepetitionsRestPauseAndEnd) {
  DisplayModel m = ulrr_model();
  m.on_session_event(event(msg::SESSION_EVENT_START, 0, 0, kT0));
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 0, 0, kT0));
  auto f = m.frame(0, kT0 + 2 * kSec);
  EXPECT_EQ(f.phase, Phase::kRunning);
  EXPECT_EQ(f.reps_total, 3u);
  EXPECT_EQ(f.blocks_total, 2u);
  EXPECT_NEAR(f.block_elapsed_s, 2.0, 1e-9);
  m.on_session_event(event(msg::SESSION_EVENT_REPETITION, 0, 1, kT0 + 10 * kSec));
  EXPECT_EQ(m.frame(0, kT0 + 10 * kSec).reps_done, 1u);
  // The state's count is used too (events may be late).
  auto s = state(1, kT0 + 11 * kSec, 0, 0.22, 0, 0.22);
  s.repetition(2);
  m.on_state(s, 0);
  EXPECT_EQ(m.frame(0, kT0 + 11 * kSec).reps_done, 2u);

  m.on_session_event(event(msg::SESSION_EVENT_PAUSE, 0, 2, kT0 + 12 * kSec));
  f = m.frame(0, kT0 + 20 * kSec);
  EXPECT_EQ(f.phase, Phase::kPaused);
  EXPECT_NEAR(f.block_elapsed_s, 12.0, 1e-9) << "paused time does not count";
  m.on_session_event(event(msg::SESSION_EVENT_RESUME, 0, 2, kT0 + 22 * kSec));
  f = m.frame(0, kT0 + 23 * kSec);
  EXPECT_EQ(f.phase, Phase::kRunning);
  EXPECT_NEAR(f.block_elapsed_s, 13.0, 1e-9);

  m.on_session_event(event(msg::SESSION_EVENT_REPETITION, 0, 3, kT0 + 30 * kSec));
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_END, 0, 3, kT0 + 30 * kSec));
  m.on_session_event(event(msg::SESSION_EVENT_REST_START, 0, 3, kT0 + 30 * kSec));
  f = m.frame(0, kT0 + 40 * kSec);
  EXPECT_EQ(f.phase, Phase::kRest);
  EXPECT_NEAR(f.rest_total_s, 30.0, 1e-9);
  EXPECT_NEAR(f.rest_left_s, 20.0, 1e-9);
  // Pausing during the rest freezes the countdown.
  m.on_session_event(event(msg::SESSION_EVENT_PAUSE, 0, 3, kT0 + 40 * kSec));
  EXPECT_NEAR(m.frame(0, kT0 + 50 * kSec).rest_left_s, 20.0, 1e-9);
  m.on_session_event(event(msg::SESSION_EVENT_RESUME, 0, 3, kT0 + 50 * kSec));
  f = m.frame(0, kT0 + 55 * kSec);
  EXPECT_EQ(f.phase, Phase::kRest);
  EXPECT_NEAR(f.rest_left_s, 15.0, 1e-9);
  m.on_session_event(event(msg::SESSION_EVENT_REST_END, 0, 3, kT0 + 70 * kSec));
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 1, 0, kT0 + 70 * kSec));
  f = m.frame(0, kT0 + 75 * kSec);
  EXPECT_EQ(f.block_index, 1u);
  EXPECT_EQ(f.reps_done, 0u);
  EXPECT_EQ(f.reps_total, 0u);
  EXPECT_NEAR(f.block_duration_s, 60.0, 1e-9) << "a timed block";
  m.on_session_event(event(msg::SESSION_EVENT_STOP, 1, 0, kT0 + 130 * kSec, "completed"));
  f = m.frame(0, kT0 + 131 * kSec);
  EXPECT_EQ(f.phase, Phase::kComplete);
  EXPECT_EQ(f.detail, "completed");
  EXPECT_EQ(m.frame(0, kT0 + 131 * kSec + 31LL * 60 * kSec).phase, Phase::kNoSession)
      << "an old session's end is not shown for ever";

  const auto events = m.take_events();
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(json::parse(events.front())["kind"], "start");
  EXPECT_EQ(json::parse(events.back())["kind"], "stop");
  EXPECT_TRUE(m.take_events().empty());
}

TEST(DisplayModel, StopBeforeTheLastBlockIsNotComplete) {
  DisplayModel m = ulrr_model();
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 0, 0, kT0));
  m.on_session_event(event(msg::SESSION_EVENT_STOP, 0, 1, kT0 + kSec, "stopped by the therapist"));
  EXPECT_EQ(m.frame(0, kT0 + kSec).phase, Phase::kStopped);
  m.on_session_event(event(msg::SESSION_EVENT_ABORT, 0, 1, kT0 + kSec, "range of motion"));
  EXPECT_EQ(m.frame(0, kT0 + kSec).phase, Phase::kAborted);
}

TEST(DisplayModel, FaultsAreRaisedAndCleared) {
  DisplayModel m = ulrr_model();
  msg::FaultEvent e;
  e.device_id("dev");
  e.code(msg::FAULT_RANGE_OF_MOTION);
  e.severity(msg::FAULT_SEVERITY_PROTECTIVE_STOP);
  e.active(true);
  e.axis(1);
  e.measured_si(0.41);
  e.limit_si(0.40);
  e.message("y beyond the prescribed range");
  m.on_fault(e);
  auto f = m.frame(0, kT0);
  ASSERT_EQ(f.faults.size(), 1u);
  EXPECT_EQ(f.faults[0].code, msg::FAULT_RANGE_OF_MOTION);
  const auto j = json::parse(encode_frame(f));
  EXPECT_EQ(j["faults"][0]["code"], "range_of_motion");
  EXPECT_EQ(j["faults"][0]["severity"], "protective_stop");
  EXPECT_EQ(j["faults"][0]["axis"], 1);
  EXPECT_EQ(j["faults"][0]["message"], "y beyond the prescribed range");
  e.active(false);
  m.on_fault(e);
  EXPECT_TRUE(m.frame(0, kT0).faults.empty());
  const auto ev = m.take_events();
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(json::parse(ev[0])["active"], true);
  EXPECT_EQ(json::parse(ev[1])["active"], false);
}

TEST(DisplayModel, UlrrScoreIsTimeWithinToleranceOfTheReference) {
  DisplayModel m = ulrr_model();
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 0, 0, kT0));
  // 1 s on target (5 mm off), then 1 s off target (30 mm off), 100 Hz.
  std::uint64_t seq = 1;
  for (int i = 0; i <= 200; ++i) {
    const double off = i <= 100 ? 0.005 : 0.03;
    m.on_state(state(seq++, kT0 + i * 10'000'000LL, 0.0 + off, 0.25, 0.0, 0.25), 0);
  }
  const auto f = m.frame(0, kT0 + 2 * kSec);
  EXPECT_TRUE(f.scoring);
  EXPECT_FALSE(f.on_target);
  EXPECT_NEAR(f.error_si, 0.03, 1e-9);
  EXPECT_NEAR(f.scored_s, 2.0, 1e-6);
  EXPECT_NEAR(f.on_target_s, 1.0, 0.011);
  EXPECT_NEAR(json::parse(encode_frame(f))["score"]["pct"].get<double>(), 50.0, 0.6);
  EXPECT_EQ(m.states_lost(), 0u);
}

TEST(DisplayModel, CooperativeScoreUsesThePathAndGapsCountLittle) {
  DisplayModel m = ulrr_model();
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 1, 0, kT0));
  auto s = state(1, kT0, 0.1, 0.22, 5.0, 5.0);  // on the cooperative circle; reference ignored
  s.mode(msg::EXERCISE_MODE_COOPERATIVE_SPRING);
  s.block_index(1);
  m.on_state(s, 0);
  s.sequence_number(10);  // 8 samples lost, 5 s gap
  s.timestamp().utc_ns(kT0 + 5 * kSec);
  s.timestamp().mono_ns(5 * kSec);
  m.on_state(s, 0);
  const auto f = m.frame(0, kT0 + 5 * kSec);
  EXPECT_TRUE(f.on_target);
  EXPECT_NEAR(f.error_si, 0.0, 1e-4);
  EXPECT_NEAR(f.scored_s, 0.1, 1e-9) << "a gap counts at most 100 ms";
  EXPECT_EQ(m.states_lost(), 8u);
}

TEST(DisplayModel, NoScoreWhileStoppedPausedOrIdle) {
  DisplayModel m = ulrr_model();
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 0, 0, kT0));
  auto s = state(1, kT0, 0, 0.22, 0, 0.22);
  s.safety(msg::SAFETY_PROTECTIVE_STOP);
  s.mode(msg::EXERCISE_MODE_PROTECTIVE_STOP);
  m.on_state(s, 0);
  EXPECT_FALSE(m.frame(0, kT0).scoring);
  m.on_session_event(event(msg::SESSION_EVENT_PAUSE, 0, 0, kT0));
  s.safety(msg::SAFETY_OK);
  s.mode(msg::EXERCISE_MODE_HOLD);
  m.on_state(s, 0);
  EXPECT_FALSE(m.frame(0, kT0).scoring);
}

TEST(DisplayModel, SpindleScoreIsTheRotationAngleToTheReference) {
  ModelOptions o;
  o.device_id = "dev";
  DisplayModel m(o);
  m.on_info(info(msg::DEVICE_MODEL_SPINDLE));
  msg::Prescription p = plan();
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  b.trajectory(msg::TRAJECTORY_ADL_PROFILE);
  b.adl_task(msg::ADL_JAR);
  b.repetitions(5);
  p.blocks({b});
  m.on_prescription(p);
  EXPECT_EQ(json::parse(m.hello_json())["plan"]["blocks"][0]["adl"], "jar");
  EXPECT_TRUE(json::parse(m.hello_json())["plan"]["blocks"][0]["path"].empty());
  m.on_session_event(event(msg::SESSION_EVENT_BLOCK_START, 0, 0, kT0));
  // Actual: phi = 30 deg (quaternion left empty: derived from the pose); reference phi = 20 deg.
  msg::DeviceState s = state(1, kT0, 0, 0, 0, 0);
  const double deg = std::numbers::pi / 180.0;
  s.pose_phi_rad(30 * deg);
  s.orientation_wxyz({0, 0, 0, 0});
  s.reference_task_si({0, 0, 20 * deg});
  m.on_state(s, 0);
  auto f = m.frame(0, kT0);
  EXPECT_NEAR(f.error_si, 10 * deg, 1e-9);
  EXPECT_FALSE(f.on_target) << "10 deg > the 8 deg tolerance";
  EXPECT_NEAR(f.orientation_wxyz[0], std::cos(15 * deg), 1e-9);
  EXPECT_NEAR(f.orientation_wxyz[3], std::sin(15 * deg), 1e-9);
  EXPECT_NEAR(f.reference_wxyz[3], std::sin(10 * deg), 1e-9);
  // The device's own quaternion wins when it sent one: a tilt about X of 5 deg vs the same reference.
  const Eigen::Quaterniond q(Eigen::AngleAxisd(20 * deg, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(5 * deg, Eigen::Vector3d::UnitX()));
  s.orientation_wxyz({q.w(), q.x(), q.y(), q.z()});
  s.sequence_number(2);
  m.on_state(s, 0);
  f = m.frame(0, kT0);
  EXPECT_NEAR(f.error_si, 5 * deg, 1e-9);
  EXPECT_TRUE(f.on_target);
}

TEST(DisplayModel, StaleWhenStateStopsOrTheDeviceIsGone) {
  DisplayModel m = ulrr_model();
  EXPECT_TRUE(m.frame(0, kT0).stale) << "no state yet";
  m.on_state(state(1, kT0, 0, 0.22, 0, 0.22), 1'000 * 1'000'000LL);
  EXPECT_FALSE(m.frame(1'100 * 1'000'000LL, kT0).stale);
  EXPECT_TRUE(m.frame(1'301 * 1'000'000LL, kT0).stale) << "300 ms without state";
  m.on_device_alive(false);
  const auto f = m.frame(1'100 * 1'000'000LL, kT0);
  EXPECT_TRUE(f.stale);
  EXPECT_FALSE(f.device_alive);
}

TEST(DisplayModel, TheDeviceStateIsTheAuthorityWhenEventsWereMissed) {
  DisplayModel m = ulrr_model();
  auto s = state(1, kT0, 0, 0.22, 0, 0.22);
  s.block_index(1);
  s.repetition(4);
  m.on_state(s, 0);
  auto f = m.frame(0, kT0);
  EXPECT_EQ(f.phase, Phase::kRunning);
  EXPECT_EQ(f.session_id, "s-1");
  EXPECT_EQ(f.block_index, 1u);
  EXPECT_EQ(f.reps_done, 4u);
  s.session_id("");
  s.sequence_number(2);
  m.on_state(s, 0);
  EXPECT_EQ(m.frame(0, kT0).phase, Phase::kStopped);
}

TEST(FrameJson, EncodesEveryFieldTheMillisecondTimestampAndRounding) {
  Frame f;
  f.hello_revision = 7;
  f.have_state = true;
  f.device_alive = true;
  f.sequence = 123456;
  f.state_utc_ns = 1'700'000'000'123'456'789LL;
  f.age_ms = 3.14159;
  f.model = msg::DEVICE_MODEL_ULRR;
  f.mode = msg::EXERCISE_MODE_COOPERATIVE_SPRING;
  f.safety = msg::SAFETY_WARNING;
  f.active_fault = msg::FAULT_SPEED_LIMIT;
  f.position_m = {0.0123456789, 0.25, std::nan("")};
  f.session_id = "s-1";
  f.phase = Phase::kRest;
  f.block_index = 1;
  f.blocks_total = 4;
  f.reps_done = 2;
  f.reps_total = 10;
  f.rest_left_s = 12.3456;
  f.scoring = true;
  f.on_target = true;
  f.on_target_s = 3;
  f.scored_s = 4;
  const auto j = json::parse(encode_frame(f));
  EXPECT_EQ(j["t"], "frame");
  EXPECT_EQ(j["rev"], 7);
  EXPECT_EQ(j["state"], true);
  EXPECT_EQ(j["stale"], false);
  EXPECT_EQ(j["alive"], true);
  EXPECT_EQ(j["seq"], 123456);
  EXPECT_DOUBLE_EQ(j["ts"].get<double>(), 1'700'000'000'123.456);  // ms, microsecond resolution
  EXPECT_DOUBLE_EQ(j["age"].get<double>(), 3.142);
  EXPECT_EQ(j["model"], "ulrr");
  EXPECT_EQ(j["mode"], "cooperative_spring");
  EXPECT_EQ(j["safety"], "warning");
  EXPECT_EQ(j["fault"], "speed_limit");
  EXPECT_DOUBLE_EQ(j["p"][0].get<double>(), 0.012346);
  EXPECT_DOUBLE_EQ(j["p"][2].get<double>(), 0.0) << "NaN never reaches the page";
  EXPECT_EQ(j["q"].size(), 4u);
  EXPECT_EQ(j["s"]["phase"], "rest");
  EXPECT_EQ(j["s"]["done"], 2);
  EXPECT_EQ(j["s"]["total"], 10);
  EXPECT_EQ(j["s"]["blocks"], 4);
  EXPECT_DOUBLE_EQ(j["s"]["rest_left"].get<double>(), 12.346);
  EXPECT_EQ(j["score"]["active"], true);
  EXPECT_EQ(j["score"]["on"], true);
  EXPECT_DOUBLE_EQ(j["score"]["pct"].get<double>(), 75.0);
  EXPECT_TRUE(j["faults"].is_array());
}

TEST(FrameJson, WithoutStateOnlyTheSessionPart) {
  Frame f;
  f.stale = true;
  f.session_id = "bad \xFF utf8";  // replaced, not thrown on
  const auto text = encode_frame(f);
  const auto j = json::parse(text);
  EXPECT_EQ(j["state"], false);
  EXPECT_FALSE(j.contains("p"));
  EXPECT_FALSE(j.contains("ts"));
  EXPECT_EQ(j["s"]["phase"], "no_session");
  EXPECT_LT(text.size(), 400u);
}

}  // namespace
}  // namespace rehab::display
