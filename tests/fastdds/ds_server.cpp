// fastdds_ds_server XML PROFILE: a Fast DDS Discovery Server participant
// created from PROFILE of XML (the test renders deploy/dds/discovery_server.xml.in
// into XML), on the library this binary is linked with, so that the
// Discovery Server tests (test_fastdds_ds_rediscovery) run the server on the
// library under test. Like fast-discovery-server, plus one line on stdout
// per discovery event, the time being the system-wide monotonic clock in ms
// (comparable with the parent's std::chrono::steady_clock):
//   MS ready
//   MS discovered|removed|dropped NAME
//   MS writer|reader TOPIC          (an endpoint discovered)
// Runs until killed (the test kills it with SIGKILL, as a crash would).
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastrtps/types/TypesBase.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;

namespace {

long long now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

class Announcer : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
    const char* what = nullptr;
    switch (info.status) {
      case ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT: what = "discovered"; break;
      case ParticipantDiscoveryInfo::REMOVED_PARTICIPANT: what = "removed"; break;
      case ParticipantDiscoveryInfo::DROPPED_PARTICIPANT: what = "dropped"; break;
      default: return;
    }
    std::printf("%lld %s %s\n", now_ms(), what, info.info.m_participantName.to_string().c_str());
    std::fflush(stdout);
  }
  void on_publisher_discovery(fdds::DomainParticipant*, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::WriterDiscoveryInfo::DISCOVERED_WRITER) return;
    std::printf("%lld writer %s\n", now_ms(), info.info.topicName().c_str());
    std::fflush(stdout);
  }
  void on_subscriber_discovery(fdds::DomainParticipant*, eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ReaderDiscoveryInfo::DISCOVERED_READER) return;
    std::printf("%lld reader %s\n", now_ms(), info.info.topicName().c_str());
    std::fflush(stdout);
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s XML PROFILE\n", argv[0]);
    return 64;
  }
  if (const char* v = std::getenv("REHAB_FDDS_LOG"); v != nullptr && *v == '1')
    fdds::Log::SetVerbosity(fdds::Log::Warning);
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(argv[1]) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "fastdds_ds_server: cannot load %s\n", argv[1]);
    return 1;
  }
  static Announcer announcer;
  fdds::DomainParticipant* server = factory->create_participant_with_profile(0, argv[2], &announcer);
  if (server == nullptr) {
    std::fprintf(stderr, "fastdds_ds_server: cannot create the server participant from profile %s\n", argv[2]);
    return 1;
  }
  std::printf("%lld ready\n", now_ms());
  std::fflush(stdout);
  for (;;) pause();
}
