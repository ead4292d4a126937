// rehab-clinic over DDS (run inside deploy/netns-exec): late-joining devices
// receive and acknowledge the active prescription; a rejected version leaves
// the previous one in force (and on the topic); a restart loses nothing;
// heartbeats flow; session summaries feed adherence; a device's live status
// comes from its low-rate DeviceStatus, a fault with the sample that
// changed it, and the clinic reads no full-rate state.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "clinic/prescription/sqlite_store.hpp"
#include "device/core/clock.hpp"
#include "clinic/api/api.hpp"
#include "clinic/dds/dds_link.hpp"
#include "clinic/dds/idl_convert.hpp"
#include "rehab/msg/state_batchPubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "tests/clinic/dds/fake_device.hpp"
#include "tests/services/process.hpp"

namespace rehab::clinic {
namespace {

namespace fs = std::filesystem;
using testing::FakeDevice;
using namespace std::chrono_literals;

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_TEST_SOURCE_DIR;
}
std::string read(const std::string& rel) {
  std::ifstream f(source_dir() + "/" + rel);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

bool eventually(const std::function<bool()>& pred, std::chrono::milliseconds timeout = 15s) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return pred();
}

class ClinicDds : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-clinic-dds-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "clinic.db").string();
    start_clinic();
    local_.local_user = "test";
    ASSERT_TRUE(core_->directory().add_patient(local_, {"P-1", "test patient", "", std::nullopt}));
    ASSERT_TRUE(core_->directory().register_device(local_, "ulrr-t1", rx::DeviceModel::kUlrr, "SN"));
  }
  void TearDown() override {
    link_.reset();
    core_.reset();
    fs::remove_all(dir_);
  }
  void start_clinic(std::chrono::milliseconds reconcile_period = 200ms,
                    std::chrono::milliseconds device_silence = std::chrono::milliseconds(5000)) {
    auto store = rx::SqliteClinicStore::open(db_);
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o);
    DdsLinkOptions lo;
    lo.reconcile_period = reconcile_period;
    lo.device_silence = device_silence;
    lo.device_recovery_max = std::max(device_silence, std::chrono::milliseconds(2000));
    auto l = DdsLink::start(*core_, lo);
    ASSERT_TRUE(l) << l.error().message;
    link_ = std::move(*l);
  }
  void stop_clinic() {
    link_.reset();
    core_.reset();
  }
  rx::PrescriptionVersion prescribe(const std::string& notes = "", std::optional<std::uint32_t> base = std::nullopt) {
    PrescribeRequest r;
    r.patient_id = "P-1";
    r.device_id = "ulrr-t1";
    r.base_version = base;
    std::string text = read("deploy/clinic/plans/ulrr-short.json");
    auto doc = nlohmann::json::parse(text);
    if (!notes.empty()) doc["notes"] = notes;
    r.plan = doc;
    auto v = core_->prescriptions().prescribe(local_, r);
    EXPECT_TRUE(v) << (v ? "" : v.error().error.message);
    return v ? *v : rx::PrescriptionVersion{};
  }
  rx::Delivery delivery(const std::string& id, std::uint32_t v) {
    auto p = core_->prescriptions().prescription(local_, id, v);
    return p ? p->delivery : rx::Delivery::kPending;
  }

  fs::path dir_;
  std::string db_;
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<DdsLink> link_;
  Principal local_;
};

TEST_F(ClinicDds, DeviceStartingAfterIssueReceivesAndAcknowledges) {
  const auto v1 = prescribe();
  ASSERT_EQ(v1.version, 1u);
  // Published before any device exists (transient-local keeps it).
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 1) == rx::Delivery::kPublished; }, 5s));
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev) << dev.error().message;
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force().has_value(); })) << "the late device never got it";
  EXPECT_EQ((*dev)->in_force()->id, v1.id);
  EXPECT_EQ((*dev)->in_force()->version, 1u);
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 1) == rx::Delivery::kAccepted; }));
  // Its DeviceInfo refreshed the record and it is online.
  ASSERT_TRUE(eventually([&] {
    auto d = core_->fleet().device(local_, "ulrr-t1");
    return d && d->online && d->device.report.has_value();
  }));
  auto d = core_->fleet().device(local_, "ulrr-t1");
  EXPECT_EQ(d->device.report->calibration_version, 1u);
  ASSERT_TRUE(d->in_force);
  EXPECT_EQ(d->in_force->version, 1u);
  EXPECT_GT(link_->stats().heartbeats, 0u);
}

// The device's prescription writer exists (and matches) once the device has
// announced itself, before any prescription: the first one is then not held
// up by endpoint matching (seconds per endpoint with DDS-Security over TCP).
TEST_F(ClinicDds, AnnouncedDeviceIsMatchedBeforeItsFirstPrescription) {
  EXPECT_EQ(link_->matched_devices(), 0);
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev) << dev.error().message;
  ASSERT_TRUE(eventually([&] { return link_->matched_devices() == 1; }))
      << "no prescription writer matched the announced device";
  EXPECT_EQ(link_->stats().prescriptions_written, 0u);
  EXPECT_FALSE((*dev)->in_force().has_value());
  const auto v1 = prescribe();
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force().has_value(); }));
  EXPECT_EQ((*dev)->in_force()->version, v1.version);
}

// A new version goes out because the core hands it to the link, not
// because the link rescans every device: with the periodic scan an hour
// away, both versions reach the device.
TEST_F(ClinicDds, ChangedPrescriptionIsPublishedWithoutARescan) {
  stop_clinic();
  start_clinic(std::chrono::hours(1));
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev) << dev.error().message;
  ASSERT_TRUE(eventually([&] { return link_->matched_devices() == 1; }));
  const auto v1 = prescribe();
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force().has_value(); })) << "the first version never arrived";
  EXPECT_EQ((*dev)->in_force()->version, v1.version);
  const auto v2 = prescribe("second", v1.version);
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force() && (*dev)->in_force()->version == v2.version; }))
      << "the second version never arrived";
  ASSERT_TRUE(eventually([&] { return delivery(v2.id, v2.version) == rx::Delivery::kAccepted; }));
}

// The patient's language goes out with the prescription, and a change of
// the patient record reaches the device with the version in force (the
// reconcile writes it again), without a new version.
TEST_F(ClinicDds, ThePatientsLanguageComesWithThePrescription) {
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev) << dev.error().message;
  rx::PatientUpdate u;
  u.id = "P-1";
  u.language = "ar";
  auto pt = core_->directory().update_patient(local_, u, 1);
  ASSERT_TRUE(pt) << pt.error().message;
  const auto v1 = prescribe();
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force().has_value(); }));
  EXPECT_EQ((*dev)->in_force()->language, "ar");
  u.language = "zh-hans";
  ASSERT_TRUE(core_->directory().update_patient(local_, u, pt->revision));
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force() && (*dev)->in_force()->language == "zh-Hans"; }))
      << "the changed language never reached the device";
  EXPECT_EQ((*dev)->in_force()->version, v1.version);
}

// A peer's strings are not trusted to be UTF-8: a DeviceInfo with bytes
// that are not made the store's JSON dump throw on the link thread, which
// ended rehab-clinic. They arrive replaced ('?', doc::utf8_safe), and the
// device is listed.
TEST_F(ClinicDds, DeviceInfoWithBytesThatAreNotUtf8IsStoredReplaced) {
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR, {}, "SN-\xff\xfe", "v1\xc3");
  ASSERT_TRUE(dev) << dev.error().message;
  ASSERT_TRUE(eventually([&] {
    auto d = core_->fleet().device(local_, "ulrr-t1");
    return d && d->device.report.has_value();
  })) << "the DeviceInfo never reached the store";
  auto d = core_->fleet().device(local_, "ulrr-t1");
  EXPECT_EQ(d->device.report->software_version, "v1?");
  // The API's answer (a JSON dump of the device) holds.
  ApiRouter api(*core_, local_);
  HttpRequest r;
  r.method = "GET";
  r.path = "/api/devices/ulrr-t1";
  const HttpResponse out = api.handle(r);
  EXPECT_EQ(out.status, 200) << out.body;
  EXPECT_NE(out.body.find("\"serial\":\"SN-??\""), std::string::npos) << out.body;
  // The link still works: a prescription reaches the device.
  const auto v1 = prescribe();
  ASSERT_TRUE(eventually([&] { return (*dev)->in_force().has_value(); }));
  EXPECT_EQ((*dev)->in_force()->version, v1.version);
}

TEST_F(ClinicDds, RejectedVersionLeavesThePreviousOneInForce) {
  auto policy = [](const msg::Prescription& p) -> std::optional<std::string> {
    if (p.notes().to_string().find("REJECT") != std::string::npos) return std::string("block 0 speed above the device's limit");
    return std::nullopt;
  };
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR, policy);
  ASSERT_TRUE(dev) << dev.error().message;
  const auto v1 = prescribe();
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 1) == rx::Delivery::kAccepted; }));
  const auto v2 = prescribe("REJECT this one", 1);
  ASSERT_EQ(v2.version, 2u);
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 2) == rx::Delivery::kRejected; }));
  auto rejected = core_->prescriptions().prescription(local_, v1.id, 2);
  EXPECT_EQ(rejected->delivery_reason, "block 0 speed above the device's limit");
  // Version 1 stays accepted and in force, on the device and in the clinic.
  EXPECT_EQ(delivery(v1.id, 1), rx::Delivery::kAccepted);
  EXPECT_EQ((*dev)->in_force()->version, 1u);
  auto d = core_->fleet().device(local_, "ulrr-t1");
  ASSERT_TRUE(d->in_force);
  EXPECT_EQ(d->in_force->version, 1u);
  ASSERT_TRUE(d->target);
  EXPECT_EQ(d->target->version, 1u) << "the topic must carry the version in force";
  // A device (re)connecting now gets version 1, not the rejected version 2.
  dev->reset();
  auto again = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(again);
  ASSERT_TRUE(eventually([&] { return (*again)->in_force().has_value(); }));
  EXPECT_EQ((*again)->in_force()->version, 1u);
  for (const auto& r : (*again)->received()) EXPECT_NE(r.version, 2u);
  // A corrected version 3 is accepted and supersedes version 1.
  const auto v3 = prescribe("", 2);
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 3) == rx::Delivery::kAccepted; }));
  EXPECT_EQ(delivery(v1.id, 1), rx::Delivery::kSuperseded);
  EXPECT_EQ(delivery(v1.id, 2), rx::Delivery::kRejected);
}

TEST_F(ClinicDds, RestartLosesNothing) {
  const auto v1 = prescribe();
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev);
  ASSERT_TRUE(eventually([&] { return delivery(v1.id, 1) == rx::Delivery::kAccepted; }));
  ASSERT_TRUE(core_->auth().bootstrap_admin("admin", "Admin", "a long enough password"));
  auto login = core_->auth().login("admin", "a long enough password", "test");
  ASSERT_TRUE(login);
  dev->reset();
  stop_clinic();

  start_clinic();
  // The login session, patients, versions and their delivery state survived.
  auto who = core_->auth().authenticate(login->token);
  ASSERT_TRUE(who) << who.error().message;
  EXPECT_EQ(who->therapist_id, "admin");
  EXPECT_EQ(core_->directory().patient(local_, "P-1")->alias, "test patient");
  EXPECT_EQ(delivery(v1.id, 1), rx::Delivery::kAccepted);
  auto h = core_->prescriptions().history(local_, v1.id);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->size(), 1u);
  // The restarted clinic republishes: a device connecting now gets version 1.
  auto late = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(late);
  ASSERT_TRUE(eventually([&] { return (*late)->in_force().has_value(); }));
  EXPECT_EQ((*late)->in_force()->id, v1.id);
  EXPECT_EQ(delivery(v1.id, 1), rx::Delivery::kAccepted);
}

TEST_F(ClinicDds, HeartbeatsAndSessionSummariesFlow) {
  auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "probe"});
  ASSERT_TRUE(p);
  // The clinic's heartbeat is in "clinic", the recorder's summaries in "recorder".
  auto hb = (*p)->reader<msg::HeartbeatPubSubType>(dds::topic::kHeartbeat, "heartbeat",
                                                   {.partitions = {dds::partition::kClinic}});
  auto sw = (*p)->writer<msg::SessionSummaryPubSubType>(dds::topic::kSessionSummary, "session_summary",
                                                        {.partitions = {dds::partition::kRecorder}});
  ASSERT_TRUE(hb && sw);
  std::string role;
  ASSERT_TRUE(eventually([&] {
    (*hb)->take([&](const msg::Heartbeat& h, const dds::fdds::SampleInfo&) { role = h.role().to_string(); });
    return role == "clinic";
  }));
  const auto v1 = prescribe();
  msg::SessionSummary s;
  s.session_id("S-1");
  s.device_id("ulrr-t1");
  s.patient_id("P-1");
  s.prescription_id(v1.id);
  s.prescription_version(1);
  s.started().utc_ns(utc_ns());
  s.ended().utc_ns(utc_ns() + 1'000'000'000);
  s.completed(true);
  s.blocks_completed(3);
  s.blocks_prescribed(3);
  ASSERT_TRUE((*sw)->wait_matched(1, 5s));
  ASSERT_TRUE((*sw)->write(s));
  ASSERT_TRUE(eventually([&] {
    auto a = core_->prescriptions().adherence(local_, "P-1", 7);
    return a && (*a)["completed_sessions"] == 1;
  }));
  sw->reset();
  hb->reset();
}

// The recorder's progress reports (partition "recorder") reach the device
// list: a session in progress reads "recorded" while they advance.
TEST_F(ClinicDds, RecordingProgressReachesTheDeviceList) {
  auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "probe"});
  ASSERT_TRUE(p);
  auto pw = (*p)->writer<msg::RecordingProgressPubSubType>(dds::topic::kRecordingProgress, "recording_progress",
                                                           {.partitions = {dds::partition::kRecorder}});
  ASSERT_TRUE(pw);
  ASSERT_TRUE((*pw)->wait_matched(1, 10s));
  LiveState live;
  live.received_utc_ns = utc_ns();
  live.sequence = 42;
  live.session_id = "S-1";
  core_->fleet().on_device_state("ulrr-t1", live);
  msg::RecordingProgress m;
  m.device_id("ulrr-t1");
  m.recorder_id("site/7");
  m.last_sequence(42);
  m.last_sample().utc_ns(live.received_utc_ns);
  m.stored().utc_ns(live.received_utc_ns);
  ASSERT_TRUE((*pw)->write(m));
  ASSERT_TRUE(eventually([&] {
    auto d = core_->fleet().device(local_, "ulrr-t1");
    return d && d->recording && d->recording->last_sequence == 42;
  }));
  auto d = core_->fleet().device(local_, "ulrr-t1");
  EXPECT_EQ(d->recording->recorder_id, "site/7");
  EXPECT_EQ(d->recording_state, RecordingState::kRecorded);
  EXPECT_GE(link_->stats().recording_progress, 1u);
  pw->reset();
}

// rehab-device's status reaches the fleet view, and a fault comes with the
// sample that changed it: the device's status period is 60 s, so every
// status the clinic receives within the test (well under 60 s after the
// first) was written because something changed, none because a period
// passed. The state runs at 100 Hz meanwhile; the clinic receives a handful
// of statuses, not the state samples.
TEST_F(ClinicDds, DeviceStatusReachesTheFleetAndAFaultComesWithItsChange) {
  ASSERT_TRUE(core_->directory().register_device(local_, "dev-st", rx::DeviceModel::kSpindle, "SN-ST"));
  auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "probe"});
  ASSERT_TRUE(p);
  auto cmd = (*p)->writer<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command",
                                                          {.partitions = {dds::partition::device("dev-st")}});
  ASSERT_TRUE(cmd);
  const pid_t pid = rehab::testing::spawn({rehab::testing::binary("rehab-device"), "--model", "spindle", "--hardware",
                                           "sim", "--device-id", "dev-st", "--state-rate-hz", "100", "--status-period-ms",
                                           "60000", "--duration-s", "40", "--rt", "none"});
  ASSERT_GT(pid, 0);
  auto live = [&]() -> std::optional<LiveState> {
    auto d = core_->fleet().device(local_, "dev-st");
    if (!d || !d->online) return std::nullopt;
    return d->live;
  };
  ASSERT_TRUE(eventually([&] { return live() && live()->sequence > 0; }, 10s)) << "no status from rehab-device";
  EXPECT_EQ(live()->fault, static_cast<std::int32_t>(msg::FAULT_NONE));
  EXPECT_EQ(live()->safety, static_cast<std::int32_t>(msg::SAFETY_OK));
  ASSERT_TRUE((*cmd)->wait_matched(1, 10s));
  msg::ExerciseCommand c;
  c.device_id("dev-st");
  c.command_sequence(1);
  c.kind(msg::COMMAND_EMERGENCY_STOP);
  c.issuer("test");
  ASSERT_TRUE((*cmd)->write(c));
  EXPECT_TRUE(eventually([&] {
    auto l = live();
    return l && l->safety == static_cast<std::int32_t>(msg::SAFETY_EMERGENCY_STOP) &&
           l->fault == static_cast<std::int32_t>(msg::FAULT_EMERGENCY_STOP);
  }, 10s)) << "safety " << (live() ? live()->safety : -1) << ", fault " << (live() ? live()->fault : -1);
  // A status per change (start-up, the stop), not one per state sample.
  EXPECT_LT(link_->stats().device_statuses, 20u);
  kill(pid, SIGTERM);
  EXPECT_EQ(rehab::testing::wait_exit(pid, 15s), 0);
  cmd->reset();
}

// rehab-clinic's participant has no reader on the full-rate state topics.
// Proof by discovery: a device-side writer of DeviceState and one of
// DeviceStateBatch in a device partition would match any reader of the
// clinic on them. The clinic announces its readers over the reliable,
// ordered discovery stream in the order it makes them, the recorder's
// RecordingProgress reader last (DdsLink::start); once that one matched
// this probe's writer, every reader the clinic has was discovered, and the
// state writers matched none of them.
// A home that is matched but silent (its DeviceStatus writer stays, it
// writes nothing): the link recreates its DeviceStatus reader, then every
// device reader, audits each step, shows the device "silent" rather than
// "offline", and ends the climb once the home is heard again. A home that
// writes its status is never touched.
TEST_F(ClinicDds, AMatchedButSilentHomeIsShownSilentAndItsReadersAreRecreated) {
  stop_clinic();
  start_clinic(200ms, 1000ms);
  ASSERT_TRUE(core_->directory().register_device(local_, "ulrr-t2", rx::DeviceModel::kUlrr, "SN2"));
  auto dev = FakeDevice::start("ulrr-t1", msg::DEVICE_MODEL_ULRR);
  auto other = FakeDevice::start("ulrr-t2", msg::DEVICE_MODEL_ULRR);
  ASSERT_TRUE(dev && other);
  auto link_of = [&](const std::string& id) {
    auto d = core_->fleet().device(local_, id);
    return !d ? std::string("?") : d->online ? "online" : d->silent ? "silent" : "offline";
  };
  auto audited = [&](const std::string& action, const std::string& id) {
    rx::AuditFilter f;
    auto rows = core_->directory().audit(local_, f);
    int n = 0;
    if (rows)
      for (const auto& r : *rows) n += r.action == action && r.entity_id == id;
    return n;
  };
  ASSERT_TRUE(eventually([&] { return link_of("ulrr-t1") == "online" && link_of("ulrr-t2") == "online"; }, 15s));
  // Positive control: statuses arriving, no step.
  std::this_thread::sleep_for(2s);
  EXPECT_EQ(link_->stats().reader_recreations, 0u);

  const auto silent_from = std::chrono::steady_clock::now();
  (*dev)->set_silent(true);
  ASSERT_TRUE(eventually([&] { return audited("device.link.recover", "ulrr-t1") >= 1; }, 6s))
      << "no recovery step for the silent home";
  const auto first_step = std::chrono::steady_clock::now();
  EXPECT_TRUE(eventually([&] { return link_of("ulrr-t1") == "silent"; }, 5s)) << link_of("ulrr-t1");
  ASSERT_TRUE(eventually([&] { return audited("device.link.recover", "ulrr-t1") >= 2; }, 6s))
      << "no second step (every device reader) while still silent";
  EXPECT_EQ(audited("device.link.recover", "ulrr-t2"), 0) << "the home that writes was taken for silent";
  EXPECT_EQ(link_of("ulrr-t2"), "online");
  EXPECT_GE(link_->stats().reader_recreations, 2u);

  const auto resumed = std::chrono::steady_clock::now();
  (*dev)->set_silent(false);
  ASSERT_TRUE(eventually([&] { return audited("device.link.recovered", "ulrr-t1") == 1; }, 6s))
      << "the home's status came back but no recovery was recorded";
  const auto recovered = std::chrono::steady_clock::now();
  EXPECT_EQ(link_of("ulrr-t1"), "online");
  EXPECT_EQ(link_->stats().devices_recovered, 1u);
  EXPECT_EQ(core_->fleet().health()["devices_silent"], 0);
  const auto ms = [](auto d) { return std::chrono::duration_cast<std::chrono::milliseconds>(d).count(); };
  std::printf("silence -> first step %lld ms; status back -> recovered %lld ms\n",
              static_cast<long long>(ms(first_step - silent_from)), static_cast<long long>(ms(recovered - resumed)));
}

TEST_F(ClinicDds, ClinicHasNoReaderOnTheStateTopics) {
  auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "probe"});
  ASSERT_TRUE(p);
  const dds::EndpointOptions own{.partitions = {dds::partition::device("ulrr-t1")}};
  auto state = (*p)->writer<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
  auto batch = (*p)->writer<msg::DeviceStateBatchPubSubType>(dds::topic::kDeviceStateBatch, "device_state_batch", own);
  auto status = (*p)->writer<msg::DeviceStatusPubSubType>(dds::topic::kDeviceStatus, "device_status", own);
  auto progress = (*p)->writer<msg::RecordingProgressPubSubType>(dds::topic::kRecordingProgress, "recording_progress",
                                                                 {.partitions = {dds::partition::kRecorder}});
  ASSERT_TRUE(state && batch && status && progress);
  ASSERT_TRUE((*progress)->wait_matched(1, 10s));
  ASSERT_TRUE((*status)->wait_matched(1, 10s));
  EXPECT_EQ((*state)->matched(), 0);
  EXPECT_EQ((*batch)->matched(), 0);
  progress->reset();
  status->reset();
  batch->reset();
  state->reset();
}

}  // namespace
}  // namespace rehab::clinic
