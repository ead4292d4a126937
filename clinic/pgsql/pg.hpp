#pragma once
// Internal to the PostgreSQL stores (included by their .cpp files only, so
// libpqxx stays a private dependency): connecting, describing failures,
// versioned schema migrations, number formatting that round-trips.
//
// Thread safety: the functions are reentrant; a pqxx::connection is not
// thread-safe and is used by one thread at a time (one store = one connection).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <span>
#include <string>

#include <pqxx/pqxx>

#include "clinic/pgsql/uri.hpp"
#include "device/core/result.hpp"

namespace rehab::pgsql {

// What went wrong in a libpqxx call, in one line.
struct Failure {
  std::string sqlstate;  // "" when not a server error
  std::string message;
  bool connection = false;  // the connection broke (server down, network)
};

inline std::string one_line(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  for (char& c : s) {
    if (c == '\n' || c == '\t') c = ' ';
  }
  return s;
}

inline Failure describe(const std::exception& e) {
  Failure f;
  f.message = one_line(e.what());
  if (const auto* s = dynamic_cast<const pqxx::sql_error*>(&e)) {
    f.sqlstate = s->sqlstate();
    // pqxx appends "Query was: ..." to some messages; keep the server's words.
    if (const auto q = f.message.find("Query was:"); q != std::string::npos) f.message = one_line(f.message.substr(0, q));
  }
  if (dynamic_cast<const pqxx::broken_connection*>(&e) != nullptr || f.sqlstate.starts_with("08")) f.connection = true;
  return f;
}

// One connection to the target, with application_name set and the store's
// schema first on the search path (unqualified names are the store's tables).
inline Result<std::unique_ptr<pqxx::connection>> connect(const Target& t, const std::string& application,
                                                          const std::string& schema) {
  std::string conninfo = t.conninfo;
  conninfo += (conninfo.find('?') == std::string::npos ? "?" : "&");
  conninfo += "application_name=" + application + "&connect_timeout=10";
  try {
    auto c = std::make_unique<pqxx::connection>(conninfo);
    pqxx::nontransaction n(*c);
    n.exec("SET search_path TO " + schema + ", pg_catalog");
    n.exec("SET client_min_messages TO warning");
    return c;
  } catch (const std::exception& e) {
    return error("cannot connect to PostgreSQL at " + t.shown + ": " + describe(e).message);
  }
}

struct Migration {
  int version;
  const char* what;
  const char* sql;
};

// Brings <schema> to `target` (each version in its own transaction, under an
// advisory lock so that two processes opening at once do not both migrate).
// Refuses a schema that holds tables but no RehabLink version table, and a
// schema version newer than this build's. Returns the version now stored.
inline Result<int> migrate(pqxx::connection& c, const std::string& schema, std::span<const Migration> migrations,
                           int target, const std::string& shown) {
  const std::string where = "PostgreSQL " + shown + " schema " + schema;
  int version = 0;
  try {
    for (;;) {
      pqxx::work tx(c);
      tx.exec("SELECT pg_advisory_xact_lock(hashtext('rehablink-schema:" + schema + "'))");
      tx.exec("CREATE SCHEMA IF NOT EXISTS " + schema);
      const bool has_meta =
          !tx.exec_params1("SELECT to_regclass($1) IS NULL", schema + ".schema_version")[0].as<bool>();
      if (!has_meta) {
        const auto tables = tx.exec_params1(
            "SELECT count(*) FROM information_schema.tables WHERE table_schema = $1", schema)[0].as<long>();
        if (tables != 0)
          return error(where + " holds " + std::to_string(tables) +
                       " tables but no RehabLink schema version; refusing to use it (left untouched)");
        tx.exec("CREATE TABLE schema_version (version INTEGER PRIMARY KEY, what TEXT NOT NULL, "
                "applied_utc_ns BIGINT NOT NULL)");
      }
      version = tx.exec1("SELECT COALESCE(MAX(version), 0) FROM schema_version")[0].as<int>();
      const int newest = migrations.empty() ? 0 : migrations.back().version;
      if (version > newest)
        return error(where + " has schema version " + std::to_string(version) + ", newer than this build's " +
                     std::to_string(newest) + "; use a newer RehabLink (left untouched)");
      const Migration* next = nullptr;
      for (const auto& m : migrations) {
        if (m.version == version + 1 && m.version <= target) next = &m;
      }
      if (next == nullptr) {
        tx.commit();
        return version;
      }
      try {
        tx.exec(next->sql);
      } catch (const std::exception& e) {
        return error(where + ": migration to version " + std::to_string(next->version) + " (" + next->what +
                     ") failed: " + describe(e).message + "; left at version " + std::to_string(version));
      }
      tx.exec_params("INSERT INTO schema_version (version, what, applied_utc_ns) VALUES ($1, $2, "
                     "(extract(epoch from clock_timestamp()) * 1e9)::bigint)",
                     next->version, next->what);
      tx.commit();
    }
  } catch (const std::exception& e) {
    return error(where + ": cannot open the schema: " + describe(e).message);
  }
}

// Doubles as text that reads back bit-exactly; NaN and infinities in
// PostgreSQL's spelling.
inline std::string num(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  char b[32];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

inline double parse_num(const char* s) {
  if (s == nullptr) return std::nan("");
  return std::strtod(s, nullptr);  // strtod reads NaN, Infinity, -Infinity too
}

}  // namespace rehab::pgsql
