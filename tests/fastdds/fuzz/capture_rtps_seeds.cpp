// Writes the seed corpus of fuzz_fastdds_rtps_receiver: the datagrams a peer
// participant sends to the target participant (rtps_rig.hpp) while they
// discover each other, match their endpoints and exchange samples, small
// ones (DATA) and ones larger than the peer's 1400-byte datagrams
// (DATA_FRAG), with the acknowledgements and heartbeats of reliable
// delivery. Both run in this process on the inject transport; a thread
// carries every datagram to its destination and saves the peer's ones to
// the target (distinct contents only).
//
//   fastdds_capture_rtps_seeds DIR [MAX_FILES]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/fastdds/support/inject_transport.hpp"
#include "tests/fastdds/support/rtps_rig.hpp"

namespace rf = rehab::fastdds_test;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s DIR [MAX_FILES]\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  const size_t max_files = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 48;
  rf::silence_fastdds_log();

  std::set<std::vector<uint8_t>> seen;
  size_t written = 0;
  rf::InjectLoopback loopback([&](const std::string& tag, uint32_t port, const uint8_t* data, uint32_t size) {
    const bool to_target =
        port == rf::kMetatrafficMulticastPort || port == rf::kTargetMetatrafficPort || port == rf::kTargetUserPort;
    std::vector<uint8_t> bytes(data, data + size);
    if (tag == "peer" && to_target && written < max_files && seen.insert(bytes).second) {
      char name[64];
      std::snprintf(name, sizeof name, "/seed-%03zu.rtps", written++);
      std::ofstream(dir + name, std::ios::binary)
          .write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    }
  });

  int rc = 0;
  {
    rf::RtpsRig target(rf::kTargetPrefix, 0, "target");
    rf::RtpsRig peer(rf::kPeerPrefix, 1, "peer", 1400);
    std::this_thread::sleep_for(std::chrono::seconds(2));
    // Taken as they come: the reader keeps the last 16 samples, its own
    // writer's included.
    size_t received = 0;
    for (int i = 0; i < 8; ++i) {
      peer.write(std::vector<uint8_t>(static_cast<size_t>(16 + 8 * i), static_cast<uint8_t>(i)));
      target.write(std::vector<uint8_t>(24, static_cast<uint8_t>(0x40 + i)));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      received += target.take_all();
    }
    for (int i = 0; i < 2; ++i) {
      peer.write(std::vector<uint8_t>(4000, static_cast<uint8_t>(0x80 + i)));
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    for (int i = 0; i < 100 && received < 10; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      received += target.take_all();
    }
    std::printf("target received %zu samples of the peer's 10; %zu seeds written\n", received, written);
    rc = received == 10 ? 0 : 1;
  }
  return rc;
}
