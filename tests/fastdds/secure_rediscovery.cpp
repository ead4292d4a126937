// Regression test of a secure pair that one side dropped
// (deploy/fastdds/patches/0012-security-reauthenticate-dropped-participant.patch),
// and a probe of DDS-Security's discovery and key exchange.
//
// Two secure participants of one process over UDP on 127.0.0.1, each behind a
// chaining transport that can drop or delay datagrams by what they carry
// (handshake, volatile secure channel, RTPS-protected traffic): a "home"
// (device identity of a rehab-pki PKI) writes a TRANSIENT_LOCAL DeviceInfo
// every 500 ms and reads the "clinic"'s Heartbeat; the clinic (clinic
// identity) reads the DeviceInfo and writes a Heartbeat every 100 ms. Leases
// of rehab_wan_secure: 5 s, announced every second.
//
//   fastdds_secure_rediscovery
//       The test, two scenarios, each in a child process: both pairs deliver;
//       then one side (the home, then the clinic) sends nothing for 8 s, so
//       that the other removes it (its lease expires there only); then both
//       pairs must deliver again within 20 s. Fast DDS 2.9.1 never does: the
//       side that removed its peer starts a new handshake that the peer,
//       still holding it as authenticated, ignores (or, as the replier, waits
//       for a request that never comes), while the peer keeps its matches.
//       Both scenarios run; the exit is the first failure's. Exit 0: both
//       passed; 1: a scenario's pairs did not deliver
//       again (matched on one side only); 2: the pairs never delivered before
//       the outage; 4: no lease expired during the outage (the test proved
//       nothing); 3: set-up. Needs deploy/security/rehab-pki (REHAB_SOURCE_DIR,
//       else the source dir this was built from); runs inside deploy/netns-exec.
//
//   fastdds_secure_rediscovery probe PKI_DIR SECONDS [RULE...]
//       Prints the match counts and deliveries every 500 ms until both pairs
//       delivered (after the last drop-all window, if any).
//       RULE: drop-vol-data:FROM:N   drop the first N volatile-secure
//                                    datagrams carrying a DATA sent by FROM
//             delay-rx:AT:MS[@[FROM-]UNTIL] hold each datagram received by
//                                    AT for MS ms (from FROM until UNTIL ms
//                                    after the start)
//             drop-rtps:FROM:MS      drop the RTPS-protected datagrams FROM
//                                    sends during its first MS ms
//             drop-all:FROM:START@END drop everything FROM sends between START
//                                    and END ms
//       FROM / AT: home or clinic. PKI_DIR holds identities/clinic and
//       identities/device-probe-1. PROBE_LOG=1: Fast DDS's log at Info
//       (compiled in only with HAVE_LOG_NO_INFO 0), PROBE_TRACE=1: every
//       datagram sent, PROBE_LEASE_S: the lease. Exit 0: both pairs
//       delivered; 1: a pair matched and did not deliver; 2: none matched.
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

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <sys/wait.h>
#include <signal.h>
#include <unistd.h>
#include <string>
#include <thread>
#include <vector>

#include "devicePubSubTypes.h"
#include "tests/fastdds/support/hook_transport.hpp"
#include "tests/fastdds/support/secure_pki.hpp"

namespace fdds = eprosima::fastdds::dds;
namespace frtps = eprosima::fastrtps::rtps;
using clk = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

enum class Kind { kSpdp, kHandshake, kVolatile, kVolatileData, kRtpsProtected, kOther };

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::kSpdp: return "spdp";
    case Kind::kHandshake: return "handshake";
    case Kind::kVolatile: return "volatile";
    case Kind::kVolatileData: return "volatile-data";
    case Kind::kRtpsProtected: return "rtps-protected";
    default: return "other";
  }
}

// What a datagram carries, from its submessage ids (the volatile secure
// endpoints do not use RTPS protection: their submessages are SEC_PREFIX ...
// SEC_POSTFIX in a message of their own).
Kind classify(const uint8_t* d, uint32_t n) {
  if (n < 24 || std::memcmp(d, "RTPS", 4) != 0) return Kind::kOther;
  if (d[20] == 0x33) return Kind::kRtpsProtected;  // SRTPS_PREFIX
  uint32_t pos = 20;
  bool sec = false;
  uint32_t sec_body = 0;
  while (pos + 4 <= n) {
    const uint8_t id = d[pos];
    const bool le = (d[pos + 1] & 1) != 0;
    const uint16_t len = le ? static_cast<uint16_t>(d[pos + 2] | (d[pos + 3] << 8))
                            : static_cast<uint16_t>((d[pos + 2] << 8) | d[pos + 3]);
    if (id == 0x31) sec = true;
    if (id == 0x30 && len > sec_body) sec_body = len;
    if (id == 0x15 && pos + 16 <= n) {  // DATA: writer id at +12
      const uint8_t* w = d + pos + 12;
      if (w[0] == 0x00 && w[1] == 0x01 && w[2] == 0x00 && w[3] == 0xc2) return Kind::kSpdp;
      if (w[0] == 0x00 && w[1] == 0x02 && w[2] == 0x01 && w[3] == 0xc3) return Kind::kHandshake;
    }
    if (len == 0) break;
    pos += 4 + len;
  }
  if (sec) return sec_body > 200 ? Kind::kVolatileData : Kind::kVolatile;
  return Kind::kOther;
}

struct Rules {
  int drop_vol_data[2] = {0, 0};  // per sender (0 home, 1 clinic)
  int delay_rx_ms[2] = {0, 0};
  int delay_rx_from_ms[2] = {0, 0};
  int delay_rx_until_ms[2] = {1 << 30, 1 << 30};
  int drop_rtps_ms[2] = {0, 0};
  int drop_all_from_ms[2] = {-1, -1};
  int drop_all_until_ms[2] = {-1, -1};
  clk::time_point start = clk::now();
  std::mutex mutex;
  int dropped[2] = {0, 0};
};
Rules g_rules;
int g_lease_s = 5;

// Datagrams through the rules of g_rules; `who` 0: the home, 1: the clinic.
rehab::fastdds_test::TransportHooks filter_hooks(int who) {
  rehab::fastdds_test::TransportHooks hooks;
  hooks.send = [who](const frtps::octet* buf, uint32_t size) {
    const Kind k = classify(buf, size);
    if (std::getenv("PROBE_TRACE") != nullptr) {
      std::string ids;
      for (uint32_t pos = 20; pos + 4 <= size;) {
        const bool le = (buf[pos + 1] & 1) != 0;
        const uint16_t len = le ? static_cast<uint16_t>(buf[pos + 2] | (buf[pos + 3] << 8))
                                : static_cast<uint16_t>((buf[pos + 2] << 8) | buf[pos + 3]);
        char t[24];
        std::snprintf(t, sizeof t, " %02x/%u", buf[pos], len);
        ids += t;
        if (len == 0) break;
        pos += 4 + len;
      }
      std::printf("  send %s %s %u:%s\n", who == 0 ? "home" : "clinic", kind_name(k), size, ids.c_str());
    }
    {
      std::lock_guard<std::mutex> g(g_rules.mutex);
      const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(clk::now() - g_rules.start).count();
      bool drop = false;
      if (k == Kind::kVolatileData && g_rules.drop_vol_data[who] > 0) {
        --g_rules.drop_vol_data[who];
        drop = true;
      }
      if (k == Kind::kRtpsProtected && ms < g_rules.drop_rtps_ms[who]) drop = true;
      if (ms >= g_rules.drop_all_from_ms[who] && ms < g_rules.drop_all_until_ms[who]) {
        ++g_rules.dropped[who];
        return false;  // an outage: not printed
      }
      if (drop) {
        ++g_rules.dropped[who];
        std::printf("  [%5lld ms] dropped %s datagram of %u bytes from %s\n", static_cast<long long>(ms),
                    kind_name(k), size, who == 0 ? "home" : "clinic");
        return false;
      }
    }
    return true;
  };
  hooks.receive = [who](const frtps::octet* buf, uint32_t size,
                        const std::function<void(const frtps::octet*, uint32_t)>& deliver) {
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(clk::now() - g_rules.start).count();
    if (g_rules.delay_rx_ms[who] > 0 && ms >= g_rules.delay_rx_from_ms[who] && ms < g_rules.delay_rx_until_ms[who]) {
      std::this_thread::sleep_for(std::chrono::milliseconds(g_rules.delay_rx_ms[who]));
    }
    deliver(buf, size);
  };
  return hooks;
}

fdds::DomainParticipant* make_participant(const std::string& bundle, int who) {
  const rehab::fastdds_test::TransportHooks hooks = filter_hooks(who);
  fdds::DomainParticipantQos q =
      rehab::fastdds_test::loopback_udp_qos(who == 0 ? "probe-home" : "probe-clinic", who, 2, &hooks);
  // The leases of rehab_wan_secure (deploy/dds/rehab_profiles.xml).
  q.wire_protocol().builtin.discovery_config.leaseDuration = {g_lease_s, 0};
  q.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod = {1, 0};
  rehab::fastdds_test::add_builtin_security(q, bundle);
  return fdds::DomainParticipantFactory::get_instance()->create_participant(0, q);
}

struct Side {
  fdds::DomainParticipant* p = nullptr;
  fdds::Publisher* pub = nullptr;
  fdds::Subscriber* sub = nullptr;
  fdds::DataWriter* w = nullptr;
  fdds::DataReader* r = nullptr;
};

bool setup(Side& s, bool home, const std::string& pki) {
  s.p = make_participant(pki + (home ? "/identities/device-probe-1" : "/identities/clinic"), home ? 0 : 1);
  if (s.p == nullptr) return false;
  fdds::TypeSupport info(new rehab::msg::DeviceInfoPubSubType());
  fdds::TypeSupport hb(new rehab::msg::HeartbeatPubSubType());
  info.register_type(s.p);
  hb.register_type(s.p);
  auto* ti = s.p->create_topic("rehab/device_info", info.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  auto* th = s.p->create_topic("rehab/heartbeat", hb.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::PublisherQos pq;
  fdds::SubscriberQos sq;
  pq.partition().push_back(home ? "device/probe-1" : "clinic");
  sq.partition().push_back(home ? "clinic" : "device/probe-1");
  s.pub = s.p->create_publisher(pq);
  s.sub = s.p->create_subscriber(sq);
  fdds::DataWriterQos wq;
  fdds::DataReaderQos rq;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  if (home) {
    wq.durability().kind = fdds::TRANSIENT_LOCAL_DURABILITY_QOS;
    s.w = s.pub->create_datawriter(ti, wq);
    s.r = s.sub->create_datareader(th, rq);
  } else {
    rq.durability().kind = fdds::TRANSIENT_LOCAL_DURABILITY_QOS;
    s.w = s.pub->create_datawriter(th, wq);
    s.r = s.sub->create_datareader(ti, rq);
  }
  return s.w != nullptr && s.r != nullptr;
}

int take_count(fdds::DataReader* r, bool info) {
  int n = 0;
  fdds::SampleInfo si;
  if (info) {
    rehab::msg::DeviceInfo d;
    while (r->take_next_sample(&d, &si) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) n += si.valid_data ? 1 : 0;
  } else {
    rehab::msg::Heartbeat h;
    while (r->take_next_sample(&h, &si) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) n += si.valid_data ? 1 : 0;
  }
  return n;
}

// Two participants of one process must talk through the transport (and the
// crypto plugin), not the intraprocess shortcut.
void no_intraprocess() {
  eprosima::fastrtps::LibrarySettingsAttributes lib;
  lib.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(lib);
}

void teardown(Side& home, Side& clinic) {
  for (Side* s : {&home, &clinic}) {
    s->p->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(s->p);
  }
}

struct Counts {
  fdds::PublicationMatchedStatus iw, hw;
  fdds::SubscriptionMatchedStatus ir, hr;
  int info = 0, hb = 0;
};

// One period of the exchange: the clinic's heartbeat (and, every fifth, the
// home's DeviceInfo), 100 ms, then what each reader took and the matches.
void step(Side& home, Side& clinic, uint64_t& seq, Counts& c) {
  rehab::msg::Heartbeat h;
  h.participant_id("probe-clinic");
  h.role("clinic");
  h.heartbeat_sequence(++seq);
  clinic.w->write(&h);
  if (seq % 5 == 0) {
    rehab::msg::DeviceInfo info;
    info.device_id("probe-1");
    info.serial("PROBE");
    home.w->write(&info);
  }
  std::this_thread::sleep_for(100ms);
  c.info += take_count(clinic.r, true);
  c.hb += take_count(home.r, false);
  home.w->get_publication_matched_status(c.iw);
  clinic.r->get_subscription_matched_status(c.ir);
  clinic.w->get_publication_matched_status(c.hw);
  home.r->get_subscription_matched_status(c.hr);
}

void print(const char* what, const Counts& c) {
  std::printf("  %s: info writer matched %d reader matched %d received %d; heartbeat writer matched %d reader "
              "matched %d received %d\n",
              what, c.iw.current_count, c.ir.current_count, c.info, c.hw.current_count, c.hr.current_count, c.hb);
  std::fflush(stdout);
}

// The test's scenario, in a child process: `silent` (0 home, 1 clinic) sends
// nothing for 8 s once both pairs delivered.
int scenario(const std::string& pki, int silent) {
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
  no_intraprocess();
  g_rules.start = clk::now();
  Side home, clinic;
  if (!setup(clinic, false, pki) || !setup(home, true, pki)) return 3;
  uint64_t seq = 0;
  Counts c;
  auto deadline = clk::now() + 30s;
  while ((c.info == 0 || c.hb == 0) && clk::now() < deadline) step(home, clinic, seq, c);
  print("before the outage", c);
  if (c.info == 0 || c.hb == 0) {
    teardown(home, clinic);
    return 2;
  }
  {
    std::lock_guard<std::mutex> g(g_rules.mutex);
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(clk::now() - g_rules.start).count();
    g_rules.drop_all_from_ms[silent] = static_cast<int>(ms);
    g_rules.drop_all_until_ms[silent] = static_cast<int>(ms) + 8000;
  }
  // The side that hears nothing removes its peer when its lease (5 s)
  // expires: its matches with the peer's endpoints go.
  const auto outage_end = clk::now() + 8000ms;
  bool removed = false;
  while (clk::now() < outage_end) {
    step(home, clinic, seq, c);
    const bool gone = silent == 0 ? (c.ir.current_count == 0 && c.hw.current_count == 0)
                                  : (c.iw.current_count == 0 && c.hr.current_count == 0);
    removed = removed || gone;
  }
  print("end of the outage", c);
  if (!removed) {
    std::printf("  the %s's lease never expired at its peer during the outage\n", silent == 0 ? "home" : "clinic");
    std::fflush(stdout);
    teardown(home, clinic);
    return 4;
  }
  c.info = c.hb = 0;
  deadline = clk::now() + 20s;
  const auto again = clk::now();
  while ((c.info == 0 || c.hb == 0) && clk::now() < deadline) step(home, clinic, seq, c);
  print("after the outage", c);
  std::printf("  delivering again %s %.1f s after the outage\n", c.info > 0 && c.hb > 0 ? "within" : "not within",
              std::chrono::duration<double>(clk::now() - again).count());
  std::fflush(stdout);
  const int rc = c.info > 0 && c.hb > 0 ? 0 : 1;
  teardown(home, clinic);
  return rc;
}

}  // namespace

int probe_main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: fastdds_secure_rediscovery probe PKI_DIR SECONDS [RULE...]\n");
    return 3;
  }
  const std::string pki = argv[1];
  const int seconds = std::atoi(argv[2]);
  for (int i = 3; i < argc; ++i) {
    std::string r = argv[i];
    const auto c1 = r.find(':'), c2 = r.rfind(':');
    if (c1 == std::string::npos || c2 == c1) return 3;
    const std::string what = r.substr(0, c1), side = r.substr(c1 + 1, c2 - c1 - 1);
    const int v = std::atoi(r.c_str() + c2 + 1);
    const int who = side == "home" ? 0 : 1;
    if (what == "drop-vol-data") g_rules.drop_vol_data[who] = v;
    else if (what == "delay-rx") {
      g_rules.delay_rx_ms[who] = v;
      // @UNTIL or @FROM-UNTIL (ms after the start)
      if (const auto at = r.find('@', c2); at != std::string::npos) {
        const auto dash = r.find('-', at);
        if (dash != std::string::npos) {
          g_rules.delay_rx_from_ms[who] = std::atoi(r.c_str() + at + 1);
          g_rules.delay_rx_until_ms[who] = std::atoi(r.c_str() + dash + 1);
        } else {
          g_rules.delay_rx_until_ms[who] = std::atoi(r.c_str() + at + 1);
        }
      }
    }
    else if (what == "drop-rtps") g_rules.drop_rtps_ms[who] = v;
    else if (what == "drop-all") {
      g_rules.drop_all_from_ms[who] = v;
      const auto at = r.find('@', c2);
      if (at == std::string::npos) return 3;
      g_rules.drop_all_until_ms[who] = std::atoi(r.c_str() + at + 1);
    }
    else return 3;
  }
  if (const char* l = std::getenv("PROBE_LEASE_S")) g_lease_s = std::atoi(l);
  if (std::getenv("PROBE_LOG") != nullptr) {
    fdds::Log::SetVerbosity(fdds::Log::Kind::Info);
  } else {
    fdds::Log::SetVerbosity(fdds::Log::Kind::Warning);
  }
  no_intraprocess();

  g_rules.start = clk::now();
  Side home, clinic;
  if (!setup(clinic, false, pki) || !setup(home, true, pki)) {
    std::fprintf(stderr, "set-up failed\n");
    return 3;
  }
  rehab::msg::DeviceInfo info;
  info.device_id("probe-1");
  info.serial("PROBE");
  home.w->write(&info);

  // Deliveries are counted from the end of the last outage (drop-all), if
  // any: the pairs must deliver again after it.
  int outage_end_ms = std::max(g_rules.drop_all_until_ms[0], g_rules.drop_all_until_ms[1]);
  for (int w = 0; w < 2; ++w) {
    if (g_rules.delay_rx_from_ms[w] > 0) outage_end_ms = std::max(outage_end_ms, g_rules.delay_rx_until_ms[w]);
  }
  int info_rx = 0, hb_rx = 0;
  uint64_t seq = 0;
  const auto t0 = clk::now();
  const auto deadline = t0 + std::chrono::seconds(seconds);
  auto next_print = t0;
  auto next_info = t0;
  fdds::PublicationMatchedStatus iw, hw;
  fdds::SubscriptionMatchedStatus ir, hr;
  while (clk::now() < deadline) {
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(clk::now() - g_rules.start).count();
    rehab::msg::Heartbeat h;
    h.participant_id("probe-clinic");
    h.role("clinic");
    h.heartbeat_sequence(++seq);
    clinic.w->write(&h);
    if (clk::now() >= next_info) {
      next_info += 500ms;
      home.w->write(&info);
    }
    std::this_thread::sleep_for(100ms);
    const int i = take_count(clinic.r, true), b = take_count(home.r, false);
    if (ms >= outage_end_ms) {
      info_rx += i;
      hb_rx += b;
    }
    home.w->get_publication_matched_status(iw);
    clinic.r->get_subscription_matched_status(ir);
    clinic.w->get_publication_matched_status(hw);
    home.r->get_subscription_matched_status(hr);
    if (clk::now() >= next_print) {
      next_print += 500ms;
      std::printf("[%5lld ms] info: writer matched %d reader matched %d received %d | heartbeat: writer matched %d "
                  "reader matched %d received %d\n",
                  static_cast<long long>(ms), iw.current_count, ir.current_count, info_rx, hw.current_count,
                  hr.current_count, hb_rx);
      std::fflush(stdout);
    }
    if (info_rx > 0 && hb_rx > 0) break;
  }
  std::printf("result: info writer matched %d, reader matched %d, received %d; heartbeat writer matched %d, reader "
              "matched %d, received %d (after %d ms)\n",
              iw.current_count, ir.current_count, info_rx, hw.current_count, hr.current_count, hb_rx,
              std::max(outage_end_ms, 0));
  int rc = 0;
  if (info_rx == 0 || hb_rx == 0) {
    rc = (iw.current_count > 0 || ir.current_count > 0 || hw.current_count > 0 || hr.current_count > 0) ? 1 : 2;
  }
  std::fflush(stdout);
  for (Side* s : {&home, &clinic}) {
    s->p->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(s->p);
  }
  return rc;
}

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "probe") return probe_main(argc - 1, argv + 1);
  const char* env_src = std::getenv("REHAB_SOURCE_DIR");
  const std::string src = env_src ? env_src : REHAB_SOURCE_DIR_DEFAULT;
  char tmpl[] = "/tmp/rehab-secure-rediscovery.XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return 3;
  const std::string dir = tmpl, pki = dir + "/pki";
  if (!rehab::fastdds_test::make_pki(src, pki, {"probe-1"})) {
    std::fprintf(stderr, "set-up failed (rehab-pki from %s)\n", src.c_str());
    return 3;
  }
  int rc = 0;
  for (int silent = 0; silent < 2; ++silent) {
    std::printf("scenario: the %s silent for 8 s\n", silent == 0 ? "home" : "clinic");
    std::fflush(stdout);
    const pid_t k = fork();
    if (k == 0) {
      alarm(90);  // a wedged child fails the test by SIGALRM
      std::_Exit(scenario(pki, silent));
    }
    int st = 0;
    waitpid(k, &st, 0);
    const int one = WIFSIGNALED(st) ? 128 + WTERMSIG(st) : WEXITSTATUS(st);
    std::printf("scenario: %s (exit %d)\n", one == 0 ? "passed" : "FAILED", one);
    if (rc == 0) rc = one;
  }
  std::filesystem::remove_all(dir);
  return rc;
}
