#include "hub/store/migrations.hpp"

#include <fmt/format.h>

namespace livemap::hub {

const std::vector<Migration>& migrations() {
  static const std::vector<Migration> all = {
      {1, "edge health",
       R"sql(
CREATE TABLE camera_status (
  camera_id         TEXT PRIMARY KEY,
  t_sent_ms         INTEGER NOT NULL,
  t_received_ms     INTEGER NOT NULL,
  state             TEXT    NOT NULL,
  fps               REAL    NOT NULL,
  frames_total      INTEGER NOT NULL,
  drops_total       INTEGER NOT NULL,
  uptime_s          INTEGER NOT NULL,
  temperature_c     REAL,
  tamper            INTEGER NOT NULL,
  outbox_depth      INTEGER NOT NULL,
  source_reconnects INTEGER NOT NULL,
  last_seq          INTEGER NOT NULL,
  software_version  TEXT    NOT NULL,
  board             TEXT    NOT NULL
) STRICT;

CREATE TABLE edge_health (
  id                INTEGER PRIMARY KEY,
  camera_id         TEXT    NOT NULL,
  t_sent_ms         INTEGER NOT NULL,
  t_received_ms     INTEGER NOT NULL,
  state             TEXT    NOT NULL,
  fps               REAL    NOT NULL,
  frames_total      INTEGER NOT NULL,
  drops_total       INTEGER NOT NULL,
  uptime_s          INTEGER NOT NULL,
  temperature_c     REAL,
  tamper            INTEGER NOT NULL,
  outbox_depth      INTEGER NOT NULL
) STRICT;
CREATE INDEX edge_health_camera_time ON edge_health (camera_id, t_sent_ms);
)sql"},
  };
  return all;
}

Status migrate(sql::Database& db, int64_t now_ms) {
  if (auto st = db.exec("CREATE TABLE IF NOT EXISTS schema_migrations ("
                        " version INTEGER PRIMARY KEY, name TEXT NOT NULL, applied_ms INTEGER NOT NULL) STRICT");
      !st) {
    return st;
  }
  auto current = db.query_int("SELECT COALESCE(MAX(version), 0) FROM schema_migrations");
  if (!current) return std::move(current).error();
  const int newest = migrations().back().version;
  if (*current > newest) {
    return make_error(ErrorCode::kCorrupt,
                      fmt::format("database {} is at schema version {}, newer than this hub's {}: refusing to touch it",
                                  db.path().string(), *current, newest));
  }
  for (const Migration& m : migrations()) {
    if (m.version <= *current) continue;
    if (auto st = db.exec("BEGIN IMMEDIATE"); !st) return st;
    Status st = db.exec(m.sql);
    if (st) {
      auto ins = db.prepare("INSERT INTO schema_migrations (version, name, applied_ms) VALUES (?, ?, ?)");
      if (!ins) {
        st = std::move(ins).error();
      } else {
        st = ins->bind(1, int64_t{m.version}).bind(2, m.name).bind(3, now_ms).run();
      }
    }
    if (!st) {
      (void)db.exec("ROLLBACK");
      return std::move(st).error().with_context(fmt::format("migration {} ({})", m.version, m.name));
    }
    if (auto c = db.exec("COMMIT"); !c) return c;
  }
  return ok();
}

}  // namespace livemap::hub
