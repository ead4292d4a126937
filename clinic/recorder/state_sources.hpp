#pragma once
// Which stream a device's state is recorded from, when rehab-recorder reads
// both rehab/device_state_batch and rehab/device_state (--per-sample-state).
//
// The batch topic is the recorder's stream (idl/state_batch.idl). A device
// that publishes no batches (older device software, third-party devices) is
// recorded from its per-sample DeviceState until its first batch arrives;
// from then on only its batches count. At that hand-over the samples of the
// batch that were already stored from the per-sample stream are skipped, so
// the gap detector never sees the sequence go backwards (which it would
// record as a counter reset) and nothing is stored twice.
//
// Thread-safe: the per-sample and the batch reader threads call it; `store`
// runs under the lock, so what is queued for a device keeps the order in
// which the hand-over was decided. Allocates only for a device seen first.
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

namespace rehab::recorder {

class StateSources {
 public:
  // A per-sample DeviceState of `device` with sequence `seq`: store(seq) is
  // called unless the device sends batches. True when it was stored.
  template <class Store>
  bool single(std::string_view device, std::uint64_t seq, Store&& store) {
    std::lock_guard l(mu_);
    Source& s = find(device);
    if (s.batches) return false;
    s.last_single = seq;
    s.any_single = true;
    store();
    return true;
  }

  // A batch of `device`: store(handover, last_single) is called. handover is
  // true for the device's first batch after samples were stored from its
  // per-sample stream: then the batch's samples with a sequence number
  // <= last_single are stored already and must be skipped.
  template <class Store>
  void batch(std::string_view device, Store&& store) {
    std::lock_guard l(mu_);
    Source& s = find(device);
    const bool handover = !s.batches && s.any_single;
    s.batches = true;
    store(handover, s.last_single);
  }

  bool sends_batches(std::string_view device) const {
    std::lock_guard l(mu_);
    auto it = sources_.find(device);
    return it != sources_.end() && it->second.batches;
  }

 private:
  struct Source {
    bool batches = false;      // a batch arrived: the per-sample stream is ignored
    bool any_single = false;   // a per-sample sample was stored
    std::uint64_t last_single = 0;
  };
  Source& find(std::string_view device) {
    auto it = sources_.find(device);
    if (it == sources_.end()) it = sources_.emplace(std::string(device), Source{}).first;
    return it->second;
  }
  mutable std::mutex mu_;
  std::map<std::string, Source, std::less<>> sources_;
};

}  // namespace rehab::recorder
