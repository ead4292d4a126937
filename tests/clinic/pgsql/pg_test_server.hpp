#pragma once
// The PostgreSQL server of the tests (CTest fixture pg_server, started by
// deploy/postgres/test-server): its URI from $REHAB_PG_URI or the file named
// by $REHAB_PG_URI_FILE. No server is a test failure, never a skip.
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>

#include <pqxx/pqxx>

namespace rehab::test {

inline std::string pg_uri() {
  if (const char* u = std::getenv("REHAB_PG_URI"); u != nullptr && *u != '\0') return u;
  if (const char* f = std::getenv("REHAB_PG_URI_FILE"); f != nullptr && *f != '\0') {
    std::ifstream in(f);
    std::string uri;
    if (std::getline(in, uri) && !uri.empty()) return uri;
    throw std::runtime_error(std::string("no PostgreSQL test server: ") + f +
                             " is missing or empty (did the pg_server fixture run? deploy/postgres/test-server)");
  }
  throw std::runtime_error(
      "no PostgreSQL test server: set REHAB_PG_URI or REHAB_PG_URI_FILE (ctest runs deploy/postgres/test-server)");
}

// A site id nobody else uses in this server (tests share one database).
inline std::string unique_site(const std::string& prefix) {
  static std::atomic<int> n{0};
  std::random_device rd;
  return prefix + "-" + std::to_string(getpid() % 100000) + "-" + std::to_string(rd() % 100000) + "-" +
         std::to_string(n.fetch_add(1));
}

inline std::string with_param(const std::string& uri, const std::string& param) {
  return uri + (uri.find('?') == std::string::npos ? "?" : "&") + param;
}

// The test URI with its database name replaced.
inline std::string with_database(const std::string& uri, const std::string& db) {
  const auto scheme = uri.find("://") + 3;
  const auto slash = uri.find('/', scheme);
  const auto q = uri.find('?', scheme);
  std::string out = uri.substr(0, slash == std::string::npos ? q : slash) + "/" + db;
  if (q != std::string::npos) out += uri.substr(q);
  return out;
}

// A new, empty database on the test server; returns its URI.
inline std::string fresh_database(const std::string& prefix) {
  std::string name = prefix + "_" + std::to_string(getpid()) + "_" + std::to_string(std::random_device{}() % 1000000);
  for (char& c : name) {
    if (c == '-') c = '_';
  }
  pqxx::connection c(pg_uri());
  pqxx::nontransaction n(c);
  n.exec("CREATE DATABASE " + name);
  return with_database(pg_uri(), name);
}

// Runs SQL against a URI (site= stripped), for tests that tamper with a database.
inline pqxx::result pg_exec(const std::string& uri, const std::string& sql) {
  std::string u = uri;
  if (const auto s = u.find("site="); s != std::string::npos) {
    const auto e = u.find('&', s);
    if (e == std::string::npos) {
      u.erase(s - 1);
    } else {
      u.erase(s, e - s + 1);
    }
  }
  pqxx::connection c(u);
  pqxx::work w(c);
  auto r = w.exec(sql);
  w.commit();
  return r;
}

}  // namespace rehab::test
