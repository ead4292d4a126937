// Decimation, paths, latency statistics and command mapping.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <nlohmann/json.hpp>

#include "device/display/commands.hpp"
#include "device/websocket/decimator.hpp"
#include "device/display/latency.hpp"
#include "device/display/path.hpp"

namespace rehab::display {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kPeriod = 1'000'000'000 / 60;

// Feeds samples at the given rate for 1 s, polling as the bridge does
// (at every sample and at every deadline); returns the send times.
std::vector<std::int64_t> run(double rate_hz, std::int64_t start_ns = 0, std::int64_t duration_ns = 1'000'000'000) {
  FrameDecimator d(kPeriod);
  std::vector<std::int64_t> sent;
  const auto step = static_cast<std::int64_t>(1e9 / rate_hz);
  std::int64_t next_sample = start_ns;
  for (;;) {
    const std::int64_t t = std::min(next_sample, d.deadline_ns());
    if (t >= start_ns + duration_ns) break;
    if (t == next_sample) {
      d.offer();
      next_sample += step;
    }
    if (d.due(t)) sent.push_back(t);
  }
  return sent;
}

TEST(FrameDecimator, FastStateBecomesSixtyFramesASecond) {
  for (double rate : {120.0, 250.0, 500.0, 1000.0}) {
    const auto sent = run(rate);
    EXPECT_NEAR(static_cast<double>(sent.size()), 60.0, 1.0) << rate << " Hz";
    for (std::size_t i = 1; i < sent.size(); ++i)
      EXPECT_GE(sent[i] - sent[i - 1], kPeriod - 1) << rate << " Hz: frames closer than a period";
  }
}

TEST(FrameDecimator, SlowStateGoesOutAtOnce) {
  // 30 Hz: every sample is sent when it arrives (no added latency).
  const auto sent = run(30.0);
  EXPECT_EQ(sent.size(), 31u);  // samples at 0, 1/30, ..., 30/30 - 10 ns
  for (std::size_t i = 0; i < sent.size(); ++i) EXPECT_EQ(sent[i], static_cast<std::int64_t>(i) * (1'000'000'000 / 30));
}

TEST(FrameDecimator, APendingSampleWaitsForTheSlotAndIsReplacedNotQueued) {
  FrameDecimator d(kPeriod);
  d.offer();
  EXPECT_TRUE(d.due(0));
  d.offer();  // 2 ms later
  EXPECT_FALSE(d.due(2 * kMs));
  d.offer();  // 4 ms later: still one pending frame
  EXPECT_FALSE(d.due(4 * kMs));
  EXPECT_EQ(d.deadline_ns(), kPeriod);
  EXPECT_TRUE(d.due(kPeriod));
  EXPECT_FALSE(d.pending());
  EXPECT_FALSE(d.due(kPeriod + 1));
  EXPECT_EQ(d.deadline_ns(), FrameDecimator::kNever);
  EXPECT_EQ(d.sent(), 2u);
}

TEST(FrameDecimator, NoBurstAfterAPause) {
  FrameDecimator d(kPeriod);
  d.offer();
  ASSERT_TRUE(d.due(0));
  // One second without data, then a fast stream again.
  const std::int64_t t0 = 1'000'000'000;
  d.offer();
  ASSERT_TRUE(d.due(t0));
  d.offer();
  EXPECT_FALSE(d.due(t0 + 2 * kMs)) << "the grid restarted at the resumed stream";
  EXPECT_TRUE(d.due(t0 + kPeriod));
}

TEST(FrameDecimator, LateWakeUpsKeepTheAverageRate) {
  // Each send happens 3 ms after its slot: still 60 per second.
  FrameDecimator d(kPeriod);
  int n = 0;
  for (std::int64_t t = 0; t < 1'000'000'000; t += kMs) {
    d.offer();
    if (d.deadline_ns() + 3 * kMs <= t && d.due(t)) ++n;
  }
  EXPECT_NEAR(n, 60, 1);
}

TEST(Commands, ButtonsMapToTheirExerciseCommands) {
  EXPECT_EQ(command_kind(*parse_action("pause")), msg::COMMAND_PAUSE);
  EXPECT_EQ(command_kind(*parse_action("resume")), msg::COMMAND_RESUME);
  EXPECT_EQ(command_kind(*parse_action("stop")), msg::COMMAND_PROTECTIVE_STOP);
  EXPECT_FALSE(parse_action("STOP"));
  EXPECT_FALSE(parse_action("rearm")) << "the patient page never re-arms";
  EXPECT_FALSE(parse_action("emergency_stop"));
}

TEST(Commands, ParsesPageMessages) {
  auto c = parse_client_message(R"({"t":"command","action":"stop","id":42})");
  ASSERT_TRUE(c) << c.error();
  const auto& cmd = std::get<CommandRequest>(*c);
  EXPECT_EQ(cmd.action, Action::kStop);
  EXPECT_EQ(cmd.id, 42);
  auto l = parse_client_message(R"({"t":"latency","frame_ms":[12.5,30],"render_ms":[1.25]})");
  ASSERT_TRUE(l) << l.error();
  const auto& rep = std::get<LatencyReport>(*l);
  EXPECT_EQ(rep.frame_ms, (std::vector<double>{12.5, 30.0}));
  EXPECT_EQ(rep.render_ms, (std::vector<double>{1.25}));
}

TEST(Commands, BadPageMessagesGetOneLineErrors) {
  EXPECT_EQ(parse_client_message("not json").error(), "message is not JSON");
  EXPECT_EQ(parse_client_message("[1]").error(), "message must be a JSON object");
  EXPECT_EQ(parse_client_message(R"({"x":1})").error(), "message has no string field \"t\"");
  EXPECT_NE(parse_client_message(R"({"t":"command","action":"jump"})").error().find("unknown action \"jump\""),
            std::string::npos);
  EXPECT_EQ(parse_client_message(R"({"t":"command","action":"stop","id":"x"})").error(),
            "command id must be an integer");
  EXPECT_EQ(parse_client_message(R"({"t":"latency","frame_ms":"1"})").error(), "frame_ms must be an array of numbers");
  EXPECT_NE(parse_client_message(R"({"t":"dance"})").error().find("unknown message type"), std::string::npos);
  std::string big = R"({"t":"latency","frame_ms":[)";
  for (int i = 0; i < 2000; ++i) big += (i ? ",1" : "1");
  big += "]}";
  EXPECT_NE(parse_client_message(big).error().find("more than 1024"), std::string::npos);
}

TEST(Commands, MakeCommandFillsEveryField) {
  const auto c = make_command(msg::COMMAND_PROTECTIVE_STOP, "ulrr-01", 77, "s-1", 1'700'000'000'000'000'000LL, 5);
  EXPECT_EQ(c.device_id().to_string(), "ulrr-01");
  EXPECT_EQ(c.command_sequence(), 77u);
  EXPECT_EQ(c.kind(), msg::COMMAND_PROTECTIVE_STOP);
  EXPECT_EQ(c.issuer().to_string(), "display");
  EXPECT_EQ(c.session_id().to_string(), "s-1");
  EXPECT_EQ(c.timestamp().utc_ns(), 1'700'000'000'000'000'000LL);
  EXPECT_EQ(c.timestamp().mono_ns(), 5);
}

TEST(Commands, AcknowledgementJson) {
  const auto ok = nlohmann::json::parse(ack_json(3, Action::kPause, 12, true));
  EXPECT_EQ(ok["t"], "ack");
  EXPECT_EQ(ok["id"], 3);
  EXPECT_EQ(ok["ok"], true);
  EXPECT_EQ(ok["command"], "pause");
  EXPECT_EQ(ok["sequence"], 12);
  const auto bad = nlohmann::json::parse(ack_json(4, Action::kStop, 0, false, "no writer"));
  EXPECT_EQ(bad["ok"], false);
  EXPECT_EQ(bad["command"], "protective_stop");
  EXPECT_EQ(bad["error"], "no writer");
}

msg::ExerciseBlock block(msg::TrajectoryKind k, double size = 0.0,
                         msg::ExerciseMode mode = msg::EXERCISE_MODE_PASSIVE_TRAJECTORY) {
  msg::ExerciseBlock b;
  b.mode(mode);
  b.trajectory(k);
  b.path_size_m(size);
  return b;
}

TEST(TargetPath, CircleOfThePaperStartsAtSAndLiesOnItsCircle) {
  const auto p = target_path(block(msg::TRAJECTORY_CIRCLE));
  ASSERT_GT(p.size(), 100u);
  EXPECT_NEAR(p.front()[0], 0.0, 1e-9);
  EXPECT_NEAR(p.front()[1], 0.22, 1e-9);
  EXPECT_NEAR(p.back()[1], 0.22, 1e-9);
  int on_circle = 0;
  for (const auto& q : p)
    if (std::abs(std::hypot(q[0], q[1] - 0.28) - 0.1) < 1e-6) ++on_circle;
  EXPECT_GT(on_circle, 150);
}

TEST(TargetPath, SquareCornersAndScaling) {
  const auto p = target_path(block(msg::TRAJECTORY_SQUARE));
  auto has = [&](const std::vector<Point2>& v, double x, double y) {
    for (const auto& q : v)
      if (std::abs(q[0] - x) < 1e-9 && std::abs(q[1] - y) < 1e-9) return true;
    return false;
  };
  EXPECT_TRUE(has(p, 0.1, 0.22) && has(p, 0.1, 0.42) && has(p, -0.1, 0.42) && has(p, -0.1, 0.22));
  // path_size_m = 0.1: half the paper's size, about S.
  const auto half = target_path(block(msg::TRAJECTORY_SQUARE, 0.1));
  EXPECT_TRUE(has(half, 0.05, 0.22) && has(half, 0.05, 0.32) && has(half, -0.05, 0.32));
}

TEST(TargetPath, EightAndCooperativeCircle) {
  const auto e = target_path(block(msg::TRAJECTORY_EIGHT));
  double ymax = 0;
  for (const auto& q : e) ymax = std::max(ymax, q[1]);
  EXPECT_NEAR(ymax, 0.42, 1e-4);
  // A cooperative block that names no trajectory draws the paper's cooperative circle.
  const auto c = target_path(block(msg::TRAJECTORY_NONE, 0.0, msg::EXERCISE_MODE_COOPERATIVE_SPRING));
  ASSERT_FALSE(c.empty());
  EXPECT_NEAR(distance_to_polyline(c, {0.1, 0.22}), 0.0, 1e-4);
  EXPECT_TRUE(target_path(block(msg::TRAJECTORY_ADL_PROFILE)).empty());
  EXPECT_TRUE(target_path(block(msg::TRAJECTORY_NONE)).empty());
}

TEST(TargetPath, DistanceToPolyline) {
  const std::vector<Point2> l{{0, 0}, {1, 0}, {1, 1}};
  EXPECT_DOUBLE_EQ(distance_to_polyline(l, {0.5, 0.2}), 0.2);
  EXPECT_DOUBLE_EQ(distance_to_polyline(l, {-3, 4}), 5.0);
  EXPECT_DOUBLE_EQ(distance_to_polyline(l, {1.5, 0.5}), 0.5);
  EXPECT_DOUBLE_EQ(distance_to_polyline({{2, 2}}, {2, 3}), 1.0);
  EXPECT_TRUE(std::isinf(distance_to_polyline({}, {0, 0})));
}

TEST(LatencyStats, NearestRankPercentiles) {
  LatencyStats s(1000);
  for (int i = 1; i <= 100; ++i) s.add(i);
  s.add(-1.0);  // ignored
  s.add(std::nan(""));
  const auto r = s.summary();
  EXPECT_EQ(r.count, 100u);
  EXPECT_DOUBLE_EQ(r.p50_ms, 50.0);
  EXPECT_DOUBLE_EQ(r.p90_ms, 90.0);
  EXPECT_DOUBLE_EQ(r.p99_ms, 99.0);
  EXPECT_DOUBLE_EQ(r.max_ms, 100.0);
  EXPECT_DOUBLE_EQ(r.mean_ms, 50.5);
  s.reset();
  EXPECT_EQ(s.summary().count, 0u);
}

TEST(LatencyStats, KeepsTheLatestWindow) {
  LatencyStats s(10);
  for (int i = 0; i < 100; ++i) s.add(i < 90 ? 1000.0 : 1.0);
  const auto r = s.summary();
  EXPECT_EQ(r.count, 100u);
  EXPECT_EQ(r.window, 10u);
  EXPECT_DOUBLE_EQ(r.max_ms, 1.0);
}

}  // namespace
}  // namespace rehab::display
