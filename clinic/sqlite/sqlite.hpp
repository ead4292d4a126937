#pragma once
// Internal to the SQLite stores (included by their .cpp files only): what
// clinic/pgsql/pg.hpp is to the PostgreSQL stores. A prepared statement with
// typed binds and column reads, row loops that turn a failed step into the
// store's own error, plain exec, transactions for migrations, and the file
// header check made before SQLite opens a file.
//
// Errors: the helpers never choose an error kind. They hand a Failure (the
// connection's extended result code and message) to the caller's `fail`
// function, which maps it onto the store's errors and names what was being
// done.
//
// Thread safety: a connection and its statements are used by one thread at a
// time (one store = one connection, opened with SQLITE_OPEN_NOMUTEX).
#include <sqlite3.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::sqlite {

// What the connection reported last.
struct Failure {
  int code = SQLITE_ERROR;  // extended result code (sqlite3_extended_result_codes is on in the stores)
  std::string message;
};

inline Failure failure(sqlite3* db) {
  if (db == nullptr) return {SQLITE_NOMEM, "out of memory"};
  return {sqlite3_extended_errcode(db), sqlite3_errmsg(db)};
}

// A prepared statement. Binds are sequential (1, 2, ...; numbered
// parameters ?N take the N-th bind); reset() starts again for the next row.
class Stmt {
 public:
  Stmt() = default;
  // flags: e.g. SQLITE_PREPARE_PERSISTENT for a statement kept for the connection's life.
  Stmt(sqlite3* db, std::string_view sql, unsigned flags = 0) : db_(db) {
    if (sqlite3_prepare_v3(db, sql.data(), static_cast<int>(sql.size()), flags, &s_, nullptr) != SQLITE_OK) {
      failure_ = sqlite::failure(db);
      sqlite3_finalize(s_);
      s_ = nullptr;
    }
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(Stmt&& o) noexcept : db_(o.db_), s_(std::exchange(o.s_, nullptr)), failure_(std::move(o.failure_)), i_(o.i_) {}
  Stmt& operator=(Stmt&& o) noexcept {
    std::swap(db_, o.db_);
    std::swap(s_, o.s_);
    std::swap(failure_, o.failure_);
    std::swap(i_, o.i_);
    return *this;
  }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  bool prepared() const { return s_ != nullptr; }
  explicit operator bool() const { return prepared(); }
  // Why preparing failed, else the connection's last failure.
  Failure failure() const { return prepared() ? sqlite::failure(db_) : failure_; }

  Stmt& reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
    i_ = 0;
    return *this;
  }

  Stmt& bind(std::int64_t v) {
    sqlite3_bind_int64(s_, ++i_, static_cast<sqlite3_int64>(v));
    return *this;
  }
  Stmt& bind(std::int32_t v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(std::uint32_t v) { return bind(static_cast<std::int64_t>(v)); }
  // Unsigned 64-bit counters are stored bit-cast to INTEGER (u64() reads them back).
  Stmt& bind(std::uint64_t v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(bool v) { return bind(static_cast<std::int64_t>(v ? 1 : 0)); }
  // NaN is stored as NULL (and real() reads NULL as NaN).
  Stmt& bind(double v) {
    if (std::isnan(v)) return bind_null();
    sqlite3_bind_double(s_, ++i_, v);
    return *this;
  }
  Stmt& bind(std::string_view v) {
    sqlite3_bind_text(s_, ++i_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& bind(const std::string& v) { return bind(std::string_view(v)); }
  Stmt& bind(const char* v) { return bind(std::string_view(v)); }
  template <class T>
  Stmt& bind(const std::optional<T>& v) {
    return v ? bind(*v) : bind_null();
  }
  Stmt& bind_null() {
    sqlite3_bind_null(s_, ++i_);
    return *this;
  }
  // "" binds NULL (an optional reference to another row).
  Stmt& bind_or_null(const std::string& v) { return v.empty() ? bind_null() : bind(v); }
  // The bytes are copied only when `copy` (else they must outlive the step).
  Stmt& bind_blob(const void* p, std::size_t n, bool copy = true) {
    sqlite3_bind_blob(s_, ++i_, p, static_cast<int>(n), copy ? SQLITE_TRANSIENT : SQLITE_STATIC);
    return *this;
  }

  // SQLITE_ROW, SQLITE_DONE or an error code.
  int step() { return s_ == nullptr ? SQLITE_MISUSE : sqlite3_step(s_); }

  bool is_null(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }
  std::int64_t i64(int c) const { return static_cast<std::int64_t>(sqlite3_column_int64(s_, c)); }
  std::uint64_t u64(int c) const { return static_cast<std::uint64_t>(i64(c)); }
  std::uint32_t u32(int c) const { return static_cast<std::uint32_t>(i64(c)); }
  std::int32_t i32(int c) const { return static_cast<std::int32_t>(i64(c)); }
  bool boolean(int c) const { return i64(c) != 0; }
  double real(int c) const {
    if (is_null(c)) return std::numeric_limits<double>::quiet_NaN();
    return sqlite3_column_double(s_, c);
  }
  std::string text(int c) const {
    const auto* p = sqlite3_column_text(s_, c);
    if (p == nullptr) return {};
    return std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, c)));
  }
  std::optional<std::string> opt_text(int c) const {
    if (is_null(c)) return std::nullopt;
    return text(c);
  }
  const void* blob(int c, std::size_t& n) const {
    n = static_cast<std::size_t>(sqlite3_column_bytes(s_, c));
    return sqlite3_column_blob(s_, c);
  }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* s_ = nullptr;
  Failure failure_;
  int i_ = 0;
};

// ------------------------------------------------------------ row loops
//
// `read(const Stmt&)` returns the record of the current row, as a T or a
// Result<T>; `fail(const Failure&)` returns the store's error
// (tl::unexpected<Error>).

namespace detail {
template <class R>
struct IsResult : std::false_type {};
template <class T>
struct IsResult<Result<T>> : std::true_type {};
template <class R>
struct RowType {
  using type = R;
};
template <class T>
struct RowType<Result<T>> {
  using type = T;
};
template <class Read>
using RowOf = typename RowType<std::invoke_result_t<Read&, const Stmt&>>::type;
}  // namespace detail

// Runs a statement that returns no rows.
template <class Fail>
Status done(Stmt& s, Fail&& fail) {
  if (!s) return fail(s.failure());
  const int rc = s.step();
  if (rc != SQLITE_DONE && rc != SQLITE_ROW) return fail(s.failure());
  return {};
}

// Every row (at most `limit`), in the statement's order.
template <class Read, class Fail>
Result<std::vector<detail::RowOf<Read>>> all(Stmt& s, Read&& read, Fail&& fail,
                                             std::size_t limit = std::numeric_limits<std::size_t>::max()) {
  std::vector<detail::RowOf<Read>> out;
  if (!s) return fail(s.failure());
  int rc = SQLITE_DONE;
  while (out.size() < limit && (rc = s.step()) == SQLITE_ROW) {
    auto r = read(static_cast<const Stmt&>(s));
    if constexpr (detail::IsResult<decltype(r)>::value) {
      if (!r) return tl::unexpected<Error>(std::move(r).error());
      out.push_back(std::move(*r));
    } else {
      out.push_back(std::move(r));
    }
  }
  if (rc != SQLITE_DONE && rc != SQLITE_ROW) return fail(s.failure());
  return out;
}

// The first row, or nullopt when there is none.
template <class Read, class Fail>
Result<std::optional<detail::RowOf<Read>>> first(Stmt& s, Read&& read, Fail&& fail) {
  auto rows = all(s, std::forward<Read>(read), std::forward<Fail>(fail), 1);
  if (!rows) return tl::unexpected<Error>(std::move(rows).error());
  if (rows->empty()) return std::optional<detail::RowOf<Read>>();
  return std::optional<detail::RowOf<Read>>(std::move(rows->front()));
}

// ------------------------------------------------------------ whole statements

// Runs one or more statements without results; the error is SQLite's message.
inline Status exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string m = err != nullptr ? err : failure(db).message;
    sqlite3_free(err);
    return error(std::move(m));
  }
  return {};
}

// A transaction for set-up code (migrations). BEGIN IMMEDIATE takes the write
// lock up front, so what is read inside still holds at COMMIT; destroyed
// without commit(), it rolls back.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) { begun_ = exec(db, "BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (begun_ && !done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  const Status& begun() const { return begun_; }
  Status commit() {
    auto st = exec(db_, "COMMIT");
    if (st) done_ = true;
    return st;
  }

 private:
  sqlite3* db_;
  Status begun_;
  bool done_ = false;
};

// Checks, without SQLite, that `path` is an SQLite database or an empty file
// (which SQLite treats as an empty database). The error says what is wrong
// in a few words ("cannot read", "is not a SQLite database (...)") for the
// caller to put after the file's name.
inline Status check_header(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return error("cannot read");
  // A database starts with its 100-byte header; anything shorter is not one.
  char h[100] = {};
  f.read(h, sizeof h);
  const auto n = f.gcount();
  if (n == 0) return {};
  if (n < static_cast<std::streamsize>(sizeof h))
    return error("is not a SQLite database (file of " + std::to_string(n) + " bytes)");
  if (std::memcmp(h, "SQLite format 3\0", 16) != 0) return error("is not a SQLite database (bad header)");
  return {};
}

}  // namespace rehab::sqlite
