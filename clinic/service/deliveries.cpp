#include "clinic/service/deliveries.hpp"

#include <utility>

namespace rehab::clinic {

using nlohmann::json;

std::optional<rx::PrescriptionVersion> Deliveries::in_force_of(const std::vector<rx::PrescriptionVersion>& versions) {
  for (auto it = versions.rbegin(); it != versions.rend(); ++it)
    if (it->delivery == rx::Delivery::kAccepted) return *it;
  return std::nullopt;
}

std::optional<rx::PrescriptionVersion> Deliveries::target_of(const std::vector<rx::PrescriptionVersion>& versions) {
  if (versions.empty()) return std::nullopt;
  // The newest version, unless the device refused it: then the one it
  // accepted last stays on the topic (a late joiner must get what is in force).
  if (versions.back().delivery != rx::Delivery::kRejected) return versions.back();
  return in_force_of(versions);
}

rx::PrescriptionVersion Deliveries::with_language(rx::PrescriptionVersion v) {
  // A patient that cannot be read leaves the language to the display: the
  // plan still goes out.
  if (auto pt = c_.store().patient(v.patient_id)) v.language = pt->language;
  return v;
}

void Deliveries::changed(const rx::PrescriptionVersion& target) {
  auto v = with_language(target);
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    queue_[v.device_id] = std::move(v);  // a newer target of the device replaces the one not taken yet
  }
  queue_cv_.notify_all();
}

void Deliveries::changed_locked(const std::string& device_id) {
  auto versions = c_.store().device_versions(device_id);
  if (!versions) {
    // The periodic full reconcile of the link publishes it later.
    c_.log("cannot read prescriptions of device " + device_id + ": " + versions.error().message, rehab::log::Level::kError);
    return;
  }
  if (auto t = target_of(*versions)) changed(*t);
}

std::vector<rx::PrescriptionVersion> Deliveries::take_changes() {
  std::vector<rx::PrescriptionVersion> out;
  std::lock_guard<std::mutex> lock(queue_mutex_);
  out.reserve(queue_.size());
  for (auto& [id, v] : queue_) out.push_back(std::move(v));
  queue_.clear();
  return out;
}

bool Deliveries::wait_changes(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(queue_mutex_);
  return queue_cv_.wait_for(lock, timeout, [&] { return !queue_.empty(); });
}

std::vector<rx::PrescriptionVersion> Deliveries::publication_targets() {
  std::vector<rx::PrescriptionVersion> out;
  auto lock = c_.lock();
  auto ds = c_.store().devices();
  if (!ds) {
    c_.log("cannot read devices: " + ds.error().message, rehab::log::Level::kError);
    return out;
  }
  for (const auto& d : *ds) {
    auto versions = c_.store().device_versions(d.id);
    if (!versions) {
      c_.log("cannot read prescriptions of device " + d.id + ": " + versions.error().message, rehab::log::Level::kError);
      continue;
    }
    if (auto t = target_of(*versions)) out.push_back(with_language(std::move(*t)));
  }
  return out;
}

void Deliveries::mark_published(const rx::PrescriptionVersion& v, std::int64_t t_utc_ns) {
  auto lock = c_.lock();
  auto cur = c_.store().prescription(v.id, v.version);
  if (!cur) return;
  if (cur->delivery == rx::Delivery::kPending || cur->published_utc_ns == 0) {
    const auto state = cur->delivery == rx::Delivery::kPending ? rx::Delivery::kPublished : cur->delivery;
    if (auto ok = c_.store().set_delivery(v.id, v.version, state, cur->delivery_reason, t_utc_ns, 0,
                                       c_.system_ctx("system:dds"));
        !ok)
      c_.log("cannot record the publication of " + v.id + " v" + std::to_string(v.version) + ": " + ok.error().message, rehab::log::Level::kError);
  }
}

void Deliveries::on_ack(const Ack& a) {
  const std::string actor = "device:" + a.device_id;
  {
    auto lock = c_.lock();
    auto v = c_.store().prescription(a.prescription_id, a.version);
    if (!v) {
      c_.log("acknowledgement from " + a.device_id + " for unknown prescription " + a.prescription_id + " v" +
          std::to_string(a.version) + " ignored", rehab::log::Level::kWarning);
      (void)c_.store().append_audit({0, c_.now(), actor, "prescription.ack.unknown", "prescription", a.prescription_id,
                                  json({{"version", a.version}, {"accepted", a.accepted}}).dump()});
      return;
    }
    if (v->device_id != a.device_id) {
      c_.log("acknowledgement from " + a.device_id + " for " + a.prescription_id + " (a prescription of device " +
          v->device_id + ") ignored", rehab::log::Level::kWarning);
      (void)c_.store().append_audit({0, c_.now(), actor, "prescription.ack.mismatch", "prescription", a.prescription_id,
                                  json({{"version", a.version}, {"device_id", v->device_id}}).dump()});
      return;
    }
    const rx::ChangeContext c = c_.system_ctx(actor);
    if (a.accepted) {
      if (v->delivery != rx::Delivery::kAccepted || v->acked_utc_ns != a.t_utc_ns)
        (void)c_.store().set_delivery(v->id, v->version, rx::Delivery::kAccepted, "", 0, a.t_utc_ns, c);
      // Older versions of the device are no longer in force.
      auto all = c_.store().device_versions(a.device_id);
      if (all) {
        for (const auto& w : *all) {
          if (w.issue_seq >= v->issue_seq) continue;
          if (w.delivery == rx::Delivery::kAccepted || w.delivery == rx::Delivery::kPublished ||
              w.delivery == rx::Delivery::kPending)
            (void)c_.store().set_delivery(w.id, w.version, rx::Delivery::kSuperseded, "", 0, 0, c);
        }
      }
    } else {
      const std::string reason = a.reason.empty() ? "rejected without a reason" : a.reason;
      if (v->delivery != rx::Delivery::kRejected || v->delivery_reason != reason)
        (void)c_.store().set_delivery(v->id, v->version, rx::Delivery::kRejected, reason, 0, a.t_utc_ns, c);
      c_.log("device " + a.device_id + " rejected " + v->id + " v" + std::to_string(v->version) + ": " + reason, rehab::log::Level::kWarning);
    }
    // A refusal puts the version in force back on the topic.
    changed_locked(a.device_id);
  }
}


}  // namespace rehab::clinic
