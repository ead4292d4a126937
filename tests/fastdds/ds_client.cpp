// fastdds_ds_client PROFILES SERVER_PORT NAME TOPIC...: a client of the
// Discovery Server on 127.0.0.1:SERVER_PORT (prefix of server id 0), on the
// rehab_wan profile of PROFILES (deploy/dds/rehab_profiles.xml), TCP without
// a listening port, with a reader of each TOPIC (rehab::msg::Heartbeat): a
// home joining, for test_fastdds_ds_rediscovery. A process of its own, as a
// home device is: two TCP clients without a listening port in one process
// are another defect of Debian's library (patch 0002). One line on stdout per
// participant discovered, the time being the system-wide monotonic clock in
// ms (comparable with the parent's std::chrono::steady_clock):
//   MS ready
//   MS discovered NAME
// Runs until killed.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/utils/IPLocator.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "rehab/msg/devicePubSubTypes.h"

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

long long now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

class Announcer : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
    if (info.status != ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT) return;
    std::printf("%lld discovered %s\n", now_ms(), info.info.m_participantName.to_string().c_str());
    std::fflush(stdout);
  }
};

int fail(const std::string& what) {
  std::fprintf(stderr, "fastdds_ds_client: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s PROFILES SERVER_PORT NAME TOPIC...\n", argv[0]);
    return 64;
  }
  if (const char* v = std::getenv("REHAB_FDDS_LOG"); v != nullptr && *v == '1')
    fdds::Log::SetVerbosity(fdds::Log::Warning);
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(argv[1]) != ReturnCode_t::RETCODE_OK)
    return fail(std::string("cannot load ") + argv[1]);
  fdds::DomainParticipantQos q;
  if (factory->get_participant_qos_from_profile("rehab_wan", q) != ReturnCode_t::RETCODE_OK)
    return fail("no profile rehab_wan");
  q.name(argv[3]);
  // As rehab::dds applies REHAB_DISCOVERY_SERVER (device/dds/dds.cpp): logical port = physical port.
  const int port = std::atoi(argv[2]);
  if (port <= 0 || port > 65535) return fail(std::string("bad server port ") + argv[2]);
  eprosima::fastdds::rtps::RemoteServerAttributes server;
  if (!server.ReadguidPrefix("44.53.00.5f.45.50.52.4f.53.49.4d.41")) return fail("bad server prefix");
  Locator_t loc;
  loc.kind = LOCATOR_KIND_TCPv4;
  IPLocator::setIPv4(loc, "127.0.0.1");
  IPLocator::setPhysicalPort(loc, static_cast<uint16_t>(port));
  IPLocator::setLogicalPort(loc, static_cast<uint16_t>(port));
  server.metatrafficUnicastLocatorList.push_back(loc);
  q.wire_protocol().builtin.discovery_config.m_DiscoveryServers = {server};

  static Announcer announcer;
  fdds::DomainParticipant* p = factory->create_participant(0, q, &announcer);
  if (p == nullptr) return fail("cannot create the participant");
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  if (type.register_type(p) != ReturnCode_t::RETCODE_OK) return fail("cannot register the type");
  fdds::Subscriber* sub = p->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  if (sub == nullptr) return fail("cannot create the subscriber");
  for (int i = 4; i < argc; ++i) {
    fdds::Topic* t = p->create_topic(argv[i], type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    if (t == nullptr || sub->create_datareader(t, fdds::DATAREADER_QOS_DEFAULT) == nullptr)
      return fail(std::string("cannot create a reader of ") + argv[i]);
  }
  std::printf("%lld ready\n", now_ms());
  std::fflush(stdout);
  for (;;) pause();
}
