// The matched-but-silent recovery ladder (device/dds/silence_ladder.hpp): pure logic, no DDS.
#include <gtest/gtest.h>

#include <vector>

#include "device/dds/silence_ladder.hpp"

using rehab::dds::RecoveryAction;
using rehab::dds::SilenceLadder;
using rehab::dds::SilenceLadderOptions;

namespace {
constexpr std::int64_t kS = 1'000'000'000;

// Polls every 100 ms from `from` to `to` (s) and returns the times (in ms) of each action.
struct Step {
  std::int64_t at_ms;
  RecoveryAction action;
};
std::vector<Step> run(SilenceLadder& l, double from_s, double to_s, bool matched, std::int64_t last_heard_ns) {
  std::vector<Step> out;
  for (auto t = static_cast<std::int64_t>(from_s * 10); t <= static_cast<std::int64_t>(to_s * 10); ++t) {
    const std::int64_t now = t * kS / 10;
    const RecoveryAction a = l.poll(now, matched, last_heard_ns);
    if (a != RecoveryAction::kNone) out.push_back({now / 1'000'000, a});
  }
  return out;
}
}  // namespace

TEST(SilenceLadder, ClimbsFromEndpointsToParticipantWithDoublingCappedBackoff) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 4 * kS, .participant_steps = true});
  // Heard at 10 s, then silent while matched.
  EXPECT_EQ(l.poll(10 * kS, true, 10 * kS), RecoveryAction::kNone);
  const auto steps = run(l, 10.1, 30.0, true, 10 * kS);
  ASSERT_GE(steps.size(), 5u);
  EXPECT_EQ(steps[0].at_ms, 11'000);
  EXPECT_EQ(steps[0].action, RecoveryAction::kRecreateEndpoints);
  // Then participants after 1, 2, 4, 4 ... s (capped at 4 s).
  EXPECT_EQ(steps[1].at_ms, 12'000);
  EXPECT_EQ(steps[1].action, RecoveryAction::kRecreateParticipant);
  EXPECT_EQ(steps[2].at_ms, 14'000);
  EXPECT_EQ(steps[3].at_ms, 18'000);
  EXPECT_EQ(steps[4].at_ms, 22'000);
  for (std::size_t i = 1; i < steps.size(); ++i) EXPECT_EQ(steps[i].action, RecoveryAction::kRecreateParticipant);
  EXPECT_EQ(l.endpoint_recreations(), 1u);
  EXPECT_EQ(l.participant_recreations(), steps.size() - 1);
  EXPECT_TRUE(l.climbing());
  EXPECT_EQ(l.silent_ns(), 20 * kS);
}

TEST(SilenceLadder, HearingThePeerAgainEndsTheClimbAndTheNextSilenceStartsAtStepOne) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 60 * kS, .participant_steps = true});
  ASSERT_EQ(run(l, 0.0, 2.5, true, 1).size(), 2u);  // heard at 1 ns: step 1 at 1.1 s, step 2 at 2.1 s
  EXPECT_EQ(l.step(), 2u);
  EXPECT_EQ(l.poll(3 * kS, true, 3 * kS), RecoveryAction::kNone);
  EXPECT_TRUE(l.recovered_now());
  EXPECT_FALSE(l.climbing());
  EXPECT_EQ(l.recoveries(), 1u);
  EXPECT_EQ(l.poll(3 * kS + 1, true, 3 * kS), RecoveryAction::kNone);
  EXPECT_FALSE(l.recovered_now());  // once only
  // Heard regularly: nothing.
  for (std::int64_t t = 3; t < 10; ++t) EXPECT_EQ(l.poll(t * kS, true, t * kS), RecoveryAction::kNone);
  const auto steps = run(l, 10.0, 11.4, true, 9 * kS + kS / 2);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0].at_ms, 10'500);
  EXPECT_EQ(steps[0].action, RecoveryAction::kRecreateEndpoints);
}

TEST(SilenceLadder, AnUnmatchedPeerIsAbsentNotSilent) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 60 * kS});
  EXPECT_TRUE(run(l, 0.0, 20.0, false, 0).empty());
  EXPECT_TRUE(run(l, 20.0, 40.0, false, 5 * kS).empty());
  // A writer that matches now is not silent for having been absent: the silence counts from the match.
  const auto steps = run(l, 40.0, 41.5, true, 5 * kS);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0].at_ms, 41'000);
}

TEST(SilenceLadder, MatchedButNeverHeardIsSilentFromTheMatch) {
  SilenceLadder l({.silence_ns = 2 * kS, .max_backoff_ns = 60 * kS});
  const auto steps = run(l, 5.0, 7.5, true, 0);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0].at_ms, 7'000);
}

TEST(SilenceLadder, OnceClimbingItGoesOnWhenTheRecreatedEndpointsMatchNothing) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 2 * kS});
  ASSERT_EQ(run(l, 0.0, 1.0, true, 0).size(), 1u);  // never heard, matched from 0 s
  const auto steps = run(l, 1.1, 10.0, false, 0);  // unmatched after the recreation
  ASSERT_EQ(steps.size(), 5u);                     // 2, 4, 6, 8, 10 s
  EXPECT_EQ(steps[0].at_ms, 2'000);
  EXPECT_EQ(steps[4].at_ms, 10'000);
}

TEST(SilenceLadder, WithoutClimbUnmatchedAPeerThatGoesAwayEndsTheClimb) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 2 * kS, .climb_unmatched = false});
  ASSERT_EQ(run(l, 0.0, 1.5, true, 0).size(), 1u);
  // Unmatched (the recreated reader has not matched yet): no step, still climbing.
  EXPECT_TRUE(run(l, 1.6, 2.5, false, 0).empty());
  EXPECT_TRUE(l.climbing());
  EXPECT_FALSE(l.abandoned_now());
  // Unmatched for the whole silence deadline: absent, the climb ends.
  EXPECT_EQ(l.poll(26 * kS / 10, false, 0), RecoveryAction::kNone);
  EXPECT_TRUE(l.abandoned_now());
  EXPECT_FALSE(l.climbing());
  EXPECT_TRUE(run(l, 2.7, 10.0, false, 0).empty());
  EXPECT_EQ(l.recoveries(), 0u);
  // Matched again: silent from the new match, step 1 again.
  const auto steps = run(l, 20.0, 21.0, true, 0);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0].at_ms, 21'000);
  EXPECT_EQ(steps[0].action, RecoveryAction::kRecreateEndpoints);
}

TEST(SilenceLadder, WithoutClimbUnmatchedAShortUnmatchedSpellOnlyDelaysTheNextStep) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 8 * kS, .climb_unmatched = false});
  ASSERT_EQ(run(l, 0.0, 1.0, true, 0).size(), 1u);        // step 1 at 1 s
  EXPECT_TRUE(run(l, 1.1, 2.0, false, 0).empty());        // the new reader matches only at 2.1 s
  EXPECT_TRUE(l.climbing());
  const auto steps = run(l, 2.1, 2.1, true, 0);           // due since 2 s: taken once matched
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(l.step(), 2u);
  EXPECT_TRUE(l.climbing());
}

TEST(SilenceLadder, WithoutParticipantStepsEveryStepRecreatesTheEndpoints) {
  SilenceLadder l({.silence_ns = 1 * kS, .max_backoff_ns = 8 * kS, .participant_steps = false});
  const auto steps = run(l, 0.0, 20.0, true, 1);
  ASSERT_GE(steps.size(), 4u);
  for (const auto& s : steps) EXPECT_EQ(s.action, RecoveryAction::kRecreateEndpoints);
  EXPECT_EQ(l.participant_recreations(), 0u);
}

TEST(SilenceLadder, BadOptionsAreRefusedWithTheirValue) {
  EXPECT_FALSE(rehab::dds::validate(SilenceLadderOptions{.silence_ns = 0}));
  auto r = rehab::dds::validate(SilenceLadderOptions{.silence_ns = 5 * kS, .max_backoff_ns = 1 * kS});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("1000 ms"), std::string::npos) << r.error().message;
  EXPECT_TRUE(rehab::dds::validate(SilenceLadderOptions{}));
}
