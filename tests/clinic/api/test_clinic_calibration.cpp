// A device's calibration through the JSON API, with the DDS link played by
// the test (what Calibrations hands the link, and what the link reports
// back): start, progress, result with offsets, standard deviations and the
// post-fit residual in display units, accept -> the accept command -> the
// device applies it (DeviceInfo's version) or refuses it (its notice);
// reject; every step audited; bad input, wrong states, the device rule.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

#include "clinic/api/api.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "tests/clinic/api/api_request.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::clinic {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

class Calibration : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = rx::SqliteClinicStore::open(dir_.file("clinic.db"));
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] { return now_; });
    router_ = std::make_unique<ApiRouter>(*core_);
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
    admin_ = login("admin", "admin password 1");
    for (const char* t : {"alice", "bob"})
      ASSERT_EQ(call("POST", "/api/therapists", {{"id", t}, {"password", std::string(t) + " password 1"}}, admin_).status,
                201);
    alice_ = login("alice", "alice password 1");
    bob_ = login("bob", "bob password 1");
    ASSERT_EQ(call("POST", "/api/patients", {{"id", "P-A"}, {"alias", "left"}}, alice_).status, 201);
    for (const char* d : {"ulrr-1", "ulrr-2"})
      ASSERT_EQ(call("POST", "/api/devices", {{"id", d}, {"model", "ulrr"}}, admin_).status, 201);
    ASSERT_EQ(call("POST", "/api/devices/ulrr-1/assign", {{"patient_id", "P-A"}}, alice_).status, 200);
    online("ulrr-1");
    online("ulrr-2");
    core_->calibrations().set_link(true);
  }
  void online(const std::string& id, const std::string& session = "") {
    LiveState s;
    s.received_utc_ns = now_;
    s.sequence = 1;
    s.session_id = session;
    core_->fleet().on_device_state(id, s);
  }
  HttpResponse call(const std::string& method, const std::string& path, const json& b = nullptr,
                    const std::string& token = "") {
    return router_->handle(rehab::clinic::testing::api_request(method, path, b, token));
  }
  static json body(const HttpResponse& r) { return json::parse(r.body); }
  static std::string message(const HttpResponse& r) { return body(r)["error"]["message"].get<std::string>(); }
  std::string login(const std::string& u, const std::string& p) {
    auto r = call("POST", "/api/login", {{"user", u}, {"password", p}});
    return r.status == 200 ? body(r)["token"].get<std::string>() : "";
  }
  std::vector<std::string> actions(const std::string& device) {
    std::vector<std::string> out;
    const json e = body(call("GET", "/api/audit?entity_type=device&entity_id=" + device, nullptr, admin_))["entries"];
    for (auto it = e.rbegin(); it != e.rend(); ++it) {  // oldest first
      const std::string a = (*it)["action"];
      if (a.rfind("calibration.", 0) == 0) out.push_back(a);
    }
    return out;
  }
  // Starts a calibration of ulrr-1 as alice and plays the service up to a
  // succeeded result; returns the request id.
  std::string calibrated(double duration_s = 2.0) {
    auto r = call("POST", "/api/devices/ulrr-1/calibration", {{"capture_duration_s", duration_s}}, alice_);
    EXPECT_EQ(r.status, 201) << r.body;
    const std::string id = body(r)["request_id"];
    auto out = core_->calibrations().take_outgoing();
    EXPECT_EQ(out.size(), 1u);
    if (out.size() == 1) core_->calibrations().on_sent(out[0]);
    CalibrationResultView res;
    res.request_id = id;
    res.version = 3;
    res.status = contract::CalibrationStatus::kSucceeded;
    res.offsets_si = {1.2 * kPi / 180, -0.8 * kPi / 180, 0.003};
    res.offsets_stddev_si = {0.014 * kPi / 180, 0.015 * kPi / 180, 0.000016};
    res.rms_before_si = {1.18 * kPi / 180, 0.83 * kPi / 180, 0.003};
    res.rms_after_si = {0.13 * kPi / 180, 0.14 * kPi / 180, 0.0005};
    res.samples = 700;
    core_->calibrations().on_result("ulrr-1", res);
    return id;
  }

  rehab::testing::TempDir dir_{"rehab-clinic-calibration"};
  std::int64_t now_ = 1'741'000'000'000'000'000;  // 2025-03-03
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::string admin_, alice_, bob_;
};

TEST_F(Calibration, StartedShowsProgressThenTheResultAndIsAppliedOnAccept) {
  auto r = call("POST", "/api/devices/ulrr-1/calibration", {{"capture_duration_s", 2.5}, {"run_excitation", true}},
                alice_);
  ASSERT_EQ(r.status, 201) << r.body;
  const json started = body(r);
  const std::string id = started["request_id"];
  EXPECT_THAT(id, ::testing::StartsWith("CAL-"));
  EXPECT_EQ(started["state"], "sending");
  EXPECT_EQ(started["requested_by"], "therapist:alice");
  EXPECT_EQ(started["capture_duration_s"], 2.5);

  // What the link is to write: the request, with the device's model.
  auto out = core_->calibrations().take_outgoing();
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].kind, CalibrationOutgoing::Kind::kRequest);
  EXPECT_EQ(out[0].device_id, "ulrr-1");
  EXPECT_EQ(out[0].request_id, id);
  EXPECT_EQ(out[0].model, contract::DeviceModel::kUlrr);
  EXPECT_EQ(out[0].params.capture_duration_s, 2.5);
  EXPECT_TRUE(out[0].params.run_excitation);
  EXPECT_TRUE(core_->calibrations().take_outgoing().empty());
  core_->calibrations().on_sent(out[0]);
  EXPECT_EQ(body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_))["state"], "requested");

  // The service's progress.
  CalibrationProgressView p;
  p.request_id = id;
  p.phase = contract::CalibrationPhase::kCapturing;
  p.seconds_captured = 1.25;
  p.seconds_needed = 2.5;
  p.excitation_running = true;
  p.device_samples = 125;
  p.mocap_samples = 120;
  core_->calibrations().on_progress("ulrr-1", p);
  json g = body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_));
  EXPECT_EQ(g["state"], "capturing");
  EXPECT_TRUE(g["running"]);
  EXPECT_EQ(g["progress"]["seconds_captured"], 1.25);
  EXPECT_EQ(g["progress"]["seconds_needed"], 2.5);
  EXPECT_TRUE(g["progress"]["excitation_running"]);
  EXPECT_EQ(g["progress"]["device_samples"], 125);
  // One running at a time.
  r = call("POST", "/api/devices/ulrr-1/calibration", json::object(), alice_);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(message(r), HasSubstr(id + " of device ulrr-1 is capturing"));
  // Not acceptable before its result.
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), alice_).status, 409);

  // The result: offsets, standard deviations and residual, SI and shown (deg, mm).
  CalibrationResultView res;
  res.request_id = id;
  res.version = 4;
  res.status = contract::CalibrationStatus::kSucceeded;
  res.offsets_si = {1.2 * kPi / 180, -0.8 * kPi / 180, 0.003};
  res.offsets_stddev_si = {0.014 * kPi / 180, 0.015 * kPi / 180, 0.000016};
  res.rms_after_si = {0.13 * kPi / 180, 0.14 * kPi / 180, 0.0005};
  CalibrationProgressView done;
  done.request_id = id;
  done.phase = contract::CalibrationPhase::kDone;
  core_->calibrations().on_progress("ulrr-1", done);
  core_->calibrations().on_result("ulrr-1", res);
  core_->calibrations().on_result("ulrr-1", res);  // transient-local again after a reconnect: once
  g = body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_));
  EXPECT_EQ(g["state"], "succeeded");
  EXPECT_FALSE(g["running"]);
  EXPECT_EQ(g["result"]["version"], 4);
  EXPECT_EQ(g["result"]["status"], "succeeded");
  EXPECT_NEAR(g["result"]["offsets"][0].get<double>(), 1.2, 1e-9);
  EXPECT_NEAR(g["result"]["offsets"][2].get<double>(), 3.0, 1e-9);  // the ULRR lift in mm
  EXPECT_NEAR(g["result"]["offsets_stddev"][1].get<double>(), 0.015, 1e-9);
  EXPECT_NEAR(g["result"]["rms_after"][2].get<double>(), 0.5, 1e-9);
  EXPECT_EQ(g["axes"][2]["unit"], "mm");
  // The capture's counts stay shown after the service's DONE (which has none).
  EXPECT_EQ(g["progress"]["phase"], "done");
  EXPECT_EQ(g["progress"]["seconds_captured"], 1.25);
  EXPECT_EQ(g["progress"]["device_samples"], 125);

  // Accepted: the link is handed the accept command of that version.
  r = call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(body(r)["state"], "accepted");
  EXPECT_EQ(body(r)["decided_by"], "therapist:alice");
  out = core_->calibrations().take_outgoing();
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].kind, CalibrationOutgoing::Kind::kAccept);
  EXPECT_EQ(out[0].version, 4u);
  // Another version in a DeviceInfo is not this one.
  core_->calibrations().on_device_calibration("ulrr-1", 3);
  EXPECT_EQ(body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_))["state"], "accepted");
  core_->calibrations().on_device_calibration("ulrr-1", 4);
  EXPECT_EQ(body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_))["state"], "applied");
  EXPECT_EQ(actions("ulrr-1"), (std::vector<std::string>{"calibration.request", "calibration.result",
                                                         "calibration.accept", "calibration.applied"}));
  // The therapist reads the steps they made.
  const json mine = body(call("GET", "/api/audit?actor=therapist:alice", nullptr, alice_))["entries"];
  std::set<std::string> seen;
  for (const auto& e : mine) seen.insert(e["action"].get<std::string>());
  EXPECT_TRUE(seen.count("calibration.request") && seen.count("calibration.accept")) << mine.dump();
}

TEST_F(Calibration, TheDevicesRefusalIsShownWithItsReasonAndMayBeRetried) {
  const std::string id = calibrated();
  ASSERT_EQ(call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), alice_).status, 200);
  (void)core_->calibrations().take_outgoing();
  // Notices of other versions and other kinds are not this refusal.
  core_->calibrations().on_device_notice("ulrr-1", "calibration version 2 refused: old");
  core_->calibrations().on_device_notice("ulrr-1", "CAN bus error passive");
  EXPECT_EQ(body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_))["state"], "accepted");
  core_->calibrations().on_device_notice("ulrr-1",
                                         "calibration version 3 refused: the device is moving (stop the exercise first)");
  json g = body(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_));
  EXPECT_EQ(g["state"], "device_refused");
  EXPECT_EQ(g["reason"], "the device is moving (stop the exercise first)");
  EXPECT_EQ(actions("ulrr-1").back(), "calibration.refused");
  // Once the device is quiet the therapist may accept again.
  auto r = call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), alice_);
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(core_->calibrations().take_outgoing().size(), 1u);
}

TEST_F(Calibration, ARejectedResultIsNotSentAndCannotBeAcceptedAfterwards) {
  const std::string id = calibrated();
  auto r = call("POST", "/api/devices/ulrr-1/calibration/" + id + "/reject", {{"reason", "mocap markers loose"}}, alice_);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(body(r)["state"], "rejected");
  EXPECT_EQ(body(r)["reason"], "mocap markers loose");
  EXPECT_TRUE(core_->calibrations().take_outgoing().empty());
  r = call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), alice_);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(message(r), HasSubstr("is rejected"));
  EXPECT_EQ(actions("ulrr-1").back(), "calibration.reject");
  // A new calibration may start after a decision.
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration", json::object(), alice_).status, 201);
}

TEST_F(Calibration, BadRequestsAndStatesAreRefusedNamingWhy) {
  for (const json& b : {json{{"capture_duration_s", 0.5}}, json{{"capture_duration_s", 601}},
                        json{{"capture_duration_s", "20"}}, json{{"run_excitation", 1}}, json{{"duration", 5}}}) {
    auto r = call("POST", "/api/devices/ulrr-1/calibration", b, alice_);
    EXPECT_EQ(r.status, 400) << b.dump() << " " << r.body;
  }
  EXPECT_THAT(message(call("POST", "/api/devices/ulrr-1/calibration", {{"capture_duration_s", 0.5}}, alice_)),
              HasSubstr("capture_duration_s must lie in [1, 600] s"));
  EXPECT_EQ(call("GET", "/api/devices/ulrr-1/calibration", nullptr, alice_).status, 404);  // none yet
  // Offline, in a session, no DDS link.
  now_ += 10'000'000'000;
  auto r = call("POST", "/api/devices/ulrr-1/calibration", json::object(), alice_);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(message(r), HasSubstr("offline"));
  online("ulrr-1", "S-1");
  r = call("POST", "/api/devices/ulrr-1/calibration", json::object(), alice_);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(message(r), HasSubstr("in session S-1"));
  online("ulrr-1");
  core_->calibrations().set_link(false);
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration", json::object(), alice_).status, 503);
  core_->calibrations().set_link(true);
  // Another request id than the latest: 404 naming the latest.
  const std::string id = calibrated();
  r = call("POST", "/api/devices/ulrr-1/calibration/CAL-OTHER/accept", json::object(), alice_);
  EXPECT_EQ(r.status, 404);
  EXPECT_THAT(message(r), HasSubstr("that is " + id));
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", {{"force", true}}, alice_).status, 400);
  EXPECT_TRUE(core_->calibrations().take_outgoing().empty());
}

TEST_F(Calibration, ARequestNoServiceTakesIsUndeliveredAndAnotherMayStart) {
  auto r = call("POST", "/api/devices/ulrr-2/calibration", {{"capture_duration_s", 1}}, bob_);
  ASSERT_EQ(r.status, 201) << r.body;
  auto out = core_->calibrations().take_outgoing();
  ASSERT_EQ(out.size(), 1u);
  core_->calibrations().on_undelivered(out[0], "no calibration service is reachable for ulrr-2");
  json g = body(call("GET", "/api/devices/ulrr-2/calibration", nullptr, bob_));
  EXPECT_EQ(g["state"], "undelivered");
  EXPECT_THAT(g["reason"].get<std::string>(), HasSubstr("no calibration service"));
  EXPECT_EQ(actions("ulrr-2"), (std::vector<std::string>{"calibration.request", "calibration.undelivered"}));
  EXPECT_EQ(call("POST", "/api/devices/ulrr-2/calibration", json::object(), bob_).status, 201);
}

TEST_F(Calibration, ATherapistCalibratesOnlyDevicesTheyMaySee) {
  // ulrr-1 is assigned to alice's patient: bob gets the 404 of a missing device, audited.
  auto r = call("POST", "/api/devices/ulrr-1/calibration", json::object(), bob_);
  EXPECT_EQ(r.status, 404);
  EXPECT_EQ(call("POST", "/api/devices/no-such/calibration", json::object(), bob_).status, 404);
  const std::string id = calibrated();
  EXPECT_EQ(call("GET", "/api/devices/ulrr-1/calibration", nullptr, bob_).status, 404);
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration/" + id + "/accept", json::object(), bob_).status, 404);
  EXPECT_EQ(call("POST", "/api/devices/ulrr-1/calibration/" + id + "/reject", json::object(), bob_).status, 404);
  const json denied = body(call("GET", "/api/audit?actor=therapist:bob", nullptr, admin_))["entries"];
  std::set<std::string> what;
  for (const auto& e : denied)
    if (e["action"] == "access.denied") what.insert(e["detail"]["action"].get<std::string>());
  EXPECT_TRUE(what.count("calibration.request") && what.count("calibration.read") && what.count("calibration.accept"))
      << denied.dump();
  // A result is still alice's to decide; no login, no calibration.
  EXPECT_EQ(call("GET", "/api/devices/ulrr-1/calibration").status, 401);
}

}  // namespace
}  // namespace rehab::clinic
