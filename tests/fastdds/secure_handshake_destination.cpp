// Regression test of deploy/fastdds/patches/0014-security-messages-to-their-destination.patch:
// a handshake message is sent to the participant it is meant for, not to
// every participant its writer matched.
//
// A clinic and three homes (the clinic and a device identity of a rehab-pki
// PKI), four participants of one process over UDP on 127.0.0.1 with
// intraprocess delivery off, created disabled and then enabled together so
// that their handshakes overlap (all six pairs authenticate). Each is behind a
// chaining transport that reads every datagram it receives: a DATA of the
// participant stateless writer (ENTITYID_P2P_BUILTIN_PARTICIPANT_STATELESS_
// WRITER, DDS-Security 7.4.3) travels in clear and names the participant it
// is meant for (ParticipantGenericMessage::destination_participant_key); the
// transport counts those meant for another participant. The clinic writes a
// Heartbeat, each home reads it and writes a DeviceInfo the clinic reads.
//
// Passes (exit 0) when every secure pair matched (the clinic's heartbeat
// writer and DeviceInfo reader with 3 homes each, each home's reader and
// writer with the clinic) and, 3 s later, no participant had received a
// handshake message meant for another. Fast DDS 2.9.1's stateless writer
// sends each message to every matched participant's reader (each discards
// the others' by their destination), and so did its volatile secure writer
// the crypto tokens, encrypted once per participant: N participants
// authenticating at once cost N * N. Exit 1: handshake messages reached
// other participants; 2: the pairs did not match within 30 s; 3: set-up.
// Also prints, per participant, the protected submessages (SEC_PREFIX) it
// received: the key exchange and the protected endpoints' traffic, where the
// same fix saves the crypto tokens meant for others (not asserted: encrypted,
// they do not show their destination). Needs deploy/security/rehab-pki
// (REHAB_SOURCE_DIR, else the source dir this was built from); runs inside
// deploy/netns-exec.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastrtps/attributes/LibrarySettingsAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "devicePubSubTypes.h"
#include "tests/fastdds/support/hook_transport.hpp"
#include "tests/fastdds/support/secure_pki.hpp"
#include "tests/fastdds/support/wait.hpp"

namespace fdds = eprosima::fastdds::dds;
namespace frtps = eprosima::fastrtps::rtps;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr int kParticipants = 4;  // 0: the clinic, 1-3: homes
constexpr size_t kPrefix = 12;

struct Seen {
  std::array<uint8_t, kPrefix> own{};   // this participant's GUID prefix, once known
  std::atomic<bool> own_known{false};
  std::atomic<int> handshakes{0};       // handshake DATA received
  std::atomic<int> foreign{0};          // ... meant for another participant
  std::atomic<int> protected_submessages{0};  // SEC_PREFIX submessages received
};
std::array<Seen, kParticipants> g_seen;

uint16_t u16(const uint8_t* p, bool le) {
  return le ? static_cast<uint16_t>(p[0] | (p[1] << 8)) : static_cast<uint16_t>((p[0] << 8) | p[1]);
}

// Each DATA of the stateless writer in one datagram: where its payload names
// the destination participant (after the encapsulation and the message's two
// identities, 4 + 24 + 24 bytes), compared with the receiver's prefix.
void inspect(Seen& seen, const uint8_t* d, uint32_t n) {
  if (n < 20 || std::memcmp(d, "RTPS", 4) != 0) return;
  for (uint32_t pos = 20; pos + 4 <= n;) {
    const uint8_t id = d[pos], flags = d[pos + 1];
    const bool le = (flags & 0x01) != 0;
    uint32_t len = u16(d + pos + 2, le);
    if (len == 0) len = n - pos - 4;  // the last submessage
    const uint32_t body = pos + 4, end = body + len;
    if (end > n) return;
    if (id == 0x31) seen.protected_submessages.fetch_add(1);  // SEC_PREFIX
    const uint8_t stateless_writer[4] = {0x00, 0x02, 0x01, 0xc3};
    if (id == 0x15 && len >= 20 && std::memcmp(d + body + 8, stateless_writer, 4) == 0) {
      uint32_t p = body + 4 + u16(d + body + 2, le);  // octetsToInlineQos counts from after itself
      if ((flags & 0x02) != 0) {                       // inline QoS: a parameter list up to PID_SENTINEL
        while (p + 4 <= end && u16(d + p, le) != 0x0001) p += 4u + u16(d + p + 2, le);
        p += 4;
      }
      const uint32_t destination = p + 4 + 24 + 24;
      if (destination + kPrefix <= end && seen.own_known.load()) {
        seen.handshakes.fetch_add(1);
        if (std::memcmp(d + destination, seen.own.data(), kPrefix) != 0) seen.foreign.fetch_add(1);
      }
    }
    pos = end;
  }
}

struct Side {
  fdds::DomainParticipant* p = nullptr;
  fdds::DataWriter* w = nullptr;
  fdds::DataReader* r = nullptr;
};

bool setup(Side& s, int who, const std::string& pki) {
  const bool clinic = who == 0;
  rehab::fastdds_test::TransportHooks hooks;
  hooks.receive = [who](const frtps::octet* buf, uint32_t size,
                        const std::function<void(const frtps::octet*, uint32_t)>& deliver) {
    inspect(g_seen[static_cast<size_t>(who)], buf, size);
    deliver(buf, size);
  };
  fdds::DomainParticipantQos q = rehab::fastdds_test::loopback_udp_qos(
      clinic ? "destination-clinic" : "destination-home-" + std::to_string(who), who, kParticipants, &hooks);
  rehab::fastdds_test::add_builtin_security(q, pki + (clinic ? "/identities/clinic" : "/identities/device-dest-1"));
  s.p = fdds::DomainParticipantFactory::get_instance()->create_participant(0, q);
  if (s.p == nullptr) return false;

  fdds::TypeSupport info(new rehab::msg::DeviceInfoPubSubType());
  fdds::TypeSupport hb(new rehab::msg::HeartbeatPubSubType());
  info.register_type(s.p);
  hb.register_type(s.p);
  auto* ti = s.p->create_topic("rehab/device_info", info.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  auto* th = s.p->create_topic("rehab/heartbeat", hb.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::PublisherQos pq;
  fdds::SubscriberQos sq;
  pq.partition().push_back(clinic ? "clinic" : "device/dest-1");
  sq.partition().push_back(clinic ? "device/dest-1" : "clinic");
  auto* pub = s.p->create_publisher(pq);
  auto* sub = s.p->create_subscriber(sq);
  fdds::DataWriterQos wq;
  fdds::DataReaderQos rq;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  s.w = pub->create_datawriter(clinic ? th : ti, wq);
  s.r = sub->create_datareader(clinic ? ti : th, rq);
  return s.w != nullptr && s.r != nullptr;
}

int check(const std::string& pki) {
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
  eprosima::fastrtps::LibrarySettingsAttributes lib;
  lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);
  // Created disabled, enabled together: the four start their handshakes at
  // once, as homes do when a clinic comes up.
  fdds::DomainParticipantFactoryQos fq;
  fq.entity_factory().autoenable_created_entities = false;
  fdds::DomainParticipantFactory::get_instance()->set_qos(fq);

  std::array<Side, kParticipants> sides;
  for (int who = 0; who < kParticipants; ++who) {
    if (!setup(sides[static_cast<size_t>(who)], who, pki)) return 3;
  }
  for (int who = 0; who < kParticipants; ++who) {
    const Side& s = sides[static_cast<size_t>(who)];
    if (s.p->enable() != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) return 3;
    // The GUID prefix a secure participant has once enabled: DDS-Security
    // derives it from the identity (before, guid() is the candidate).
    Seen& seen = g_seen[static_cast<size_t>(who)];
    std::memcpy(seen.own.data(), s.p->guid().guidPrefix.value, kPrefix);
    seen.own_known.store(true);
  }

  auto matched = [&sides] {
    for (int who = 0; who < kParticipants; ++who) {
      const Side& s = sides[static_cast<size_t>(who)];
      if (!rehab::fastdds_test::pair_matched(s.w, s.r, who == 0 ? kParticipants - 1 : 1)) return false;
    }
    return true;
  };
  const auto t0 = clk::now();
  while (!matched() && clk::now() - t0 < 30s) std::this_thread::sleep_for(100ms);
  const bool all = matched();
  std::printf("every pair matched: %s after %.1f s\n", all ? "yes" : "NO",
              std::chrono::duration<double>(clk::now() - t0).count());
  std::this_thread::sleep_for(3s);  // resends and late steps

  int foreign = 0;
  for (int who = 0; who < kParticipants; ++who) {
    const Seen& s = g_seen[static_cast<size_t>(who)];
    std::printf("  %-7s received %3d handshake messages, %3d meant for another participant; %4d protected "
                "submessages (SEC_PREFIX)\n",
                who == 0 ? "clinic" : ("home " + std::to_string(who)).c_str(), s.handshakes.load(), s.foreign.load(),
                s.protected_submessages.load());
    foreign += s.foreign.load();
  }
  std::fflush(stdout);
  for (Side& s : sides) {
    s.p->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(s.p);
  }
  if (!all) return 2;
  return foreign == 0 ? 0 : 1;
}

}  // namespace

int main() {
  return rehab::fastdds_test::with_throwaway_pki("secure-destination", {"dest-1"}, REHAB_SOURCE_DIR_DEFAULT, check);
}
