// The SessionStore conformance cases (store_conformance.hpp), run against
// every backend that instantiates them.
#include "tests/clinic/recording/store_conformance.hpp"

#include <bit>
#include <cmath>
#include <thread>

#include "clinic/recording/sample_block.hpp"

using namespace rehab::recording;
using namespace rehab::recording::test;
using namespace rehab::recording::conformance;

namespace {

// The double columns of a sample in sample_block.hpp's order.
double column(const StateSample& s, std::size_t c) {
  const Axes* g[] = {&s.joint_position_si, &s.joint_velocity_si, &s.joint_effort_si,
                     &s.joint_reference_si, &s.task_position_si,  &s.task_velocity_si,
                     &s.task_reference_si,  &s.force_N,           &s.torque_Nm};
  return c == kDoubleColumns - 1 ? s.condition_number : (*g[c / 3])[c % 3];
}

bool same_bits(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }

std::vector<StateSample> read_all(SessionStore& store, const SessionIdentity& k, const TimeRange& r = {}) {
  std::vector<StateSample> got;
  auto st = store.for_each_sample(k, r, [&](const StateSample& s) {
    got.push_back(s);
    return true;
  });
  EXPECT_TRUE(st) << (st ? "" : st.error().message);
  return got;
}

}  // namespace

TEST_P(Conformance, SampleRoundTripIsExact) {
  auto store = open();
  auto b = session_batch("ulrr-1", "S1", 1, 101);
  b.samples[5].condition_number = std::nan("");
  b.samples[6].force_N = {std::nan(""), INFINITY, -INFINITY};
  b.samples[7].task_position_si = {1e-310, -0.0, 0.1 + 0.2};  // subnormal, signed zero, not-short decimal
  ASSERT_TRUE(store->write(b));
  std::vector<StateSample> got;
  ASSERT_TRUE(store->for_each_sample({"ulrr-1", "S1"}, {}, [&](const StateSample& s) {
    got.push_back(s);
    return true;
  }));
  ASSERT_EQ(got.size(), 100u);
  for (std::size_t i = 0; i < got.size(); ++i) {
    const auto& a = got[i];
    const auto& e = b.samples[i];
    EXPECT_EQ(a.sequence, e.sequence);
    EXPECT_EQ(a.cycle, e.cycle);
    EXPECT_EQ(a.t_utc_ns, e.t_utc_ns);
    EXPECT_EQ(a.t_mono_ns, e.t_mono_ns);
    EXPECT_EQ(a.task_position_si, e.task_position_si);
    EXPECT_EQ(std::signbit(a.task_position_si[1]), std::signbit(e.task_position_si[1]));
    EXPECT_EQ(a.task_reference_si, e.task_reference_si);
    EXPECT_EQ(a.task_velocity_si, e.task_velocity_si);
    EXPECT_EQ(a.joint_position_si, e.joint_position_si);
    EXPECT_EQ(a.joint_velocity_si, e.joint_velocity_si);
    EXPECT_EQ(a.joint_effort_si, e.joint_effort_si);
    EXPECT_EQ(a.joint_reference_si, e.joint_reference_si);
    if (i == 6) {
      EXPECT_TRUE(std::isnan(a.force_N[0]));
      EXPECT_EQ(a.force_N[1], INFINITY);
      EXPECT_EQ(a.force_N[2], -INFINITY);
    } else {
      EXPECT_EQ(a.force_N, e.force_N);
    }
    EXPECT_EQ(a.torque_Nm, e.torque_Nm);
    EXPECT_EQ(a.mode, e.mode);
    EXPECT_EQ(a.repetition, e.repetition);
    EXPECT_EQ(a.loop_overruns, e.loop_overruns);
    EXPECT_EQ(a.device_id.view(), "ulrr-1");
    EXPECT_EQ(a.session_id.view(), "S1");
    if (i == 5) {
      EXPECT_TRUE(std::isnan(a.condition_number));
    } else {
      EXPECT_EQ(a.condition_number, e.condition_number);
    }
  }
  // Time range selects by t_utc_ns inclusive.
  std::size_t n = 0;
  ASSERT_TRUE(store->for_each_sample({"ulrr-1", "S1"}, {sample("", "", 10).t_utc_ns, sample("", "", 19).t_utc_ns},
                                     [&](const StateSample&) {
                                       ++n;
                                       return true;
                                     }));
  EXPECT_EQ(n, 10u);
  // visit returning false stops early.
  n = 0;
  ASSERT_TRUE(store->for_each_sample({"ulrr-1", "S1"}, {}, [&](const StateSample&) { return ++n < 3; }));
  EXPECT_EQ(n, 3u);
}

TEST_P(Conformance, FailedBatchStoresNothing) {
  auto store = open();
  ASSERT_TRUE(store->write(session_batch("d1", "S1", 1, 11)));
  auto bad = session_batch("d1", "S2", 11, 21);
  bad.samples.push_back(sample("d1", "NO-SUCH-SESSION", 99));  // no session row for it
  GapRecord g{"d1", "S2", 5, 3, kT0, kT0 + 1};
  bad.gaps.push_back(g);
  auto st = store->write(bad);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("NO-SUCH-SESSION"), std::string::npos) << st.error().message;
  EXPECT_EQ(st.error().message.find('\n'), std::string::npos) << "one line";
  // Neither S2 nor its samples nor the gap exist; S1 is intact.
  EXPECT_FALSE(*store->session({"d1", "S2"}));
  EXPECT_EQ(count_samples(*store, {"d1", "S1"}), 10u);
  EXPECT_EQ(count_samples(*store, {"d1", "S2"}), 0u);
  // The store stays usable after the rollback.
  ASSERT_TRUE(store->write(session_batch("d1", "S3", 30, 35)));
  EXPECT_EQ(count_samples(*store, {"d1", "S3"}), 5u);
}

TEST_P(Conformance, SessionUpsertNeverErasesWhatIsStored) {
  auto store = open();
  WriteBatch b;
  RecordedSession r;
  r.key = {"d1", "S1"};
  r.patient_id = "P-9";
  r.prescription_id = "RX";
  r.started_utc_ns = kT0;
  r.samples_recorded = 500;
  r.samples_lost = 4;
  r.gaps = 2;
  r.ended_utc_ns = kT0 + 1000;
  r.end_reason = EndReason::kStopped;
  b.sessions.push_back(r);
  ASSERT_TRUE(store->write(b));
  RecordedSession stale;
  stale.key = r.key;
  stale.started_utc_ns = kT0 + 50;
  stale.samples_recorded = 10;
  b.sessions = {stale};
  ASSERT_TRUE(store->write(b));
  auto got = store->session(r.key);
  ASSERT_TRUE(got && *got);
  const auto& g = (*got)->record;
  EXPECT_EQ(g.patient_id, "P-9");
  EXPECT_EQ(g.prescription_id, "RX");
  EXPECT_EQ(g.started_utc_ns, kT0);
  EXPECT_EQ(g.samples_recorded, 500u);
  EXPECT_EQ(g.samples_lost, 4u);
  EXPECT_EQ(g.gaps, 2u);
  EXPECT_EQ(g.ended_utc_ns, kT0 + 1000);
  EXPECT_EQ(g.end_reason, EndReason::kStopped);
}

TEST_P(Conformance, FiltersSessionsByPatientDeviceAndTime) {
  auto store = open();
  WriteBatch b;
  const std::int64_t day = 86'400'000'000'000;
  for (int i = 0; i < 6; ++i) {
    RecordedSession r;
    r.key = {i % 2 ? "spindle-1" : "ulrr-1", "S" + std::to_string(i)};
    r.patient_id = i < 3 ? "P-A" : "P-B";
    r.started_utc_ns = kT0 + i * day;
    b.sessions.push_back(r);
  }
  DeviceInfoRecord d;
  d.device_id = "spindle-1";
  d.model = DeviceModel::kSpindle;
  b.device_infos.push_back(d);
  ASSERT_TRUE(store->write(b));
  SessionFilter f;
  f.patient_id = "P-A";
  EXPECT_EQ(store->sessions(f)->size(), 3u);
  f.device_id = "ulrr-1";
  EXPECT_EQ(store->sessions(f)->size(), 2u);  // S0, S2
  SessionFilter t;
  t.from_utc_ns = kT0 + 2 * day;
  t.to_utc_ns = kT0 + 4 * day;
  auto in = store->sessions(t);
  ASSERT_EQ(in->size(), 2u);
  EXPECT_EQ((*in)[0].record.key.session_id, "S2");
  EXPECT_EQ((*in)[1].record.key.session_id, "S3");
  EXPECT_EQ((*in)[0].model, DeviceModel::kUnknown);
  EXPECT_EQ((*in)[1].model, DeviceModel::kSpindle);
  EXPECT_EQ(store->sessions({})->size(), 6u);
  EXPECT_EQ(store->sessions_with_id("S4")->size(), 1u);
}

TEST_P(Conformance, DuplicateEventsAndPrescriptionsAreStoredOnce) {
  auto store = open();
  auto b = session_batch("d1", "S1", 1, 3);
  b.events.push_back(event("d1", "S1", EventKind::kStart, 1));
  b.events.push_back(event("d1", "S1", EventKind::kStart, 1));  // re-delivery
  PrescriptionRecord p;
  p.device_id = "d1";
  p.prescription_id = "RX-7";
  p.version = 2;
  p.issued_utc_ns = kT0;
  b.prescriptions = {p, p};
  ASSERT_TRUE(store->write(b));
  EXPECT_EQ(store->events({"d1", "S1"})->size(), 1u);
  b.samples.clear();
  ASSERT_TRUE(store->write(b));
  EXPECT_EQ(store->events({"d1", "S1"})->size(), 1u);
}

TEST_P(Conformance, EveryRecordKindRoundTripsAndSurvivesReopening) {
  {
    auto store = open();
    auto b = session_batch("d1", "S1", 1, 4);
    b.sessions[0].ended_utc_ns = kT0 + 99;
    b.sessions[0].end_reason = EndReason::kAborted;
    b.blocks[0].repetitions = 3;
    b.blocks[0].mode = 4;
    b.events.push_back(event("d1", "S1", EventKind::kBlockStart, 2, 0, 1));
    FaultRecord f;
    f.device_id = "d1";
    f.session_id = "S1";
    f.fault_sequence = 7;
    f.t_utc_ns = kT0 + 5;
    f.code = 3;
    f.severity = 2;
    f.active = true;
    f.axis = 1;
    f.measured_si = 12.5;
    f.limit_si = std::nan("");
    f.message = "over-current axis 1";
    b.faults.push_back(f);
    b.gaps.push_back({"d1", "S1", 10, 4, kT0 + 9, kT0 + 14});
    b.gaps.push_back({"d1", "", 1, 1, kT0, kT0 + 1});  // outside a session: not listed under S1
    SummaryRecord s;
    s.key = {"d1", "S1"};
    s.computed_utc_ns = kT0 + 100;
    s.metrics.block_index = 0;
    s.metrics.samples = 3;
    s.metrics.movement_time_s = 0.003;
    s.metrics.tracking_rmsd_si = {0.001, 0.002, std::nan("")};
    s.metrics.sparc = std::nan("");
    s.metrics.velocity_peaks = 2;
    s.metrics.repetitions_completed = 3;
    b.summaries.push_back(s);
    CommandRecord c;
    c.device_id = "d1";
    c.session_id = "S1";
    c.command_sequence = 1;
    c.t_utc_ns = kT0;
    c.kind = 1;
    b.commands = {c, c};
    DeviceInfoRecord d;
    d.device_id = "d1";
    d.model = DeviceModel::kUlrr;
    d.serial = "SN-1";
    d.control_rate_hz = 1000;
    d.state_rate_hz = 250;
    d.calibration_version = 4;
    d.started_utc_ns = kT0 - 5;
    d.detail_json = R"({"x":1})";
    b.device_infos.push_back(d);
    b.device_progress.push_back({"d1", 3, kT0 + 3});
    RunRecord run;
    run.run_id = kT0;
    run.started_utc_ns = kT0;
    run.updated_utc_ns = kT0 + 1;
    run.host = "clinic-1";
    run.pid = 42;
    run.samples_received = 3;
    run.samples_stored = 3;
    b.run = run;
    ASSERT_TRUE(store->write(b));
  }
  auto store = open();
  auto s = store->session({"d1", "S1"});
  ASSERT_TRUE(s && *s);
  EXPECT_EQ((*s)->record.end_reason, EndReason::kAborted);
  EXPECT_EQ((*s)->record.ended_utc_ns, kT0 + 99);
  EXPECT_EQ((*s)->model, DeviceModel::kUlrr);
  auto blocks = store->blocks({"d1", "S1"});
  ASSERT_EQ(blocks->size(), 1u);
  EXPECT_EQ((*blocks)[0].repetitions, 3u);
  EXPECT_EQ((*blocks)[0].mode, 4);
  EXPECT_EQ((*blocks)[0].ended_utc_ns, 0);
  auto ev = store->events({"d1", "S1"});
  ASSERT_EQ(ev->size(), 1u);
  EXPECT_EQ((*ev)[0].kind, EventKind::kBlockStart);
  EXPECT_EQ((*ev)[0].repetition, 1u);
  auto faults = store->faults({"d1", "S1"});
  ASSERT_EQ(faults->size(), 1u);
  EXPECT_TRUE((*faults)[0].active);
  EXPECT_EQ((*faults)[0].measured_si, 12.5);
  EXPECT_TRUE(std::isnan((*faults)[0].limit_si));
  EXPECT_EQ((*faults)[0].message, "over-current axis 1");
  auto gaps = store->gaps({"d1", "S1"});
  ASSERT_EQ(gaps->size(), 1u);
  EXPECT_EQ((*gaps)[0].first_missing, 10u);
  EXPECT_EQ((*gaps)[0].count, 4u);
  auto sums = store->summaries({"d1", "S1"});
  ASSERT_EQ(sums->size(), 1u);
  EXPECT_EQ((*sums)[0].metrics.tracking_rmsd_si[1], 0.002);
  EXPECT_TRUE(std::isnan((*sums)[0].metrics.tracking_rmsd_si[2]));
  EXPECT_TRUE(std::isnan((*sums)[0].metrics.sparc));
  EXPECT_EQ((*sums)[0].metrics.velocity_peaks, 2u);
  EXPECT_EQ((*sums)[0].metrics.movement_time_s, 0.003);
  auto dev = store->device("d1");
  ASSERT_TRUE(dev && *dev);
  EXPECT_EQ((*dev)->serial, "SN-1");
  EXPECT_EQ((*dev)->state_rate_hz, 250);
  EXPECT_EQ((*dev)->calibration_version, 4u);
  EXPECT_EQ((*dev)->detail_json, R"({"x":1})");
  EXPECT_FALSE(*store->device("nope"));
  auto progress = store->progress("d1");
  ASSERT_TRUE(progress && *progress);
  EXPECT_EQ((*progress)->last_sequence, 3u);
  EXPECT_EQ((*progress)->last_seen_utc_ns, kT0 + 3);  // a restarted recorder's gap starts there
  EXPECT_FALSE(*store->progress("nope"));
  auto runs = store->runs();
  ASSERT_EQ(runs->size(), 1u);
  EXPECT_EQ((*runs)[0].host, "clinic-1");
  EXPECT_EQ((*runs)[0].stopped_utc_ns, 0);
  EXPECT_EQ(count_samples(*store, {"d1", "S1"}), 3u);
}

TEST_P(Conformance, ReadOnlyOpenCannotWrite) {
  { ASSERT_TRUE(open()->write(session_batch("d1", "S1", 1, 5))); }
  auto ro = open(/*read_only=*/true);
  EXPECT_EQ(count_samples(*ro, {"d1", "S1"}), 4u);
  EXPECT_FALSE(ro->write(session_batch("d1", "S2", 5, 9)));
  EXPECT_FALSE(*ro->session({"d1", "S2"}));
}

TEST_P(Conformance, TwoConnectionsWriteTheSameSiteConcurrently) {
  auto a = open();
  auto b = open();
  std::thread ta([&] {
    for (int i = 0; i < 20; ++i) {
      auto st = a->write(session_batch("d1", "A" + std::to_string(i), 0, 20));
      EXPECT_TRUE(st) << (st ? "" : st.error().message);
    }
  });
  std::thread tb([&] {
    for (int i = 0; i < 20; ++i) {
      auto st = b->write(session_batch("d2", "B" + std::to_string(i), 0, 20));
      EXPECT_TRUE(st) << (st ? "" : st.error().message);
    }
  });
  ta.join();
  tb.join();
  EXPECT_EQ(a->sessions({})->size(), 40u);
  EXPECT_EQ(count_samples(*b, {"d1", "A7"}), 20u);
}

// A device whose model is known is stored with its sensor policy in blocks:
// joint positions (encoder counts, with a calibration offset on one axis)
// exact, the other doubles within half their quantum, non-finite values and
// -0.0 exact. Rows are exact throughout.
TEST_P(Conformance, SamplesOfAKnownModelKeepEncoderCountsExactAndTheRestWithinTheirQuanta) {
  auto store = open();
  for (const auto model : {DeviceModel::kUlrr, DeviceModel::kSpindle}) {
    const std::string dev = model == DeviceModel::kUlrr ? "ulrr-q" : "spindle-q";
    WriteBatch info;
    DeviceInfoRecord d;
    d.device_id = dev;
    d.model = model;
    info.device_infos.push_back(d);
    ASSERT_TRUE(store->write(info));
    auto b = session_batch(dev, "S1", 1, 301);
    const double step = 2 * 3.141592653589793 / 16384;  // SPINDLE's encoder
    for (auto& x : b.samples) {
      for (std::size_t i = 0; i < 3; ++i) x.joint_position_si[i] = std::round(x.joint_position_si[i] / step) * step;
      x.joint_position_si[1] += 0.0123;  // a calibration offset
    }
    b.samples[3].force_N = {std::nan(""), INFINITY, -0.0};
    b.samples[4].torque_Nm[1] = 1e-310;
    b.samples[5].task_velocity_si[2] = -INFINITY;
    b.samples[6].condition_number = std::nan("");
    ASSERT_TRUE(store->write(b));
    const auto got = read_all(*store, {dev, "S1"});
    ASSERT_EQ(got.size(), b.samples.size());
    const auto policy = GetParam().format == SampleFormat::kBlocks ? sensor_policy(model) : lossless_policy();
    for (std::size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i].sequence, b.samples[i].sequence);
      EXPECT_EQ(got[i].t_utc_ns, b.samples[i].t_utc_ns);
      EXPECT_EQ(got[i].t_mono_ns, b.samples[i].t_mono_ns);
      for (std::size_t c = 0; c < kDoubleColumns; ++c) {
        const double a = column(got[i], c), e = column(b.samples[i], c);
        if (policy.columns[c].exact || !std::isfinite(e) || (e == 0.0 && std::signbit(e))) {
          EXPECT_TRUE(same_bits(a, e)) << dev << " sample " << i << " column " << c << ": " << a << " != " << e;
        } else {
          EXPECT_LE(std::fabs(a - e), max_error(policy.columns[c])) << dev << " sample " << i << " column " << c;
        }
      }
    }
    for (std::size_t c = 0; c < 3; ++c) EXPECT_TRUE(policy.columns[c].exact) << "joint positions are encoder counts";
  }
}

// A site recorded in rows before blocks, then in blocks, then in rows again:
// one session read as one stream, in time order, exact.
TEST_P(Conformance, RowsAndBlocksOfOneSessionAreReadTogetherInTimeOrder) {
  { ASSERT_TRUE(open_format(SampleFormat::kRows)->write(session_batch("d1", "S1", 1, 51))); }
  { ASSERT_TRUE(open_format(SampleFormat::kBlocks)->write(session_batch("d1", "S1", 51, 101))); }
  { ASSERT_TRUE(open_format(SampleFormat::kRows)->write(session_batch("d1", "S1", 101, 151))); }
  auto store = open(/*read_only=*/true);
  const auto got = read_all(*store, {"d1", "S1"});
  ASSERT_EQ(got.size(), 150u);
  for (std::size_t i = 0; i < got.size(); ++i) {
    const auto e = sample("d1", "S1", i + 1);
    EXPECT_EQ(got[i].sequence, e.sequence);
    EXPECT_EQ(got[i].joint_position_si, e.joint_position_si);
    EXPECT_EQ(got[i].force_N, e.force_N);
  }
  // A range across the three parts.
  const auto part = read_all(*store, {"d1", "S1"}, {sample("", "", 40).t_utc_ns, sample("", "", 120).t_utc_ns});
  ASSERT_EQ(part.size(), 81u);
  EXPECT_EQ(part.front().sequence, 40u);
  EXPECT_EQ(part.back().sequence, 120u);
}

// Two commits whose samples interleave in time (a device clock stepped
// back): read in (time, sequence) order all the same.
TEST_P(Conformance, InterleavedCommitsAreReadInTimeOrder) {
  auto store = open();
  auto a = session_batch("d1", "S1", 1, 41);
  auto b = session_batch("d1", "S1", 41, 81);
  for (std::size_t i = 0; i < a.samples.size(); ++i) a.samples[i].t_utc_ns = kT0 + static_cast<std::int64_t>(2 * i);
  for (std::size_t i = 0; i < b.samples.size(); ++i) b.samples[i].t_utc_ns = kT0 + static_cast<std::int64_t>(2 * i + 1);
  b.samples[7].t_utc_ns = kT0 + 14;  // a tie with a's 8th sample: the lower sequence first
  ASSERT_TRUE(store->write(a));
  ASSERT_TRUE(store->write(b));
  const auto got = read_all(*store, {"d1", "S1"});
  ASSERT_EQ(got.size(), 80u);
  for (std::size_t i = 1; i < got.size(); ++i) {
    const bool ordered = got[i - 1].t_utc_ns < got[i].t_utc_ns ||
                         (got[i - 1].t_utc_ns == got[i].t_utc_ns && got[i - 1].sequence < got[i].sequence);
    EXPECT_TRUE(ordered) << "at " << i << ": " << got[i - 1].t_utc_ns << "/" << got[i - 1].sequence << " then "
                         << got[i].t_utc_ns << "/" << got[i].sequence;
  }
  EXPECT_EQ(read_all(*store, {"d1", "S1"}, {kT0 + 10, kT0 + 19}).size(), 10u);  // 14 twice, 15 not at all
}
