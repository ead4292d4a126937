// rehab-cmd: send one exercise command to a device over DDS and, optionally,
// wait for the device to show its effect. For operators, the demo and tests.
//
//   rehab-cmd --device-id ID start|pause|resume|stop|protective-stop|estop|rearm
//   rehab-cmd --device-id ID accept-calibration --version N
//   rehab-cmd --device-id ID rollback-calibration
//   rehab-cmd --device-id ID wait-state --timeout-s S        (first DeviceState)
//   --wait (start, stop, rearm, estop, protective-stop): until the device
//   shows the command's effect in its DeviceState, or refuses it
//
// Commands are volatile: one written before the device's reader matched is
// lost. The recorder also reads commands and its reader may match first (a
// lost start in test_deploy_secure_wan), so the command waits
// for the device's own reader: the device's participant is the writer of
// its DeviceInfo (transient local), and the command writer's listener
// knows which readers matched (dds::Writer::wait_matched_participant).
// Waiting for every reader's acknowledgement instead of the 300 ms below
// cost 2.5 s per command here (the ACKNACK waits for the writer's periodic
// heartbeat).
//
// Exit codes (device/cli/options.hpp): 0 sent after the device's reader
// matched (with --wait: and its effect seen); 1 no DeviceInfo or no device
// reader within the timeout (with --wait: or no effect); 3 the device refused
// the command (--wait; its reason on stderr); 64 usage; 69 DDS set-up error;
// 70 internal error (an exception, one line on stderr).
//
// A refusal is the device's FaultEvent notice "command <kind> (#<sequence>)
// refused: <reason>" (device_service.cpp), matched by this command's
// sequence number.
#include <cstdio>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "idl/contract/ids.hpp"
#include "device/core/clock.hpp"
#include "devicePubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = rehab::msg;

constexpr int kRefused = 3;  // the device refused the command (--wait)

const std::map<std::string, msg::CommandKind>& kinds() {
  static const std::map<std::string, msg::CommandKind> k{
      {"start", msg::COMMAND_START_SESSION},
      {"pause", msg::COMMAND_PAUSE},
      {"resume", msg::COMMAND_RESUME},
      {"stop", msg::COMMAND_STOP_SESSION},
      {"protective-stop", msg::COMMAND_PROTECTIVE_STOP},
      {"estop", msg::COMMAND_EMERGENCY_STOP},
      {"rearm", msg::COMMAND_REARM},
      {"accept-calibration", msg::COMMAND_ACCEPT_CALIBRATION},
      {"rollback-calibration", msg::COMMAND_ROLLBACK_CALIBRATION},
      {"heartbeat", msg::COMMAND_HEARTBEAT},
  };
  return k;
}

}  // namespace

static int run_main(int argc, char** argv) {
  CLI::App app{"rehab-cmd: send an exercise command to a RehabLink device over DDS"};
  app.set_version_flag("--version", rehab::version::line("rehab-cmd"));
  rehab::cli::Style style(app, "rehab-cmd", rehab::log::Style::kTool,
                          "  1   no DeviceInfo, state or command reader of the device within --timeout-s\n"
                          "      (--wait: or the command's effect not seen within it)\n"
                          "  3   --wait: the device refused the command (its reason on stderr)\n"
                          "  69  DDS cannot be set up\n");
  bool json = false;
  bool wait_effect = false;
  app.require_subcommand(1);
  app.fallthrough();  // options of the tool may follow the subcommand
  std::string device_id;
  std::string profile = "rehab_local";
  std::string issuer = "operator";
  std::string session_id;
  int domain = 0;
  double timeout_s = 10.0;
  unsigned version = 0;
  style.device_id(app, device_id, "device to command", true);
  style.dds_profile(app, profile);
  style.dds_domain(app, domain, {"--domain"});
  style.json(app, json, "print what was sent as JSON (wait-state always prints JSON)");
  app.add_option("--timeout-s", timeout_s, "how long to wait for the device to match")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  app.add_option("--issuer", issuer, "who sends the command")->capture_default_str();
  app.add_flag("--wait", wait_effect,
               "start, stop, rearm, estop, protective-stop: wait (within --timeout-s) until the device's state shows "
               "the command's effect, or the device refuses it (exit 3)");

  for (const auto& [name, kind] : kinds()) {
    auto* sc = app.add_subcommand(name, "send COMMAND " + name);
    if (kind == msg::COMMAND_START_SESSION) sc->add_option("--session-id", session_id, "session id (default: the device chooses)");
    if (kind == msg::COMMAND_ACCEPT_CALIBRATION)
      sc->add_option("--version", version, "calibration version to apply")->required()->check(CLI::PositiveNumber);
  }
  auto* wait_state = app.add_subcommand("wait-state", "wait for the device's first DeviceState, print its mode and safety");
  if (auto rc = style.parse(argc, argv)) return *rc;
  msg::CommandKind kind = msg::COMMAND_NONE;
  for (const auto& [name, k] : kinds())
    if (app.got_subcommand(name)) kind = k;
  const bool waitable = kind == msg::COMMAND_START_SESSION || kind == msg::COMMAND_STOP_SESSION ||
                        kind == msg::COMMAND_REARM || kind == msg::COMMAND_EMERGENCY_STOP ||
                        kind == msg::COMMAND_PROTECTIVE_STOP;
  if (wait_effect && !waitable)
    return style.usage_error("--wait: only for start, stop, rearm, estop and protective-stop (the state shows "
                             "no effect of " + app.get_subcommands().front()->get_name() + ")");

  // Before any DDS traffic: a usage error costs no participant.
  if (auto ok = rehab::dds::partition::check_device_id(device_id); !ok) {
    return style.usage_error("--device-id: " + ok.error().message);
  }
  rehab::dds::ParticipantOptions po;
  po.profile = profile;
  po.domain_id = domain;
  po.name = "rehab-cmd";
  auto participant = rehab::dds::Participant::create(po);
  if (!participant) {
    rehab::log::error("%s", participant.error().message.c_str());
    return rehab::cli::kUnavailable;
  }
  const auto timeout = std::chrono::milliseconds(static_cast<long>(timeout_s * 1000.0));
  // The device's own partition (permissions model, docs/deployment.md section 2).
  const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_id)}};

  if (wait_state->parsed()) {
    auto reader = (*participant)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
    if (!reader) {
      rehab::log::error("%s", reader.error().message.c_str());
      return rehab::cli::kUnavailable;
    }
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      (*reader)->wait(100ms);
      bool found = false;
      (*reader)->take([&](const msg::DeviceState& s, const auto&) {
        if (found || s.device_id().to_string() != device_id) return;
        found = true;
        std::printf("{\"device_id\":\"%s\",\"sequence_number\":%llu,\"mode\":%d,\"safety\":%d}\n", device_id.c_str(),
                    static_cast<unsigned long long>(s.sequence_number()), static_cast<int>(s.mode()),
                    static_cast<int>(s.safety()));
      });
      if (found) return 0;
    }
    rehab::log::error("no state from device %s within %.1f s", device_id.c_str(), timeout_s);
    return 1;
  }

  auto writer = (*participant)->writer<msg::ExerciseCommandPubSubType>(rehab::dds::topic::kCommand, "command", own);
  if (!writer) {
    rehab::log::error("%s", writer.error().message.c_str());
    return rehab::cli::kUnavailable;
  }
  // The device's participant: the writer of its DeviceInfo. A restarted
  // device may briefly have two; the command goes to whichever matches.
  auto info = (*participant)->reader<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info", own);
  if (!info) {
    rehab::log::error("%s", info.error().message.c_str());
    return rehab::cli::kUnavailable;
  }
  const auto end = std::chrono::steady_clock::now() + timeout;
  std::vector<eprosima::fastrtps::rtps::GuidPrefix_t> device_participants;
  while (device_participants.empty() && std::chrono::steady_clock::now() < end) {
    (*info)->wait(100ms);
    (*info)->take([&](const msg::DeviceInfo& i, const rehab::dds::fdds::SampleInfo& si) {
      if (i.device_id().to_string() == device_id) device_participants.push_back(rehab::dds::participant_of(si));
    });
  }
  if (device_participants.empty()) {
    rehab::log::error("no DeviceInfo from %s within %.1f s (is rehab-device running?)",
                 device_id.c_str(), timeout_s);
    return 1;
  }
  // --wait: the device's state and its notices, read from before the send
  // (the notice is volatile to a reader that matches late).
  std::unique_ptr<rehab::dds::Reader<msg::DeviceStatePubSubType>> state;
  std::unique_ptr<rehab::dds::Reader<msg::FaultEventPubSubType>> notices;
  if (wait_effect) {
    auto st = (*participant)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
    auto no = (*participant)->reader<msg::FaultEventPubSubType>(rehab::dds::topic::kFault, "fault", own);
    if (!st || !no) {
      rehab::log::error("%s", (!st ? st.error() : no.error()).message.c_str());
      return rehab::cli::kUnavailable;
    }
    state = std::move(*st);
    notices = std::move(*no);
  }
  bool device_matched = false;
  while (!device_matched && std::chrono::steady_clock::now() < end) {
    for (const auto& p : device_participants) device_matched = device_matched || (*writer)->wait_matched_participant(p, 0ms);
    if (!device_matched) std::this_thread::sleep_for(20ms);
  }
  if (!device_matched) {
    rehab::log::error("device %s is known but its command reader did not match within %.1f s",
                 device_id.c_str(), timeout_s);
    return 1;
  }
  {
    // Other readers (the recorder keeps every command) get until discovery
    // settles: 1.5 s without a new match, within the timeout.
    const auto settle = std::chrono::milliseconds(1500);
    int last = (*writer)->matched();
    auto since = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() < end && std::chrono::steady_clock::now() - since < settle) {
      std::this_thread::sleep_for(50ms);
      const int now = (*writer)->matched();
      if (now != last) {
        last = now;
        since = std::chrono::steady_clock::now();
      }
    }
  }
  std::string session_before;  // --wait on start: the session the state showed before the send
  if (wait_effect) {
    while ((notices->matched() == 0 || state->matched() == 0) && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(20ms);
    if (notices->matched() == 0 || state->matched() == 0) {
      rehab::log::error("device %s: its state or notice writer did not match within %.1f s", device_id.c_str(), timeout_s);
      return 1;
    }
    state->take([&](const msg::DeviceState& s, const auto&) {
      if (s.device_id().to_string() == device_id) session_before = s.session_id().to_string();
    });
  }
  msg::ExerciseCommand c;
  c.kind(kind);
  c.device_id(device_id);
  c.command_sequence(static_cast<unsigned long long>(rehab::utc_ns()));  // monotonic enough across invocations
  c.timestamp().utc_ns(rehab::utc_ns());
  c.timestamp().mono_ns(rehab::mono_ns());
  c.issuer(issuer.substr(0, 31));
  c.session_id(session_id.substr(0, 63));
  c.calibration_version(version);
  if (!(*writer)->write(c)) {
    rehab::log::error("the command could not be written");
    return rehab::cli::kUnavailable;
  }
  const std::string sent = app.get_subcommands().front()->get_name();
  if (wait_effect) {
    const std::string mine = "(#" + std::to_string(c.command_sequence()) + ") refused";
    auto effect = [&](const msg::DeviceState& s) {
      const std::string sid = s.session_id().to_string();
      switch (kind) {
        case msg::COMMAND_START_SESSION:
          return !sid.empty() && (session_id.empty() ? sid != session_before : sid == session_id);
        case msg::COMMAND_STOP_SESSION: return sid.empty();
        case msg::COMMAND_REARM: return s.safety() == msg::SAFETY_OK || s.safety() == msg::SAFETY_WARNING;
        case msg::COMMAND_EMERGENCY_STOP: return s.safety() == msg::SAFETY_EMERGENCY_STOP;
        case msg::COMMAND_PROTECTIVE_STOP:
          return s.safety() == msg::SAFETY_PROTECTIVE_STOP || s.safety() == msg::SAFETY_EMERGENCY_STOP;
        default: return false;
      }
    };
    std::string refusal;
    std::string seen_session;
    bool done = false;
    while (!done && refusal.empty() && std::chrono::steady_clock::now() < end) {
      (void)notices->wait(20ms);
      notices->take([&](const msg::FaultEvent& f, const auto&) {
        const std::string m = f.message().to_string();
        if (f.code() == msg::FAULT_NONE && m.find(mine) != std::string::npos) refusal = m;
      });
      state->take([&](const msg::DeviceState& s, const auto&) {
        if (done || s.device_id().to_string() != device_id || !effect(s)) return;
        done = true;
        seen_session = s.session_id().to_string();
      });
    }
    if (!refusal.empty()) {
      rehab::log::error("device %s refused %s: %s", device_id.c_str(), sent.c_str(), refusal.c_str());
      return kRefused;
    }
    if (!done) {
      rehab::log::error("device %s: no effect of %s in its state within %.1f s", device_id.c_str(), sent.c_str(),
                        timeout_s);
      return 1;
    }
    if (json) {
      std::string sid;  // a session id is any string a sender chose: escaped
      for (const unsigned char ch : seen_session) {
        if (ch == '"' || ch == '\\') sid += '\\';
        if (ch >= 0x20) sid += static_cast<char>(ch);
      }
      std::printf("{\"sent\":\"%s\",\"device_id\":\"%s\",\"effect\":true,\"session_id\":\"%s\"}\n", sent.c_str(),
                  device_id.c_str(), sid.c_str());
    } else
      std::printf("%s on %s%s\n", sent.c_str(), device_id.c_str(),
                  seen_session.empty() ? ": done" : (": session " + seen_session).c_str());
    return 0;
  }
  // Give reliable delivery time before the participant goes away.
  std::this_thread::sleep_for(300ms);
  if (json)
    std::printf("{\"sent\":\"%s\",\"device_id\":\"%s\"}\n", sent.c_str(), device_id.c_str());  // both [a-z0-9_-]
  else
    std::printf("sent %s to %s\n", sent.c_str(), device_id.c_str());
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-cmd", [&] { return run_main(argc, argv); });
}
