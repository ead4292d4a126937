// Regression test of the PDP lease-check race
// (deploy/fastdds/patches/0004-pdp-lease-check-after-removal.patch): the
// assertion in PDP::check_remote_participant_liveliness (PDP.cpp:1140,
// assert(GUID_t::unknown() != remote_participant->m_guid)), seen in
// rehab-device at load 30+.
//
// The race: the lease timer's callback (event thread) waits for the
// PDP mutex while a receive thread removes the same remote participant
// (cancels the timer, clears the proxy, returns it to the pool); the callback
// then checks a cleared proxy. Here: a target participant on the inject
// transport; remote participants announced by hand with a 1 ms lease, each
// followed, after a random 0.3-1.7 ms (around its lease expiry, when its
// timer fires), by its own goodbye (a disposed DATA(p)) on this thread, in
// batches (many timers due at once keep the event thread busy). Exits 0 when
// no attempt hit the assertion (which aborts the process: SIGABRT), 1 when
// the target discovered none of them (the test would prove nothing).
//
//   fastdds_pdp_lease_race [ATTEMPTS] [SECONDS] [BATCH]   (1000000 40 50)
#include <fastdds/dds/domain/DomainParticipantListener.hpp>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <random>
#include <vector>

#include "tests/fastdds/support/inject_transport.hpp"
#include "tests/fastdds/support/rtps_bytes.hpp"
#include "tests/fastdds/support/rtps_rig.hpp"

namespace rf = rehab::fastdds_test;

namespace {

std::array<uint8_t, 12> prefix_of(uint32_t i) {
  return {0x01, 0x0f, 'R', 'A', 'C', 'E', 0, 0, static_cast<uint8_t>(i >> 24), static_cast<uint8_t>(i >> 16),
          static_cast<uint8_t>(i >> 8), static_cast<uint8_t>(i)};
}

// Counts what the target makes of the remote participants.
struct Counter : eprosima::fastdds::dds::DomainParticipantListener {
  std::atomic<uint32_t> discovered{0}, removed{0}, dropped{0};
  void on_participant_discovery(eprosima::fastdds::dds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using S = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    if (info.status == S::DISCOVERED_PARTICIPANT) {
      ++discovered;
    } else if (info.status == S::REMOVED_PARTICIPANT) {
      ++removed;
    } else if (info.status == S::DROPPED_PARTICIPANT) {
      ++dropped;
    }
  }
};

void deliver(const std::vector<uint8_t>& d) {
  rf::InjectHub::instance().deliver(rf::kMetatrafficMulticastPort, d.data(), static_cast<uint32_t>(d.size()));
}

}  // namespace

int main(int argc, char** argv) {
  const uint32_t attempts = argc > 1 ? static_cast<uint32_t>(std::strtoul(argv[1], nullptr, 10)) : 1000000;
  const double seconds = argc > 2 ? std::strtod(argv[2], nullptr) : 40.0;
  const uint32_t batch = argc > 3 ? static_cast<uint32_t>(std::strtoul(argv[3], nullptr, 10)) : 50;
  rf::silence_fastdds_log();
  auto& target = *new rf::RtpsRig(rf::kTargetPrefix, 0, "target");
  auto* counter = new Counter();
  target.participant->set_listener(counter);
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> delay_us(300, 1700);
  const auto start = std::chrono::steady_clock::now();
  uint32_t done = 0;
  // In batches: many lease timers due at once keep the event thread busy,
  // which is what widens the window on a loaded machine.
  while (done < attempts) {
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() > seconds) {
      break;
    }
    const uint32_t n = std::min<uint32_t>(batch, attempts - done);
    for (uint32_t k = 0; k < n; ++k) {
      deliver(rf::spdp_announcement(prefix_of(done + k + 1), 0, 4'294'967, 7999));  // 1 ms lease
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(delay_us(rng));
    while (std::chrono::steady_clock::now() < until) {
    }
    for (uint32_t k = 0; k < n; ++k) {
      deliver(rf::spdp_goodbye(prefix_of(done + k + 1)));
    }
    const uint32_t before = done;
    done += n;
    if (done / 2000 != before / 2000) {
      std::printf("%u attempts: %u discovered, %u removed by their goodbye, %u dropped at lease expiry\n", done,
                  counter->discovered.load(), counter->removed.load(), counter->dropped.load());
      std::fflush(stdout);
    }
  }
  std::printf("%u attempts in %.1f s, no assertion: %u discovered, %u removed by their goodbye, %u dropped\n", done,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
              counter->discovered.load(), counter->removed.load(), counter->dropped.load());
  std::fflush(stdout);
  std::_Exit(counter->discovered.load() > 0 ? 0 : 1);
}
