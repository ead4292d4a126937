#pragma once
// RAII ownership of Fast DDS entities for the RehabLink services.
//
//   auto p = Participant::create({.name = "rehab-device"});      // Result<...>
//   auto w = (*p)->writer<msg::DeviceStatePubSubType>(topic::kDeviceState, "device_state");
//   auto r = (*p)->reader<msg::PrescriptionPubSubType>(topic::kPrescription, "prescription");
//
// QoS comes from XML profiles (deploy/dds/rehab_profiles.xml): the
// participant profile chooses transports and discovery, endpoint profiles
// carry each topic's QoS. Entities are created on the service's own threads
// and never inside listener callbacks (readers are polled or waited on with a
// WaitSet; the only listeners record discovery and matches under a mutex). A Participant must outlive the
// Writers and Readers it made; each deletes its own entity on destruction.
//
// Thread safety: Writer::write and Reader::take/wait may be called from one
// thread each (Fast DDS entities are internally synchronised). Neither is
// real-time safe: the control loop hands samples to a DDS thread through a
// lock-free queue (device/core/spsc_queue.hpp).
//
// DDS-Security (docs/deployment.md): a participant is secure when security
// is required (ParticipantOptions::require_security, REHAB_DDS_REQUIRE_SECURITY=1,
// or a profile carrying the property rehab.security=required such as
// rehab_lan_secure / rehab_wan_secure) or when security files are configured
// (ParticipantOptions::security, REHAB_DDS_SECURITY_DIR, REHAB_DDS_<FILE>).
// There is no silent fallback: when security is required or configured and
// a file is missing, or this Fast DDS build would ignore the security
// properties, Participant::create fails with an error naming the cause.
// Least privilege is by partition: a device writes and reads only in
// partition "device/<id>" (partition::device), so endpoints of secure
// participants pass EndpointOptions{.partitions = {...}}.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "device/core/result.hpp"
#include "device/dds/fastdds_log.hpp"

namespace rehab::dds {

namespace fdds = eprosima::fastdds::dds;

// Topic names of the platform. Types: idl/*.idl.
namespace topic {
inline constexpr const char* kDeviceInfo = "rehab/device_info";             // msg::DeviceInfo
inline constexpr const char* kDeviceState = "rehab/device_state";           // msg::DeviceState
inline constexpr const char* kDeviceStateBatch = "rehab/device_state_batch";  // msg::DeviceStateBatch (recorder)
inline constexpr const char* kDeviceStatus = "rehab/device_status";         // msg::DeviceStatus (clinic)
inline constexpr const char* kFault = "rehab/fault";                        // msg::FaultEvent
inline constexpr const char* kCommand = "rehab/command";                    // msg::ExerciseCommand
inline constexpr const char* kHeartbeat = "rehab/heartbeat";                // msg::Heartbeat
inline constexpr const char* kPrescription = "rehab/prescription";          // msg::Prescription
inline constexpr const char* kPrescriptionAck = "rehab/prescription_ack";   // msg::PrescriptionAck
inline constexpr const char* kSessionEvent = "rehab/session_event";         // msg::SessionEvent
inline constexpr const char* kSessionSummary = "rehab/session_summary";     // msg::SessionSummary
inline constexpr const char* kRecordingProgress = "rehab/recording_progress";  // msg::RecordingProgress
inline constexpr const char* kMocap = "rehab/mocap";                        // msg::MocapSample
inline constexpr const char* kCalibrationRequest = "rehab/calibration_request";  // msg::CalibrationRequest
inline constexpr const char* kCalibrationResult = "rehab/calibration_result";    // msg::CalibrationResult
inline constexpr const char* kCalibrationProgress = "rehab/calibration_progress";  // msg::CalibrationProgress
}  // namespace topic

// DDS partitions of the permissions model (deploy/security/roles/*.xml.in).
namespace partition {
// Everything a device publishes and everything addressed to it: "device/<id>".
// Readers that attribute samples to a device read through this partition
// and drop samples whose device_id differs (the access control binds the
// partition, not the sample's key, to the device's identity).
std::string device(const std::string& device_id);
// The device id of a writer's partition list: <id> when it holds exactly one
// name and that is "device/<id>" with a literal id (no wildcard); else empty.
std::string device_of(const std::vector<std::string>& partitions);
// A device id usable as a partition name: 1-32 of [A-Za-z0-9._-] (the
// rule of deploy/security/rehab-pki; no wildcard can widen a partition).
Status check_device_id(const std::string& device_id);
inline constexpr const char* kAllDevices = "device/*";  // clinic-side readers of every device
inline constexpr const char* kClinic = "clinic";        // heartbeats of the clinic-side services
inline constexpr const char* kRecorder = "recorder";    // the recorder's session summaries
}  // namespace partition

// DDS-Security files of one participant (docs/deployment.md). Empty fields
// are taken from `directory` (the bundle deploy/security/rehab-pki writes,
// with the default names in the comments), then from the environment
// variable named beside them, then from $REHAB_DDS_SECURITY_DIR.
struct SecurityFiles {
  std::string directory{};
  std::string identity_ca{};     // identity_ca.pem     REHAB_DDS_IDENTITY_CA     (PEM, CA of every identity)
  std::string certificate{};     // cert.pem            REHAB_DDS_CERTIFICATE     (PEM, this participant)
  std::string private_key{};     // key.pem             REHAB_DDS_PRIVATE_KEY     (PEM, EC P-256)
  std::string permissions_ca{};  // permissions_ca.pem  REHAB_DDS_PERMISSIONS_CA  (PEM)
  std::string governance{};      // governance.p7s      REHAB_DDS_GOVERNANCE      (S/MIME signed XML)
  std::string permissions{};     // permissions.p7s     REHAB_DDS_PERMISSIONS     (S/MIME signed XML)
};

struct ParticipantOptions {
  int domain_id = 0;
  // XML profiles file; empty: $REHAB_DDS_PROFILES, else the one installed
  // with the executable (<dir of the executable>/../share/rehablink/, in the
  // build tree a copy of deploy/dds/), else /etc/rehablink/rehab_profiles.xml.
  std::string profiles_file;
  // Participant profile: "rehab_local" (loopback + SHM only, the default),
  // "rehab_default" (built-in transports), or one from a deployment file.
  std::string profile = "rehab_local";
  std::string name;  // participant name, shown by discovery tools
  // DDS-Security: see the header comment. Both are additive: the defaults
  // keep a participant open unless the environment or the profile says otherwise.
  SecurityFiles security{};
  bool require_security = false;
  // Discovery servers of a discovery-client profile (rehab_wan, rehab_wan_secure):
  // "[PREFIX@]HOST:PORT[;...]", e.g. "44.53.00.5f.45.50.52.4f.53.49.4d.41@clinic.example.org:11811".
  // Empty: $REHAB_DISCOVERY_SERVER, else the servers in the profile. PREFIX
  // defaults to the server id 0 prefix of `fastdds discovery`; the locator is
  // TCPv4 when the profile has a TCPv4 transport, else UDPv4. Ignored by
  // profiles that do not use a discovery server.
  std::string discovery_server{};
  // Unicast discovery peers "HOST[:PORT][;...]" replacing the profile's
  // initial peers (rehab_wan_secure: the clinic's TCP ports). Empty:
  // $REHAB_DDS_PEERS, else the profile's. With a TCPv4 transport PORT is the
  // peer's listening port (required); with UDPv4 it is optional (Fast DDS
  // then tries the well-known ports of the first participants of the host).
  std::string peers{};
  // TCPv4 transport of the profile (WAN): the port this participant listens
  // on (clinic side; 0: $REHAB_DDS_TCP_PORT, else the profile's; home-side
  // participants listen on none and connect out) and the public address it
  // announces when behind NAT with a port forward (empty: $REHAB_DDS_TCP_WAN_ADDRESS).
  int tcp_listening_port = 0;
  std::string tcp_wan_address{};
};

// Options from the deployment's environment (deploy/systemd/*.env):
// REHAB_DDS_PROFILE, REHAB_DDS_DOMAIN, REHAB_DDS_PROFILES and
// REHAB_DDS_PARTICIPANT_NAME over `base`. Services call it for the defaults
// of their command-line options. Security and discovery-server variables are
// read by Participant::create itself, so no service can forget them.
Result<ParticipantOptions> options_from_environment(ParticipantOptions base = {});

// Endpoint placement. Non-empty partitions give the endpoint its own
// Publisher/Subscriber with that partition list (owned by the Writer/Reader).
struct EndpointOptions {
  std::vector<std::string> partitions;
};

// The profiles file that ParticipantOptions{} resolves to.
std::string default_profiles_file();

namespace detail {
// Partitions of the writers a participant knows, by writer GUID: remote ones
// from discovery (a participant listener that only records, under a mutex,
// and never touches entities), its own ones when they are created. Readers
// use it to attribute a sample to the device partition its writer is in
// (SampleInfo::publication_handle is the writer's GUID; Fast DDS 2.9 does
// not implement DataReader::get_matched_publication_data).
class WriterDirectory final : public fdds::DomainParticipantListener {
 public:
  void on_publisher_discovery(fdds::DomainParticipant* participant,
                              eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override;
  void learn(const eprosima::fastrtps::rtps::GUID_t& writer, std::vector<std::string> partitions);
  // Device id of the writer's partition (partition::device_of), empty when
  // the writer is in no single device partition. A writer not yet known is
  // waited for up to `wait` (its discovery callback may still be running on
  // the discovery thread while its first sample is taken), once per writer.
  std::string device_of(const eprosima::fastrtps::rtps::InstanceHandle_t& writer, std::chrono::milliseconds wait);
  // The same without waiting and without giving up on the writer: empty
  // when unknown or in no single device partition.
  std::string known_device(const eprosima::fastrtps::rtps::GUID_t& writer) const;

 private:
  mutable std::mutex mu_;
  std::condition_variable learned_;
  std::map<eprosima::fastrtps::rtps::GUID_t, std::string> device_;  // writer -> device id ("" = none)
  std::set<eprosima::fastrtps::rtps::GUID_t> given_up_;
};

// The readers a writer matched, by GUID, kept by its listener from
// on_publication_matched (Fast DDS 2.9 returns RETCODE_UNSUPPORTED from
// DataWriter::get_matched_subscriptions). The callback only records under a
// mutex; it never touches entities. Attached when the writer is created, so
// no match is missed.
class MatchedReaders final : public fdds::DataWriterListener {
 public:
  void on_publication_matched(fdds::DataWriter* writer, const fdds::PublicationMatchedStatus& info) override;
  // True when a reader of the participant with this GUID prefix is matched.
  bool has_participant(const eprosima::fastrtps::rtps::GuidPrefix_t& participant) const;

 private:
  mutable std::mutex mu_;
  std::set<eprosima::fastrtps::rtps::GUID_t> readers_;
};

// The writers a reader matched, by GUID, kept by its listener from
// on_subscription_matched (Fast DDS 2.9 does not implement
// DataReader::get_matched_publications). Records under a mutex only.
class MatchedWriters final : public fdds::DataReaderListener {
 public:
  void on_subscription_matched(fdds::DataReader* reader, const fdds::SubscriptionMatchedStatus& info) override;
  std::vector<eprosima::fastrtps::rtps::GUID_t> writers() const;

 private:
  mutable std::mutex mu_;
  std::set<eprosima::fastrtps::rtps::GUID_t> writers_;
};
}  // namespace detail

// The GUID prefix of a sample's writer's participant (SampleInfo::publication_handle).
eprosima::fastrtps::rtps::GuidPrefix_t participant_of(const fdds::SampleInfo& info);

template <class PubSub>
class Writer;
template <class PubSub>
class Reader;

class Participant {
 public:
  static Result<std::unique_ptr<Participant>> create(const ParticipantOptions& opt = {});
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  // endpoint_profile: a <data_writer>/<data_reader> profile name of the XML file.
  template <class PubSub>
  Result<std::unique_ptr<Writer<PubSub>>> writer(const std::string& topic_name,
                                                 const std::string& endpoint_profile);
  template <class PubSub>
  Result<std::unique_ptr<Reader<PubSub>>> reader(const std::string& topic_name,
                                                 const std::string& endpoint_profile);
  // The same in the partitions of `where`. On a secure participant the
  // permissions decide: an endpoint outside them is refused (error).
  template <class PubSub>
  Result<std::unique_ptr<Writer<PubSub>>> writer(const std::string& topic_name, const std::string& endpoint_profile,
                                                 const EndpointOptions& where);
  template <class PubSub>
  Result<std::unique_ptr<Reader<PubSub>>> reader(const std::string& topic_name, const std::string& endpoint_profile,
                                                 const EndpointOptions& where);

  fdds::DomainParticipant* native() const { return participant_; }
  const std::string& profiles_file() const { return profiles_file_; }
  // True when DDS-Security (authentication, access control, encryption) is on.
  bool secure() const { return secure_; }

 private:
  Participant() = default;
  template <class PubSub>
  Result<fdds::Topic*> topic(const std::string& name);
  Result<fdds::Publisher*> publisher_for(const EndpointOptions& where);
  Result<fdds::Subscriber*> subscriber_for(const EndpointOptions& where);
  std::string refused_hint() const;

  // Declared before participant_ use: it must outlive the participant
  // (the destructor deletes the participant first).
  std::shared_ptr<detail::WriterDirectory> writers_ = std::make_shared<detail::WriterDirectory>();
  fdds::DomainParticipant* participant_ = nullptr;
  fdds::Publisher* publisher_ = nullptr;
  fdds::Subscriber* subscriber_ = nullptr;
  std::map<std::string, fdds::Topic*> topics_;
  std::string profiles_file_;
  bool secure_ = false;
};

template <class PubSub>
class Writer {
 public:
  using Sample = typename PubSub::type;
  // owner: non-null when the publisher was made for this writer (its
  // partitions) and is deleted with it.
  Writer(fdds::Publisher* pub, fdds::DataWriter* w, fdds::DomainParticipant* owner,
         std::unique_ptr<detail::MatchedReaders> matched)
      : publisher_(pub), writer_(w), owner_(owner), matched_(std::move(matched)) {}
  ~Writer() {
    // Bounded: Fast DDS 2.9.1 waits here for its event thread, which a TCP
    // peer that stopped reading can block for ever (fastdds_log.hpp).
    TeardownDeadline deadline(kTeardownLimit, "DDS writer teardown", kExitTransportFault);
    publisher_->delete_datawriter(writer_);
    if (owner_ != nullptr) owner_->delete_publisher(publisher_);
  }
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // False when Fast DDS refused the sample (history full with a
  // non-blocking reliable writer, or the entity is gone).
  bool write(const Sample& s) { return writer_->write(const_cast<Sample*>(&s)); }
  // Number of matched readers.
  int matched() const {
    fdds::PublicationMatchedStatus st;
    writer_->get_publication_matched_status(st);
    return st.current_count;
  }
  // Waits until at least n readers matched; false on timeout.
  bool wait_matched(int n, std::chrono::milliseconds timeout) const;
  // Waits until a reader of the participant with this GUID prefix (a
  // sample's participant_of) matched: the one reader a volatile sample
  // must reach. False on timeout.
  bool wait_matched_participant(const eprosima::fastrtps::rtps::GuidPrefix_t& participant,
                                std::chrono::milliseconds timeout) const;
  fdds::DataWriter* native() const { return writer_; }

 private:
  fdds::Publisher* publisher_;
  fdds::DataWriter* writer_;
  fdds::DomainParticipant* owner_;
  // Destroyed after the destructor has deleted the DataWriter that calls it.
  std::unique_ptr<detail::MatchedReaders> matched_;
};

template <class PubSub>
class Reader {
 public:
  using Sample = typename PubSub::type;
  Reader(fdds::Subscriber* sub, fdds::DataReader* r, fdds::DomainParticipant* owner = nullptr,
         std::shared_ptr<detail::WriterDirectory> writers = nullptr,
         std::unique_ptr<detail::MatchedWriters> matched = nullptr)
      : subscriber_(sub), reader_(r), owner_(owner), writers_(std::move(writers)), matched_(std::move(matched)) {
    reader_->get_statuscondition().set_enabled_statuses(fdds::StatusMask::data_available());
    waitset_.attach_condition(reader_->get_statuscondition());
  }
  ~Reader() {
    TeardownDeadline deadline(kTeardownLimit, "DDS reader teardown", kExitTransportFault);  // as ~Writer
    waitset_.detach_condition(reader_->get_statuscondition());
    subscriber_->delete_datareader(reader_);
    if (owner_ != nullptr) owner_->delete_subscriber(subscriber_);
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  // Blocks until data may be available or the timeout passes.
  bool wait(std::chrono::nanoseconds timeout) {
    active_.clear();  // keeps its capacity: no allocation once it held the condition
    const auto s = std::chrono::duration_cast<std::chrono::seconds>(timeout);
    const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(timeout - s);
    return waitset_.wait(active_, eprosima::fastrtps::Duration_t(static_cast<int32_t>(s.count()),
                                                               static_cast<uint32_t>(ns.count()))) ==
           eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK;
  }
  // Takes every available sample; f(const Sample&, const fdds::SampleInfo&)
  // is called for each valid one. Returns the number of valid samples.
  template <class F>
  std::size_t take(F&& f) {
    std::size_t n = 0;
    fdds::SampleInfo info;
    while (reader_->take_next_sample(&scratch_, &info) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) {
        f(static_cast<const Sample&>(scratch_), static_cast<const fdds::SampleInfo&>(info));
        ++n;
      }
    }
    return n;
  }
  // Takes every available sample and attributes it to the device whose
  // partition "device/<id>" its writer is in: f(const Sample&, const
  // fdds::SampleInfo&, const std::string& device_id) is called only when
  // key_of(sample) equals that id. DDS-Security binds the partition, not the
  // sample's key, to an identity, so a sample claiming another device, or
  // from a writer in no single device partition (or several), is dropped
  // and counted in dropped_foreign(). Returns the number delivered to f.
  template <class KeyOf, class F>
  std::size_t take_from_devices(KeyOf&& key_of, F&& f) {
    std::size_t n = 0;
    fdds::SampleInfo info;
    while (reader_->take_next_sample(&scratch_, &info) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const std::string device =
          writers_ ? writers_->device_of(info.publication_handle, std::chrono::milliseconds(200)) : std::string();
      const Sample& sample = scratch_;
      if (device.empty() || key_of(sample) != device) {
        ++dropped_foreign_;
        continue;
      }
      f(sample, static_cast<const fdds::SampleInfo&>(info), device);
      ++n;
    }
    return n;
  }
  // Samples take_from_devices dropped (key not the writer's device, or no device partition).
  std::uint64_t dropped_foreign() const { return dropped_foreign_; }
  int matched() const {
    fdds::SubscriptionMatchedStatus st;
    reader_->get_subscription_matched_status(st);
    return st.current_count;
  }
  bool wait_matched(int n, std::chrono::milliseconds timeout) const;
  // The devices whose writer (in partition "device/<id>") this reader has
  // matched now: what a clinic-side reader of device/* is connected to,
  // whether or not it delivers. Empty for a reader made without the
  // participant's directory.
  std::set<std::string> matched_devices() const {
    std::set<std::string> out;
    if (!matched_ || !writers_) return out;
    for (const auto& w : matched_->writers())
      if (std::string d = writers_->known_device(w); !d.empty()) out.insert(std::move(d));
    return out;
  }
  // Writers currently alive (liveliness QoS).
  int alive_writers() const {
    fdds::LivelinessChangedStatus st;
    reader_->get_liveliness_changed_status(st);
    return st.alive_count;
  }
  fdds::DataReader* native() const { return reader_; }

 private:
  fdds::Subscriber* subscriber_;
  fdds::DataReader* reader_;
  fdds::DomainParticipant* owner_;
  std::shared_ptr<detail::WriterDirectory> writers_;
  // Destroyed after the destructor has deleted the DataReader that calls it.
  std::unique_ptr<detail::MatchedWriters> matched_;
  fdds::WaitSet waitset_;
  fdds::ConditionSeq active_;  // wait()'s triggered conditions, reused
  Sample scratch_{};
  std::uint64_t dropped_foreign_ = 0;
};

// ---- implementation of the templates ----

namespace detail {
bool wait_until(const std::function<bool()>& pred, std::chrono::milliseconds timeout);
}

template <class PubSub>
bool Writer<PubSub>::wait_matched(int n, std::chrono::milliseconds timeout) const {
  return detail::wait_until([&] { return matched() >= n; }, timeout);
}
template <class PubSub>
bool Writer<PubSub>::wait_matched_participant(const eprosima::fastrtps::rtps::GuidPrefix_t& participant,
                                              std::chrono::milliseconds timeout) const {
  return detail::wait_until([&] { return matched_->has_participant(participant); }, timeout);
}
template <class PubSub>
bool Reader<PubSub>::wait_matched(int n, std::chrono::milliseconds timeout) const {
  return detail::wait_until([&] { return matched() >= n; }, timeout);
}

template <class PubSub>
Result<fdds::Topic*> Participant::topic(const std::string& name) {
  if (auto it = topics_.find(name); it != topics_.end()) return it->second;
  fdds::TypeSupport type(new PubSub());
  if (type.register_type(participant_) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK)
    return error("cannot register DDS type " + type.get_type_name());
  fdds::Topic* t = participant_->create_topic(name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  if (t == nullptr) return error("cannot create DDS topic " + name);
  topics_.emplace(name, t);
  return t;
}

template <class PubSub>
Result<std::unique_ptr<Writer<PubSub>>> Participant::writer(const std::string& topic_name,
                                                            const std::string& endpoint_profile) {
  return writer<PubSub>(topic_name, endpoint_profile, EndpointOptions{});
}

template <class PubSub>
Result<std::unique_ptr<Reader<PubSub>>> Participant::reader(const std::string& topic_name,
                                                            const std::string& endpoint_profile) {
  return reader<PubSub>(topic_name, endpoint_profile, EndpointOptions{});
}

template <class PubSub>
Result<std::unique_ptr<Writer<PubSub>>> Participant::writer(const std::string& topic_name,
                                                            const std::string& endpoint_profile,
                                                            const EndpointOptions& where) {
  auto t = topic<PubSub>(topic_name);
  if (!t) return tl::unexpected(t.error());
  auto pub = publisher_for(where);
  if (!pub) return tl::unexpected(pub.error());
  auto matched = std::make_unique<detail::MatchedReaders>();
  fdds::DataWriter* w = (*pub)->create_datawriter_with_profile(*t, endpoint_profile, matched.get(),
                                                               fdds::StatusMask::publication_matched());
  if (w == nullptr) {
    if (*pub != publisher_) participant_->delete_publisher(*pub);
    return error("cannot create DDS writer on " + topic_name + " with profile '" + endpoint_profile + "' (" +
                 refused_hint() + ")");
  }
  // Our own writers are not reported by discovery: a reader of this
  // participant attributes their samples from here.
  writers_->learn(w->guid(), where.partitions);
  return std::make_unique<Writer<PubSub>>(*pub, w, *pub != publisher_ ? participant_ : nullptr, std::move(matched));
}

template <class PubSub>
Result<std::unique_ptr<Reader<PubSub>>> Participant::reader(const std::string& topic_name,
                                                            const std::string& endpoint_profile,
                                                            const EndpointOptions& where) {
  auto t = topic<PubSub>(topic_name);
  if (!t) return tl::unexpected(t.error());
  auto sub = subscriber_for(where);
  if (!sub) return tl::unexpected(sub.error());
  auto matched = std::make_unique<detail::MatchedWriters>();
  fdds::DataReader* r = (*sub)->create_datareader_with_profile(*t, endpoint_profile, matched.get(),
                                                               fdds::StatusMask::subscription_matched());
  if (r == nullptr) {
    if (*sub != subscriber_) participant_->delete_subscriber(*sub);
    return error("cannot create DDS reader on " + topic_name + " with profile '" + endpoint_profile + "' (" +
                 refused_hint() + ")");
  }
  return std::make_unique<Reader<PubSub>>(*sub, r, *sub != subscriber_ ? participant_ : nullptr, writers_,
                                          std::move(matched));
}

}  // namespace rehab::dds
