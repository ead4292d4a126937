#pragma once
// What the parts of the clinic service (clinic/service/core.hpp) share: the
// store and the one mutex that serialises it, the clock, the options, the
// log, and the access rule every part applies before it reads or changes a
// patient, device or prescription (the rule itself: core.hpp).
//
// Thread safety: lock() serialises the store; store() and the access
// functions below may only be called while that lock is held. now(),
// options() and log() are thread-safe.
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>

#include "clinic/prescription/store.hpp"
#include "device/core/log.hpp"
#include "clinic/service/types.hpp"

namespace rehab::clinic {

class ServiceContext {
 public:
  using Clock = std::function<std::int64_t()>;  // ns since 1970
  ServiceContext(std::unique_ptr<rx::ClinicStore> store, CoreOptions options, Clock clock);
  ServiceContext(const ServiceContext&) = delete;
  ServiceContext& operator=(const ServiceContext&) = delete;

  std::int64_t now() const { return clock_(); }
  const CoreOptions& options() const { return options_; }
  // The patient's calendar: their own time_zone, else the clinic's (also
  // for a stored name this host's tzdata no longer knows).
  TimeZone zone_of(const rx::Patient& pt) const {
    if (pt.time_zone.empty()) return options_.time_zone;
    auto z = TimeZone::named(pt.time_zone);
    return z ? *z : options_.time_zone;
  }
  // One line through the program's log (device/core/log.hpp): its severity
  // reaches journald, and the time is stamped once (by the journal under
  // systemd, by the log otherwise).
  void log(const std::string& line, rehab::log::Level level = rehab::log::Level::kInfo) const;

  [[nodiscard]] std::unique_lock<std::mutex> lock() const { return std::unique_lock<std::mutex>(mutex_); }
  // Only with lock() held.
  rx::ClinicStore& store() { return *store_; }

  rx::ChangeContext ctx(const Principal& p) const { return {p.actor(), clock_()}; }
  rx::ChangeContext system_ctx(const std::string& actor) const { return {actor, clock_()}; }

 private:
  std::unique_ptr<rx::ClinicStore> store_;
  CoreOptions options_;
  Clock clock_;
  mutable std::mutex mutex_;
};

Status require_admin(const Principal& p);

// ---- the access rule, with the store lock held.
namespace access {
// Whether p treats the patient (responsible therapist, care team; admins all).
bool treats(const Principal& p, const rx::Patient& pt);
// Audits a refused call ("access.denied", with `action`) and returns its error.
Error deny(ServiceContext& c, const Principal& p, const std::string& type, const std::string& id,
           const std::string& action, rx::Errc code, const std::string& message);
// The patient, device or prescription when p may see it; else kNotFound,
// one message for "missing" and "not yours", audited for non-admins.
Result<rx::Patient> patient(ServiceContext& c, const Principal& p, const std::string& id, const std::string& action);
Result<rx::Device> device(ServiceContext& c, const Principal& p, const std::string& id, const std::string& action);
Result<rx::PrescriptionVersion> prescription(ServiceContext& c, const Principal& p, const std::string& id,
                                             std::optional<std::uint32_t> version, const std::string& action);
// Ids of the patients p treats; nullopt for an admin (every patient).
Result<std::optional<std::set<std::string>>> treated(ServiceContext& c, const Principal& p);
// Whether p may validate or prescribe r (its patient, device and prescription).
Status prescribe(ServiceContext& c, const Principal& p, const PrescribeRequest& r, const std::string& action);
}  // namespace access

}  // namespace rehab::clinic
