#pragma once
// Deliveries: which version the prescription topic must carry per device,
// and the bookkeeping of what the devices made of it.
//  - Target of a device: its newest version, unless the device refused it;
//    then the version it accepted last stays on the topic (a device that
//    joins late must get what is in force).
//  - Acknowledgements: an accepted version supersedes the older ones, a
//    rejected one leaves the previously accepted version in force.
//  - Changes for the DDS link: a new version, a revocation or a refusal
//    hands the device's new target to the link (changed(), take_changes()),
//    so it publishes that one prescription instead of rescanning every
//    device; publication_targets() is the full scan the link still runs
//    every reconcile period (changes made by another process on the same
//    database, writes to retry).
//
// Thread safety: every public member is thread-safe. Lock order: the store
// lock (ServiceContext) before the change queue's own.
#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "clinic/service/context.hpp"

namespace rehab::clinic {

class Deliveries {
 public:
  explicit Deliveries(ServiceContext& c) : c_(c) {}
  Deliveries(const Deliveries&) = delete;
  Deliveries& operator=(const Deliveries&) = delete;

  // The target of one device's versions (issue order); nullopt: none.
  static std::optional<rx::PrescriptionVersion> target_of(const std::vector<rx::PrescriptionVersion>& versions);
  // The version the device accepted last; nullopt: none.
  static std::optional<rx::PrescriptionVersion> in_force_of(const std::vector<rx::PrescriptionVersion>& versions);

  // The version each device's prescription instance must carry now (every device).
  std::vector<rx::PrescriptionVersion> publication_targets();
  // The link wrote v to the topic (t_utc_ns: when).
  void mark_published(const rx::PrescriptionVersion& v, std::int64_t t_utc_ns);
  void on_ack(const Ack& a);

  // `target` is now its device's target: queued for the link (a newer
  // target of the same device replaces one not taken yet), with its
  // patient's language. The caller holds the store lock.
  void changed(const rx::PrescriptionVersion& target);
  // The same, with the store lock held, for a device whose target may have changed.
  void changed_locked(const std::string& device_id);
  // The targets changed since the last call, one per device (the link thread).
  std::vector<rx::PrescriptionVersion> take_changes();
  // Waits until a change is queued or the timeout passes; true when one is.
  bool wait_changes(std::chrono::milliseconds timeout);

 private:
  // v with its patient's language (PrescriptionVersion::language); the store lock held.
  rx::PrescriptionVersion with_language(rx::PrescriptionVersion v);

  ServiceContext& c_;
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::map<std::string, rx::PrescriptionVersion> queue_;  // device id -> its new target
};

}  // namespace rehab::clinic
