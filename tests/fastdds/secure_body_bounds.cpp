// Regression test of deploy/fastdds/patches/0019-security-protected-body-within-message.patch:
// the builtin crypto plugin decodes a protected RTPS message only when the
// protected bytes it announces are in the message.
//
// A clinic and a home (the clinic and a device identity of a rehab-pki PKI,
// whose governance protects whole RTPS messages: rtps_protection_kind
// ENCRYPT), one process, UDP on 127.0.0.1, intraprocess delivery off. Once the
// pair matched, the clinic's transport (a chaining transport in front of its
// UDP transport) hands the clinic's receiver one datagram of its own before
// the next datagram it receives: an RTPS header with the home's GUID prefix
// (authenticated, so the clinic has its key material), SRTPS_PREFIX (any
// SecureDataHeader), SEC_BODY of 4 bytes holding a protected length of 16000
// (big-endian), SRTPS_POSTFIX with a 16-byte MAC and no receiver-specific
// MACs: 76 bytes, ending where an inaccessible page starts. Fast DDS 2.9.1's
// AESGCMGMAC_Transform::decode_rtps_message then hands EVP_DecryptUpdate
// 16000 bytes from a message of 4, before the MAC is found wrong: SIGSEGV on
// the clinic's receive thread (the whole process dies). Anyone who knows an
// authenticated participant's GUID prefix (it travels in clear in every RTPS
// header) and reaches a port can send it.
//
// Passes (exit 0) when the process survives and the clinic still reads the
// home's DeviceInfo samples after the datagram. Exit 2: the pair did not
// match within 30 s; 3: set-up; 4: no sample after the datagram; killed by
// SIGSEGV: the defect. Needs deploy/security/rehab-pki (REHAB_SOURCE_DIR,
// else the source dir this was built from); runs inside deploy/netns-exec.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastrtps/attributes/LibrarySettingsAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <sys/mman.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "devicePubSubTypes.h"
#include "tests/fastdds/support/hook_transport.hpp"
#include "tests/fastdds/support/secure_pki.hpp"
#include "tests/fastdds/support/wait.hpp"

namespace fdds = eprosima::fastdds::dds;
namespace frtps = eprosima::fastrtps::rtps;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr uint32_t kAnnouncedProtectedBytes = 16000;

std::array<uint8_t, 12> g_home_prefix{};
std::atomic<bool> g_armed{false};      // set once the pair matched
std::atomic<bool> g_delivered{false};  // the datagram went to the clinic's receiver

// The datagram, copied to the end of a page followed by an inaccessible one.
const uint8_t* datagram_at_page_end(uint32_t& size) {
  std::vector<uint8_t> m = {'R', 'T', 'P', 'S', 2, 3, 0x01, 0x0f};
  m.insert(m.end(), g_home_prefix.begin(), g_home_prefix.end());
  // SRTPS_PREFIX, little-endian, 20 bytes: transformation kind (AES128-GCM),
  // key id, session id, IV suffix. The receiver decodes with the sender's
  // participant key material whatever the header names.
  const uint8_t prefix[] = {0x33, 0x01, 20, 0, 0, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1};
  m.insert(m.end(), prefix, prefix + sizeof prefix);
  // SEC_BODY of 4 bytes: the protected length (big-endian), nothing of it here.
  const uint32_t n = kAnnouncedProtectedBytes;
  const uint8_t body[] = {0x30, 0x01, 4, 0, static_cast<uint8_t>(n >> 24), static_cast<uint8_t>(n >> 16),
                          static_cast<uint8_t>(n >> 8), static_cast<uint8_t>(n)};
  m.insert(m.end(), body, body + sizeof body);
  // SRTPS_POSTFIX, 20 bytes: a 16-byte common MAC, no receiver-specific MACs.
  const uint8_t postfix[] = {0x34, 0x01, 20, 0};
  m.insert(m.end(), postfix, postfix + sizeof postfix);
  m.insert(m.end(), 20, 0);
  const size_t page = static_cast<size_t>(sysconf(_SC_PAGESIZE));
  auto* area =
      static_cast<uint8_t*>(mmap(nullptr, 2 * page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0));
  if (area == MAP_FAILED) return nullptr;
  mprotect(area + page, page, PROT_NONE);
  uint8_t* at = area + page - m.size();
  std::memcpy(at, m.data(), m.size());
  size = static_cast<uint32_t>(m.size());
  return at;
}

// The clinic's hooks: before the first datagram it receives once armed, the
// crafted protected message.
rehab::fastdds_test::TransportHooks injecting_hooks() {
  rehab::fastdds_test::TransportHooks hooks;
  hooks.receive = [](const frtps::octet* buf, uint32_t size,
                     const std::function<void(const frtps::octet*, uint32_t)>& deliver) {
    if (g_armed.load() && !g_delivered.exchange(true)) {
      uint32_t n = 0;
      const uint8_t* d = datagram_at_page_end(n);
      if (d != nullptr) {
        std::printf("delivering a protected message of %u bytes announcing %u protected bytes\n", n,
                    kAnnouncedProtectedBytes);
        std::fflush(stdout);
        deliver(d, n);
        std::printf("the clinic's receiver returned\n");
        std::fflush(stdout);
      }
    }
    deliver(buf, size);
  };
  return hooks;
}

struct Side {
  fdds::DomainParticipant* p = nullptr;
  fdds::DataWriter* w = nullptr;
  fdds::DataReader* r = nullptr;
};

bool setup(Side& s, bool clinic, const std::string& pki) {
  const rehab::fastdds_test::TransportHooks hooks = injecting_hooks();
  fdds::DomainParticipantQos q =
      rehab::fastdds_test::loopback_udp_qos(clinic ? "body-clinic" : "body-home", clinic ? 0 : 1, 2, clinic ? &hooks : nullptr);
  rehab::fastdds_test::add_builtin_security(q, pki + (clinic ? "/identities/clinic" : "/identities/device-body-1"));
  s.p = fdds::DomainParticipantFactory::get_instance()->create_participant(0, q);
  if (s.p == nullptr) return false;

  fdds::TypeSupport info(new rehab::msg::DeviceInfoPubSubType());
  info.register_type(s.p);
  auto* ti = s.p->create_topic("rehab/device_info", info.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  if (clinic) {
    fdds::SubscriberQos sq;
    sq.partition().push_back("device/body-1");
    fdds::DataReaderQos rq;
    rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
    s.r = s.p->create_subscriber(sq)->create_datareader(ti, rq);
    return s.r != nullptr;
  }
  fdds::PublisherQos pq;
  pq.partition().push_back("device/body-1");
  fdds::DataWriterQos wq;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  s.w = s.p->create_publisher(pq)->create_datawriter(ti, wq);
  return s.w != nullptr;
}

// Samples the clinic takes while the home writes, for up to `limit`.
int exchange(Side& clinic, Side& home, std::chrono::milliseconds limit) {
  rehab::msg::DeviceInfo sample;
  fdds::SampleInfo si;
  int got = 0;
  const auto end = clk::now() + limit;
  while (got == 0 && clk::now() < end) {
    home.w->write(&sample);
    std::this_thread::sleep_for(100ms);
    while (clinic.r->take_next_sample(&sample, &si) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
      if (si.valid_data) ++got;
    }
  }
  return got;
}

int check(const std::string& pki) {
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
  eprosima::fastrtps::LibrarySettingsAttributes lib;
  lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);

  Side clinic, home;
  if (!setup(clinic, true, pki) || !setup(home, false, pki)) return 3;
  // The GUID prefix a secure participant has once enabled (derived from its identity).
  std::memcpy(g_home_prefix.data(), home.p->guid().guidPrefix.value, g_home_prefix.size());

  auto matched = [&] { return rehab::fastdds_test::pair_matched(home.w, clinic.r); };
  const auto t0 = clk::now();
  while (!matched() && clk::now() - t0 < 30s) std::this_thread::sleep_for(100ms);
  if (!matched()) {
    std::printf("the secure pair did not match within 30 s\n");
    return 2;
  }
  const int before = exchange(clinic, home, 10s);
  std::printf("matched after %.1f s; the clinic read %d sample(s) before the datagram\n",
              std::chrono::duration<double>(clk::now() - t0).count(), before);
  // From here the crypto plugin's warnings too (with the fix: the refused message).
  fdds::Log::Flush();
  fdds::Log::SetCategoryFilter(std::regex("SECURITY_CRYPTO"));
  fdds::Log::SetVerbosity(fdds::Log::Kind::Warning);
  g_armed.store(true);
  const auto t1 = clk::now();
  while (!g_delivered.load() && clk::now() - t1 < 10s) std::this_thread::sleep_for(10ms);
  if (!g_delivered.load()) {
    std::printf("the clinic received nothing to deliver the datagram before\n");
    return 3;
  }
  std::this_thread::sleep_for(500ms);
  const int after = exchange(clinic, home, 10s);
  std::printf("the clinic read %d sample(s) after the datagram\n", after);
  fdds::Log::Flush();
  std::fflush(stdout);
  for (Side* s : {&home, &clinic}) {
    s->p->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(s->p);
  }
  return after > 0 ? 0 : 4;
}

}  // namespace

int main() {
  return rehab::fastdds_test::with_throwaway_pki("secure-body", {"body-1"}, REHAB_SOURCE_DIR_DEFAULT, check);
}
