// rehab-cal-request: sends one CalibrationRequest to rehab-calibrate serve
// and waits for its CalibrationResult. For the fault tests (test_kill9.sh)
// and operators; the device applies a result only on
// `rehab-cmd accept-calibration --version N`.
//
//   rehab-cal-request --device-id ID --request-id R [--model spindle|ulrr]
//       [--capture-s S] [--excitation] [--no-wait] [--timeout-s T] [--dds-profile P]
//
// Prints the result as one JSON line:
//   {"device_id":..,"request_id":..,"status":"succeeded|failed|refused","version":N,"message":..,"samples":N}
// Exit codes: 0 result received (any status) or, with --no-wait, request
// sent; 1 no calibration service matched or no result within the timeout;
// 2 usage or DDS set-up error.
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "idl/contract/ids.hpp"
#include "device/core/clock.hpp"
#include "rehab/msg/calibrationPubSubTypes.h"
#include "device/dds/dds.hpp"

namespace {
namespace msg = rehab::msg;
using namespace std::chrono_literals;

const char* status_name(msg::CalibrationStatus s) {
  switch (s) {
    case msg::CALIBRATION_SUCCEEDED: return "succeeded";
    case msg::CALIBRATION_FAILED: return "failed";
    case msg::CALIBRATION_REFUSED: return "refused";
  }
  return "unknown";
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rehab-cal-request: request a calibration from rehab-calibrate serve and wait for the result"};
  std::string device_id, request_id, model = "spindle", profile = "rehab_local";
  double capture_s = 10.0, timeout_s = 60.0;
  bool excitation = false, no_wait = false;
  app.add_option("--device-id", device_id, "device to calibrate")->required()->check([](const std::string& s) {
    return rehab::contract::id_length_ok(s, rehab::contract::kDeviceIdMaxLength)
               ? std::string()
               : "device id must have 1.." + std::to_string(rehab::contract::kDeviceIdMaxLength) + " characters";
  });
  app.add_option("--request-id", request_id, "request id (matches the result)")->required()->check(
      [](const std::string& s) {
        return s.empty() || s.size() > 63 ? std::string("request id must have 1..63 characters") : std::string();
      });
  app.add_option("--model", model, "device model")->check(CLI::IsMember({"spindle", "ulrr"}))->capture_default_str();
  app.add_option("--capture-s", capture_s, "capture duration [s]")->check(CLI::Range(1.0, 600.0))->capture_default_str();
  app.add_flag("--excitation", excitation, "let the service drive the device through its excitation blocks");
  app.add_flag("--no-wait", no_wait, "send the request and exit without waiting for the result");
  app.add_option("--timeout-s", timeout_s, "how long to wait for the service and the result [s]")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  app.add_option("--dds-profile", profile, "DDS participant profile")->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }

  rehab::dds::ParticipantOptions po;
  po.profile = profile;
  po.name = "rehab-cal-request";
  auto p = rehab::dds::Participant::create(po);
  if (!p) {
    std::fprintf(stderr, "rehab-cal-request: %s\n", p.error().message.c_str());
    return 2;
  }
  // In the device's partition, as the clinic sends requests (docs/deployment.md section 2).
  if (auto ok = rehab::dds::partition::check_device_id(device_id); !ok) {
    std::fprintf(stderr, "rehab-cal-request: --device-id: %s\n", ok.error().message.c_str());
    return 2;
  }
  const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_id)}};
  auto w = (*p)->writer<msg::CalibrationRequestPubSubType>(rehab::dds::topic::kCalibrationRequest,
                                                           "calibration_request", own);
  auto r = (*p)->reader<msg::CalibrationResultPubSubType>(rehab::dds::topic::kCalibrationResult,
                                                          "calibration_result", own);
  if (!w || !r) {
    std::fprintf(stderr, "rehab-cal-request: %s\n", (!w ? w.error() : r.error()).message.c_str());
    return 2;
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1e3));
  const auto left = [&] {
    return std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
  };
  // Requests are volatile: a request written before the service's reader matched is lost.
  if (!(*w)->wait_matched(1, left())) {
    std::fprintf(stderr, "rehab-cal-request: no calibration service matched within %.1f s (is rehab-calibrate serve running?)\n",
                 timeout_s);
    return 1;
  }
  std::this_thread::sleep_for(300ms);  // the service's other endpoints match a moment later
  msg::CalibrationRequest q;
  q.device_id(device_id);
  q.request_id(request_id);
  q.timestamp().utc_ns(rehab::utc_ns());
  q.timestamp().mono_ns(rehab::mono_ns());
  q.requested_by("rehab-cal-request");
  q.model(model == "ulrr" ? msg::DEVICE_MODEL_ULRR : msg::DEVICE_MODEL_SPINDLE);
  q.capture_duration_s(capture_s);
  q.run_excitation(excitation);
  if (!(*w)->write(q)) {
    std::fprintf(stderr, "rehab-cal-request: the request could not be written\n");
    return 2;
  }
  if (no_wait) {
    std::this_thread::sleep_for(300ms);  // reliable delivery before the participant goes away
    std::printf("sent %s for %s\n", request_id.c_str(), device_id.c_str());
    return 0;
  }
  while (left().count() > 0) {
    (*r)->wait(std::min<std::chrono::nanoseconds>(200ms, left()));
    bool found = false;
    (*r)->take([&](const msg::CalibrationResult& res, const auto&) {
      if (found || res.device_id().to_string() != device_id || res.request_id().to_string() != request_id) return;
      found = true;
      nlohmann::json j = {{"device_id", device_id},
                          {"request_id", request_id},
                          {"status", status_name(res.status())},
                          {"version", res.calibration_version()},
                          {"message", res.message().to_string()},
                          {"samples", res.samples()}};
      std::printf("%s\n", j.dump().c_str());
    });
    if (found) return 0;
  }
  std::fprintf(stderr, "rehab-cal-request: no result for %s within %.1f s\n", request_id.c_str(), timeout_s);
  return 1;
}
