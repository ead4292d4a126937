// Regression test of deploy/fastdds/patches/0023-pdp-removal-waits-for-discovery.patch:
// a remote participant removed while its discovery is still running on the
// receive thread leaves nothing matched with it.
//
// Fast DDS 2.9.1's PDP listener creates the proxy of a new participant under
// the PDP mutex, then releases it and, on the receive thread, calls the
// user's listener and assigns the participant's built-in endpoints with the
// proxy. A removal meanwhile (its lease expiring on the event thread, its
// goodbye on another receive thread) went ahead at once: it unmatched
// nothing (nothing was matched yet), cleared the proxy and returned it to the
// pool, while the receive thread went on reading it. Read while cleared, the
// proxy's property list is walked past its end (the fuzz smoke's
// heap-buffer-overflow in ParticipantProxyData::get_persistence_guid, a
// DATA(p) without a lease: 0 s); read after, the endpoints are matched with
// a participant no longer known, for good: the local SPDP and SEDP writers
// keep sending to it.
//
// Here the window is made wide instead of hit by chance: the listener holds
// the discovery of a participant announced with a 1 ms lease for 300 ms, so
// its lease expires inside it. The participant must be dropped once, and
// afterwards nothing may be sent to its locator. With 2.9.1 the drop runs
// beside the assignment and the target announces itself to the dropped
// participant's locator every few seconds.
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/rtps/participant/ParticipantDiscoveryInfo.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <thread>

#include "tests/fastdds/support/inject_transport.hpp"
#include "tests/fastdds/support/rtps_bytes.hpp"
#include "tests/fastdds/support/rtps_rig.hpp"

namespace rf = rehab::fastdds_test;
using namespace std::chrono_literals;
using Status = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;

namespace {

constexpr std::array<uint8_t, 12> kRemotePrefix{0x01, 0x0f, 'D', 'R', 'O', 'P', 0, 0, 0, 0, 0, 7};
constexpr uint32_t kRemotePort = 7999;
constexpr auto kHoldDiscovery = 300ms;

struct SlowListener : eprosima::fastdds::dds::DomainParticipantListener {
  std::atomic<int> discovered{0}, dropped{0}, removed{0};
  void on_participant_discovery(eprosima::fastdds::dds::DomainParticipant*, Status&& info) override {
    if (std::memcmp(info.info.m_guid.guidPrefix.value, kRemotePrefix.data(), kRemotePrefix.size()) != 0) {
      return;
    }
    if (info.status == Status::DISCOVERED_PARTICIPANT) {
      ++discovered;
      std::this_thread::sleep_for(kHoldDiscovery);  // the lease (1 ms) expires meanwhile
    } else if (info.status == Status::DROPPED_PARTICIPANT) {
      ++dropped;
      // Lets a drop that runs beside the assignment (2.9.1) clear the proxy
      // only after the assignment: the outcome is stale matches, not a race.
      std::this_thread::sleep_for(200ms);
    } else if (info.status == Status::REMOVED_PARTICIPANT) {
      ++removed;
    }
  }
};

}  // namespace

TEST(FastddsPdpRemovalDuringDiscovery, LeaseExpiryInsideDiscoveryLeavesNoEndpointMatched) {
  rf::silence_fastdds_log();
  rf::RtpsRig target(rf::kTargetPrefix, 0, "target");
  SlowListener listener;
  ASSERT_EQ(target.participant->set_listener(&listener), eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK);

  std::atomic<int> sent_to_remote{0};
  rf::InjectHub::instance().set_send_observer([&](const std::string&, uint32_t port, const uint8_t*, uint32_t) {
    if (port == kRemotePort) {
      ++sent_to_remote;
    }
  });

  const auto announcement = rf::spdp_announcement(kRemotePrefix, 0, 4'294'967, kRemotePort);  // 1 ms lease
  ASSERT_TRUE(rf::InjectHub::instance().deliver(rf::kMetatrafficMulticastPort, announcement.data(),
                                                static_cast<uint32_t>(announcement.size())));
  for (auto until = std::chrono::steady_clock::now() + 5s;
       listener.dropped.load() == 0 && std::chrono::steady_clock::now() < until;) {
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(listener.discovered.load(), 1);
  ASSERT_EQ(listener.dropped.load(), 1) << "the 1 ms lease did not expire";

  // Whatever the drop itself sent is over; from now on nothing may go to the
  // dropped participant (the SPDP writer announces every 3 s, the SEDP
  // writers send heartbeats to matched readers).
  std::this_thread::sleep_for(500ms);
  sent_to_remote = 0;
  std::this_thread::sleep_for(4s);
  rf::InjectHub::instance().set_send_observer(nullptr);
  EXPECT_EQ(sent_to_remote.load(), 0)
      << "the target still sends to the locator of a participant it dropped: endpoints matched after the drop";
  EXPECT_EQ(listener.dropped.load(), 1);
  EXPECT_EQ(listener.removed.load(), 0);
  target.participant->set_listener(nullptr);
}
