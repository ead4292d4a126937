#pragma once
// One place that turns a --db value into a store: a postgresql:// (or
// postgres://) URI opens the PostgreSQL implementation (multi-site clinics,
// ?site=ID), anything else is a SQLite file. Used by rehab-review and
// rehab-console so that both read what the services write, on either backend.
// Set-up only (opens connections, may migrate); not for real-time threads.
#include <memory>
#include <string>

#include "clinic/prescription/store.hpp"
#include "clinic/recording/store.hpp"
#include "device/core/result.hpp"

namespace rehab::stores {

struct SessionStoreOptions {
  bool read_only = false;  // review: never writes, never creates, never migrates
  // SQLite: PRAGMA quick_check before trusting the file (O(its size)). A
  // service that opens the file for every request checks it once at start
  // and opens it without the check afterwards.
  bool quick_check = true;
};

// Errors name the file, or the URI with its password hidden.
Result<std::unique_ptr<recording::SessionStore>> open_session_store(const std::string& db,
                                                                     const SessionStoreOptions& o = {});
Result<std::unique_ptr<prescription::ClinicStore>> open_clinic_store(const std::string& db);

// What to show of `db` in messages: a URI's password is hidden.
std::string shown(const std::string& db);

}  // namespace rehab::stores
