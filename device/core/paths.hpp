#pragma once
// The default paths of RehabLink's databases: one set for every tool and the
// systemd units (deploy/systemd), which tmpfiles.d creates on an installed
// host (deploy/systemd/rehablink.tmpfiles; docs/deployment.md section 4). So
// rehab-review, rehab-console --db and rehab-clinic --site-db on the clinic
// host find what rehab-clinic and rehab-recorder store.
//   /var/lib/rehablink/clinic/clinic.db  the clinic database (rehab-clinic's own, 0600)
//   /var/lib/rehablink/site/site.db      the site database (rehab-recorder writes it;
//                                        group rehablink-therapists may read it)
// $REHAB_DATA_DIR, when set and not empty, holds both instead (clinic.db,
// site.db): a demo or test run outside the installed layout.
#include <cstdlib>
#include <string>
#include <string_view>

namespace rehab::paths {

inline constexpr std::string_view kDataDir = "/var/lib/rehablink";
inline constexpr std::string_view kClinicDatabase = "/var/lib/rehablink/clinic/clinic.db";
inline constexpr std::string_view kSiteDatabase = "/var/lib/rehablink/site/site.db";

namespace detail {
inline std::string in_data_dir(std::string_view installed, std::string_view file) {
  if (const char* d = std::getenv("REHAB_DATA_DIR"); d != nullptr && *d != '\0') {
    return std::string(d) + "/" + std::string(file);
  }
  return std::string(installed);
}
}  // namespace detail

// The clinic database a tool opens when given none. Reads the environment
// (not thread-safe against setenv): call at start-up.
inline std::string clinic_database() { return detail::in_data_dir(kClinicDatabase, "clinic.db"); }

// The site database a tool opens when given none (same caveat).
inline std::string site_database() { return detail::in_data_dir(kSiteDatabase, "site.db"); }

}  // namespace rehab::paths
