#include "clinic/stores/open.hpp"

#include "clinic/pgsql/uri.hpp"
#include "clinic/prescription/pg_store.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/recording/pg_store.hpp"
#include "clinic/recording/sqlite_store.hpp"

namespace rehab::stores {

Result<std::unique_ptr<recording::SessionStore>> open_session_store(const std::string& db,
                                                                     const SessionStoreOptions& o) {
  if (pgsql::is_postgres_uri(db)) {
    recording::PgOptions po;
    po.read_only = o.read_only;
    auto s = recording::PgStore::open(db, po);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<recording::SessionStore>(std::move(*s));
  }
  recording::SqliteOptions so;
  so.read_only = o.read_only;
  // A reader checks the file before trusting it; a corrupt file is refused, never repaired.
  so.check = o.quick_check ? recording::IntegrityCheck::kQuick : recording::IntegrityCheck::kNone;
  auto s = recording::SqliteStore::open(db, so);
  if (!s) return tl::unexpected(s.error());
  return std::unique_ptr<recording::SessionStore>(std::move(*s));
}

Result<std::unique_ptr<prescription::ClinicStore>> open_clinic_store(const std::string& db) {
  if (pgsql::is_postgres_uri(db)) {
    auto s = prescription::PgClinicStore::open(db);
    if (!s) return tl::unexpected(s.error());
    return std::unique_ptr<prescription::ClinicStore>(std::move(*s));
  }
  auto s = prescription::SqliteClinicStore::open(db);
  if (!s) return tl::unexpected(s.error());
  return std::unique_ptr<prescription::ClinicStore>(std::move(*s));
}

std::string shown(const std::string& db) { return pgsql::is_postgres_uri(db) ? pgsql::redact_uri(db) : db; }

}  // namespace rehab::stores
