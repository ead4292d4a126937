#include "tests/clinic/dds/fake_device.hpp"

#include "device/core/clock.hpp"

namespace rehab::clinic::testing {

Result<std::unique_ptr<FakeDevice>> FakeDevice::start(const std::string& id, msg::DeviceModel model, Policy policy,
                                                   const std::string& serial, const std::string& software_version) {
  std::unique_ptr<FakeDevice> d(new FakeDevice());
  d->id_ = id;
  d->model_ = model;
  d->policy_ = std::move(policy);
  auto p = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "fake-" + id});
  if (!p) return tl::unexpected(p.error());
  d->participant_ = std::move(*p);
  // In the device's partition, as rehab-device (docs/deployment.md section 2).
  const dds::EndpointOptions own{.partitions = {dds::partition::device(id)}};
  auto iw = d->participant_->writer<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", own);
  auto sw = d->participant_->writer<msg::DeviceStatusPubSubType>(dds::topic::kDeviceStatus, "device_status", own);
  auto aw = d->participant_->writer<msg::PrescriptionAckPubSubType>(dds::topic::kPrescriptionAck, "prescription_ack", own);
  auto rr = d->participant_->reader<msg::PrescriptionPubSubType>(dds::topic::kPrescription, "prescription", own);
  if (!iw) return tl::unexpected(iw.error());
  if (!sw) return tl::unexpected(sw.error());
  if (!aw) return tl::unexpected(aw.error());
  if (!rr) return tl::unexpected(rr.error());
  d->info_ = std::move(*iw);
  d->status_ = std::move(*sw);
  d->ack_ = std::move(*aw);
  d->rx_ = std::move(*rr);
  msg::DeviceInfo info;
  info.device_id(id);
  info.model(model);
  info.serial(serial.empty() ? "FAKE-" + id : serial);
  info.software_version(software_version.empty() ? std::string("fake-1") : software_version);
  info.hardware_backend("sim");
  if (model == msg::DEVICE_MODEL_ULRR) {
    info.ulrr().l1_m(0.315);
    info.ulrr().l2_m(0.315);
    info.ulrr().l3_m(0.385);
    info.ulrr().l4_m(0.385);
    info.ulrr().lift_min_m(0.0);
    info.ulrr().lift_max_m(0.3);
  }
  info.max_handle_force_N(80.0);
  info.max_handle_torque_Nm(7.0);
  info.calibration_version(1);
  info.started().utc_ns(utc_ns());
  d->info_->write(info);
  d->thread_ = std::thread([raw = d.get()] { raw->run(); });
  return d;
}

FakeDevice::~FakeDevice() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  rx_.reset();
  ack_.reset();
  status_.reset();
  info_.reset();
  participant_.reset();
}

std::optional<Received> FakeDevice::in_force() const {
  std::lock_guard<std::mutex> lock(m_);
  return in_force_;
}

std::vector<Received> FakeDevice::received() const {
  std::lock_guard<std::mutex> lock(m_);
  return received_;
}

void FakeDevice::run() {
  std::uint64_t seq = 0;
  auto next_state = std::chrono::steady_clock::now();
  while (!stop_) {
    rx_->take([&](const msg::Prescription& p, const dds::fdds::SampleInfo&) {
      if (p.device_id().to_string() != id_) return;  // another device's instance
      Received r{p.prescription_id().to_string(), p.version(), p.active(), true, {}, p.language().to_string()};
      if (policy_)
        if (auto why = policy_(p)) {
          r.accepted = false;
          r.reason = *why;
        }
      msg::PrescriptionAck a;
      a.device_id(id_);
      a.prescription_id(r.id);
      a.version(r.version);
      a.status(r.accepted ? msg::ACK_ACCEPTED : msg::ACK_REJECTED);
      a.reject_reason(r.reason);
      a.timestamp().utc_ns(utc_ns());
      ack_->write(a);
      std::lock_guard<std::mutex> lock(m_);
      received_.push_back(r);
      if (r.accepted) in_force_ = r;
    });
    if (std::chrono::steady_clock::now() >= next_state) {
      msg::DeviceStatus s;
      s.device_id(id_);
      s.status_sequence(seq + 1);
      s.trigger(seq == 0 ? msg::STATUS_TRIGGER_FIRST : msg::STATUS_TRIGGER_PERIODIC);
      s.state_sequence_number(++seq * 50);  // as if at 100 Hz
      s.published().utc_ns(utc_ns());
      s.last_sample().utc_ns(utc_ns());
      s.mode(msg::EXERCISE_MODE_IDLE);
      s.safety(msg::SAFETY_OK);
      if (!silent_) status_->write(s);
      next_state += std::chrono::milliseconds(500);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

}  // namespace rehab::clinic::testing
