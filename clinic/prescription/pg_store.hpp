#pragma once
// PostgreSQL implementation of ClinicStore, for multi-site clinics: one
// database holds every site, each row carries the site id of its store
// (what one clinic.db per site is to SqliteClinicStore). Tables live in the
// schema rehab_clinic (the recorder's in rehab_recording: both may share a
// database).
//
// Same contract as SqliteClinicStore (store.hpp; the conformance tests in
// tests/clinic/prescription/test_pg_store.cpp hold both to it):
//  - every mutating call is one transaction with its audit entry; a failure
//    rolls all of it back. Writers of one site are serialised by a
//    transaction-scoped advisory lock taken first (SQLite's BEGIN IMMEDIATE),
//    so the checks made inside a transaction still hold at COMMIT.
//  - the schema is created or migrated on open, one transaction per version
//    (rehab_clinic.schema_version), under an advisory lock; a newer schema,
//    or a rehab_clinic schema with tables but no version, is refused untouched.
//    Back up with pg_dump before upgrading (there is no VACUUM INTO here).
//  - issued prescription versions and the audit log are immutable, enforced
//    by triggers in the database (UPDATE, DELETE, TRUNCATE are refused).
//  - every statement is prepared once per connection.
//  - errors carry an Errc: unique violations are kConflict, foreign-key and
//    check violations kInvalid, a lost connection kUnavailable, the rest
//    kStorage; messages name the URI without its password.
//
// Target: a libpq URI, postgresql://user@host/db[?site=<id>&...] (see
// clinic/pgsql/uri.hpp).
//
// Thread safety: one instance is one connection and is not thread-safe (the
// service serialises calls, clinic/service/core.hpp). Several instances and
// processes may share one database and one site.
#include <memory>
#include <optional>
#include <string>

#include "clinic/prescription/rules.hpp"

namespace rehab::prescription {

inline constexpr int kPgClinicSchemaVersion = 6;

struct PgClinicOptions {
  // Tests only: stop migrating at this schema version (to build old schemas).
  std::optional<int> migrate_to;
};

// ClinicRules (rules.hpp) over the rows of one site: the rules are
// ClinicRules', the connection, migrations and SQL this class's.
class PgClinicStore final : public ClinicRules {
 public:
  static Result<std::unique_ptr<PgClinicStore>> open(const std::string& uri, const PgClinicOptions& options = {});
  ~PgClinicStore() override;

  const std::string& site() const { return site_; }
  // The URI without its password.
  const std::string& shown() const { return shown_; }

 private:
  PgClinicStore(std::unique_ptr<ClinicRows> rows, std::string site, std::string shown);

  std::string site_;
  std::string shown_;
};

}  // namespace rehab::prescription
