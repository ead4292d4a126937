#pragma once
// SQLite implementation of ClinicStore: one database file per clinic
// (default $REHAB_DATA_DIR/clinic.db, else /var/lib/rehablink/clinic/clinic.db).
//
// Opening is careful with what is on disk:
//  1. an existing file must start with the SQLite header, else it is refused
//     without being opened;
//  2. its application_id must be RehabLink clinic's ("RHCL"), or the file must
//     be an empty database; its schema version must not be newer than this
//     build's; PRAGMA quick_check must pass. A refused file is not modified.
//  3. pending schema migrations are applied, each in its own transaction
//     (schema version = PRAGMA user_version). Before the first migration of
//     a database that holds data, a copy is written beside it with
//     VACUUM INTO (<file>.pre-v<N>.bak), so an upgrade can be undone.
// Settings: WAL journal, synchronous = FULL (a committed prescription
// survives a power cut), foreign_keys = ON, busy_timeout so that the service
// and a local console can share the file.
// Immutability of issued prescription versions and of the audit log is
// enforced by triggers in the database itself, not only by this code.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "clinic/prescription/rules.hpp"

namespace rehab::prescription {

inline constexpr std::int32_t kClinicApplicationId = 0x5248434C;  // "RHCL"
inline constexpr int kClinicSchemaVersion = 6;

struct SqliteClinicOptions {
  int busy_timeout_ms = 5000;
  bool backup_before_migration = true;
  // Tests only: stop migrating at this schema version (to build old databases).
  std::optional<int> migrate_to;
};

// $REHAB_DATA_DIR/clinic.db, else /var/lib/rehablink/clinic/clinic.db (device/core/paths.hpp).
std::string default_clinic_database();

// ClinicRules (rules.hpp) over SQLite rows: the rules are ClinicRules', the
// file handling and the SQL this class's.
class SqliteClinicStore final : public ClinicRules {
 public:
  static Result<std::unique_ptr<SqliteClinicStore>> open(const std::string& path,
                                                         const SqliteClinicOptions& options = {});
  ~SqliteClinicStore() override;

  const std::string& path() const { return path_; }
  // The backup written before migrating, if any.
  const std::string& backup_path() const { return backup_path_; }
  // Files whose "other" permissions open() removed (one line each; the
  // database and its -wal/-shm are 0600 when created here).
  const std::vector<std::string>& restricted_modes() const { return restricted_modes_; }

 private:
  SqliteClinicStore(std::unique_ptr<ClinicRows> rows, std::string path, std::string backup_path,
                    std::vector<std::string> restricted_modes);

  std::string path_;
  std::string backup_path_;
  std::vector<std::string> restricted_modes_;
};

}  // namespace rehab::prescription
