#pragma once
// PostgreSQL connection targets of the clinic's stores (no libpq here: the
// services include this to choose a store from their --db option).
//
// A target is a libpq connection URI, postgresql://[user[:password]@][host][:port]/dbname[?param=value&...],
// plus one RehabLink parameter, site=<id> (default "default"): the site whose
// rows the store reads and writes. It is removed before the URI reaches
// libpq (which would refuse an unknown parameter). Several sites share one
// database; every row carries its site id (what separate files are to SQLite).
//
// Thread safety: pure functions, safe from any thread.
#include <string>
#include <string_view>

#include "device/core/result.hpp"

namespace rehab::pgsql {

inline constexpr const char* kDefaultSite = "default";

// True for "postgresql://..." and "postgres://..." (the libpq URI schemes).
bool is_postgres_uri(std::string_view s) noexcept;

// The URI with any password replaced by "***" (user:***@host, password=***),
// for error messages and logs.
std::string redact_uri(std::string_view uri);

struct Target {
  std::string conninfo;  // what libpq gets (site removed)
  std::string site;      // 1..32 of [A-Za-z0-9_-]
  std::string shown;     // redact_uri of the original, for messages
};

// Splits off site=; refuses a malformed site id or a URI that is not postgresql://.
Result<Target> parse_target(const std::string& uri);

// Site ids: 1..32 characters of [A-Za-z0-9_-].
bool valid_site(std::string_view site) noexcept;

}  // namespace rehab::pgsql
