// RAII over sqlite3 with its return codes translated to Status in one function.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <span>
#include <string_view>
#include <vector>
#include <type_traits>

#include <sqlite3.h>

#include "common/core/result.hpp"

namespace livemap::sql {

// The one translation of sqlite3 result codes.
Status check(int rc, sqlite3* db, std::string_view what);

class Statement {
 public:
  Statement() = default;
  Statement(sqlite3* db, sqlite3_stmt* s) : db_(db), s_(s) {}
  ~Statement() { sqlite3_finalize(s_); }
  Statement(Statement&& o) noexcept : db_(o.db_), s_(o.s_) { o.s_ = nullptr; }
  Statement& operator=(Statement&& o) noexcept {
    if (this != &o) {
      sqlite3_finalize(s_);
      db_ = o.db_;
      s_ = o.s_;
      o.s_ = nullptr;
    }
    return *this;
  }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Binds by 1-based index.
  Statement& bind(int i, int64_t v) { sqlite3_bind_int64(s_, i, v); return *this; }
  Statement& bind(int i, double v) { sqlite3_bind_double(s_, i, v); return *this; }
  Statement& bind(int i, std::string_view v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind(int i, std::span<const uint8_t> v) {
    sqlite3_bind_blob64(s_, i, v.data(), v.size(), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind_null(int i) { sqlite3_bind_null(s_, i); return *this; }
  Statement& bind(int i, const std::optional<double>& v) { return v ? bind(i, *v) : bind_null(i); }

  // Steps once: true with a row, false when done.
  Result<bool> step();
  // Steps to completion and resets, for INSERT/UPDATE.
  Status run();
  // Steps through every row, calling f() with the statement positioned on it (f may return a
  // Status to stop with an error), then resets. The one row loop of every query.
  template <class F>
  Status each_row(F&& f) {
    for (;;) {
      auto more = step();
      if (!more) {
        reset();
        return std::move(more).error();
      }
      if (!*more) break;
      if constexpr (std::is_void_v<decltype(f())>) {
        f();
      } else if (Status st = f(); !st) {
        reset();
        return st;
      }
    }
    reset();
    return ok();
  }
  void reset() { sqlite3_reset(s_); sqlite3_clear_bindings(s_); }

  int64_t column_int(int i) const { return sqlite3_column_int64(s_, i); }
  double column_double(int i) const { return sqlite3_column_double(s_, i); }
  std::vector<uint8_t> column_blob(int i) const {
    const auto* p = static_cast<const uint8_t*>(sqlite3_column_blob(s_, i));
    return p ? std::vector<uint8_t>(p, p + sqlite3_column_bytes(s_, i)) : std::vector<uint8_t>();
  }
  bool column_is_null(int i) const { return sqlite3_column_type(s_, i) == SQLITE_NULL; }
  std::string column_text(int i) const {
    const auto* p = sqlite3_column_text(s_, i);
    return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, i))) : std::string();
  }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* s_ = nullptr;
};

class Database {
 public:
  // Opens (creating the file and its directory if needed) with WAL, synchronous=NORMAL,
  // foreign keys on and a busy timeout.
  static Result<Database> open(const std::filesystem::path& path, bool read_only = false);
  Database() = default;
  ~Database() { sqlite3_close_v2(db_); }
  Database(Database&& o) noexcept : db_(o.db_), path_(std::move(o.path_)) { o.db_ = nullptr; }
  Database& operator=(Database&& o) noexcept {
    if (this != &o) {
      sqlite3_close_v2(db_);
      db_ = o.db_;
      path_ = std::move(o.path_);
      o.db_ = nullptr;
    }
    return *this;
  }
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  Status exec(std::string_view sql);
  Result<Statement> prepare(std::string_view sql);
  // A single integer from a query like "PRAGMA user_version".
  Result<int64_t> query_int(std::string_view sql);
  Result<std::string> query_text(std::string_view sql);
  sqlite3* handle() const { return db_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  sqlite3* db_ = nullptr;
  std::filesystem::path path_;
};

}  // namespace livemap::sql
