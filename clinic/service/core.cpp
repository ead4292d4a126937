#include "clinic/service/core.hpp"

#include <utility>

#include "device/core/clock.hpp"

namespace rehab::clinic {

ClinicCore::ClinicCore(std::unique_ptr<rx::ClinicStore> store, CoreOptions options, Clock clock)
    : context_(std::move(store), options, clock ? std::move(clock) : Clock(&utc_ns)),
      auth_(context_),
      directory_(context_),
      deliveries_(context_),
      prescriptions_(context_, deliveries_),
      fleet_(context_),
      sessions_(context_),
      calibrations_(context_, fleet_) {}

ClinicCore::~ClinicCore() = default;

int ClinicCore::schema_version() const {
  auto lock = context_.lock();
  return context_.store().schema_version();
}

}  // namespace rehab::clinic
