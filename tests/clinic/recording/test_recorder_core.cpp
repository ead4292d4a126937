// RecorderCore: grouping by session and block, gaps, restarts.
#include <gtest/gtest.h>

#include <algorithm>

#include "clinic/recording/gap_detector.hpp"
#include "clinic/recording/recorder_core.hpp"
#include "test_util.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;

namespace {

void commit(RecorderCore& core, SessionStore& store) {
  auto st = store.write(core.prepare_batch());
  ASSERT_TRUE(st) << st.error().message;
  core.batch_written();
}

std::size_t count_samples(SessionStore& s, const SessionIdentity& k) {
  std::size_t n = 0;
  auto st = s.for_each_sample(k, {}, [&](const StateSample&) {
    ++n;
    return true;
  });
  EXPECT_TRUE(st);
  return n;
}

std::uint64_t gap_total(const std::vector<GapRecord>& gaps) {
  std::uint64_t n = 0;
  for (const auto& g : gaps) n += g.count;
  return n;
}

}  // namespace

TEST(GapDetector, ClassifiesEveryStep) {
  GapDetector g;
  EXPECT_EQ(g.observe(10).kind, GapDetector::Kind::kFirst);
  EXPECT_EQ(g.observe(11).kind, GapDetector::Kind::kInOrder);
  auto o = g.observe(15);
  EXPECT_EQ(o.kind, GapDetector::Kind::kGap);
  EXPECT_EQ(o.first_missing, 12u);
  EXPECT_EQ(o.count, 3u);
  EXPECT_EQ(g.observe(15).kind, GapDetector::Kind::kDuplicate);
  EXPECT_EQ(g.observe(16).kind, GapDetector::Kind::kInOrder);
  EXPECT_EQ(g.observe(1).kind, GapDetector::Kind::kReset);
  EXPECT_EQ(g.observe(2).kind, GapDetector::Kind::kInOrder);
  GapDetector r;
  r.resume_after(100);
  o = r.observe(150);
  EXPECT_EQ(o.kind, GapDetector::Kind::kGap);
  EXPECT_EQ(o.first_missing, 101u);
  EXPECT_EQ(o.count, 49u);
}

TEST(RecorderCore, GroupsSamplesIntoSessionsAndBlocksFromEvents) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  // Idle samples before the session: counted, not stored.
  for (std::uint64_t i = 1; i <= 50; ++i) core.on_sample(sample("ulrr-1", "", i));
  core.on_event(event("ulrr-1", "S1", EventKind::kStart, 51));
  core.on_event(event("ulrr-1", "S1", EventKind::kBlockStart, 51, 0));
  for (std::uint64_t i = 51; i <= 1050; ++i) {
    core.on_sample(sample("ulrr-1", "S1", i, 0));
    if (i % 250 == 0) core.on_event(event("ulrr-1", "S1", EventKind::kRepetition, i, 0, static_cast<std::uint32_t>(i / 250)));
  }
  core.on_event(event("ulrr-1", "S1", EventKind::kBlockEnd, 1050, 0));
  commit(core, *store);  // a batch boundary in the middle of the session
  core.on_event(event("ulrr-1", "S1", EventKind::kBlockStart, 1100, 1));
  for (std::uint64_t i = 1051; i <= 2050; ++i) core.on_sample(sample("ulrr-1", "S1", i, 1));
  core.on_event(event("ulrr-1", "S1", EventKind::kStop, 2050, 1));
  // Another device at the same time, a different session with the same id.
  core.on_event(event("spindle-1", "S1", EventKind::kStart, 60));
  for (std::uint64_t i = 60; i < 160; ++i) core.on_sample(sample("spindle-1", "S1", i, 0));
  const auto& batch = core.prepare_batch();
  EXPECT_GT(batch.samples.size(), 1000u);
  ASSERT_TRUE(store->write(batch));
  auto jobs = core.batch_written();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_TRUE(jobs[0].session_ended);
  EXPECT_EQ(jobs[0].key, (SessionIdentity{"ulrr-1", "S1"}));

  auto s = store->session({"ulrr-1", "S1"});
  ASSERT_TRUE(s && *s);
  const auto& r = (*s)->record;
  EXPECT_EQ(r.patient_id, "P-001");
  EXPECT_EQ(r.prescription_id, "RX-7");
  EXPECT_EQ(r.prescription_version, 2u);
  EXPECT_EQ(r.samples_recorded, 2000u);
  EXPECT_EQ(r.samples_lost, 0u);
  EXPECT_EQ(r.first_sequence, 51u);
  EXPECT_EQ(r.last_sequence, 2050u);
  EXPECT_EQ(r.end_reason, EndReason::kStopped);
  EXPECT_EQ(r.ended_utc_ns, sample("", "", 2050).t_utc_ns);
  EXPECT_EQ(r.blocks_completed, 1u);  // block 1 ended by STOP, not BLOCK_END
  auto blocks = store->blocks({"ulrr-1", "S1"});
  ASSERT_EQ(blocks->size(), 2u);
  EXPECT_EQ((*blocks)[0].repetitions, 4u);
  EXPECT_EQ((*blocks)[0].started_utc_ns, sample("", "", 51).t_utc_ns);
  EXPECT_EQ((*blocks)[0].ended_utc_ns, sample("", "", 1050).t_utc_ns);
  EXPECT_EQ((*blocks)[1].started_utc_ns, sample("", "", 1100).t_utc_ns);  // event time, not the first sample's
  EXPECT_EQ((*blocks)[1].ended_utc_ns, sample("", "", 2050).t_utc_ns);
  EXPECT_EQ(core.counters().samples_idle, 50u);
  // START, BLOCK_START x2, 4 x REPETITION, BLOCK_END, STOP.
  EXPECT_EQ(store->events({"ulrr-1", "S1"})->size(), 9u);
  auto other = store->session({"spindle-1", "S1"});
  ASSERT_TRUE(other && *other);
  EXPECT_EQ((*other)->record.samples_recorded, 100u);
  EXPECT_EQ((*other)->record.end_reason, EndReason::kOpen);
  EXPECT_EQ(core.open_sessions(), 1u);  // ulrr-1/S1 closed and forgotten
}

TEST(RecorderCore, RecordsEveryGapWithFirstMissingAndCount) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 1));
  std::uint64_t stored = 0;
  for (std::uint64_t i = 1; i <= 1000; ++i) {
    const bool lost = (i >= 100 && i < 110) || i == 500 || (i > 900 && i <= 950);
    if (!lost) {
      core.on_sample(sample("d1", "S1", i));
      ++stored;
    }
  }
  core.on_sample(sample("d1", "S1", 1000));  // duplicate: not stored twice
  commit(core, *store);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_EQ(gaps->size(), 3u);
  EXPECT_EQ((*gaps)[0].first_missing, 100u);
  EXPECT_EQ((*gaps)[0].count, 10u);
  EXPECT_EQ((*gaps)[0].before_utc_ns, sample("", "", 99).t_utc_ns);
  EXPECT_EQ((*gaps)[0].after_utc_ns, sample("", "", 110).t_utc_ns);
  EXPECT_EQ((*gaps)[1].first_missing, 500u);
  EXPECT_EQ((*gaps)[1].count, 1u);
  EXPECT_EQ((*gaps)[2].first_missing, 901u);
  EXPECT_EQ((*gaps)[2].count, 50u);
  auto s = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(s.samples_recorded, stored);
  EXPECT_EQ(s.samples_lost, 61u);
  EXPECT_EQ(s.gaps, 3u);
  EXPECT_EQ(core.counters().duplicates, 1u);
}

// Samples lost before the session's first received one leave no jump to
// detect; the START event's state sequence makes them a recorded gap.
TEST(RecorderCore, LossBeforeTheFirstReceivedSampleIsAGapWhenStartComesFirst) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  auto start = event("d1", "S1", EventKind::kStart, 100);
  start.state_sequence = 100;
  core.on_event(start);
  for (std::uint64_t i = 151; i <= 300; ++i) core.on_sample(sample("d1", "S1", i));
  commit(core, *store);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 101u);
  EXPECT_EQ((*gaps)[0].count, 50u);
  auto s = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(s.samples_recorded, 150u);
  EXPECT_EQ(s.samples_lost, 50u);
}

TEST(RecorderCore, LossBeforeTheFirstReceivedSampleIsAGapWhenStartComesLate) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  for (std::uint64_t i = 151; i <= 300; ++i) core.on_sample(sample("d1", "S1", i));
  auto start = event("d1", "S1", EventKind::kStart, 100);
  start.state_sequence = 100;
  core.on_event(start);  // events travel on another topic: it may arrive after the samples
  commit(core, *store);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 101u);
  EXPECT_EQ((*gaps)[0].count, 50u);
  EXPECT_EQ((*gaps)[0].after_utc_ns, sample("", "", 151).t_utc_ns);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_lost, 50u);
}

TEST(RecorderCore, ASampleSentBeforeStartAndDeliveredAfterItIsNotAReset) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  auto start = event("d1", "S1", EventKind::kStart, 100);
  start.state_sequence = 100;
  core.on_event(start);
  core.on_sample(sample("d1", "", 99));  // idle samples, overtaken by the event
  core.on_sample(sample("d1", "", 100));
  for (std::uint64_t i = 101; i <= 200; ++i) core.on_sample(sample("d1", "S1", i));
  commit(core, *store);
  EXPECT_TRUE(store->gaps({"d1", "S1"})->empty());
  EXPECT_EQ(core.counters().sequence_resets, 0u);
  EXPECT_EQ(core.counters().gaps, 0u);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_recorded, 100u);
}

TEST(RecorderCore, SequenceResetIsLoggedNotSilent) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  for (std::uint64_t i = 1000; i < 1010; ++i) core.on_sample(sample("d1", "S1", i));
  for (std::uint64_t i = 1; i < 5; ++i) core.on_sample(sample("d1", "S1", i));  // device service restarted
  commit(core, *store);
  auto events = store->events({"d1", "S1"});
  ASSERT_EQ(events->size(), 1u);
  EXPECT_EQ((*events)[0].kind, EventKind::kRecorderSequenceReset);
  EXPECT_NE((*events)[0].detail.find("1009 to 1"), std::string::npos) << (*events)[0].detail;
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_recorded, 14u);
  EXPECT_EQ(core.counters().sequence_resets, 1u);
}

// kill -9 of the device mid-session: the restarted device numbers its samples
// from 1 and knows nothing of its old session, which would never get a STOP
// or ABORT. The recorder closes it, aborted, at its last sample.
TEST(RecorderCore, ASessionTheRestartedDeviceAbandonedIsClosedAtItsLastSample) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 1000));
  for (std::uint64_t i = 1000; i < 1010; ++i) core.on_sample(sample("d1", "S1", i));
  commit(core, *store);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.ended_utc_ns, 0);  // open
  for (std::uint64_t i = 1; i < 5; ++i) core.on_sample(sample("d1", "", i));  // restarted, idle
  commit(core, *store);
  const auto r = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(r.end_reason, EndReason::kAborted);
  EXPECT_EQ(r.ended_utc_ns, sample("", "", 1009).t_utc_ns);
  EXPECT_EQ(r.samples_recorded, 10u);  // the new device's idle samples are not its
  EXPECT_EQ(core.counters().sessions_abandoned, 1u);
  EXPECT_EQ(core.open_sessions(), 0u);
  bool abort_event = false;
  const auto events = store->events({"d1", "S1"});  // kept: a range-for over *temporary would dangle
  ASSERT_TRUE(events);
  for (const auto& e : *events)
    abort_event |= e.kind == EventKind::kAbort && e.detail.find("device restarted") != std::string::npos;
  EXPECT_TRUE(abort_event);
  // A new session after the restart is a session of its own.
  core.on_event(event("d1", "S2", EventKind::kStart, 5));
  for (std::uint64_t i = 5; i < 10; ++i) core.on_sample(sample("d1", "S2", i));
  commit(core, *store);
  EXPECT_EQ((*store->session({"d1", "S2"}))->record.samples_recorded, 5u);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_recorded, 10u);
}

TEST(RecorderCore, RestartContinuesTheOpenSessionAndRecordsTheOutageAsAGap) {
  TempDir dir;
  const auto path = dir.file("site.db");
  {
    auto store = open_store(path);
    RecorderCore core(*store);
    core.on_event(event("d1", "S1", EventKind::kStart, 1));
    core.on_event(event("d1", "S1", EventKind::kBlockStart, 1, 0));
    for (std::uint64_t i = 1; i <= 400; ++i) core.on_sample(sample("d1", "S1", i, 0));
    core.on_event(event("d1", "S1", EventKind::kRepetition, 400, 0, 1));
    commit(core, *store);
    // Samples 401..450 reached the process but were never committed (crash).
    for (std::uint64_t i = 401; i <= 450; ++i) core.on_sample(sample("d1", "S1", i, 0));
  }
  auto store = open_store(path);
  RecorderCore core(*store);
  for (std::uint64_t i = 600; i <= 1000; ++i) core.on_sample(sample("d1", "S1", i, 0));
  core.on_event(event("d1", "S1", EventKind::kRepetition, 900, 0, 2));
  core.on_event(event("d1", "S1", EventKind::kBlockEnd, 1000, 0));
  core.on_event(event("d1", "S1", EventKind::kStop, 1000, 0));
  commit(core, *store);
  EXPECT_EQ(core.counters().sessions_resumed, 1u);
  auto all = store->sessions({});
  ASSERT_EQ(all->size(), 1u) << "the same session, not a new one";
  const auto& r = (*all)[0].record;
  EXPECT_EQ(r.samples_recorded, 400u + 401u);
  EXPECT_EQ(r.samples_lost, 199u);  // 401..599
  EXPECT_EQ(r.gaps, 1u);
  EXPECT_EQ(r.patient_id, "P-001");
  EXPECT_EQ(r.end_reason, EndReason::kStopped);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 401u);
  EXPECT_EQ((*gaps)[0].count, 199u);
  // The outage spans from the last stored sample (the restarted core reloads
  // its time, not only its number) to the first one after the restart.
  EXPECT_EQ((*gaps)[0].before_utc_ns, sample("", "", 400).t_utc_ns);
  EXPECT_EQ((*gaps)[0].after_utc_ns, sample("", "", 600).t_utc_ns);
  EXPECT_EQ(gap_total(*gaps), r.samples_lost);
  auto blocks = store->blocks({"d1", "S1"});
  ASSERT_EQ(blocks->size(), 1u);
  EXPECT_EQ((*blocks)[0].repetitions, 2u);
  EXPECT_EQ((*blocks)[0].started_utc_ns, sample("", "", 1).t_utc_ns);
  bool resumed_note = false;
  auto events = store->events({"d1", "S1"});
  ASSERT_TRUE(events);
  for (const auto& e : *events) resumed_note |= e.kind == EventKind::kRecorderResumed;
  EXPECT_TRUE(resumed_note);
}

TEST(RecorderCore, SamplesBeforeStartAndAfterStop) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  // The state topic is faster than the event topic: samples come first.
  for (std::uint64_t i = 10; i < 20; ++i) core.on_sample(sample("d1", "S1", i));
  core.on_event(event("d1", "S1", EventKind::kStart, 12));
  core.on_event(event("d1", "S1", EventKind::kStop, 19));  // its last sample: 19
  commit(core, *store);
  // Late samples of the closed session are not stored under it.
  for (std::uint64_t i = 20; i < 25; ++i) core.on_sample(sample("d1", "S1", i));
  commit(core, *store);
  const auto r = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(r.started_utc_ns, sample("", "", 10).t_utc_ns);
  EXPECT_EQ(r.patient_id, "P-001");
  EXPECT_EQ(r.samples_recorded, 10u);
  EXPECT_EQ(core.counters().samples_idle, 5u);
}

TEST(RecorderCore, FaultsAttachToTheDevicesCurrentSession) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 1));
  core.on_sample(sample("d1", "S1", 1));
  FaultRecord f;
  f.device_id = "d1";
  f.fault_sequence = 1;
  f.t_utc_ns = kT0 + 5;
  f.code = 5;
  f.active = true;
  f.measured_si = 61.0;
  f.limit_si = 60.0;
  f.message = "handle force 61 N > 60 N";
  core.on_fault(f);
  core.on_event(event("d1", "S1", EventKind::kAbort, 2));
  commit(core, *store);
  auto faults = store->faults({"d1", "S1"});
  ASSERT_EQ(faults->size(), 1u);
  EXPECT_EQ((*faults)[0].message, "handle force 61 N > 60 N");
  EXPECT_DOUBLE_EQ((*faults)[0].measured_si, 61.0);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.end_reason, EndReason::kAborted);
}

TEST(RecorderCore, RejectsOverlongIds) {
  StateSample s;
  EXPECT_FALSE(s.device_id.assign(std::string(33, 'd')));
  EXPECT_TRUE(s.device_id.assign(std::string(32, 'd')));
  EXPECT_EQ(s.device_id.view().size(), 32u);
  EXPECT_FALSE(s.session_id.assign(std::string_view("a\0b", 3)));
}

TEST(RecorderCore, LateSamplesOfAnEndedSessionAreKeptWithinTheGrace) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store, /*late_sample_grace_ns=*/1'000'000'000);
  core.on_event(event("d", "S", EventKind::kStart, 1));
  for (std::uint64_t i = 1; i <= 100; ++i) core.on_sample(sample("d", "S", i));
  core.on_event(event("d", "S", EventKind::kStop, 150));  // the event overtakes samples 101..150
  ASSERT_TRUE(store->write(core.prepare_batch()));
  EXPECT_TRUE(core.batch_written(/*now=*/0).empty()) << "no session summary during the grace";
  for (std::uint64_t i = 101; i <= 160; ++i) core.on_sample(sample("d", "S", i));  // 151..160: after the end
  ASSERT_TRUE(store->write(core.prepare_batch()));
  EXPECT_TRUE(core.batch_written(500'000'000).empty());
  ASSERT_TRUE(store->write(core.prepare_batch()));
  auto jobs = core.batch_written(1'000'000'000);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_TRUE(jobs[0].session_ended);
  const auto r = (*store->session({"d", "S"}))->record;
  EXPECT_EQ(r.samples_recorded, 150u);
  EXPECT_EQ(r.end_reason, EndReason::kStopped);
  EXPECT_EQ(core.counters().samples_idle, 10u);
  EXPECT_EQ(core.open_sessions(), 0u);
}

// Samples lost after a session's last received one have nothing behind them
// to show a jump: the STOP event's state sequence (the device's last sample
// in the session) closes them as a gap when the session closes.
TEST(RecorderCore, LossAfterTheLastReceivedSampleIsAGapWhenTheSessionCloses) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 10));
  for (std::uint64_t i = 11; i <= 90; ++i) core.on_sample(sample("d1", "S1", i));
  core.on_event(event("d1", "S1", EventKind::kStop, 100));  // 91..100 never arrive
  ASSERT_TRUE(store->write(core.prepare_batch()));
  EXPECT_TRUE(core.batch_written().empty()) << "kept one more batch for its trailing gap";
  ASSERT_TRUE(store->write(core.prepare_batch()));  // carries the trailing gap
  auto jobs = core.batch_written();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_TRUE(jobs[0].session_ended);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 91u);
  EXPECT_EQ((*gaps)[0].count, 10u);
  EXPECT_EQ((*gaps)[0].before_utc_ns, sample("", "", 90).t_utc_ns);
  auto s = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(s.samples_recorded, 80u);
  EXPECT_EQ(s.samples_lost, 10u);
  EXPECT_EQ(s.gaps, 1u);
  EXPECT_EQ(core.open_sessions(), 0u);
  // The device's idle stream continues after the session: no second gap for 91..100.
  for (std::uint64_t i = 101; i <= 110; ++i) core.on_sample(sample("d1", "", i));
  commit(core, *store);
  EXPECT_EQ(core.counters().gaps, 1u);
  EXPECT_EQ(core.counters().samples_lost, 10u);
  EXPECT_EQ(core.counters().sequence_resets, 0u);
}

TEST(RecorderCore, ASessionWhoseEverySampleWasLostIsOneGap) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 10));
  core.on_event(event("d1", "S1", EventKind::kStop, 50));
  commit(core, *store);
  commit(core, *store);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 11u);
  EXPECT_EQ((*gaps)[0].count, 40u);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_lost, 40u);
}

// A late sample that arrives while the session waits for its tail is
// stored, and not counted as lost as well.
TEST(RecorderCore, ALateTailSampleIsStoredNotCountedLost) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("d1", "S1", EventKind::kStart, 10));
  for (std::uint64_t i = 11; i <= 95; ++i) core.on_sample(sample("d1", "S1", i));
  core.on_event(event("d1", "S1", EventKind::kStop, 100));
  commit(core, *store);
  for (std::uint64_t i = 96; i <= 98; ++i) core.on_sample(sample("d1", "S1", i));  // 99, 100 never arrive
  commit(core, *store);
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 99u);
  EXPECT_EQ((*gaps)[0].count, 2u);
  auto s = (*store->session({"d1", "S1"}))->record;
  EXPECT_EQ(s.samples_recorded, 88u);
  EXPECT_EQ(s.samples_lost, 2u);
  EXPECT_EQ(core.open_sessions(), 0u);
}

TEST(RecorderCore, NoTrailingGapWhenTheStreamWentPastTheEnd) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store, /*late_sample_grace_ns=*/1'000'000'000);
  core.on_event(event("d1", "S1", EventKind::kStart, 10));
  for (std::uint64_t i = 11; i <= 100; ++i) core.on_sample(sample("d1", "S1", i));
  core.on_event(event("d1", "S1", EventKind::kStop, 100));
  for (std::uint64_t i = 101; i <= 120; ++i) core.on_sample(sample("d1", "", i));  // idle, after the end
  ASSERT_TRUE(store->write(core.prepare_batch()));
  EXPECT_TRUE(core.batch_written(0).empty());
  ASSERT_TRUE(store->write(core.prepare_batch()));
  auto jobs = core.batch_written(1'000'000'000);  // grace over: closed at once (nothing missing at its end)
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_TRUE(jobs[0].session_ended);
  EXPECT_EQ(core.counters().gaps, 0u);
  EXPECT_EQ((*store->session({"d1", "S1"}))->record.samples_lost, 0u);
}

// Samples arrive in runs of one device and session (a DDS batch), runs of
// several devices interleaved; the core finds a run's device and session
// once (RecorderCore::LastSample). Each sample still goes where its own ids
// say: a gap inside a run, the same session id on two devices, a session
// forgotten after its end (its late samples idle, also in the run that
// follows), and a new session starting inside a device's run.
TEST(RecorderCore, InterleavedRunsOfDevicesGoToTheirOwnSessions) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  core.on_event(event("a", "S1", EventKind::kStart, 1));
  core.on_event(event("b", "S1", EventKind::kStart, 1));
  for (std::uint64_t run = 0; run < 5; ++run) {
    for (std::uint64_t i = 40 * run + 1; i <= 40 * run + 40; ++i) core.on_sample(sample("b", "S1", i));
    for (std::uint64_t i = 40 * run + 1; i <= 40 * run + 40; ++i)
      if (i < 95 || i > 97) core.on_sample(sample("a", "S1", i));
  }
  core.on_event(event("a", "S1", EventKind::kStop, 200));
  commit(core, *store);  // a/S1 ended with nothing missing: forgotten now, right after a run of it
  EXPECT_EQ(core.open_sessions(), 1u);
  core.on_event(event("c", "S9", EventKind::kStart, 300));  // a new session (where a/S1's memory was)
  for (std::uint64_t i = 201; i <= 240; ++i) core.on_sample(sample("a", "S1", i));  // after its end: idle
  for (std::uint64_t i = 201; i <= 240; ++i) core.on_sample(sample("b", "S1", i));
  for (std::uint64_t i = 241; i <= 250; ++i) core.on_sample(sample("a", "S1", i));
  for (std::uint64_t i = 251; i <= 290; ++i) core.on_sample(sample("a", "S2", i));  // a new session, same run
  commit(core, *store);
  const auto a1 = (*store->session({"a", "S1"}))->record;
  EXPECT_EQ(a1.samples_recorded, 197u);
  EXPECT_EQ(a1.samples_lost, 3u);
  EXPECT_EQ(a1.gaps, 1u);
  EXPECT_EQ(a1.first_sequence, 1u);
  EXPECT_EQ(a1.last_sequence, 200u);
  const auto b1 = (*store->session({"b", "S1"}))->record;
  EXPECT_EQ(b1.samples_recorded, 240u);
  EXPECT_EQ(b1.samples_lost, 0u);
  const auto a2 = store->session({"a", "S2"});
  ASSERT_TRUE(a2 && *a2);
  EXPECT_EQ((*a2)->record.samples_recorded, 40u);
  EXPECT_EQ((*a2)->record.first_sequence, 251u);
  const auto c9 = store->session({"c", "S9"});
  ASSERT_TRUE(c9 && *c9);
  EXPECT_EQ((*c9)->record.samples_recorded, 0u);
  EXPECT_EQ(core.counters().samples_idle, 50u);
  EXPECT_EQ(core.counters().gaps, 1u);
}

// A device another writer stored while this core's batch could not be
// committed (SessionStore::take_lost_devices after a reconnect): its
// uncommitted rows are dropped and it is reloaded from the store, so the
// other writer's samples are never stored again and what nobody stored is
// one gap of the same session row.
TEST(RecorderCore, ADiscardedDeviceIsReloadedAndItsUnstoredSamplesAreOneGap) {
  TempDir dir;
  auto store = open_store(dir.file("site.db"));
  RecorderCore core(*store);
  for (const char* d : {"d1", "d2"}) core.on_event(event(d, "S1", EventKind::kStart, 0));
  for (std::uint64_t i = 1; i <= 100; ++i) {
    core.on_sample(sample("d1", "S1", i));
    core.on_sample(sample("d2", "S1", i));
  }
  commit(core, *store);
  // Buffered, not committed (the store was unreachable).
  for (std::uint64_t i = 101; i <= 150; ++i) {
    core.on_sample(sample("d1", "S1", i));
    core.on_sample(sample("d2", "S1", i));
  }
  core.on_event(event("d1", "S1", EventKind::kRepetition, 120, 0, 1));
  // Meanwhile another writer stored d1 up to 180.
  {
    RecorderCore other(*store);
    for (std::uint64_t i = 170; i <= 180; ++i) other.on_sample(sample("d1", "S1", i));
    commit(other, *store);
  }
  auto dropped = core.discard_device("d1", "another writer stored it");
  EXPECT_EQ(dropped.samples, 50u);
  ASSERT_EQ(dropped.records.events.size(), 1u);  // kept for replay, not dropped
  EXPECT_EQ(dropped.records.events[0].kind, EventKind::kRepetition);
  for (const auto& e : core.prepare_batch().events) EXPECT_NE(e.device_id, "d1");
  core.replay(std::move(dropped.records));  // the device is this core's again
  const auto& pending = core.prepare_batch();
  for (const auto& s : pending.samples) EXPECT_EQ(s.device_id.str(), "d2");
  EXPECT_EQ(pending.samples.size(), 50u);
  // The samples still queued for d1: those the other stored are duplicates,
  // the rest continue after them.
  for (std::uint64_t i = 151; i <= 200; ++i) core.on_sample(sample("d1", "S1", i));
  commit(core, *store);
  auto s = store->session({"d1", "S1"});
  ASSERT_TRUE(s && *s);
  EXPECT_EQ(count_samples(*store, {"d1", "S1"}), 100u + 11u + 20u);  // 1..100, 170..180, 181..200
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  EXPECT_EQ(gap_total(*gaps), 69u);  // 101..169: nobody stored them
  auto all = store->sessions({});
  ASSERT_TRUE(all);
  EXPECT_EQ(all->size(), 2u);  // one row per device, continued
  EXPECT_EQ(count_samples(*store, {"d2", "S1"}), 150u);
  auto events = store->events({"d1", "S1"});
  ASSERT_TRUE(events);
  EXPECT_EQ(std::count_if(events->begin(), events->end(),
                          [](const SessionEventRecord& e) { return e.kind == EventKind::kRepetition; }),
            1);
}

namespace {

// A store that can be unreachable (as a lost database connection): every
// call fails while down, and works on the real store again after.
class UnreachableStore final : public SessionStore {
  template <class T>
  using Result = rehab::Result<T>;
  using Status = rehab::Status;

 public:
  explicit UnreachableStore(SessionStore& s) : s_(s) {}
  bool down = false;
  Status write(const WriteBatch& b) override { return down ? fail() : s_.write(b); }
  Result<std::vector<SessionInfo>> sessions(const SessionFilter& f) override {
    if (down) return fail();
    return s_.sessions(f);
  }
  Result<std::optional<SessionInfo>> session(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.session(k);
  }
  Result<std::vector<SessionInfo>> sessions_with_id(const std::string& id) override {
    if (down) return fail();
    return s_.sessions_with_id(id);
  }
  Result<std::vector<BlockRecord>> blocks(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.blocks(k);
  }
  Result<std::vector<SessionEventRecord>> events(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.events(k);
  }
  Result<std::vector<FaultRecord>> faults(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.faults(k);
  }
  Result<std::vector<GapRecord>> gaps(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.gaps(k);
  }
  Result<std::vector<SummaryRecord>> summaries(const SessionIdentity& k) override {
    if (down) return fail();
    return s_.summaries(k);
  }
  Result<std::optional<DeviceInfoRecord>> device(const std::string& d) override {
    if (down) return fail();
    return s_.device(d);
  }
  Result<std::optional<DeviceProgress>> progress(const std::string& d) override {
    if (down) return fail();
    return s_.progress(d);
  }
  Result<std::vector<RunRecord>> runs() override {
    if (down) return fail();
    return s_.runs();
  }
  Status for_each_sample(const SessionIdentity& k, const TimeRange& r,
                         const std::function<bool(const StateSample&)>& fn) override {
    if (down) return fail();
    return s_.for_each_sample(k, r, fn);
  }

 private:
  static tl::unexpected<rehab::Error> fail() { return rehab::error("connection lost; reconnecting in 200 ms"); }
  SessionStore& s_;
};

}  // namespace

// The recorder restarts while the database is unreachable: the device's
// first samples (and events) arrive before its stored progress and open
// session can be looked up. They are held until the store answers, then
// taken as if it had answered at once: the same session row continued, the
// samples missed while down one gap from the last stored sample, the late
// copies of stored samples not stored again.
TEST(RecorderCore, ADeviceFirstSeenWhileTheStoreIsUnreachableContinuesWithItsGap) {
  TempDir dir;
  auto sqlite = open_store(dir.file("site.db"));
  {
    RecorderCore core(*sqlite);
    core.on_event(event("d1", "S1", EventKind::kStart, 1));
    for (std::uint64_t i = 1; i <= 400; ++i) core.on_sample(sample("d1", "S1", i));
    core.on_event(event("d3", "S1", EventKind::kStart, 1));
    for (std::uint64_t i = 1; i <= 100; ++i) core.on_sample(sample("d3", "S1", i));
    commit(core, *sqlite);
  }
  UnreachableStore store(*sqlite);
  store.down = true;
  RecorderCore core(store);
  // Late copies of stored samples (a reconnecting reader), then the stream after the restart.
  for (std::uint64_t i = 395; i <= 400; ++i) core.on_sample(sample("d1", "S1", i));
  for (std::uint64_t i = 450; i <= 500; ++i) core.on_sample(sample("d1", "S1", i));
  core.on_event(event("d1", "S1", EventKind::kRepetition, 480, 0, 1));
  for (std::uint64_t i = 150; i <= 160; ++i) core.on_sample(sample("d3", "S1", i));
  EXPECT_EQ(core.pending_rows(), 6u + 51u + 1u + 11u) << "held rows count against the pending bound";
  EXPECT_FALSE(store.write(core.prepare_batch()));  // the writer's attempt while down
  for (std::uint64_t i = 501; i <= 520; ++i) core.on_sample(sample("d1", "S1", i));
  store.down = false;
  commit(core, store);
  core.on_event(event("d1", "S1", EventKind::kStop, 520));
  commit(core, store);

  SessionFilter f;
  f.device_id = "d1";
  auto all = sqlite->sessions(f);
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 1u) << "the same session, not a new one";
  const auto& r = (*all)[0].record;
  EXPECT_EQ(r.started_utc_ns, sample("", "", 1).t_utc_ns);
  EXPECT_EQ(r.first_sequence, 1u);
  EXPECT_EQ(r.samples_recorded, 400u + 71u);
  EXPECT_EQ(r.samples_lost, 49u);  // 401..449
  EXPECT_EQ(count_samples(*sqlite, {"d1", "S1"}), 400u + 71u) << "nothing stored twice";
  auto gaps = sqlite->gaps({"d1", "S1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 401u);
  EXPECT_EQ((*gaps)[0].count, 49u);
  EXPECT_EQ((*gaps)[0].before_utc_ns, sample("", "", 400).t_utc_ns);
  EXPECT_EQ((*gaps)[0].after_utc_ns, sample("", "", 450).t_utc_ns);
  EXPECT_EQ(core.counters().duplicates, 6u);
  EXPECT_EQ(core.counters().sessions_resumed, 2u);
  // d3: only the stream after the restart arrived.
  auto s3 = sqlite->session({"d3", "S1"});
  ASSERT_TRUE(s3 && *s3);
  EXPECT_EQ((*s3)->record.samples_recorded, 111u);
  EXPECT_EQ((*s3)->record.samples_lost, 49u);  // 101..149
  auto gaps3 = sqlite->gaps({"d3", "S1"});
  ASSERT_TRUE(gaps3);
  ASSERT_EQ(gaps3->size(), 1u);
  EXPECT_EQ((*gaps3)[0].first_missing, 101u);
  EXPECT_EQ((*gaps3)[0].before_utc_ns, sample("", "", 100).t_utc_ns);
  auto p = sqlite->progress("d1");
  ASSERT_TRUE(p && *p);
  EXPECT_EQ((*p)->last_sequence, 520u);
  auto events = sqlite->events({"d1", "S1"});
  ASSERT_TRUE(events);
  EXPECT_EQ(std::count_if(events->begin(), events->end(),
                          [](const SessionEventRecord& e) { return e.kind == EventKind::kRecorderResumed; }),
            1);
  EXPECT_EQ(std::count_if(events->begin(), events->end(),
                          [](const SessionEventRecord& e) { return e.kind == EventKind::kRepetition; }),
            1);
}

// A device never stored before, first seen while the store is unreachable:
// its START's sequence still anchors the loss before its first sample.
TEST(RecorderCore, ANewDeviceFirstSeenWhileTheStoreIsUnreachableKeepsItsLeadingGap) {
  TempDir dir;
  auto sqlite = open_store(dir.file("site.db"));
  UnreachableStore store(*sqlite);
  store.down = true;
  RecorderCore core(store);
  core.on_event(event("d2", "S1", EventKind::kStart, 10));
  for (std::uint64_t i = 21; i <= 60; ++i) core.on_sample(sample("d2", "S1", i));
  EXPECT_FALSE(store.write(core.prepare_batch()));
  store.down = false;
  commit(core, store);
  auto s = sqlite->session({"d2", "S1"});
  ASSERT_TRUE(s && *s);
  EXPECT_EQ((*s)->record.samples_recorded, 40u);
  EXPECT_EQ((*s)->record.samples_lost, 10u);  // 11..20
  auto gaps = sqlite->gaps({"d2", "S1"});
  ASSERT_TRUE(gaps);
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 11u);
}
