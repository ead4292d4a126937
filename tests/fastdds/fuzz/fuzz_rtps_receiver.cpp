// libFuzzer target: Fast DDS's RTPS receive path (the patched library of
// deploy/fastdds, MessageReceiver and everything it calls: the submessage
// parsers, the parameter lists of discovery, the readers' and writers'
// protocol state machines).
//
// One participant (tests/fastdds/support/rtps_rig.hpp: a reliable writer and
// a reliable reader, DDS-Security compiled in but not enabled) on the
// in-process inject transport; each input is one datagram, handed to the
// receiver of each of its ports (SPDP multicast, metatraffic unicast, user
// unicast) on this thread, as if it had arrived from the network. The
// participant lives across inputs, so discovery state builds up the way it
// does on a real network: the seed corpus (captured by
// fastdds_capture_rtps_seeds from a peer talking to this very participant)
// first makes it discover the peer and match its endpoints, then feeds their
// DATA, DATA_FRAG, HEARTBEAT and ACKNACK traffic. A crash, a sanitizer report
// in our code or an abort from the library (its assertions are on) is a
// finding. The library itself is built by gcc without coverage
// instrumentation or sanitizers: libFuzzer sees no coverage inside it (it
// cannot steer towards new paths of the parser) and ASan sees only what
// reaches our code or crashes outright; docs/fuzzing.md.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "tests/fastdds/support/inject_transport.hpp"
#include "tests/fastdds/support/rtps_rig.hpp"

namespace rf = rehab::fastdds_test;

// At exit the participant factory deletes the participant, and 2.9.1's
// StatisticsListenersImpl deletes a StatisticsAncillary subclass through a
// base without a virtual destructor (StatisticsCommon.hpp:50): ASan's
// new-delete-type-mismatch, in the library's teardown, on every run. Not an
// input's doing, so that one check is off (docs/fuzzing.md).
extern "C" const char* __asan_default_options() { return "new_delete_type_mismatch=0"; }

namespace {

rf::RtpsRig& rig() {
  // Never destroyed: libFuzzer exits without unwinding, and tearing the
  // participant down at exit only costs time.
  static rf::RtpsRig* r = [] {
    rf::silence_fastdds_log();
    return new rf::RtpsRig(rf::kTargetPrefix, 0, "target");
  }();
  return *r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rf::RtpsRig& r = rig();
  // The transport's receive buffer: a real one never delivers more.
  if (size > 65500) {
    return -1;
  }
  const auto n = static_cast<uint32_t>(size);
  for (uint32_t port : {rf::kMetatrafficMulticastPort, rf::kTargetMetatrafficPort, rf::kTargetUserPort}) {
    rf::InjectHub::instance().deliver(port, data, n);
  }
  // Deserialize whatever reached the reader.
  r.take_all();
  return 0;
}
