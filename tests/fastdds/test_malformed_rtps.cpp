// Regression tests of the RTPS receive path's bounds
// (deploy/fastdds/patches/0003-rtps-parser-bounds.patch, 0011, 0016-0018).
//
// Each case builds one malformed datagram by hand and hands it to a
// participant's receiver through the in-process inject transport
// (support/inject_transport.hpp): the library's whole receive path, no
// sockets. Each case runs in a child process (2 GiB address-space limit,
// killed after kChildTimeout) so that a crash, an abort or a hang of the
// unpatched library fails that case only; the parent asserts that the child
// exited 0 (the participant survived the datagram and still works), and for
// the allocation cases that it never grew past kMaxRssKb.
//   * DATA(p) whose PID_IDENTITY_TOKEN announces 8 million properties (a
//     9-byte count): the unpatched reader allocates and constructs them all
//     (about 600 MB) before reading one.
//   * the same with 8 million binary properties (CVE-2024-30258's fix bounds
//     both sequences; about 500 MB unpatched).
//   * DATA(p) whose token's binary property announces a 512 MiB value: the
//     unpatched reader allocates it before checking the message's length.
//   * DATA_FRAG of a matched writer holding a sample's last fragment with
//     4 of its 1024 bytes, the datagram ending at a page followed by an
//     inaccessible one: the unpatched reader copies 1024 bytes (SIGSEGV).
//   * the same with fragments 1 to 64 of a 64 KiB sample, the last included
//     (CVE-2026-22590: a large sample size, a few bytes): the unpatched
//     reader copies 64 KiB.
//   * GAP of a matched writer for [1, 2^40): the unpatched reader walks the
//     range one number at a time under its mutex (a hang).
//   * GAP for [3, 2^40), above a hole: the unpatched reader also inserts each
//     number into a set (a hang, then out of memory).
//   * HEARTBEAT of a matched writer whose first available number is 2^40
//     (CVE-2025-65016): the low mark jumps there at once, then the unpatched
//     reader walks its notification mark up to it one number at a time under
//     its mutex (a hang).
//   * DATA(w) numbered 2^40 to the SEDP publications reader, then a HEARTBEAT
//     of the peer's SEDP writer making it available (patch 0011): the
//     builtin history stores it and the unpatched reader walks 2^40 numbers
//     to notify it (a hang; 0003 does not cover this walk).
//   * HEARTBEAT of a matched writer, not final, first = last =
//     (INT32_MAX, 0xFFFFFFFE) (patch 0017, GHSA-6m2p-wjv5-386v): the
//     unpatched reader's answer adds 255 to it and SequenceNumber_t's
//     operator+ asserts (SIGABRT).
//   * DATA(w) of the peer's SEDP writer whose PID_DATA_REPRESENTATION, or
//     PID_DATASHARING, announces 2^32 - 1 elements in a 4-byte parameter
//     (patch 0018, CVE-2026-49861): the unpatched reader pushes one element
//     per announced one, reads failing, until std::bad_alloc (gigabytes).
//   * DATA(w) whose PID_PARTITION holds a name of size 0xFFFFFFF8 (patch
//     0018, CVE-2026-102681): the unpatched reader's position moves 8 bytes
//     back, and it stores the same two names in turn 2^32 - 1 times.
//   * a TCP control message (logical port 0) of 4 bytes, shorter than its
//     16-byte header, whose header length says 4 (patch 0016): the unpatched
//     listener wraps the payload size to 2^64 - 12, sizes a 4 GiB payload
//     (std::bad_alloc under the child's limit, std::terminate: SIGABRT) and
//     copies into it. On a real TCPv4 listener on 127.0.0.1.
//   * an eProsima statistics submessage followed by another submessage: the
//     unpatched receiver asserts that it ends the datagram (SIGABRT; found by
//     the fuzz target).
//   * the CDR readers themselves (inline in CDRMessage.hpp, so compiled from
//     the headers of the Fast DDS this build uses, as the library's own
//     sources are): a string size and a readData length that wrap the 32-bit
//     bound check, property, binary-property and data-holder counts and an
//     octet-vector size larger than the message. Unpatched, the wrapped size
//     passes the check and the others allocate before checking.
// Inside deploy/netns-exec (label dds), though nothing here uses a network.
#include <gtest/gtest.h>

#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/rtps/messages/CDRMessage.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <mutex>
#include <new>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/fastdds/support/inject_transport.hpp"
#include "tests/fastdds/support/rtps_bytes.hpp"
#include "tests/fastdds/support/rtps_rig.hpp"
#include "tests/fastdds/support/tcp_qos.hpp"

namespace rf = rehab::fastdds_test;
using rf::Bytes;
using rf::param;
using rf::rtps_header;
using rf::submessage;
using namespace std::chrono_literals;

namespace {

constexpr auto kChildTimeout = 20s;
constexpr long kMaxRssKb = 256 * 1024;
constexpr rlim_t kAddressSpace = rlim_t{2} << 30;

// ---- datagrams --------------------------------------------------------------

// An SPDP DATA(p) of a participant with this prefix whose PID_IDENTITY_TOKEN
// holds `token` (a DataHolder's encoding).
std::vector<uint8_t> spdp_with_token(const Bytes& token) {
  const std::array<uint8_t, 12> prefix{0x01, 0x0f, 0x52, 0x48, 0x4c, 0x4b, 0, 0, 0, 0, 0, 0x66};
  Bytes pl;
  pl.u8(0).u8(3).u16(0);  // PL_CDR_LE encapsulation (big-endian id), options
  param(pl, 0x0050, rf::participant_guid(prefix));                               // PID_PARTICIPANT_GUID
  param(pl, 0x0015, Bytes{}.u8(2).u8(3));                                        // PID_PROTOCOL_VERSION
  param(pl, 0x0016, Bytes{}.u8(1).u8(15));                                       // PID_VENDORID
  param(pl, 0x1001, token);                                                      // PID_IDENTITY_TOKEN
  pl.u16(0x0001).u16(0);                                                         // PID_SENTINEL
  Bytes m = rtps_header(prefix);
  submessage(m, 0x15, 0x04, rf::spdp_data_body(1).raw(pl));  // DATA, D flag
  return m.b;
}

std::vector<uint8_t> entity(const eprosima::fastrtps::rtps::GUID_t& guid) {
  return {guid.entityId.value, guid.entityId.value + 4};
}

// ---- child processes ---------------------------------------------------------

struct ChildResult {
  bool timed_out = false;
  int status = 0;
  long maxrss_kb = 0;
  std::string describe() const {
    char s[128];
    if (timed_out) {
      std::snprintf(s, sizeof s, "hung (killed after %lld s)", static_cast<long long>(kChildTimeout.count()));
    } else if (WIFSIGNALED(status)) {
      std::snprintf(s, sizeof s, "killed by signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
    } else {
      std::snprintf(s, sizeof s, "exit %d", WEXITSTATUS(status));
    }
    return std::string(s) + ", max RSS " + std::to_string(maxrss_kb / 1024) + " MiB";
  }
  bool ok() const { return !timed_out && WIFEXITED(status) && WEXITSTATUS(status) == 0; }
};

ChildResult run_child(const std::function<int()>& body) {
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    rlimit lim{kAddressSpace, kAddressSpace};
    setrlimit(RLIMIT_AS, &lim);
    if (std::getenv("REHAB_FDDS_LOG") == nullptr) {
      rf::silence_fastdds_log();
    } else {
      eprosima::fastdds::dds::Log::SetVerbosity(eprosima::fastdds::dds::Log::Kind::Info);
    }
    const int rc = body();
    std::fflush(nullptr);
    _exit(rc);  // no teardown: the verdict is in
  }
  ChildResult r;
  const auto deadline = std::chrono::steady_clock::now() + kChildTimeout;
  rusage usage{};
  while (true) {
    const pid_t done = wait4(pid, &r.status, WNOHANG, &usage);
    if (done == pid) {
      break;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      r.timed_out = true;
      kill(pid, SIGKILL);
      wait4(pid, &r.status, 0, &usage);
      break;
    }
    std::this_thread::sleep_for(20ms);
  }
  r.maxrss_kb = usage.ru_maxrss;
  return r;
}

template <typename Pred>
bool wait_for(Pred pred, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) {
      return false;
    }
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

// Each rig's reader and writer match their own participant's too: matched
// with the other rig means two.
bool matched(rf::RtpsRig& a, rf::RtpsRig& b) {
  eprosima::fastdds::dds::SubscriptionMatchedStatus rs;
  eprosima::fastdds::dds::PublicationMatchedStatus ws;
  for (rf::RtpsRig* r : {&a, &b}) {
    r->reader->get_subscription_matched_status(rs);
    r->writer->get_publication_matched_status(ws);
    if (rs.current_count < 2 || ws.current_count < 2) {
      return false;
    }
  }
  return true;
}

// Child exit codes.
constexpr int kNoMatch = 10;
constexpr int kDeaf = 11;
constexpr int kMute = 12;

// A target and a peer, matched over the loopback; then `inject` (given both)
// and `check` (0 when the target still works). The child exits without
// tearing them down (leaked on purpose: the verdict is in).
int with_matched_pair(const std::function<void(rf::RtpsRig&, rf::RtpsRig&)>& inject,
                      const std::function<int(rf::RtpsRig&, rf::RtpsRig&)>& check) {
  new rf::InjectLoopback();
  auto& target = *new rf::RtpsRig(rf::kTargetPrefix, 0, "target");
  auto& peer = *new rf::RtpsRig(rf::kPeerPrefix, 1, "peer");
  if (!wait_for([&] { return matched(target, peer); }, 10s)) {
    return kNoMatch;
  }
  inject(target, peer);
  return check(target, peer);
}

// The target still receives the peer's samples.
int target_hears(rf::RtpsRig& target, rf::RtpsRig& peer) {
  size_t got = 0;
  const bool ok = wait_for(
      [&] {
        peer.write({1, 2, 3, 4});
        got += target.take_all();
        return got > 0;
      },
      5s);
  return ok ? 0 : kDeaf;
}

// The peer still receives the target's samples (the target's reader may
// rightly drop the peer's after a GAP that voids its sequence numbers).
int target_talks(rf::RtpsRig& target, rf::RtpsRig& peer) {
  size_t got = 0;
  const bool ok = wait_for(
      [&] {
        target.write({5, 6, 7, 8});
        got += peer.take_all();
        return got > 0;
      },
      5s);
  return ok ? 0 : kMute;
}

// After a malformed DATA(p): the same target still discovers and hears a
// peer (nothing the datagram left behind blocks it).
int spdp_case(const std::vector<uint8_t>& datagram) {
  auto& target = *new rf::RtpsRig(rf::kTargetPrefix, 0, "target");
  rf::InjectHub::instance().deliver(rf::kMetatrafficMulticastPort, datagram.data(),
                                    static_cast<uint32_t>(datagram.size()));
  std::printf("datagram of %zu bytes delivered\n", datagram.size());
  new rf::InjectLoopback();
  auto& peer = *new rf::RtpsRig(rf::kPeerPrefix, 1, "peer");
  if (!wait_for([&] { return matched(target, peer); }, 10s)) {
    return kNoMatch;
  }
  return target_hears(target, peer);
}

std::vector<uint8_t> gap(rf::RtpsRig& target, rf::RtpsRig& peer, uint64_t start, uint64_t base) {
  Bytes body;
  body.raw(entity(target.reader->guid()).data(), 4).raw(entity(peer.writer->guid()).data(), 4);
  body.sn(start).sn(base).u32(0);  // gapStart, gapList: base, 0 bits
  Bytes m = rtps_header(rf::kPeerPrefix);
  submessage(m, 0x08, 0, body);
  return m.b;
}

std::vector<uint8_t> heartbeat(rf::RtpsRig& target, rf::RtpsRig& peer, uint64_t first, uint64_t last) {
  Bytes body;
  body.raw(entity(target.reader->guid()).data(), 4).raw(entity(peer.writer->guid()).data(), 4);
  body.sn(first).sn(last).u32(0x7000'0000);  // a count above any the peer's writer has sent
  Bytes m = rtps_header(rf::kPeerPrefix);
  submessage(m, 0x07, 0x02, body);  // HEARTBEAT, final: no answer asked
  return m.b;
}

// A DATA_FRAG of the peer's writer to the target's reader announcing
// fragments [first, first + count) of `fragment` bytes of a `sample`-byte
// sample, of which it holds 4 bytes; the datagram ends where an inaccessible
// page starts, so that a reader copying what the fragments imply crashes.
void deliver_data_frag_at_page_end(rf::RtpsRig& target, rf::RtpsRig& peer, uint32_t first, uint16_t count,
                                   uint16_t fragment, uint32_t sample) {
  Bytes body;
  body.u16(0).u16(28);  // extraFlags, octetsToInlineQos
  body.raw(entity(target.reader->guid()).data(), 4).raw(entity(peer.writer->guid()).data(), 4);
  body.sn(1000).u32(first).u16(count).u16(fragment).u32(sample);
  body.u8(0).u8(1).u8(0).u8(0);  // the 4 bytes that are here
  Bytes m = rtps_header(rf::kPeerPrefix);
  submessage(m, 0x16, 0, body);
  const size_t page = static_cast<size_t>(sysconf(_SC_PAGESIZE));
  auto* area =
      static_cast<uint8_t*>(mmap(nullptr, 2 * page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0));
  mprotect(area + page, page, PROT_NONE);
  uint8_t* at = area + page - m.b.size();
  std::memcpy(at, m.b.data(), m.b.size());
  rf::InjectHub::instance().deliver(rf::kTargetUserPort, at, static_cast<uint32_t>(m.b.size()));
}

// A DATA(w) of the peer's SEDP publications writer to the target's SEDP
// publications reader whose parameter list is PID_ENDPOINT_GUID (a writer of
// the peer: the listener keys the change by it, and drops a change without
// one before parsing the rest), `params`, then PID_SENTINEL, numbered 1000,
// and a HEARTBEAT of that writer with first = last = 1000: the reader takes
// it at once, whatever the peer's writer sent before, and its listener parses
// it (WriterProxyData::readFromCDRMessage).
void deliver_sedp_writer_data(const Bytes& params) {
  const std::array<uint8_t, 4> reader{0, 0, 3, 0xc7};
  const std::array<uint8_t, 4> writer{0, 0, 3, 0xc2};
  const uint64_t sn = 1000;
  Bytes guid;
  guid.raw(rf::kPeerPrefix.data(), 12).u8(0).u8(0).u8(0x10).u8(0x03);
  Bytes data;
  data.u16(0).u16(16).raw(reader.data(), 4).raw(writer.data(), 4).sn(sn);
  data.u8(0).u8(3).u16(0);  // PL_CDR_LE
  param(data, 0x005a, guid);  // PID_ENDPOINT_GUID
  data.raw(params).u16(0x0001).u16(0);  // the parameters, PID_SENTINEL
  Bytes hb;
  hb.raw(reader.data(), 4).raw(writer.data(), 4).sn(sn).sn(sn).u32(0x7000'0000);
  Bytes m = rtps_header(rf::kPeerPrefix);
  submessage(m, 0x15, 0x04, data);  // DATA(w), D flag
  submessage(m, 0x07, 0x02, hb);    // HEARTBEAT, final
  rf::InjectHub::instance().deliver(rf::kTargetMetatrafficPort, m.b.data(), static_cast<uint32_t>(m.b.size()));
}

// A TCP listener's port for the TCP case (inside the test's own namespace).
constexpr uint16_t kTcpListenerPort = 17651;

// The names of the participants one discovered (Fast DDS's threads).
class DiscoveredNames : public eprosima::fastdds::dds::DomainParticipantListener {
 public:
  void on_participant_discovery(eprosima::fastdds::dds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT) return;
    std::lock_guard<std::mutex> lock(mutex_);
    names_.insert(info.info.m_participantName.to_string());
  }
  bool has(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex_);
    return names_.count(name) != 0;
  }

 private:
  std::mutex mutex_;
  std::set<std::string> names_;
};

void expect_survives(const char* what, const ChildResult& r, bool check_rss) {
  std::printf("%s: %s\n", what, r.describe().c_str());
  EXPECT_TRUE(r.ok()) << what << ": " << r.describe();
  if (check_rss) {
    EXPECT_LT(r.maxrss_kb, kMaxRssKb) << what << ": " << r.describe();
  }
}

}  // namespace

TEST(FastddsMalformedRtps, PropertySequenceCountIsBoundedByTheMessage) {
  Bytes token;
  token.str("DDS:Auth:PKI-DH:1.0").u32(8'000'000);  // 8 million properties, none there
  const auto datagram = spdp_with_token(token);
  expect_survives("DATA(p) token with 8e6 properties", run_child([&] { return spdp_case(datagram); }), true);
}

TEST(FastddsMalformedRtps, BinaryPropertySequenceCountIsBoundedByTheMessage) {
  Bytes token;
  token.str("DDS:Auth:PKI-DH:1.0").u32(0).u32(8'000'000);  // no properties, 8 million binary ones, none there
  const auto datagram = spdp_with_token(token);
  expect_survives("DATA(p) token with 8e6 binary properties", run_child([&] { return spdp_case(datagram); }),
                  true);
}

TEST(FastddsMalformedRtps, OctetVectorLengthIsBoundedByTheMessage) {
  Bytes token;
  token.str("DDS:Auth:PKI-DH:1.0").u32(0).u32(1).str("c.id").u32(0x2000'0000);  // a 512 MiB value, none there
  const auto datagram = spdp_with_token(token);
  expect_survives("DATA(p) token with a 512 MiB binary value", run_child([&] { return spdp_case(datagram); }),
                  true);
}

TEST(FastddsMalformedRtps, ShortLastDataFragIsRejected) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          deliver_data_frag_at_page_end(target, peer, 2, 1, 1024, 2048);  // fragment 2 of 2
        },
        target_hears);
  });
  expect_survives("DATA_FRAG with a short last fragment", r, false);
}

TEST(FastddsMalformedRtps, WholeSampleDataFragOfAFewBytesIsRejected) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          deliver_data_frag_at_page_end(target, peer, 1, 64, 1024, 65536);  // fragments 1-64 of 64
        },
        target_hears);
  });
  expect_survives("DATA_FRAG of fragments 1-64 (the last) with 4 bytes", r, false);
}

TEST(FastddsMalformedRtps, GapFromTheLowMarkIsSettledAtOnce) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          const auto m = gap(target, peer, 1, uint64_t{1} << 40);
          rf::InjectHub::instance().deliver(rf::kTargetUserPort, m.data(), static_cast<uint32_t>(m.size()));
        },
        target_talks);
  });
  expect_survives("GAP [1, 2^40)", r, true);
}

TEST(FastddsMalformedRtps, GapAboveAHoleIsBounded) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          const auto m = gap(target, peer, 3, uint64_t{1} << 40);
          rf::InjectHub::instance().deliver(rf::kTargetUserPort, m.data(), static_cast<uint32_t>(m.size()));
        },
        target_talks);
  });
  expect_survives("GAP [3, 2^40)", r, true);
}

TEST(FastddsMalformedRtps, HeartbeatFarAheadIsSettledAtOnce) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          const uint64_t far = uint64_t{1} << 40;
          const auto m = heartbeat(target, peer, far, far);
          rf::InjectHub::instance().deliver(rf::kTargetUserPort, m.data(), static_cast<uint32_t>(m.size()));
        },
        target_talks);
  });
  expect_survives("HEARTBEAT first = last = 2^40", r, true);
}

TEST(FastddsMalformedRtps, DataFarAheadOfAnSedpReaderIsSettledAtOnce) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig&, rf::RtpsRig&) {
          // The SEDP publications reader and writer (builtin entity ids).
          const std::array<uint8_t, 4> reader{0, 0, 3, 0xc7};
          const std::array<uint8_t, 4> writer{0, 0, 3, 0xc2};
          const uint64_t far = uint64_t{1} << 40;
          Bytes data;
          data.u16(0).u16(16).raw(reader.data(), 4).raw(writer.data(), 4);
          data.sn(far).u8(0).u8(3).u8(0).u8(0).u16(0x0001).u16(0);  // PL_CDR_LE, PID_SENTINEL
          Bytes hb;
          hb.raw(reader.data(), 4).raw(writer.data(), 4).sn(far + 1).sn(far + 1).u32(0x7000'0000);
          Bytes m = rtps_header(rf::kPeerPrefix);
          submessage(m, 0x15, 0x04, data);  // DATA(w), D flag
          submessage(m, 0x07, 0x02, hb);    // HEARTBEAT, final
          rf::InjectHub::instance().deliver(rf::kTargetMetatrafficPort, m.b.data(), static_cast<uint32_t>(m.b.size()));
        },
        target_talks);
  });
  expect_survives("SEDP DATA(w) 2^40, then HEARTBEAT first = 2^40 + 1", r, true);
}

TEST(FastddsMalformedRtps, HeartbeatAtTheTopOfTheSequenceNumbersIsIgnored) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig& target, rf::RtpsRig& peer) {
          const uint64_t top = 0x7FFF'FFFF'FFFF'FFFEull;  // (INT32_MAX, 0xFFFFFFFE)
          Bytes body;
          body.raw(entity(target.reader->guid()).data(), 4).raw(entity(peer.writer->guid()).data(), 4);
          body.sn(top).sn(top).u32(0x7000'0000);
          Bytes m = rtps_header(rf::kPeerPrefix);
          submessage(m, 0x07, 0, body);  // HEARTBEAT, not final: the reader answers it
          rf::InjectHub::instance().deliver(rf::kTargetUserPort, m.b.data(), static_cast<uint32_t>(m.b.size()));
          // The answer (an ACKNACK, where the sums are made) leaves from the event thread after the
          // reader's heartbeat response delay (5 ms by default): the check alone can end the child first.
          std::this_thread::sleep_for(200ms);
        },
        target_talks);
  });
  expect_survives("HEARTBEAT first = last = (INT32_MAX, 0xFFFFFFFE), not final", r, false);
}

TEST(FastddsMalformedRtps, SedpDataRepresentationCountIsBoundedByTheParameter) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig&, rf::RtpsRig&) {
          Bytes params;
          param(params, 0x0073, Bytes{}.u32(0xFFFF'FFFFu));  // PID_DATA_REPRESENTATION, 2^32 - 1 ids, none there
          deliver_sedp_writer_data(params);
        },
        target_talks);
  });
  expect_survives("SEDP DATA(w), PID_DATA_REPRESENTATION of 2^32 - 1 ids", r, true);
}

TEST(FastddsMalformedRtps, SedpDataSharingDomainCountIsBoundedByTheParameter) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig&, rf::RtpsRig&) {
          Bytes params;
          param(params, 0x8006, Bytes{}.u32(0xFFFF'FFFFu));  // PID_DATASHARING, 2^32 - 1 domains, none there
          deliver_sedp_writer_data(params);
        },
        target_talks);
  });
  expect_survives("SEDP DATA(w), PID_DATASHARING of 2^32 - 1 domains", r, true);
}

TEST(FastddsMalformedRtps, SedpPartitionSizeCannotMoveThePositionBack) {
  const auto r = run_child([] {
    return with_matched_pair(
        [](rf::RtpsRig&, rf::RtpsRig&) {
          Bytes names;
          // 2^32 - 1 names; the first of size 0xFFFFFFF8 (+ 0 padding: the position moves 8 bytes
          // back, onto the count, read next as a size of 0xFFFFFFFF, + 1 padding: it stays), then "AAA".
          names.u32(0xFFFF'FFFFu).u32(0xFFFF'FFF8u).raw("AAA", 4);
          Bytes params;
          param(params, 0x0029, names);  // PID_PARTITION
          deliver_sedp_writer_data(params);
        },
        target_talks);
  });
  expect_survives("SEDP DATA(w), PID_PARTITION name of size 0xFFFFFFF8", r, true);
}

TEST(FastddsMalformedRtps, TcpControlMessageShorterThanItsHeaderIsRefused) {
  namespace fdds = eprosima::fastdds::dds;
  const auto r = run_child([] {
    auto* factory = fdds::DomainParticipantFactory::get_instance();
    auto* seen = new DiscoveredNames();
    fdds::DomainParticipant* listener =
        factory->create_participant(0, rf::loopback_tcp_qos("listener", kTcpListenerPort, 0), seen);
    if (listener == nullptr) {
      return kNoMatch;
    }
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(kTcpListenerPort);
    inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
    if (fd < 0 || connect(fd, reinterpret_cast<const sockaddr*>(&to), sizeof to) != 0) {
      std::puts("cannot connect to the listener");
      return kNoMatch;
    }
    Bytes frame;
    frame.raw("RTCP", 4).u32(14 + 4).u32(0).u16(0);  // TCP header: length, CRC, logical port 0 (control)
    frame.u8(0xD1).u8(0x02).u16(4);                  // BIND_CONNECTION_REQUEST whose length is 4
    if (send(fd, frame.b.data(), frame.b.size(), 0) != static_cast<ssize_t>(frame.b.size())) {
      return kNoMatch;
    }
    std::this_thread::sleep_for(500ms);  // the listener's receive thread has the message by then
    close(fd);
    fdds::DomainParticipant* client =
        factory->create_participant(0, rf::loopback_tcp_qos("client", 0, kTcpListenerPort), nullptr);
    if (client == nullptr) {
      return kNoMatch;
    }
    return wait_for([&] { return seen->has("client"); }, 10s) ? 0 : kDeaf;
  });
  expect_survives("TCP control message of 4 bytes", r, false);
}

TEST(FastddsMalformedRtps, StatisticsSubmessageNotLastIsIgnored) {
  Bytes m = rtps_header(rf::kPeerPrefix);
  submessage(m, 0x80, 0, Bytes{}.raw(std::vector<uint8_t>(56, 0).data(), 56));  // statistics, right size
  submessage(m, 0x01, 0, Bytes{});                                              // PAD after it
  const auto datagram = m.b;
  expect_survives("statistics submessage before a PAD", run_child([&] { return spdp_case(datagram); }), false);
}

// A DATA(p) named `name` whose PID_PROPERTY_LIST holds one property, its
// value "v" sized 1 (with_nul: 2, the NUL included).
std::vector<uint8_t> spdp_with_property(uint8_t last, const std::string& name, bool with_nul) {
  const std::array<uint8_t, 12> prefix{0x01, 0x0f, 0x52, 0x48, 0x4c, 0x4b, 0, 0, 0, 0, 0, last};
  Bytes properties;
  properties.u32(1).str("rehab.key");
  if (with_nul) {
    properties.str("v");
  } else {
    properties.u32(1).u8('v').align4();
  }
  Bytes pl;
  pl.u8(0).u8(3).u16(0);
  param(pl, 0x0050, rf::participant_guid(prefix));  // PID_PARTICIPANT_GUID
  param(pl, 0x0015, Bytes{}.u8(2).u8(3));           // PID_PROTOCOL_VERSION
  param(pl, 0x0016, Bytes{}.u8(1).u8(15));          // PID_VENDORID
  param(pl, 0x0002, Bytes{}.u32(100).u32(0));       // PID_PARTICIPANT_LEASE_DURATION
  Bytes locator;
  locator.u32(1).u32(7998).u32(0).u32(0).u32(0).u8(127).u8(0).u8(0).u8(1);
  param(pl, 0x0032, locator);                       // PID_METATRAFFIC_UNICAST_LOCATOR
  param(pl, 0x0062, Bytes{}.str(name));             // PID_ENTITY_NAME
  param(pl, 0x0059, properties);                    // PID_PROPERTY_LIST
  pl.u16(0x0001).u16(0);
  Bytes m = rtps_header(prefix);
  submessage(m, 0x15, 0x04, rf::spdp_data_body(1).raw(pl));
  return m.b;
}

// Patch 0022: a property string holds its NUL within its size, else the
// DATA(p) is refused (ParameterProperty_t reads the strings with strlen, past
// the list when the NUL is missing). The same DATA(p) with the NUL is
// discovered: the case proves the refusal is the string's doing.
TEST(FastddsMalformedRtps, PropertyStringWithoutItsNulIsRefused) {
  const auto r = run_child([] {
    auto& target = *new rf::RtpsRig(rf::kTargetPrefix, 0, "target");
    auto* names = new DiscoveredNames();
    target.participant->set_listener(names);
    for (const auto& d : {spdp_with_property(0x71, "with-nul", true), spdp_with_property(0x72, "no-nul", false)}) {
      rf::InjectHub::instance().deliver(rf::kMetatrafficMulticastPort, d.data(), static_cast<uint32_t>(d.size()));
    }
    if (!wait_for([&] { return names->has("with-nul"); }, 5s)) {
      std::printf("the DATA(p) with its NUL was not discovered\n");
      return 3;
    }
    if (names->has("no-nul")) {
      std::printf("the DATA(p) whose property value lacks its NUL was discovered\n");
      return 4;
    }
    return 0;
  });
  std::printf("property string without its NUL: %s\n", r.describe().c_str());
  EXPECT_TRUE(r.ok()) << r.describe() << " (3: control case not discovered; 4: the malformed one was)";
}

// Patch 0024: a participant without security leases no decode buffers; a
// SEC_PREFIX submessage (or an SRTPS_PREFIX message), which its security
// manager answers with "decoded" (no crypto plugin), must be dropped, not
// read from a buffer that is not there (the first version of 0024: SIGSEGV
// in readSubmessageHeader, found by the fuzz smoke).
TEST(FastddsMalformedRtps, SecurePrefixToAnOpenParticipantIsDropped) {
  Bytes sec = rtps_header(rf::kPeerPrefix);
  submessage(sec, 0x31, 0, Bytes{}.u32(0).u32(0));  // SEC_PREFIX, 8 bytes
  submessage(sec, 0x01, 0, Bytes{});                // PAD
  const auto submessage_level = sec.b;
  expect_survives("SEC_PREFIX to an open participant", run_child([&] { return spdp_case(submessage_level); }),
                  false);
  Bytes srtps = rtps_header(rf::kPeerPrefix);
  submessage(srtps, 0x33, 0, Bytes{}.u32(0).u32(0));  // SRTPS_PREFIX
  const auto message_level = srtps.b;
  expect_survives("SRTPS_PREFIX to an open participant", run_child([&] { return spdp_case(message_level); }), false);
}

TEST(FastddsMalformedRtps, CdrReadersCheckLengthsBeforeUse) {
  namespace fr = eprosima::fastrtps::rtps;
  const auto r = run_child([] {
    std::setvbuf(stdout, nullptr, _IONBF, 0);  // a crash must not eat what was printed
    int failed = 0;
    auto message = [](std::initializer_list<uint32_t> words) {
      fr::CDRMessage_t m(64);
      m.msg_endian = fr::LITTLEEND;
      for (uint32_t w : words) {
        std::memcpy(m.buffer + m.length, &w, 4);
        m.length += 4;
      }
      return m;
    };
    // The allocations first, the copy that crashes an unpatched reader last.
    {
      auto m = message({8'000'000});
      fr::PropertySeq seq;
      const bool ok = fr::CDRMessage::readPropertySeq(&m, seq);
      if (ok || seq.size() > 0) {
        std::printf("readPropertySeq made %zu properties of a 4-byte message\n", seq.size());
        failed |= 4;
      }
    }
    {
      auto m = message({8'000'000});
      fr::BinaryPropertySeq seq;
      const bool ok = fr::CDRMessage::readBinaryPropertySeq(&m, seq);
      if (ok || seq.size() > 0) {
        std::printf("readBinaryPropertySeq made %zu binary properties of a 4-byte message\n", seq.size());
        failed |= 16;
      }
    }
    {
      auto m = message({8'000'000});  // a ParticipantGenericMessage's data holders (secure participants)
      fr::DataHolderSeq seq;
      const bool ok = fr::CDRMessage::readDataHolderSeq(&m, seq);
      if (ok || seq.size() > 0) {
        std::printf("readDataHolderSeq made %zu data holders of a 4-byte message\n", seq.size());
        failed |= 32;
      }
    }
    {
      auto m = message({0x2000'0000});
      std::vector<fr::octet> v;
      fr::CDRMessage::readOctetVector(&m, &v);
      if (v.capacity() > 0) {
        std::printf("readOctetVector allocated %zu bytes for a 4-byte message\n", v.capacity());
        failed |= 8;
      }
    }
    try {
      auto m = message({0, 0xFFFF'FFF8u, 0, 0});  // a string at 4 whose size wraps pos + size
      m.pos = 4;
      std::string str;
      if (fr::CDRMessage::readString(&m, &str)) {
        std::puts("readString accepted a size of 0xFFFFFFF8");
        failed |= 1;
      }
    } catch (const std::bad_alloc&) {
      std::puts("readString: the wrapped size passed its check (bad_alloc)");
      failed |= 1;
    }
    {
      auto m = message({0, 0, 0, 0, 0, 0, 0, 0});
      m.pos = 16;
      fr::octet out[16];
      if (fr::CDRMessage::readData(&m, out, 0xFFFF'FFF8u)) {  // would copy 4 GiB
        std::puts("readData accepted a length of 0xFFFFFFF8");
        failed |= 2;
      }
    }
    return failed;
  });
  expect_survives("CDR readers", r, false);
}
