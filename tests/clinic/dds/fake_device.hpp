#pragma once
// A small fake device participant for the clinic's tests: publishes its
// DeviceInfo (transient-local) and DeviceStatus (every 500 ms, as
// rehab-device's default status period), takes prescriptions
// and acknowledges each one: accepted, or rejected when the policy says so
// (a rejected one leaves the previously accepted prescription in force).
#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "devicePubSubTypes.h"
#include "device_statusPubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "device/dds/dds.hpp"

namespace rehab::clinic::testing {

struct Received {
  std::string id;
  std::uint32_t version = 0;
  bool active = true;
  bool accepted = false;
  std::string reason;
  std::string language;  // Prescription::language: the patient's
};

class FakeDevice {
 public:
  // Returns a reject reason, or nullopt to accept.
  using Policy = std::function<std::optional<std::string>(const msg::Prescription&)>;
  // serial / software_version: what its DeviceInfo announces (empty: "FAKE-<id>" / "fake-1").
  static Result<std::unique_ptr<FakeDevice>> start(const std::string& id, msg::DeviceModel model, Policy policy = {},
                                                   const std::string& serial = {},
                                                   const std::string& software_version = {});
  ~FakeDevice();
  // The prescription in force on this device (the last accepted one).
  std::optional<Received> in_force() const;
  std::vector<Received> received() const;
  // Silent: no DeviceStatus is written, the writer stays (matched but
  // silent, as a deaf home looks from the clinic).
  void set_silent(bool silent) { silent_ = silent; }

 private:
  FakeDevice() = default;
  void run();
  std::string id_;
  msg::DeviceModel model_ = msg::DEVICE_MODEL_UNKNOWN;
  Policy policy_;
  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Writer<msg::DeviceInfoPubSubType>> info_;
  std::unique_ptr<dds::Writer<msg::DeviceStatusPubSubType>> status_;
  std::unique_ptr<dds::Writer<msg::PrescriptionAckPubSubType>> ack_;
  std::unique_ptr<dds::Reader<msg::PrescriptionPubSubType>> rx_;
  mutable std::mutex m_;
  std::optional<Received> in_force_;
  std::vector<Received> received_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> silent_{false};
  std::thread thread_;
};

}  // namespace rehab::clinic::testing
