// Master + CiA 402 axes + simulated drives on the virtual bus, on a
// simulated 1 kHz clock: boot, PDO exchange, motion in every mode,
// supervision (heartbeat, EMCY, drive fault, bus-off, reboot), rogue frames.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "stack_fixture.hpp"

using namespace rehab::canopen;
using namespace rehab::canopen::testing;
using namespace std::chrono_literals;
namespace c4 = rehab::canopen::cia402;
using rehab::can::BusState;
using rehab::can::CanFilter;
using rehab::can::CanFrame;

namespace {
bool has_event(const std::vector<MasterEvent>& ev, MasterEventType t, NodeId node = 0) {
  return std::any_of(ev.begin(), ev.end(), [&](const MasterEvent& e) { return e.type == t && (node == 0 || e.node == node); });
}
}  // namespace

TEST(Stack, BootsToOperationEnabled) {
  Stack s;
  s.boot();
  auto ev = s.events();
  for (NodeId n = 1; n <= 3; ++n) {
    EXPECT_TRUE(has_event(ev, MasterEventType::boot_up, n)) << "node " << int(n);
    ASSERT_NE(s.master.status(n), nullptr);
    EXPECT_EQ(s.master.status(n)->boot_count, 1u);
  }
  s.enable_all();
  s.run(3);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(s.axes[i]->state(), c4::State::operation_enabled);
    EXPECT_EQ(s.rack.drive(i).state(), c4::State::operation_enabled);
    EXPECT_EQ(s.rack.drive(i).nmt_state(), NmtState::operational);
    EXPECT_EQ(s.axes[i]->mode_display(), 7);
    EXPECT_TRUE(s.axes[i]->statusword() & c4::sw::op_specific_12) << "ip mode active";
    EXPECT_FALSE(s.axes[i]->fault());
  }
  s.run(60);
  for (NodeId n = 1; n <= 3; ++n) EXPECT_EQ(s.master.status(n)->state, NmtState::operational);
}

TEST(Stack, ConfigureWritesTheMappingThroughSdo) {
  Stack s(1);
  s.boot();
  auto& od = s.rack.drive(0).od();
  EXPECT_EQ(od.get<std::uint8_t>(0x1600, 0), 2);
  EXPECT_EQ(od.get<std::uint32_t>(0x1600, 1), 0x60400010u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1600, 2), 0x60C10120u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1400, 1), 0x201u);
  EXPECT_EQ(od.get<std::uint8_t>(0x1401, 2), 255);
  EXPECT_EQ(od.get<std::uint32_t>(0x1601, 1), 0x60600008u);
  EXPECT_EQ(od.get<std::uint8_t>(0x1A00, 0), 3);
  EXPECT_EQ(od.get<std::uint32_t>(0x1A00, 1), 0x60410010u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1A00, 2), 0x60640020u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1A00, 3), 0x60770010u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1801, 1), 0x281u);
  EXPECT_TRUE(od.get<std::uint32_t>(0x1802, 1) & 0x80000000u) << "unused TPDO3 disabled";
  EXPECT_TRUE(od.get<std::uint32_t>(0x1403, 1) & 0x80000000u) << "unused RPDO4 disabled";
  EXPECT_EQ(od.get<std::uint16_t>(0x1017, 0), 20);
  EXPECT_EQ(od.get<std::int8_t>(0x6060, 0), 7);
  EXPECT_EQ(od.get<std::uint8_t>(0x60C2, 1), 1);
  EXPECT_EQ(od.get<std::int8_t>(0x60C2, 2), -3);
  EXPECT_EQ(od.get<std::uint32_t>(0x6076, 0), 1270u);
  EXPECT_EQ(od.get<std::uint32_t>(0x1016, 1), (127u << 16) | 100u) << "drive consumes the master's heartbeat";
}

TEST(Stack, MasterHeartbeatIsProducedAndItsLossStopsTheDrives) {
  Stack s(2);
  auto listener = s.bus.open("listener");
  const CanFilter only[] = {{0x77F, 0x7FF, false}};
  ASSERT_FALSE(listener->set_filters(only));
  s.boot();
  s.enable_all();
  CanFrame f;
  while (!listener->receive(f, 0ns)) {
  }
  s.run(100);
  int beats = 0;
  while (!listener->receive(f, 0ns)) {
    ++beats;
    EXPECT_EQ(f.dlc, 1);
    EXPECT_EQ(f.data[0], 0x05);
  }
  EXPECT_NEAR(beats, 5, 1) << "one per 20 ms";
  // The master dies: nothing is sent any more; the drives carry on alone.
  int faulted_after = -1;
  for (int k = 0; k < 300 && faulted_after < 0; ++k) {
    s.rack.step(s.now);
    s.now += 1'000'000;
    if (s.rack.drive(0).state() == c4::State::fault_reaction_active || s.rack.drive(0).state() == c4::State::fault) {
      faulted_after = k;
    }
  }
  ASSERT_GE(faulted_after, 0) << "drive kept running without its master";
  EXPECT_LE(faulted_after, 100 + 20 + 2);
  s.run(10);
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::emcy);
  EXPECT_EQ(s.axes[0]->fault().emcy_code, 0x8130);
  EXPECT_EQ(s.axes[0]->fault().emcy_class, EmcyClass::communication);
  // Back: reset and re-enable.
  s.run(30);
  for (auto& a : s.axes) a->fault_reset();
  s.run(10);
  s.enable_all();
}

TEST(Stack, OnePdoPerSync) {
  Stack s;
  s.boot();
  s.run(3);
  std::uint64_t before[3];
  for (NodeId n = 1; n <= 3; ++n) before[n - 1] = s.master.tpdo_count(n, 1);
  const auto syncs0 = s.rack.drive(0).syncs();
  s.run(100);
  for (NodeId n = 1; n <= 3; ++n) {
    EXPECT_EQ(s.master.tpdo_count(n, 1) - before[n - 1], 100u) << "node " << int(n);
    EXPECT_EQ(s.master.tpdo_count(n, 2) > 0, true);
  }
  EXPECT_EQ(s.rack.drive(0).syncs() - syncs0, 100u);
  EXPECT_EQ(s.master.counters().rogue_frames, 0u);
  EXPECT_EQ(s.master.counters().tx_errors, 0u);
}

TEST(Stack, InterpolatedPositionTracksATrajectory) {
  Stack s;
  s.boot();
  s.enable_all();
  const double p0 = s.axes[0]->position();
  double max_err = 0;
  for (int k = 0; k < 1500; ++k) {
    const double t = k * 1e-3;
    const double target = p0 + 0.3 * std::sin(2 * M_PI * 0.5 * t);
    s.cycle([&] {
      for (auto& a : s.axes) a->set_position_target(target);
    });
    if (k > 200) max_err = std::max(max_err, std::abs(s.axes[0]->position() - (p0 + 0.3 * std::sin(2 * M_PI * 0.5 * (t - 0.003)))));
  }
  EXPECT_LT(max_err, 0.01) << "rad";
  EXPECT_NEAR(s.axes[1]->velocity(), 0.3 * 2 * M_PI * 0.5 * std::cos(2 * M_PI * 0.5 * 1.499), 0.05);
  EXPECT_FALSE(s.axes[0]->fault());
}

// A drive coupled to a plant (PlantBus) is asked for its loop's reference
// several times per SYNC period. Its velocity feed-forward (IP: the slope of
// the interpolation; CSP: the velocity offset) holds on every step of the period, also the last one, which
// ends exactly where the next SYNC starts the next segment (it was 0 there:
// a quarter of the periods' feed-forward lost, the ULRR's circle over IP
// tracked 3x worse than on the sim backend).
TEST(Stack, CoupledDriveFeedsTheSlopeForwardOnEveryStep) {
  for (const c4::Mode mode : {c4::Mode::interpolated_position, c4::Mode::cyclic_sync_position}) {
    Stack s(1, mode);
    SimDrive& d = s.rack.drive(0);
    d.set_coupled(true);
    d.set_feedback(0.0, 0.0, 0.0);
    s.boot();
    s.enable_all();
    const double v = 0.5;  // rad/s at the joint: 0.5 * 300000 / 2 pi counts/s
    const double slope = v * 300000.0 / (2.0 * M_PI);
    const double p0 = s.axes[0]->position();
    double x = d.position_counts();
    int checked = 0, zero = 0;
    for (int k = 1; k <= 200; ++k) {
      s.cycle([&] {
        // The plant's four steps of the period that just ended, a perfect motor on the reference.
        for (int j = 1; j <= 4 && k > 1; ++j) {
          const DriveDemand dd = d.demand(s.now - 1'000'000 + j * 250'000, 250e-6);
          ASSERT_EQ(dd.kind, DriveDemand::Kind::position);
          if (k > 20) {
            ++checked;
            zero += std::abs(dd.velocity_counts) < 0.5 * slope;
            EXPECT_NEAR(dd.velocity_counts, slope, 0.05 * slope) << "cycle " << k << " step " << j;
            // CSP: the velocity offset (0x60B1) the master sends, not the
            // slope of the integer set-points (which is off by up to 1 count per period).
            if (mode == c4::Mode::cyclic_sync_position) {
              EXPECT_NEAR(dd.velocity_counts, slope, 1.0) << "cycle " << k;
            }
          }
          x = dd.position_counts;
        }
        d.set_feedback(x, slope, 0.0);
        s.axes[0]->set_position_target(p0 + v * k * 1e-3, v);
      });
    }
    EXPECT_EQ(checked, 180 * 4);
    EXPECT_EQ(zero, 0) << "steps without the velocity feed-forward, mode " << static_cast<int>(mode);
  }
}

// A synchronous TPDO1 is sampled at the SYNC that triggered it and read one
// cycle later: position_at() predicts where the joint is at the read, from
// that sample and the drive's velocity, over at most 4 SYNC periods.
TEST(Stack, PositionAtPredictsFromTheSyncSample) {
  Stack s(1);
  s.boot();
  s.enable_all();
  auto& a = *s.axes[0];
  const double p0 = a.position();
  for (int k = 1; k <= 300; ++k) s.cycle([&] { a.set_position_target(p0 + 0.5 * k * 1e-3); });
  s.master.read(s.now);
  a.read(s.now);  // the TPDO1 of the last SYNC, sampled 1 ms before s.now
  ASSERT_NEAR(a.velocity(), 0.5, 0.05);
  EXPECT_NEAR(a.position_at(s.now) - a.position(), a.velocity() * 1e-3, 1e-9);
  EXPECT_NEAR(a.position_at(s.now + 10'000'000) - a.position(), a.velocity() * 4e-3, 1e-9);  // bounded
  EXPECT_EQ(a.position_at(s.now - 5'000'000), a.position());  // before the sample: as sampled
}

TEST(Stack, TargetsAreClampedAndSlewLimited) {
  Stack s(1);
  s.boot();
  s.enable_all();
  auto& a = *s.axes[0];
  a.set_position_target(100.0);  // beyond position_max = 3 rad
  s.run(5);
  EXPECT_GT(a.limited_targets(), 0u);
  // 2 rad/s limit: after 100 ms at most ~0.2 rad of travel.
  s.run(95);
  EXPECT_LT(a.position(), 0.21);
  s.run(2000);
  EXPECT_NEAR(a.position(), 3.0, 0.01);
  EXPECT_FALSE(a.fault());
}

TEST(Stack, CyclicSyncPositionTracks) {
  Stack s(1, c4::Mode::cyclic_sync_position);
  s.boot();
  s.enable_all();
  EXPECT_EQ(s.axes[0]->mode_display(), 8);
  s.cycle([&] { s.axes[0]->set_position_target(0.5); });
  s.run(1000);
  EXPECT_NEAR(s.axes[0]->position(), 0.5, 2e-3);
}

TEST(Stack, CyclicSyncTorqueAccelerates) {
  Stack s(1, c4::Mode::cyclic_sync_torque);
  s.boot();
  s.enable_all();
  EXPECT_EQ(s.axes[0]->mode_display(), 10);
  const double p0 = s.axes[0]->position();
  for (int k = 0; k < 200; ++k) s.cycle([&] { s.axes[0]->set_effort_target(5.0); });
  EXPECT_GT(s.axes[0]->position(), p0 + 0.01);
  EXPECT_GT(s.axes[0]->velocity(), 0.0);
  EXPECT_GT(s.axes[0]->effort(), 0.0);
  s.cycle([&] { s.axes[0]->set_effort_target(1e6); });
  EXPECT_GT(s.axes[0]->limited_targets(), 0u) << "effort clamped to max_effort";
}

TEST(Stack, ProfilePositionHomingMoveThenBackToInterpolation) {
  Stack s(1);
  s.boot();
  s.enable_all();
  s.axes[0]->move_to(0.2);
  const int n = s.run_until([&] { return s.axes[0]->mode_display() == 1 && s.axes[0]->target_reached() &&
                                         std::abs(s.axes[0]->position() - 0.2) < 1e-3; },
                            3000);
  ASSERT_LE(n, 3000) << "profile move did not finish";
  s.axes[0]->set_mode(c4::Mode::interpolated_position);
  s.run(5);
  EXPECT_EQ(s.axes[0]->mode_display(), 7);
  s.cycle([&] { s.axes[0]->set_position_target(0.25); });
  s.run(300);
  EXPECT_NEAR(s.axes[0]->position(), 0.25, 1e-3);
}

TEST(Stack, HeartbeatLossIsAFaultWithinTheConsumerTime) {
  Stack s;
  s.boot();
  s.enable_all();
  s.events();
  s.rack.drive(1).inject(SimFault::node_loss);
  const std::int64_t t0 = s.now;
  int pdo_fault = -1, hb_event = -1;
  for (int k = 0; k < 200 && hb_event < 0; ++k) {
    s.cycle();
    if (pdo_fault < 0 && s.axes[1]->fault()) pdo_fault = k;
    for (auto& e : s.events()) {
      if (e.type == MasterEventType::heartbeat_lost) {
        EXPECT_EQ(e.node, 2);
        hb_event = static_cast<int>((e.time_ns - t0) / 1'000'000);
      }
    }
  }
  // Missing process data is seen first (10 cycles), the heartbeat loss within
  // consumer time (60 ms) + one producer period (20 ms) since the last beat.
  EXPECT_GE(pdo_fault, 0);
  EXPECT_LE(pdo_fault, 12);
  ASSERT_GE(hb_event, 0);
  EXPECT_LE(hb_event, 60 + 20 + 2);
  EXPECT_EQ(s.axes[1]->fault().kind, AxisFaultKind::heartbeat_lost);
  EXPECT_TRUE(s.master.status(2)->heartbeat_lost);
  EXPECT_FALSE(s.axes[0]->fault());
  EXPECT_FALSE(s.axes[2]->fault());
  // A persisting loss cannot be reset away.
  s.axes[1]->fault_reset();
  EXPECT_TRUE(s.axes[1]->fault());
}

TEST(Stack, HeartbeatLossWithoutProcessData) {
  Stack s(1);
  s.boot();
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::enter_pre_operational, 1));
  s.run(30);
  s.events();
  s.rack.drive(0).inject(SimFault::node_loss);
  const std::int64_t t0 = s.now;
  std::int64_t at = -1;
  for (int k = 0; k < 200 && at < 0; ++k) {
    s.cycle();
    for (auto& e : s.events()) {
      if (e.type == MasterEventType::heartbeat_lost) at = (e.time_ns - t0) / 1'000'000;
    }
  }
  ASSERT_GE(at, 0);
  EXPECT_LE(at, 82);
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::heartbeat_lost);
}

TEST(Stack, NodeRebootIsDetectedAndRecovered) {
  Stack s(2);
  s.boot();
  s.enable_all();
  s.rack.drive(0).inject(SimFault::node_loss);
  s.run(100);
  s.rack.drive(0).restore();
  s.run(5);
  auto ev = s.events();
  EXPECT_TRUE(has_event(ev, MasterEventType::boot_up, 1));
  EXPECT_TRUE(has_event(ev, MasterEventType::heartbeat_resumed, 1));
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::heartbeat_lost);
  EXPECT_EQ(s.master.status(1)->boot_count, 2u);
  s.axes[0]->fault_reset();
  EXPECT_TRUE(s.axes[0]->fault()) << "rebooted node needs re-configuration";
  // Re-configure (the drive lost its mapping), restart, re-enable.
  auto ok = s.axes[0]->configure();
  ASSERT_TRUE(ok) << ok.error().message;
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::start, 1));
  s.axes[0]->enable();
  const int n = s.run_until([&] { return s.axes[0]->operation_enabled(); }, 50);
  EXPECT_LE(n, 50);
  EXPECT_FALSE(s.axes[0]->fault());
  EXPECT_TRUE(s.axes[1]->operation_enabled()) << "the other drive kept running";
}

// fault_reset() on a rebooted node re-configures it on the cycle path (no blocking SDO).
TEST(Stack, RebootedNodeIsReconfiguredByFaultReset) {
  Stack s(2);
  s.boot();
  s.enable_all();
  s.rack.drive(0).restore();  // reboot while operational
  s.run(100);                 // it produces no heartbeat now: the master also sees it lapse
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::node_rebooted);
  EXPECT_FALSE(s.axes[0]->operation_enabled()) << "the statusword from before the boot-up is void";
  s.axes[0]->fault_reset();
  EXPECT_TRUE(s.axes[0]->resetting());
  s.axes[0]->enable();
  const int n = s.run_until([&] { return s.axes[0]->operation_enabled(); }, 200);
  EXPECT_LT(n, 200);
  EXPECT_FALSE(s.axes[0]->fault());
  EXPECT_EQ(s.axes[0]->last_reset(), ResetOutcome::cleared);
  EXPECT_EQ(s.rack.drive(0).nmt_state(), NmtState::operational);
  EXPECT_EQ(s.rack.drive(0).od().get<std::uint16_t>(od::producer_heartbeat), 20u);
  EXPECT_TRUE(s.axes[1]->operation_enabled()) << "the other drive kept running";
}

// A rebooted node that does not answer: the re-configuration ends, the fault stays, the reason names the write.
TEST(Stack, RebootedNodeThatDoesNotAnswerStaysFaulted) {
  Stack s(2);
  s.boot();
  s.enable_all();
  s.rack.drive(0).restore();
  s.run(5);
  s.rack.drive(0).set_sdo_silent(true);
  s.axes[0]->fault_reset();
  s.run_until([&] { return !s.axes[0]->resetting(); }, 400);
  EXPECT_FALSE(s.axes[0]->resetting());
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::node_rebooted);
  EXPECT_EQ(s.axes[0]->last_reset(), ResetOutcome::reconfigure_failed);
  EXPECT_EQ(s.axes[0]->reconfigure_error(), SdoAbort::timeout);
  ASSERT_NE(s.axes[0]->reconfigure_failed_write(), nullptr);
  EXPECT_EQ(s.axes[0]->reconfigure_failed_write()->index, 0x6060);  // the first write
}

TEST(Stack, OverCurrentEmcyIsATypedFault) {
  Stack s;
  s.boot();
  s.enable_all();
  s.events();
  s.rack.drive(2).inject(SimFault::over_current);
  int emcy_at = -1;
  for (int k = 0; k < 20 && emcy_at < 0; ++k) {
    s.cycle();
    for (auto& e : s.events()) {
      if (e.type == MasterEventType::emcy) {
        EXPECT_EQ(e.node, 3);
        EXPECT_EQ(e.emcy_code, 0x2310);
        EXPECT_EQ(e.error_register & 0x02, 0x02) << "current bit";
        emcy_at = k;
      }
    }
  }
  ASSERT_GE(emcy_at, 0);
  EXPECT_LE(emcy_at, 2) << "EMCY seen on the next cycle";
  EXPECT_EQ(s.axes[2]->fault().kind, AxisFaultKind::emcy);
  EXPECT_EQ(s.axes[2]->fault().emcy_class, EmcyClass::current);
  EXPECT_EQ(s.axes[2]->fault().emcy_code, 0x2310);
  // Fault reaction, then fault.
  const int n = s.run_until([&] { return s.axes[2]->state() == c4::State::fault; }, 20);
  EXPECT_LE(n, 10);
  s.axes[2]->enable();
  s.run(5);
  EXPECT_EQ(s.axes[2]->state(), c4::State::fault) << "enable is refused while a fault is latched";
  // Fault reset: drive -> switch on disabled (15), EMCY 0x0000, then re-enable.
  s.axes[2]->fault_reset();
  const int r = s.run_until([&] { return s.axes[2]->state() == c4::State::switch_on_disabled; }, 20);
  EXPECT_LE(r, 5);
  s.run(2);
  EXPECT_FALSE(s.master.status(3)->emcy_active);
  bool reset_seen = false;
  for (auto& e : s.events()) reset_seen |= e.type == MasterEventType::emcy && e.emcy_code == 0;
  EXPECT_TRUE(reset_seen);
  s.axes[2]->enable();
  EXPECT_LE(s.run_until([&] { return s.axes[2]->operation_enabled(); }, 20), 20);
  EXPECT_FALSE(s.axes[2]->fault());
  EXPECT_FALSE(s.axes[0]->fault());
}

// The EMCY is sent at once, the statusword that shows the fault only with the
// next SYNC: a fault reset asked for in between (the lifecycle's error() +
// recover() right after the fault) must still produce the rising edge of
// bit 7 in fault, not give up because the drive "is not in fault".
TEST(Stack, FaultResetRightAfterEmcyResetsTheDrive) {
  Stack s;
  s.boot();
  s.enable_all();
  s.rack.drive(2).inject(SimFault::over_current);
  ASSERT_LE(s.run_until([&] { return static_cast<bool>(s.axes[2]->fault()); }, 5), 5);
  EXPECT_EQ(s.axes[2]->fault().kind, AxisFaultKind::emcy);
  EXPECT_NE(s.axes[2]->state(), c4::State::fault) << "our statusword lags the EMCY: that is the case under test";
  s.axes[2]->fault_reset();
  EXPECT_TRUE(s.axes[2]->resetting());
  EXPECT_EQ(s.axes[2]->last_reset(), ResetOutcome::in_progress);
  s.axes[2]->fault_reset();  // asked again while the pulse runs: no restart, no harm
  bool edge_in_fault = false;
  const int n = s.run_until(
      [&] {
        edge_in_fault |= s.axes[2]->state() == c4::State::fault && (s.axes[2]->controlword() & 0x80) != 0;
        return !s.axes[2]->resetting();
      },
      50);
  EXPECT_LE(n, 20) << "fault reaction 5 ms, then the edge";
  EXPECT_TRUE(edge_in_fault);
  EXPECT_FALSE(s.axes[2]->fault());
  EXPECT_EQ(s.axes[2]->last_reset(), ResetOutcome::cleared);
  EXPECT_EQ(s.axes[2]->state(), c4::State::switch_on_disabled);
  EXPECT_FALSE(s.master.status(3)->emcy_active);
  s.axes[2]->enable();
  EXPECT_LE(s.run_until([&] { return s.axes[2]->operation_enabled(); }, 20), 20);
  EXPECT_TRUE(s.axes[0]->operation_enabled());
}

// A drive whose fault cause persists ignores the reset: the latch stays, the
// axis is not re-enabled, and last_reset() says why. Once the cause is gone
// the next reset works.
TEST(Stack, FaultResetWhileTheCausePersistsStaysInFault) {
  Stack s(2);
  s.boot();
  s.enable_all();
  s.rack.drive(1).set_fault_cause_present(true);
  s.rack.drive(1).inject(SimFault::over_current);
  ASSERT_LE(s.run_until([&] { return s.axes[1]->state() == c4::State::fault; }, 20), 20);
  s.axes[1]->fault_reset();
  s.axes[1]->enable();  // accepted as a request, but no power while resetting
  bool powered = false;
  const int n = s.run_until(
      [&] {
        powered |= s.axes[1]->operation_enabled();
        return !s.axes[1]->resetting();
      },
      200);
  EXPECT_LE(n, 110) << "the reset edge is held 100 cycles at most";
  EXPECT_FALSE(powered);
  EXPECT_EQ(s.axes[1]->fault().kind, AxisFaultKind::emcy);
  EXPECT_EQ(s.axes[1]->fault().emcy_code, 0x2310);
  EXPECT_EQ(s.axes[1]->last_reset(), ResetOutcome::drive_stayed_in_fault);
  EXPECT_NE(to_string(s.axes[1]->last_reset()).find("still present"), std::string_view::npos);
  EXPECT_EQ(s.axes[1]->state(), c4::State::fault);
  s.axes[1]->enable();
  s.run(10);
  EXPECT_EQ(s.axes[1]->state(), c4::State::fault) << "enable is refused while the fault is latched";
  EXPECT_TRUE(s.axes[0]->operation_enabled()) << "the other drive kept running";
  // The cause is gone: reset, then re-enable.
  s.rack.drive(1).set_fault_cause_present(false);
  s.axes[1]->fault_reset();
  EXPECT_LE(s.run_until([&] { return !s.axes[1]->resetting(); }, 20), 20);
  EXPECT_FALSE(s.axes[1]->fault());
  EXPECT_EQ(s.axes[1]->last_reset(), ResetOutcome::cleared);
  s.axes[1]->enable();
  EXPECT_LE(s.run_until([&] { return s.axes[1]->operation_enabled(); }, 20), 20);
}

TEST(Stack, FollowingErrorFaults) {
  Stack s(2);
  s.boot();
  s.enable_all();
  s.events();
  s.rack.drive(0).inject(SimFault::following_error);
  s.run(3);
  EXPECT_EQ(s.axes[0]->fault().kind, AxisFaultKind::emcy);
  EXPECT_EQ(s.axes[0]->fault().emcy_class, EmcyClass::following_error);
  // A real following error: shrink the window on drive 2 and move fast.
  auto ok = s.master.sdo(2).write<std::uint32_t>(c4::obj::following_error_window, 0, 5);
  ASSERT_TRUE(ok) << ok.error().message;
  const int n = s.run_until([&] {
    s.axes[1]->set_position_target(3.0);
    return static_cast<bool>(s.axes[1]->fault());
  }, 200);
  EXPECT_LT(n, 100);
  EXPECT_EQ(s.axes[1]->fault().emcy_code, 0x8611);
}

// Drives the slave through every transition with raw controlwords in RPDO1
// and checks the state decoded from its TPDO1 statusword.
TEST(Stack, EveryTransitionThroughTheBus) {
  Stack s(1);
  s.boot();
  std::uint16_t cw = 0;
  auto step = [&](std::uint16_t word) {
    cw = word;
    for (int i = 0; i < 3; ++i) {
      s.master.read(s.now);
      auto r1 = s.master.rpdo(1, 1);
      rehab::can::put_u16(&r1[0], cw);
      s.master.write(s.now);
      s.rack.step(s.now);
      s.now += 1'000'000;
    }
    s.master.read(s.now);
    s.axes[0]->read(s.now);
    return s.axes[0]->state();
  };
  using S = c4::State;
  EXPECT_EQ(step(0x00), S::switch_on_disabled);     // 0, 1 (automatic)
  EXPECT_EQ(step(0x06), S::ready_to_switch_on);     // 2 shutdown
  EXPECT_EQ(step(0x07), S::switched_on);            // 3 switch on
  EXPECT_EQ(step(0x0F), S::operation_enabled);      // 4 enable operation
  EXPECT_EQ(step(0x07), S::switched_on);            // 5 disable operation
  EXPECT_EQ(step(0x06), S::ready_to_switch_on);     // 6 shutdown
  EXPECT_EQ(step(0x00), S::switch_on_disabled);     // 7 disable voltage
  step(0x06);
  EXPECT_EQ(step(0x02), S::switch_on_disabled);     // 7 quick stop
  step(0x06);
  step(0x07);
  EXPECT_EQ(step(0x0F), S::operation_enabled);
  EXPECT_EQ(step(0x06), S::ready_to_switch_on);     // 8 shutdown from operation enabled
  step(0x07);
  step(0x0F);
  EXPECT_EQ(step(0x00), S::switch_on_disabled);     // 9 disable voltage from operation enabled
  step(0x06);
  step(0x07);
  EXPECT_EQ(step(0x00), S::switch_on_disabled);     // 10 disable voltage from switched on
  step(0x06);
  step(0x07);
  EXPECT_EQ(step(0x02), S::switch_on_disabled);     // 10 quick stop from switched on
  step(0x06);
  step(0x07);
  step(0x0F);
  EXPECT_EQ(step(0x02), S::quick_stop_active);      // 11 quick stop
  EXPECT_EQ(step(0x0F), S::operation_enabled);      // 16 (quick stop option 6)
  EXPECT_EQ(step(0x02), S::quick_stop_active);
  EXPECT_EQ(step(0x00), S::switch_on_disabled);     // 12 disable voltage
  step(0x06);
  step(0x07);
  step(0x0F);
  s.rack.drive(0).inject(SimFault::over_current);
  EXPECT_EQ(step(0x0F), S::fault_reaction_active);  // 13 fault
  s.run(0);
  S st = S::fault_reaction_active;
  for (int i = 0; i < 5 && st != S::fault; ++i) st = step(0x0F);
  EXPECT_EQ(st, S::fault);                          // 14 automatic
  EXPECT_EQ(step(0x0F), S::fault) << "no reset without the bit 7 edge";
  step(0x00);
  EXPECT_EQ(step(0x80), S::switch_on_disabled);     // 15 fault reset
}

TEST(Stack, QuickStopThroughTheAxis) {
  Stack s(1);
  s.boot();
  s.enable_all();
  auto& a = *s.axes[0];
  a.quick_stop();
  EXPECT_LE(s.run_until([&] { return a.state() == c4::State::quick_stop_active; }, 10), 10);
  s.run(20);
  EXPECT_EQ(a.state(), c4::State::quick_stop_active) << "option 6 holds in quick stop active";
  a.enable();  // transition 16
  EXPECT_LE(s.run_until([&] { return a.operation_enabled(); }, 10), 10);
  a.quick_stop();
  s.run(5);
  a.disable();  // transition 12
  EXPECT_LE(s.run_until([&] { return a.state() == c4::State::switch_on_disabled; }, 10), 10);
}

TEST(Stack, QuickStopOption2EndsInSwitchOnDisabled) {
  Stack s(1);
  s.boot();
  ASSERT_TRUE(s.master.sdo(1).write<std::int16_t>(c4::obj::quick_stop_option, 0, 2));
  s.enable_all();
  s.axes[0]->quick_stop();
  EXPECT_LE(s.run_until([&] { return s.axes[0]->state() == c4::State::switch_on_disabled; }, 50), 50);
}

TEST(Stack, BusOffStopsTransmissionAndFaultsTheAxes) {
  Stack s;
  s.boot();
  s.enable_all();
  s.events();
  const auto sent = s.master.counters().syncs_sent;
  s.master_ch->set_local_state(BusState::bus_off);
  s.run(5);
  auto ev = s.events();
  ASSERT_TRUE(has_event(ev, MasterEventType::bus_state_changed));
  for (auto& e : ev) {
    if (e.type == MasterEventType::bus_state_changed) {
      EXPECT_EQ(e.bus, BusState::bus_off);
    }
  }
  EXPECT_EQ(s.master.counters().syncs_sent, sent + 0) << "nothing sent while bus-off";
  for (auto& a : s.axes) EXPECT_EQ(a->fault().kind, AxisFaultKind::bus_off);
  s.axes[0]->fault_reset();
  EXPECT_TRUE(s.axes[0]->fault()) << "no reset while still bus-off";
  // Restart: event, then recovery by reset + enable.
  s.master_ch->set_local_state(BusState::error_active);
  s.run(2);
  ev = s.events();
  EXPECT_TRUE(has_event(ev, MasterEventType::bus_restarted));
  for (auto& a : s.axes) {
    a->fault_reset();
    a->enable();
  }
  EXPECT_LE(s.run_until([&] { return s.axes[0]->operation_enabled() && !s.axes[0]->fault(); }, 50), 50);
  EXPECT_GT(s.master.counters().syncs_sent, sent);
}

TEST(Stack, WholeBusErrorPassiveIsReported) {
  Stack s(1);
  s.boot();
  s.events();
  s.bus.set_bus_state(BusState::error_passive);
  s.run(2);
  auto ev = s.events();
  ASSERT_TRUE(has_event(ev, MasterEventType::bus_state_changed));
  EXPECT_FALSE(s.axes[0]->fault()) << "error passive still communicates";
  s.bus.set_bus_state(BusState::error_active);
}

TEST(Stack, RogueFramesAreRejectedWithAReason) {
  Stack s(2);
  s.boot();
  s.run(5);
  s.events();
  struct Case {
    CanFrame f;
    FrameIssue issue;
    const char* text;
  } cases[] = {
      {CanFrame::make(0x181, {1, 2, 3}), FrameIssue::pdo_length, "length"},
      {CanFrame::make(0x123, {}), FrameIssue::decode_error, "unknown COB-ID"},
      {CanFrame::make(0x18A, {1, 2, 3, 4, 5, 6, 7, 8}), FrameIssue::unknown_node, "not on this network"},
      {CanFrame::make(0x381, {1}), FrameIssue::unexpected_pdo, "not configured"},
      {CanFrame::make(0x701, {0x42}), FrameIssue::decode_error, "invalid NMT state"},
      {CanFrame::make(0x081, {1}), FrameIssue::decode_error, "wrong data length"},
      {CanFrame::make(0x000, {0x01, 0x00}), FrameIssue::unexpected_service, "another master"},
      {CanFrame::make(0x080, {}), FrameIssue::unexpected_service, "another master"},
      {CanFrame::make(0x581, {0x60}), FrameIssue::decode_error, "wrong data length"},
  };
  for (auto& c : cases) {
    s.bus.inject(c.f);
    s.master.read(s.now);
    MasterEvent e;
    bool got = false;
    while (s.master.poll_event(e)) {
      if (e.type != MasterEventType::rogue_frame) continue;
      got = true;
      EXPECT_EQ(e.issue, c.issue) << describe(e);
      EXPECT_EQ(e.cob_id, c.f.id);
      EXPECT_NE(describe(e).find(c.text), std::string::npos) << describe(e);
    }
    EXPECT_TRUE(got) << "COB-ID 0x" << std::hex << c.f.id;
  }
  const auto count_before = s.master.tpdo_count(1, 1);
  CanFrame ext = CanFrame::make(0x181, {1, 2, 3, 4, 5, 6, 7, 8});
  ext.extended = true;
  s.bus.inject(ext);
  s.master.read(s.now);
  EXPECT_EQ(s.master.tpdo_count(1, 1), count_before) << "rogue TPDO did not overwrite process data";
  EXPECT_GE(s.master.counters().rogue_frames, 10u);
  // The stack keeps working.
  s.enable_all();
}

TEST(Stack, NmtStopAndPreOperational) {
  Stack s(1);
  s.boot();
  s.run(30);
  s.events();
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::stop, 1));
  s.run(30);
  auto ev = s.events();
  EXPECT_TRUE(has_event(ev, MasterEventType::nmt_state_changed, 1));
  EXPECT_EQ(s.master.status(1)->state, NmtState::stopped);
  const auto n = s.master.tpdo_count(1, 1);
  s.run(10);
  EXPECT_EQ(s.master.tpdo_count(1, 1), n) << "no PDOs from a stopped node";
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::enter_pre_operational, 1));
  s.run(30);
  EXPECT_EQ(s.master.status(1)->state, NmtState::pre_operational);
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::reset_node, 1));
  s.run(5);
  ev = s.events();
  EXPECT_TRUE(has_event(ev, MasterEventType::boot_up, 1));
  EXPECT_EQ(s.master.status(1)->boot_count, 2u);
  ASSERT_FALSE(s.master.send_nmt(NmtCommand::reset_communication, 0));
  s.run(5);
  EXPECT_EQ(s.master.status(1)->boot_count, 3u);
}

TEST(Stack, WaitForBootTimesOutOnASilentNode) {
  rehab::can::VirtualCanBus bus;
  auto ch = bus.open();
  Master m(*ch);
  NodeConfig n;
  n.id = 42;
  ASSERT_TRUE(m.add_node(n));
  EXPECT_FALSE(m.add_node(n)) << "duplicate";
  NodeConfig bad;
  bad.id = 0;
  EXPECT_FALSE(m.add_node(bad));
  auto r = m.wait_for_boot(42, 20ms);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("node 42"), std::string::npos);
  auto c = m.configure(42);
  ASSERT_FALSE(c);
  EXPECT_EQ(abort_code_of(c.error().code), 0x05040000u) << c.error().message;
}

TEST(Stack, ConfigureRefusesANonCia402Node) {
  Stack s(1);
  ASSERT_TRUE(s.axes[0]->add_to_master());
  s.rack.power_on_all(rehab::mono_ns());
  ASSERT_TRUE(s.master.wait_for_boot(1, 500ms));
  s.rack.drive(0).od().set<std::uint32_t>(0x1000, 0, 0x00000191);  // a CiA 401 I/O module
  auto r = s.axes[0]->configure();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not a CiA 402 drive"), std::string::npos) << r.error().message;
}
