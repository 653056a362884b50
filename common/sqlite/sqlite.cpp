#include "common/sqlite/sqlite.hpp"

#include <fmt/format.h>

namespace livemap::sql {

Status check(int rc, sqlite3* db, std::string_view what) {
  if (rc == SQLITE_OK || rc == SQLITE_DONE || rc == SQLITE_ROW) return ok();
  ErrorCode code = ErrorCode::kIo;
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      code = ErrorCode::kUnavailable;
      break;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      code = ErrorCode::kCorrupt;
      break;
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
      code = ErrorCode::kInvalidArgument;
      break;
    case SQLITE_CANTOPEN:
      code = ErrorCode::kNotFound;
      break;
    case SQLITE_FULL:
      code = ErrorCode::kNoSpace;
      break;
    default:
      break;
  }
  const char* detail = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  return make_error(code, fmt::format("{}: {} (sqlite {})", what, detail, rc));
}

Result<bool> Statement::step() {
  const int rc = sqlite3_step(s_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return check(rc, db_, sqlite3_sql(s_)).error();
}

Status Statement::run() {
  auto r = step();
  sqlite3_reset(s_);
  sqlite3_clear_bindings(s_);
  if (!r) return std::move(r).error();
  return ok();
}

Result<Database> Database::open(const std::filesystem::path& path, bool read_only) {
  std::error_code ec;
  if (!read_only && path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
  Database d;
  d.path_ = path;
  const int flags = (read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &d.db_, flags, nullptr);
  if (rc != SQLITE_OK) return check(rc, d.db_, "opening database " + path.string()).error();
  sqlite3_extended_result_codes(d.db_, 1);
  sqlite3_busy_timeout(d.db_, 5000);
  // Fails with SQLITE_NOTADB on a file that is not a database.
  if (!read_only) {
    if (auto st = d.exec("PRAGMA journal_mode=WAL"); !st) return std::move(st).error().with_context(path.string());
  }
  if (auto st = d.exec("PRAGMA synchronous=NORMAL; PRAGMA foreign_keys=ON"); !st) {
    return std::move(st).error().with_context(path.string());
  }
  return d;
}

Status Database::exec(std::string_view sql) {
  char* err = nullptr;
  const std::string text(sql);
  const int rc = sqlite3_exec(db_, text.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    return check(rc, db_, fmt::format("executing \"{}\": {}", text.substr(0, 60), msg));
  }
  return ok();
}

Result<Statement> Database::prepare(std::string_view sql) {
  sqlite3_stmt* s = nullptr;
  const int rc = sqlite3_prepare_v3(db_, sql.data(), static_cast<int>(sql.size()), SQLITE_PREPARE_PERSISTENT, &s, nullptr);
  if (rc != SQLITE_OK) return check(rc, db_, fmt::format("preparing \"{}\"", sql.substr(0, 60))).error();
  return Statement(db_, s);
}

Result<int64_t> Database::query_int(std::string_view sql) {
  auto s = prepare(sql);
  if (!s) return std::move(s).error();
  auto row = s->step();
  if (!row) return std::move(row).error();
  if (!*row) return make_error(ErrorCode::kNotFound, fmt::format("\"{}\" returned no row", sql));
  return s->column_int(0);
}

Result<std::string> Database::query_text(std::string_view sql) {
  auto s = prepare(sql);
  if (!s) return std::move(s).error();
  auto row = s->step();
  if (!row) return std::move(row).error();
  if (!*row) return make_error(ErrorCode::kNotFound, fmt::format("\"{}\" returned no row", sql));
  return s->column_text(0);
}

}  // namespace livemap::sql
