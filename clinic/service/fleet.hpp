#pragma once
// Fleet: what this clinic knows of its devices right now. The latest
// DeviceStatus and DeviceInfo of each device (online, mode, safety, session),
// what the recorder reports stored of it (RecordingProgress: whether a
// running session reaches the site database), the last-seen times it
// persists, the DDS link's state, and the health document built from them.
// devices() joins this live state to the stored devices and their
// prescription targets under the access rule (clinic/service/core.hpp).
//
// Thread safety: every public member is thread-safe. Lock order: the store
// lock (ServiceContext) is never taken while live_mutex_ is held.
#include <cstdint>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/service/context.hpp"

namespace rehab::clinic {

class Fleet {
 public:
  explicit Fleet(ServiceContext& c) : c_(c) {}
  Fleet(const Fleet&) = delete;
  Fleet& operator=(const Fleet&) = delete;

  // The devices p may see, with their live status and prescription targets.
  Result<std::vector<DeviceStatus>> devices(const Principal& p);
  Result<DeviceStatus> device(const Principal& p, const std::string& id);

  // ---- from the DDS link
  void on_device_info(const rx::DeviceInfoUpdate& u);
  void on_device_state(const std::string& device_id, const LiveState& s);
  // A RecordingProgress report (advanced_utc_ns is set here).
  void on_recording_progress(const std::string& device_id, RecordingView r);
  // Persists the last-seen times (at most every last_seen_flush) and purges
  // expired login sessions.
  void flush_last_seen();
  void set_link_state(bool up, const std::string& detail);
  // The DDS link's recovery of a device that is matched but silent (its
  // DeviceStatus writer matched, no status for the link's deadline): each
  // step is audited ("device.link.recover", actor "system", the step, the
  // silence and what was recreated) and the device's link shows "silent"
  // (instead of "offline") until it is heard again (audited
  // "device.link.recovered") or its writer goes away (no longer silent).
  void on_link_silent(const std::string& device_id, std::uint32_t step, double silent_s, const std::string& action);
  void on_link_heard(const std::string& device_id, bool recovered);

  // {"status", "service", "time_utc", "dds", "devices_online", "devices_not_recorded", "devices_silent"}.
  nlohmann::json health();

 private:
  // Whether a device's last state is recent enough to call it online; live_mutex_ held.
  bool online_locked(const LiveState& l, std::int64_t now) const;
  // recording_state() of one device from the maps below; live_mutex_ held.
  RecordingState recording_state_locked(const std::string& device_id, bool online, const LiveState* live,
                                        std::int64_t now) const;

  ServiceContext& c_;
  mutable std::mutex live_mutex_;
  std::map<std::string, LiveState> live_;
  std::map<std::string, std::int64_t> session_since_;  // device -> when its current session id was first seen
  std::map<std::string, RecordingView> recording_;
  std::map<std::string, std::int64_t> seen_pending_;  // device -> last seen, not yet persisted
  std::set<std::string> silent_;                      // matched but silent (on_link_silent)
  std::int64_t last_flush_utc_ns_ = 0;
  bool link_up_ = false;
  std::string link_detail_ = "not started";
};

}  // namespace rehab::clinic
