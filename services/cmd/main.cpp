// rehab-cmd: send one exercise command to a device over DDS and, optionally,
// wait for the device to show its effect. For operators, the demo and tests.
//
//   rehab-cmd --device-id ID start|pause|resume|stop|protective-stop|estop|rearm
//   rehab-cmd --device-id ID accept-calibration --version N
//   rehab-cmd --device-id ID rollback-calibration
//   rehab-cmd --device-id ID wait-state --timeout-s S        (first DeviceState)
//
// A command goes out once the device's own command reader has matched
// (commands are volatile: one written before that match is lost, which is
// what a secure handshake slower than the recorder's made happen). The
// device's participant is told by its state: the writer of a DeviceState
// keyed by the device in its partition. A device that publishes no state
// within the timeout gets the command once any reader matched (as before),
// with a warning. The tool then waits until every matched reader
// acknowledged the command.
//
// Exit codes: 0 sent and acknowledged; 1 no device matched, or the command
// was not acknowledged, within the timeout; 2 usage or DDS set-up error.
#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <map>
#include <optional>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>

#include "device/core/clock.hpp"
#include "devicePubSubTypes.h"
#include "services/dds/dds.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = rehab::msg;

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

// The participant part (GUID prefix, 12 bytes) of an endpoint's handle.
using ParticipantKey = std::array<unsigned char, 12>;
ParticipantKey participant_of(const eprosima::fastrtps::rtps::InstanceHandle_t& h) {
  ParticipantKey k{};
  std::memcpy(k.data(), h.value, k.size());
  return k;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rehab-cmd: send an exercise command to a RehabLink device over DDS"};
  app.require_subcommand(1);
  app.fallthrough();  // options of the tool may follow the subcommand
  std::string device_id;
  std::string profile = "rehab_local";
  std::string issuer = "operator";
  std::string session_id;
  int domain = 0;
  double timeout_s = 10.0;
  unsigned version = 0;
  app.add_option("--device-id", device_id, "device to command")->required()->check([](const std::string& s) {
    return s.empty() || s.size() > 31 ? std::string("device id must have 1..31 characters") : std::string();
  });
  app.add_option("--dds-profile", profile, "DDS participant profile")->capture_default_str();
  app.add_option("--domain", domain, "DDS domain id")->check(CLI::Range(0, 232))->capture_default_str();
  app.add_option("--timeout-s", timeout_s, "how long to wait for the device to match")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  app.add_option("--issuer", issuer, "who sends the command")->capture_default_str();

  for (const auto& [name, kind] : kinds()) {
    auto* sc = app.add_subcommand(name, "send COMMAND " + name);
    if (kind == msg::COMMAND_START_SESSION) sc->add_option("--session-id", session_id, "session id (default: the device chooses)");
    if (kind == msg::COMMAND_ACCEPT_CALIBRATION)
      sc->add_option("--version", version, "calibration version to apply")->required()->check(CLI::PositiveNumber);
  }
  auto* wait_state = app.add_subcommand("wait-state", "wait for the device's first DeviceState, print its mode and safety");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help is success; every usage error exits 2
  }

  rehab::dds::ParticipantOptions po;
  po.profile = profile;
  po.domain_id = domain;
  po.name = "rehab-cmd";
  auto participant = rehab::dds::Participant::create(po);
  if (!participant) {
    std::fprintf(stderr, "rehab-cmd: %s\n", participant.error().message.c_str());
    return 2;
  }
  const auto timeout = std::chrono::milliseconds(static_cast<long>(timeout_s * 1000.0));
  if (auto ok = rehab::dds::partition::check_device_id(device_id); !ok) {
    std::fprintf(stderr, "rehab-cmd: --device-id: %s\n", ok.error().message.c_str());
    return 2;
  }
  // The device's own partition (permissions model, docs/deployment.md section 2).
  const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_id)}};

  if (wait_state->parsed()) {
    auto reader = (*participant)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
    if (!reader) {
      std::fprintf(stderr, "rehab-cmd: %s\n", reader.error().message.c_str());
      return 2;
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
    std::fprintf(stderr, "rehab-cmd: no state from device %s within %.1f s\n", device_id.c_str(), timeout_s);
    return 1;
  }

  auto writer = (*participant)->writer<msg::ExerciseCommandPubSubType>(rehab::dds::topic::kCommand, "command", own);
  if (!writer) {
    std::fprintf(stderr, "rehab-cmd: %s\n", writer.error().message.c_str());
    return 2;
  }
  // Commands are volatile (never replayed to a late joiner): wait until the
  // device's own reader matched (see the header), then until discovery
  // settles (the recorder also reads commands).
  auto state = (*participant)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
  if (!state) {
    std::fprintf(stderr, "rehab-cmd: %s\n", state.error().message.c_str());
    return 2;
  }
  std::optional<ParticipantKey> device;
  auto device_reader_matched = [&] {
    (*state)->take([&](const msg::DeviceState& s, const rehab::dds::fdds::SampleInfo& info) {
      if (!device && s.device_id().to_string() == device_id) device = participant_of(info.publication_handle);
    });
    if (!device) return false;
    std::vector<eprosima::fastrtps::rtps::InstanceHandle_t> readers;
    (*writer)->native()->get_matched_subscriptions(readers);
    return std::any_of(readers.begin(), readers.end(),
                       [&](const auto& h) { return participant_of(h) == *device; });
  };
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end && !device_reader_matched()) std::this_thread::sleep_for(20ms);
  if (!device_reader_matched()) {
    if ((*writer)->matched() == 0) {
      std::fprintf(stderr, "rehab-cmd: no device reader matched within %.1f s (is rehab-device running?)\n", timeout_s);
      return 1;
    }
    std::fprintf(stderr, "rehab-cmd: warning: %s published no state within %.1f s; sending to the %d matched "
                 "reader(s) without knowing the device's is among them\n", device_id.c_str(), timeout_s,
                 (*writer)->matched());
  }
  {
    const auto settle = std::chrono::milliseconds(500);
    const auto settle_end = std::chrono::steady_clock::now() + std::chrono::milliseconds(1500);
    int last = (*writer)->matched();
    auto since = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() < settle_end && std::chrono::steady_clock::now() - since < settle) {
      std::this_thread::sleep_for(50ms);
      const int now = (*writer)->matched();
      if (now != last) {
        last = now;
        since = std::chrono::steady_clock::now();
      }
    }
  }
  msg::ExerciseCommand c;
  for (const auto& [name, kind] : kinds()) {
    if (!app.got_subcommand(name)) continue;
    c.kind(kind);
  }
  c.device_id(device_id);
  c.command_sequence(static_cast<unsigned long long>(rehab::utc_ns()));  // monotonic enough across invocations
  c.timestamp().utc_ns(rehab::utc_ns());
  c.timestamp().mono_ns(rehab::mono_ns());
  c.issuer(issuer.substr(0, 31));
  c.session_id(session_id.substr(0, 63));
  c.calibration_version(version);
  if (!(*writer)->write(c)) {
    std::fprintf(stderr, "rehab-cmd: the command could not be written\n");
    return 2;
  }
  // Reliable delivery before the participant goes away.
  const auto ack_wait = eprosima::fastrtps::Duration_t(static_cast<std::int32_t>(timeout_s),
                                                       static_cast<std::uint32_t>((timeout_s - static_cast<double>(static_cast<std::int32_t>(timeout_s))) * 1e9));
  if ((*writer)->native()->wait_for_acknowledgments(ack_wait) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "rehab-cmd: %s was written but not acknowledged by every matched reader within %.1f s\n",
                 app.get_subcommands().front()->get_name().c_str(), timeout_s);
    return 1;
  }
  std::printf("sent %s to %s\n", app.get_subcommands().front()->get_name().c_str(), device_id.c_str());
  return 0;
}
