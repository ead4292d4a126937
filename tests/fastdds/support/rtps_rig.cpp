#include "rtps_rig.hpp"

#include "inject_transport.hpp"

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <cstring>
#include <memory>
#include <stdexcept>

namespace rehab::fastdds_test {

namespace fdds = eprosima::fastdds::dds;
namespace frtps = eprosima::fastrtps::rtps;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

// Samples are byte strings: a 4-byte CDR_LE encapsulation header, then the
// bytes. Unkeyed; at most kMaxBytes.
class RawBytesType : public fdds::TopicDataType {
 public:
  static constexpr uint32_t kMaxBytes = 8192;
  RawBytesType() {
    setName("rehab::fuzz::RawBytes");
    m_typeSize = kMaxBytes + 8;
    m_isGetKeyDefined = false;
  }
  bool serialize(void* data, frtps::SerializedPayload_t* payload) override {
    const auto& bytes = *static_cast<std::vector<uint8_t>*>(data);
    if (bytes.size() > kMaxBytes || payload->max_size < bytes.size() + 4) {
      return false;
    }
    const uint8_t header[4] = {0x00, 0x01, 0x00, 0x00};
    std::memcpy(payload->data, header, 4);
    if (!bytes.empty()) {
      std::memcpy(payload->data + 4, bytes.data(), bytes.size());
    }
    payload->length = static_cast<uint32_t>(bytes.size() + 4);
    payload->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(frtps::SerializedPayload_t* payload, void* data) override {
    auto& bytes = *static_cast<std::vector<uint8_t>*>(data);
    if (payload->length < 4 || payload->length - 4 > kMaxBytes) {
      return false;
    }
    bytes.assign(payload->data + 4, payload->data + payload->length);
    return true;
  }
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    return [data] { return static_cast<uint32_t>(static_cast<std::vector<uint8_t>*>(data)->size() + 4); };
  }
  void* createData() override { return new std::vector<uint8_t>(); }
  void deleteData(void* data) override { delete static_cast<std::vector<uint8_t>*>(data); }
  bool getKey(void*, frtps::InstanceHandle_t*, bool) override { return false; }
};

void require(bool ok, const char* what) {
  if (!ok) {
    throw std::runtime_error(std::string("rtps rig: ") + what);
  }
}

}  // namespace

RtpsRig::RtpsRig(const std::array<uint8_t, 12>& prefix, uint32_t participant_id, const std::string& tag,
                 uint32_t max_message_size) {
  // Participants of one process would otherwise bypass the transport
  // (intra-process delivery), and the inject transport would see nothing.
  static const bool intraprocess_off = [] {
    eprosima::fastrtps::LibrarySettingsAttributes library;
    library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
    eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
    return true;
  }();
  (void)intraprocess_off;
  fdds::DomainParticipantQos pqos;
  pqos.name(tag);
  pqos.transport().use_builtin_transports = false;
  pqos.transport().user_transports.push_back(std::make_shared<InjectTransportDescriptor>(max_message_size, tag));
  pqos.wire_protocol().participant_id = static_cast<int32_t>(participant_id);
  std::memcpy(pqos.wire_protocol().prefix.value, prefix.data(), prefix.size());
  pqos.wire_protocol().builtin.discovery_config.leaseDuration = {3600, 0};
  participant = fdds::DomainParticipantFactory::get_instance()->create_participant(0, pqos);
  require(participant != nullptr, "participant");
  fdds::TypeSupport type(new RawBytesType());
  require(type.register_type(participant) == ReturnCode_t::RETCODE_OK, "type");
  topic = participant->create_topic("rehab/fuzz", type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  require(topic != nullptr, "topic");
  publisher = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  subscriber = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  require(publisher != nullptr && subscriber != nullptr, "publisher/subscriber");
  fdds::DataWriterQos wqos = fdds::DATAWRITER_QOS_DEFAULT;
  wqos.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  wqos.durability().kind = fdds::TRANSIENT_LOCAL_DURABILITY_QOS;
  wqos.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  wqos.history().depth = 16;
  writer = publisher->create_datawriter(topic, wqos);
  require(writer != nullptr, "writer");
  fdds::DataReaderQos rqos = fdds::DATAREADER_QOS_DEFAULT;
  rqos.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  rqos.durability().kind = fdds::TRANSIENT_LOCAL_DURABILITY_QOS;
  rqos.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  rqos.history().depth = 16;
  reader = subscriber->create_datareader(topic, rqos);
  require(reader != nullptr, "reader");
}

RtpsRig::~RtpsRig() {
  if (participant != nullptr) {
    participant->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(participant);
  }
}

bool RtpsRig::write(const std::vector<uint8_t>& bytes) {
  auto copy = bytes;
  return writer->write(&copy);
}

size_t RtpsRig::take_all() {
  size_t n = 0;
  std::vector<uint8_t> sample;
  fdds::SampleInfo info;
  const auto own = participant->guid().guidPrefix;
  while (reader->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
    if (info.valid_data && info.sample_identity.writer_guid().guidPrefix != own) {
      ++n;
    }
  }
  return n;
}

void silence_fastdds_log() {
  fdds::Log::ClearConsumers();
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
}

}  // namespace rehab::fastdds_test
