// rehab-device over DDS, as a separate process (run inside deploy/netns-exec).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstdio>
#include <optional>
#include <tuple>
#include <string>
#include <vector>
#include <thread>

#include "rehab/msg/devicePubSubTypes.h"
#include "rehab/msg/device_statusPubSubTypes.h"
#include "rehab/msg/prescriptionPubSubTypes.h"
#include "rehab/msg/sessionPubSubTypes.h"
#include "device/dds/dds.hpp"
#include "tests/services/process.hpp"

namespace rdds = rehab::dds;
using namespace std::chrono_literals;
namespace msg = rehab::msg;

namespace {

std::string device_binary() { return rehab::testing::binary("rehab-device"); }

using rehab::testing::spawn;

using rehab::testing::wait_exit;

// An active prescription of one passive ADL block.
msg::Prescription passive_prescription(const std::string& device, const std::string& rx_id, std::uint32_t version,
                                       const std::string& patient, msg::AdlTask task, std::uint32_t repetitions) {
  msg::Prescription rx;
  rx.device_id(device);
  rx.prescription_id(rx_id);
  rx.version(version);
  rx.patient_id(patient);
  rx.active(true);
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  b.trajectory(msg::TRAJECTORY_ADL_PROFILE);
  b.adl_task(task);
  b.repetitions(repetitions);
  rx.blocks().push_back(b);
  return rx;
}

}  // namespace

TEST(DeviceDds, StateAtTheConfiguredRateWithoutGapsAndPrescriptionAcked) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  // The device's partition (docs/deployment.md section 2), as the clinic and display use it.
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-test")}};
  auto rx_w = (*p)->writer<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription", own);
  auto ack_r = (*p)->reader<msg::PrescriptionAckPubSubType>(rdds::topic::kPrescriptionAck, "prescription_ack", own);
  auto st_r = (*p)->reader<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", own);
  auto info_r = (*p)->reader<msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", own);
  ASSERT_TRUE(rx_w && ack_r && st_r && info_r);

  // A prescription published before the device exists (transient local).
  const msg::Prescription rx = passive_prescription("dev-test", "rx-1", 3, "patient-1", msg::ADL_CUP, 2);
  ASSERT_TRUE((*rx_w)->write(rx));
  // Another device's prescription must be ignored.
  msg::Prescription other = rx;
  other.device_id("someone-else");
  ASSERT_TRUE((*rx_w)->write(other));

  const double rate = 250.0;
  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-test",
                           "--state-rate-hz", "250", "--duration-s", "14", "--rt", "try"});
  ASSERT_GT(pid, 0);

  // Acknowledged.
  bool acked = false;
  const auto t_end = std::chrono::steady_clock::now() + 8s;
  while (!acked && std::chrono::steady_clock::now() < t_end) {
    (*ack_r)->wait(100ms);
    (*ack_r)->take([&](const msg::PrescriptionAck& a, const auto&) {
      EXPECT_EQ(a.device_id().to_string(), "dev-test");
      EXPECT_EQ(a.prescription_id().to_string(), "rx-1");
      EXPECT_EQ(a.version(), 3u);
      EXPECT_EQ(a.status(), msg::ACK_ACCEPTED) << a.reject_reason().to_string();
      acked = true;
    });
  }
  EXPECT_TRUE(acked);

  // 10 s of state: the configured rate, no sequence gap.
  std::uint64_t first = 0, last = 0, n = 0, gaps = 0;
  std::int64_t t_first = 0, t_last = 0;
  unsigned long long overruns_first = 0, overruns_last = 0;
  const auto s0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - s0 < 10s) {
    (*st_r)->wait(50ms);
    (*st_r)->take([&](const msg::DeviceState& s, const auto&) {
      if (s.device_id().to_string() != "dev-test") return;
      if (n == 0) {
        first = s.sequence_number();
        t_first = s.timestamp().mono_ns();
        overruns_first = s.loop_overruns();
      } else if (s.sequence_number() != last + 1) {
        ++gaps;
      }
      last = s.sequence_number();
      t_last = s.timestamp().mono_ns();
      overruns_last = s.loop_overruns();
      ++n;
    });
  }
  ASSERT_GT(n, 100u);
  EXPECT_EQ(gaps, 0u);
  EXPECT_EQ(last - first + 1, n);
  const double measured = static_cast<double>(n - 1) / (static_cast<double>(t_last - t_first) * 1e-9);
  // The state is decimated from loop cycles; a cycle that overruns skips the
  // wake-ups it missed, so on this non-real-time kernel the rate can fall a
  // little short. Such a shortfall must be reported (loop_overruns), never
  // silent; beyond 5 % the loop is broken, not merely jittery.
  EXPECT_NEAR(measured, rate, 0.05 * rate);
  if (measured < 0.995 * rate) {
    EXPECT_GT(overruns_last, overruns_first) << "state rate " << measured << " Hz below " << rate
                                             << " Hz without any reported overrun";
  }
  EXPECT_GT(static_cast<double>(n), 0.95 * 10.0 * rate);

  bool info = false;
  (*info_r)->take([&](const msg::DeviceInfo& i, const auto&) {
    info = i.device_id().to_string() == "dev-test" && i.model() == msg::DEVICE_MODEL_SPINDLE;
  });
  EXPECT_TRUE(info);
  // Clean shutdown on SIGTERM.
  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10s), 0);
}

// DeviceInfo is announced again every --info-period-s: a reader that lost
// the transient-local sample (or took it and forgot) still learns of the
// device.
TEST(DeviceDds, DeviceInfoIsAnnouncedAgain) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds-info";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-info")}};
  auto info_r = (*p)->reader<msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", own);
  ASSERT_TRUE(info_r);
  const pid_t pid = spawn({device_binary(), "--model", "ulrr", "--hardware", "sim", "--device-id", "dev-info",
                           "--info-period-s", "0.5", "--duration-s", "12", "--rt", "none"});
  ASSERT_GT(pid, 0);
  int announcements = 0;
  std::int64_t started_ns = 0;
  const auto t_end = std::chrono::steady_clock::now() + 10s;
  while (announcements < 6 && std::chrono::steady_clock::now() < t_end) {
    (*info_r)->wait(100ms);
    (*info_r)->take([&](const msg::DeviceInfo& i, const auto&) {
      EXPECT_EQ(i.device_id().to_string(), "dev-info");
      EXPECT_EQ(i.model(), msg::DEVICE_MODEL_ULRR);
      // The same device start each time: an announcement, not a restart.
      if (announcements > 0) {
        EXPECT_EQ(i.started().utc_ns(), started_ns);
      }
      started_ns = i.started().utc_ns();
      ++announcements;
    });
  }
  EXPECT_GE(announcements, 6) << "DeviceInfo every 0.5 s";
  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10s), 0);
}

TEST(DeviceDds, InfoPeriodOutOfRangeIsRefused) {
  const pid_t pid = spawn({device_binary(), "--model", "ulrr", "--hardware", "sim", "--device-id", "dev-bad",
                           "--info-period-s", "-1", "--duration-s", "1", "--rt", "none"});
  ASSERT_GT(pid, 0);
  EXPECT_NE(wait_exit(pid, 10s), 0);
}

// Commands, session events and fault events over DDS: a session started
// without an id gets one from the device; an emergency stop is published as a
// fault event and aborts the session; motion stays blocked until REARM.
TEST(DeviceDds, SessionEventsFaultEventsAndRearm) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds-events";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  // The device's partition (docs/deployment.md section 2), as the clinic and display use it.
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-ev")}};
  auto rx_w = (*p)->writer<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription", own);
  auto cmd_w = (*p)->writer<msg::ExerciseCommandPubSubType>(rdds::topic::kCommand, "command", own);
  auto ack_r = (*p)->reader<msg::PrescriptionAckPubSubType>(rdds::topic::kPrescriptionAck, "prescription_ack", own);
  auto st_r = (*p)->reader<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", own);
  auto ev_r = (*p)->reader<msg::SessionEventPubSubType>(rdds::topic::kSessionEvent, "session_event", own);
  auto f_r = (*p)->reader<msg::FaultEventPubSubType>(rdds::topic::kFault, "fault", own);
  ASSERT_TRUE(rx_w && cmd_w && ack_r && st_r && ev_r && f_r);

  const msg::Prescription rx = passive_prescription("dev-ev", "rx-ev", 1, "patient-ev", msg::ADL_PITCHER, 3);
  ASSERT_TRUE((*rx_w)->write(rx));

  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-ev",
                           "--state-rate-hz", "100", "--duration-s", "40", "--rt", "try"});
  ASSERT_GT(pid, 0);
  bool acked = false;
  for (auto end = std::chrono::steady_clock::now() + 10s; !acked && std::chrono::steady_clock::now() < end;) {
    (*ack_r)->wait(100ms);
    (*ack_r)->take([&](const msg::PrescriptionAck& a, const auto&) { acked = a.status() == msg::ACK_ACCEPTED; });
  }
  ASSERT_TRUE(acked);

  std::uint64_t seq = 0;
  auto send = [&](msg::CommandKind k) {
    msg::ExerciseCommand c;
    c.device_id("dev-ev");
    c.kind(k);
    c.command_sequence(++seq);
    c.issuer("test");
    return (*cmd_w)->write(c);
  };
  // Latest state, polled until pred holds or the timeout passes.
  msg::DeviceState last;
  auto state_until = [&](auto pred, std::chrono::milliseconds timeout) {
    for (auto end = std::chrono::steady_clock::now() + timeout; std::chrono::steady_clock::now() < end;) {
      (*st_r)->wait(50ms);
      bool hit = false;
      (*st_r)->take([&](const msg::DeviceState& s, const auto&) {
        last = s;
        hit = hit || pred(s);
      });
      if (hit) return true;
    }
    return false;
  };
  std::vector<msg::SessionEvent> events;
  auto take_events = [&] { (*ev_r)->take([&](const msg::SessionEvent& e, const auto&) { events.push_back(e); }); };

  ASSERT_TRUE(send(msg::COMMAND_START_SESSION));
  EXPECT_TRUE(state_until([](const msg::DeviceState& s) { return s.mode() == msg::EXERCISE_MODE_PASSIVE_TRAJECTORY; }, 5s))
      << "mode " << static_cast<int>(last.mode());
  const std::string sid = last.session_id().to_string();
  EXPECT_EQ(sid.rfind("dev-ev-", 0), 0u) << "device-chosen session id: '" << sid << "'";
  // Moving: let the reference get going.
  EXPECT_TRUE(state_until([](const msg::DeviceState& s) {
    double v = 0.0;
    for (double w : s.joint_velocity_si()) v = std::max(v, std::abs(w));
    return v > 0.05;
  }, 8s));

  ASSERT_TRUE(send(msg::COMMAND_EMERGENCY_STOP));
  bool fault_seen = false;
  for (auto end = std::chrono::steady_clock::now() + 5s; !fault_seen && std::chrono::steady_clock::now() < end;) {
    (*f_r)->wait(100ms);
    (*f_r)->take([&](const msg::FaultEvent& f, const auto&) {
      if (f.device_id().to_string() == "dev-ev" && f.code() == msg::FAULT_EMERGENCY_STOP && f.active()) fault_seen = true;
    });
  }
  EXPECT_TRUE(fault_seen) << "no FaultEvent EMERGENCY_STOP";
  EXPECT_TRUE(state_until([](const msg::DeviceState& s) { return s.safety() == msg::SAFETY_EMERGENCY_STOP; }, 3s));
  std::this_thread::sleep_for(300ms);
  take_events();
  auto has = [&](msg::SessionEventKind k) {
    for (const auto& e : events)
      if (e.kind() == k && e.session_id().to_string() == sid) return true;
    return false;
  };
  EXPECT_TRUE(has(msg::SESSION_EVENT_START));
  EXPECT_TRUE(has(msg::SESSION_EVENT_ABORT));

  // Blocked until re-arm: a new session is refused while stopped.
  ASSERT_TRUE(send(msg::COMMAND_START_SESSION));
  EXPECT_FALSE(state_until([](const msg::DeviceState& s) { return s.mode() == msg::EXERCISE_MODE_PASSIVE_TRAJECTORY; }, 1500ms));
  ASSERT_TRUE(send(msg::COMMAND_REARM));
  EXPECT_TRUE(state_until([](const msg::DeviceState& s) { return s.safety() == msg::SAFETY_OK; }, 5s))
      << "safety " << static_cast<int>(last.safety());

  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10s), 0);
}

// The clinic link is the clinic's heartbeat in partition "clinic" only. The
// home's display may write into the device's own partition (on a secure
// domain too: roles/display.xml.in), so heartbeats from there, even with
// role "clinic" or no role, must not keep the link up once the clinic's stop.
TEST(DeviceDds, HeartbeatsFromTheDevicePartitionDoNotKeepTheClinicLinkUp) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds-hb";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-hb")}};
  const rdds::EndpointOptions clinic{.partitions = {rdds::partition::kClinic}};
  auto rx_w = (*p)->writer<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription", own);
  auto cmd_w = (*p)->writer<msg::ExerciseCommandPubSubType>(rdds::topic::kCommand, "command", own);
  auto ack_r = (*p)->reader<msg::PrescriptionAckPubSubType>(rdds::topic::kPrescriptionAck, "prescription_ack", own);
  auto st_r = (*p)->reader<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", own);
  auto f_r = (*p)->reader<msg::FaultEventPubSubType>(rdds::topic::kFault, "fault", own);
  auto hb_clinic = (*p)->writer<msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat", clinic);
  auto hb_display = (*p)->writer<msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat", own);
  ASSERT_TRUE(rx_w && cmd_w && ack_r && st_r && f_r && hb_clinic && hb_display);

  const msg::Prescription rx = passive_prescription("dev-hb", "rx-hb", 1, "patient-hb", msg::ADL_PITCHER, 20);
  ASSERT_TRUE((*rx_w)->write(rx));

  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-hb",
                           "--state-rate-hz", "50", "--duration-s", "40", "--rt", "try"});
  ASSERT_GT(pid, 0);

  // Heartbeats every 100 ms: the clinic's while `clinic_beats`, the
  // display's (role "clinic", then no role) all along.
  std::atomic<bool> clinic_beats{true}, beating{true};
  std::thread beater([&] {
    std::uint64_t n = 0;
    while (beating.load()) {
      msg::Heartbeat h;
      h.heartbeat_sequence(++n);
      if (clinic_beats.load()) {
        h.participant_id("clinic");
        h.role("clinic");
        (void)(*hb_clinic)->write(h);
      }
      h.participant_id("display-dev-hb");
      h.role(n % 2 ? "clinic" : "");
      (void)(*hb_display)->write(h);
      std::this_thread::sleep_for(100ms);
    }
  });
  struct Join {
    std::atomic<bool>& flag;
    std::thread& t;
    ~Join() {
      flag.store(false);
      if (t.joinable()) t.join();
    }
  } join{beating, beater};

  bool acked = false;
  for (auto end = std::chrono::steady_clock::now() + 10s; !acked && std::chrono::steady_clock::now() < end;) {
    (*ack_r)->wait(100ms);
    (*ack_r)->take([&](const msg::PrescriptionAck& a, const auto&) { acked = a.status() == msg::ACK_ACCEPTED; });
  }
  ASSERT_TRUE(acked);

  msg::ExerciseCommand c;
  c.device_id("dev-hb");
  c.kind(msg::COMMAND_START_SESSION);
  c.command_sequence(1);
  c.issuer("test");
  ASSERT_TRUE((*cmd_w)->write(c));
  msg::DeviceState last;
  auto state_until = [&](auto pred, std::chrono::milliseconds timeout) {
    for (auto end = std::chrono::steady_clock::now() + timeout; std::chrono::steady_clock::now() < end;) {
      (*st_r)->wait(50ms);
      bool hit = false;
      (*st_r)->take([&](const msg::DeviceState& s, const auto&) {
        last = s;
        hit = hit || pred(s);
      });
      if (hit) return true;
    }
    return false;
  };
  ASSERT_TRUE(state_until([](const msg::DeviceState& s) { return s.mode() == msg::EXERCISE_MODE_PASSIVE_TRAJECTORY; }, 5s))
      << "mode " << static_cast<int>(last.mode());
  auto link_lost = [&](std::chrono::milliseconds timeout) {
    bool seen = false;
    for (auto end = std::chrono::steady_clock::now() + timeout; !seen && std::chrono::steady_clock::now() < end;) {
      (*f_r)->wait(100ms);
      (*f_r)->take([&](const msg::FaultEvent& f, const auto&) {
        seen = seen || (f.code() == msg::FAULT_CLINIC_LINK_LOST && f.active());
      });
    }
    return seen;
  };
  // Positive control: with the clinic's heartbeat the link holds (deadline 1 s).
  EXPECT_FALSE(link_lost(2500ms)) << "clinic_link_lost while the clinic's heartbeat was arriving";

  clinic_beats.store(false);
  EXPECT_TRUE(link_lost(5s)) << "the display's heartbeats kept the clinic link up";
  EXPECT_TRUE(state_until([](const msg::DeviceState& s) { return s.safety() != msg::SAFETY_OK; }, 3s))
      << "safety " << static_cast<int>(last.safety());

  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10s), 0);
}

// A clinic that is matched but silent (its heartbeat writer stays matched
// and writes nothing, as the deaf homes of the secure load runs saw it):
// the device recreates the clinic's readers, then its participant, with a
// doubling back-off, says so in a notice at each step, and ends the ladder
// when the heartbeat is heard again. No clinic_link notice while the
// heartbeat arrives.
TEST(DeviceDds, AMatchedButSilentClinicIsRecoveredReadersFirstThenTheParticipant) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds-silent";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-silent")}};
  const rdds::EndpointOptions clinic{.partitions = {rdds::partition::kClinic}};
  auto f_r = (*p)->reader<msg::FaultEventPubSubType>(rdds::topic::kFault, "fault", own);
  auto hb_w = (*p)->writer<msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat", clinic);
  ASSERT_TRUE(f_r && hb_w);

  const pid_t pid = spawn({device_binary(), "--device", "spindle", "--hardware", "sim", "--id", "dev-silent",
                           "--state-rate-hz", "20", "--duration-s", "40", "--rt", "none", "--clinic-silence-s", "1",
                           "--clinic-recovery-max-s", "2"});
  ASSERT_GT(pid, 0);
  std::atomic<bool> beats{true}, beating{true};
  std::thread beater([&] {
    std::uint64_t n = 0;
    while (beating.load()) {
      if (beats.load()) {
        msg::Heartbeat h;
        h.heartbeat_sequence(++n);
        h.participant_id("clinic");
        h.role("clinic");
        (void)(*hb_w)->write(h);
      }
      std::this_thread::sleep_for(100ms);
    }
  });
  struct Join {
    std::atomic<bool>& flag;
    std::thread& t;
    pid_t pid;
    ~Join() {
      flag.store(false);
      if (t.joinable()) t.join();
      kill(pid, SIGKILL);  // no-op once reaped below
    }
  } join{beating, beater, pid};

  // The device's clinic-link notices, with when they arrived and from which participant.
  struct Notice {
    std::string text;
    bool active;
    std::chrono::steady_clock::time_point at;
    eprosima::fastrtps::rtps::GuidPrefix_t from;
  };
  std::vector<Notice> notices;
  auto notice_until = [&](const std::string& part, std::chrono::milliseconds timeout) -> const Notice* {
    for (auto end = std::chrono::steady_clock::now() + timeout; std::chrono::steady_clock::now() < end;) {
      for (const auto& n : notices)
        if (n.text.find(part) != std::string::npos) return &n;
      (*f_r)->wait(50ms);
      (*f_r)->take([&](const msg::FaultEvent& f, const rdds::fdds::SampleInfo& info) {
        if (f.code() == msg::FAULT_NONE && f.message().to_string().rfind("clinic link", 0) == 0)
          notices.push_back({f.message().to_string(), f.active(), std::chrono::steady_clock::now(),
                             rdds::participant_of(info)});
      });
    }
    for (const auto& n : notices)
      if (n.text.find(part) != std::string::npos) return &n;
    return nullptr;
  };
  ASSERT_TRUE((*hb_w)->wait_matched(1, 10s)) << "the device's heartbeat reader never matched";
  // Positive control: the heartbeat arrives, nothing is recovered.
  EXPECT_EQ(notice_until("clinic link", 3s), nullptr) << notices.front().text;

  const auto silent_from = std::chrono::steady_clock::now();
  beats.store(false);  // still matched: the writer lives, it just writes nothing
  const Notice* readers = notice_until("readers recreated", 5s);
  ASSERT_NE(readers, nullptr) << "no reader recreation within 5 s of the silence";
  EXPECT_TRUE(readers->active);
  const auto readers_at = readers->at;
  const auto first_participant = readers->from;
  const Notice* part = notice_until("participant recreated", 5s);
  ASSERT_NE(part, nullptr) << "no participant recreation after the readers'";
  EXPECT_NE(part->from, first_participant) << "the notice should come from the new participant";
  const auto part_at = part->at;
  // The back-off doubles and is capped at 2 s: a second participant step follows.
  ASSERT_NE(notice_until("(step 3,", 5s), nullptr) << "no third step while still silent";

  const auto resumed = std::chrono::steady_clock::now();
  beats.store(true);
  const Notice* back = notice_until("recovered", 5s);
  ASSERT_NE(back, nullptr) << "no recovery notice once the heartbeat came back";
  EXPECT_FALSE(back->active);
  const auto ms = [](auto d) { return std::chrono::duration_cast<std::chrono::milliseconds>(d).count(); };
  std::printf("silence -> readers recreated %lld ms, -> participant recreated %lld ms; heartbeat back -> recovered "
              "%lld ms\n",
              static_cast<long long>(ms(readers_at - silent_from)), static_cast<long long>(ms(part_at - silent_from)),
              static_cast<long long>(ms(back->at - resumed)));
  // Heard again: the ladder is over, no further step.
  const std::size_t steps = notices.size();
  EXPECT_EQ(notice_until("(step 9", 3s), nullptr);
  EXPECT_EQ(notices.size(), steps) << notices.back().text;

  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 15s), 0);
}

// The clinic's DeviceStatus: with a status period of 60 s, every status in
// this test after the first is there because something changed, and the
// one that carries the emergency stop describes exactly the first state
// sample that had it (not a later one: no period to wait for). A reader
// that joins later gets the current status at once (transient-local), not
// at the next period.
TEST(DeviceDds, StatusComesWithTheFirstSampleOfAChangeAndReachesALateReader) {
  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-dds-status";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-stat")}};
  auto cmd_w = (*p)->writer<msg::ExerciseCommandPubSubType>(rdds::topic::kCommand, "command", own);
  auto st_r = (*p)->reader<msg::DeviceStatePubSubType>(rdds::topic::kDeviceState, "device_state", own);
  auto ss_r = (*p)->reader<msg::DeviceStatusPubSubType>(rdds::topic::kDeviceStatus, "device_status", own);
  ASSERT_TRUE(cmd_w && st_r && ss_r);
  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-stat",
                           "--state-rate-hz", "100", "--status-period-ms", "60000", "--duration-s", "40", "--rt",
                           "none"});
  ASSERT_GT(pid, 0);
  std::vector<msg::DeviceStatus> statuses;
  std::uint64_t first_fault_seq = 0;  // DeviceState sequence of the first sample with the stop's fault
  auto drain = [&] {
    (*ss_r)->take([&](const msg::DeviceStatus& m, const auto&) { statuses.push_back(m); });
    (*st_r)->take([&](const msg::DeviceState& m, const auto&) {
      if (first_fault_seq == 0 && m.active_fault() == msg::FAULT_EMERGENCY_STOP) first_fault_seq = m.sequence_number();
    });
  };
  auto until = [&](auto pred, std::chrono::seconds timeout) {
    for (auto end = std::chrono::steady_clock::now() + timeout; std::chrono::steady_clock::now() < end;) {
      (*ss_r)->wait(50ms);
      drain();
      if (pred()) return true;
    }
    return false;
  };
  ASSERT_TRUE(until([&] { return !statuses.empty(); }, 10s)) << "no DeviceStatus";
  EXPECT_EQ(statuses.front().trigger(), msg::STATUS_TRIGGER_FIRST);
  EXPECT_EQ(statuses.front().device_id().to_string(), "dev-stat");
  ASSERT_TRUE((*cmd_w)->wait_matched(1, 10s));
  msg::ExerciseCommand c;
  c.device_id("dev-stat");
  c.command_sequence(1);
  c.kind(msg::COMMAND_EMERGENCY_STOP);
  c.issuer("test");
  ASSERT_TRUE((*cmd_w)->write(c));
  auto stopped = [&] {
    for (const auto& m : statuses)
      if (m.active_fault() == msg::FAULT_EMERGENCY_STOP) return &m;
    return static_cast<const msg::DeviceStatus*>(nullptr);
  };
  ASSERT_TRUE(until([&] { return stopped() != nullptr && first_fault_seq != 0; }, 10s)) << "no status with the stop";
  const msg::DeviceStatus stop = *stopped();
  EXPECT_EQ(stop.trigger(), msg::STATUS_TRIGGER_CHANGE);
  EXPECT_EQ(stop.state_sequence_number(), first_fault_seq);
  EXPECT_EQ(stop.safety(), msg::SAFETY_EMERGENCY_STOP);
  for (std::size_t i = 0; i < statuses.size(); ++i) {
    EXPECT_EQ(statuses[i].status_sequence(), statuses.front().status_sequence() + i) << "status " << i;
    if (i > 0) {
      EXPECT_EQ(statuses[i].trigger(), msg::STATUS_TRIGGER_CHANGE) << "status " << i;
    }
  }

  // A reader made now still gets the current status (nothing changes, and
  // the next periodic one is a minute away).
  auto late = (*p)->reader<msg::DeviceStatusPubSubType>(rdds::topic::kDeviceStatus, "device_status", own);
  ASSERT_TRUE(late);
  std::optional<msg::DeviceStatus> got;
  for (auto end = std::chrono::steady_clock::now() + 10s; !got && std::chrono::steady_clock::now() < end;) {
    (*late)->wait(100ms);
    (*late)->take([&](const msg::DeviceStatus& m, const auto&) { got = m; });
  }
  ASSERT_TRUE(got) << "a late reader got no status";
  EXPECT_EQ(got->active_fault(), msg::FAULT_EMERGENCY_STOP);
  EXPECT_GE(got->status_sequence(), stop.status_sequence());

  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10s), 0);
}

TEST(DeviceDds, BadOptionsExitWithOneLine) {
  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--device-id", "x", "--rate-hz", "5"});
  EXPECT_EQ(wait_exit(pid, 10s), 64);  // EX_USAGE
}

// The publisher thread runs below the control loop, never above it.
TEST(DeviceDds, PublisherPriorityAtOrAboveTheControlLoopIsRefused) {
  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-prio",
                           "--rt-priority", "50", "--publisher-priority", "60", "--duration-s", "1", "--rt", "none"});
  ASSERT_GT(pid, 0);
  EXPECT_EQ(wait_exit(pid, 10s), 64);  // EX_USAGE
}

// rehab-cmd --wait: a refused start exits 3 with the device's reason (its
// notice names the command's sequence); an accepted one exits 0 once the
// state shows the session, and stop once it shows none.
TEST(DeviceDds, RehabCmdWaitReportsTheRefusalOrTheEffect) {
  auto cmd = [](const std::string& args) {
    std::string out;
    FILE* f = popen((rehab::testing::binary("rehab-cmd") + " --device-id dev-cw --timeout-s 15 " + args + " 2>&1").c_str(), "r");
    if (f == nullptr) return std::pair<int, std::string>{-1, out};
    char buf[512];
    while (fgets(buf, sizeof buf, f) != nullptr) out += buf;
    const int st = pclose(f);
    return std::pair<int, std::string>{WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
  };
  const pid_t pid = spawn({device_binary(), "--model", "spindle", "--hardware", "sim", "--device-id", "dev-cw",
                           "--state-rate-hz", "100", "--duration-s", "60", "--rt", "try"});
  ASSERT_GT(pid, 0);

  // No prescription yet: refused, and the reason is the device's.
  auto [rc, out] = cmd("start --wait");
  EXPECT_EQ(rc, 3) << out;
  EXPECT_NE(out.find("refused: no accepted prescription"), std::string::npos) << out;

  // --wait is refused where the state shows no effect, before any DDS traffic.
  std::tie(rc, out) = cmd("pause --wait");
  EXPECT_EQ(rc, 64) << out;

  rdds::ParticipantOptions po;
  po.profile = "rehab_local";
  po.name = "test-device-cmd-wait";
  auto p = rdds::Participant::create(po);
  ASSERT_TRUE(p) << p.error().message;
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device("dev-cw")}};
  auto rx_w = (*p)->writer<msg::PrescriptionPubSubType>(rdds::topic::kPrescription, "prescription", own);
  auto ack_r = (*p)->reader<msg::PrescriptionAckPubSubType>(rdds::topic::kPrescriptionAck, "prescription_ack", own);
  ASSERT_TRUE(rx_w && ack_r);
  const msg::Prescription rx = passive_prescription("dev-cw", "rx-cw", 1, "patient-cw", msg::ADL_CUP, 20);
  ASSERT_TRUE((*rx_w)->write(rx));
  bool acked = false;
  for (auto end = std::chrono::steady_clock::now() + 10s; !acked && std::chrono::steady_clock::now() < end;) {
    (*ack_r)->wait(100ms);
    (*ack_r)->take([&](const msg::PrescriptionAck& a, const auto&) { acked = a.status() == msg::ACK_ACCEPTED; });
  }
  ASSERT_TRUE(acked);

  std::tie(rc, out) = cmd("--json start --session-id S-cw --wait");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("\"session_id\":\"S-cw\""), std::string::npos) << out;
  std::tie(rc, out) = cmd("stop --wait");
  EXPECT_EQ(rc, 0) << out;
  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 20s), 0);
}
