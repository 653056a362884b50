#include "hub/app/backup_cli.hpp"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "common/sqlite/sqlite.hpp"

namespace livemap::hub {

namespace fs = std::filesystem;

CLI::App* add_backup_command(CLI::App& app, BackupCliOptions& o) {
  auto* c = app.add_subcommand("backup", "Copy a running hub's database consistently (SQLite's online backup)");
  auto* cfg = c->add_option("-c,--config", o.config, "Hub config (its database.path is copied)");
  c->add_option("--database", o.database, "The database file, instead of --config")->excludes(cfg);
  c->add_option("--to", o.to, "Where the copy goes (written beside it, then renamed into place)")->required();
  c->add_flag("--json", o.json, "One JSON line");
  return c;
}

namespace {

struct Copied {
  int pages = 0;
  int64_t bytes = 0;
  int restarts = 0;
};

Result<Copied> copy_database(const fs::path& from, const fs::path& tmp) {
  auto src = sql::Database::open(from, /*read_only=*/true);
  if (!src) return std::move(src).error().with_context("opening the hub's database");
  // The copy must not pick up a WAL of its own name: a fresh file, rollback journal.
  std::error_code ec;
  fs::remove(tmp, ec);
  sqlite3* dst = nullptr;
  if (sqlite3_open_v2(tmp.c_str(), &dst, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK) {
    const std::string why = dst ? sqlite3_errmsg(dst) : "out of memory";
    sqlite3_close(dst);
    return make_error(ErrorCode::kIo, fmt::format("creating {}: {}", tmp.string(), why));
  }
  Copied out;
  sqlite3_backup* b = sqlite3_backup_init(dst, "main", src->handle(), "main");
  if (!b) {
    const std::string why = sqlite3_errmsg(dst);
    sqlite3_close(dst);
    return make_error(ErrorCode::kIo, "starting the backup: " + why);
  }
  // 256 pages (1 MiB) a step, with a pause between: the hub's writer is never held up long.
  int rc = SQLITE_OK;
  int last_remaining = -1;
  do {
    rc = sqlite3_backup_step(b, 256);
    const int remaining = sqlite3_backup_remaining(b);
    if (last_remaining >= 0 && remaining > last_remaining) ++out.restarts;
    last_remaining = remaining;
    if (rc == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  } while (rc == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED);
  out.pages = sqlite3_backup_pagecount(b);
  sqlite3_backup_finish(b);
  const std::string why = sqlite3_errmsg(dst);
  const int closed = sqlite3_close(dst);
  if (rc != SQLITE_DONE) return make_error(rc == SQLITE_FULL ? ErrorCode::kNoSpace : ErrorCode::kIo, "copying: " + why);
  if (closed != SQLITE_OK) return make_error(ErrorCode::kIo, "closing the copy");
  out.bytes = static_cast<int64_t>(fs::file_size(tmp, ec));
  auto check = sql::Database::open(tmp, true);
  if (!check) return std::move(check).error().with_context("reopening the copy");
  auto integrity = check->query_text("PRAGMA integrity_check");
  if (!integrity) return std::move(integrity).error();
  if (*integrity != "ok") return make_error(ErrorCode::kCorrupt, "the copy fails integrity_check: " + *integrity);
  return out;
}

}  // namespace

int run_backup_command(const BackupCliOptions& o) {
  auto fail = [](int code, const std::string& why) {
    std::fprintf(stderr, "livemap-hub backup: %s\n", why.c_str());
    return code;
  };
  fs::path from = o.database;
  if (from.empty()) {
    if (o.config.empty()) return fail(2, "give --config (the hub's config) or --database");
    auto cfg = config::load_hub(o.config, {});
    if (!cfg) return fail(2, cfg.error().message);
    from = cfg->database.path;
  }
  std::error_code ec;
  if (!fs::exists(from, ec)) return fail(2, fmt::format("the database {} does not exist", from.string()));
  const fs::path to = o.to;
  if (fs::exists(to, ec) && fs::equivalent(from, to, ec)) return fail(2, fmt::format("--to {} is the database itself", to.string()));
  const fs::path tmp = (to.has_parent_path() ? to.parent_path() : fs::path(".")) /
                       fmt::format(".{}.{}.partial", to.filename().string(), static_cast<long>(::getpid()));
  const auto t0 = std::chrono::steady_clock::now();
  auto copied = copy_database(from, tmp);
  if (!copied) {
    fs::remove(tmp, ec);
    return fail(1, copied.error().message);
  }
  fs::rename(tmp, to, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return fail(1, fmt::format("moving the copy into place at {}: {}", to.string(), ec.message()));
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (o.json) {
    std::printf("%s\n", nlohmann::json{{"from", from.string()}, {"to", to.string()}, {"pages", copied->pages}, {"bytes", copied->bytes},
                                       {"restarts", copied->restarts}, {"seconds", seconds}, {"integrity", "ok"}}
                            .dump()
                            .c_str());
  } else {
    std::printf("%s -> %s: %d pages, %lld bytes in %.2f s, integrity ok\n", from.c_str(), to.c_str(), copied->pages,
                static_cast<long long>(copied->bytes), seconds);
  }
  return 0;
}

}  // namespace livemap::hub
