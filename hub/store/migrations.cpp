#include "hub/store/migrations.hpp"

#include <fmt/format.h>

namespace livemap::hub {

namespace {

// The 1-minute and 15-minute rollups share one layout: sums, so that buckets merge exactly.
// flow_vph = flow_w / window_ms, speed = speed_n / samples, sd from speed2_n, etc.
// The sums every rollup row holds, in this order.
constexpr const char* kRollupSums = R"sql(  observations INTEGER NOT NULL,
  count        INTEGER NOT NULL,
  window_ms    INTEGER NOT NULL,
  flow_w       REAL    NOT NULL,
  density_w    REAL    NOT NULL,
  occupancy_w  REAL    NOT NULL,
  samples      INTEGER NOT NULL,
  speed_n      REAL    NOT NULL,
  speed2_n     REAL    NOT NULL,
)sql";

// Version 2's rollups: one row per segment and bucket, summed over the cameras.
std::string rollup_table(const char* name) {
  return fmt::format(R"sql(CREATE TABLE {} (
  segment_id   TEXT    NOT NULL,
  bucket_ms    INTEGER NOT NULL,
{}  PRIMARY KEY (segment_id, bucket_ms)
) STRICT, WITHOUT ROWID;
)sql", name, kRollupSums);
}

// Version 7's rollups: one row per camera, so that a segment two cameras see counts once.
std::string camera_rollup(const char* name, int64_t bucket_ms) {
  return fmt::format(R"sql(
CREATE TABLE {0}_v7 (
  segment_id   TEXT    NOT NULL,
  bucket_ms    INTEGER NOT NULL,
  camera_id    TEXT    NOT NULL,  -- '' for buckets summed over cameras before version 7
{2}  PRIMARY KEY (segment_id, bucket_ms, camera_id)
) STRICT, WITHOUT ROWID;
-- Rebuilt per camera from the windows still stored ...
INSERT INTO {0}_v7 SELECT segment_id, window_start_ms - window_start_ms % {1}, camera_id, COUNT(*), SUM(count),
  SUM(window_ms), SUM(flow_vph * window_ms), SUM(density_vpkm * window_ms), SUM(occupancy * window_ms), SUM(samples),
  SUM(speed_mean_mps * samples), SUM((speed_sd_mps * speed_sd_mps + speed_mean_mps * speed_mean_mps) * samples)
  FROM segment_observation GROUP BY 1, 2, 3;
-- ... and older buckets kept as they were, their cameras no longer told apart.
INSERT INTO {0}_v7 SELECT segment_id, bucket_ms, '', observations, count, window_ms, flow_w, density_w, occupancy_w,
  samples, speed_n, speed2_n FROM {0} o
  WHERE NOT EXISTS (SELECT 1 FROM {0}_v7 n WHERE n.segment_id = o.segment_id AND n.bucket_ms = o.bucket_ms);
DROP TABLE {0};
ALTER TABLE {0}_v7 RENAME TO {0};
CREATE INDEX {0}_bucket ON {0} (bucket_ms);
)sql", name, bucket_ms, kRollupSums);
}

}  // namespace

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
      {2, "reliable records, acknowledgements and rollups",
       R"sql(
-- Keyed by (camera_id, seq): the key is the idempotence check and the table is its own index.
CREATE TABLE segment_observation (
  camera_id       TEXT    NOT NULL,
  seq             INTEGER NOT NULL,
  segment_id      TEXT    NOT NULL,
  window_start_ms INTEGER NOT NULL,
  window_ms       INTEGER NOT NULL,
  count           INTEGER NOT NULL,
  n_unknown       INTEGER NOT NULL,
  n_person        INTEGER NOT NULL,
  n_bicycle       INTEGER NOT NULL,
  n_car           INTEGER NOT NULL,
  n_motorcycle    INTEGER NOT NULL,
  n_bus           INTEGER NOT NULL,
  n_truck         INTEGER NOT NULL,
  flow_vph        REAL    NOT NULL,
  speed_mean_mps  REAL    NOT NULL,
  speed_sd_mps    REAL    NOT NULL,
  density_vpkm    REAL    NOT NULL,
  occupancy       REAL    NOT NULL,
  samples         INTEGER NOT NULL,
  t_received_ms   INTEGER NOT NULL,
  PRIMARY KEY (camera_id, seq)
) STRICT, WITHOUT ROWID;
-- By time, not by segment: inserts then touch the newest index pages only (a per-segment index
-- spreads every commit over one page per segment and halves the ingest rate). A segment's raw
-- history scans its time range in this covering index; longer ranges read the rollups.
CREATE INDEX segment_observation_time ON segment_observation (window_start_ms, segment_id);

CREATE TABLE sky_observation (
  id              INTEGER PRIMARY KEY,
  camera_id       TEXT    NOT NULL,
  seq             INTEGER NOT NULL,
  window_start_ms INTEGER NOT NULL,
  window_ms       INTEGER NOT NULL,
  cloud_fraction  REAL    NOT NULL,
  cloud_base_m    REAL    NOT NULL,
  cloud_vx_mps    REAL    NOT NULL,
  cloud_vy_mps    REAL    NOT NULL,
  samples         TEXT    NOT NULL,  -- JSON [[x_m, y_m, density], ...] in the site frame
  t_received_ms   INTEGER NOT NULL,
  UNIQUE (camera_id, seq)
) STRICT;
CREATE INDEX sky_observation_camera_time ON sky_observation (camera_id, window_start_ms);
CREATE INDEX sky_observation_received ON sky_observation (t_received_ms);

CREATE TABLE movable_event (
  id              INTEGER PRIMARY KEY,
  camera_id       TEXT    NOT NULL,
  seq             INTEGER NOT NULL,
  object_id       INTEGER NOT NULL,  -- the edge's random 64-bit id, stored as its signed bit pattern
  kind            TEXT    NOT NULL,  -- appeared | removed
  object_class    TEXT    NOT NULL,
  t_event_ms      INTEGER NOT NULL,
  t_first_seen_ms INTEGER NOT NULL,
  t_last_seen_ms  INTEGER NOT NULL,
  footprint       TEXT    NOT NULL,  -- JSON [[x_m, y_m], ...] in the site frame
  t_received_ms   INTEGER NOT NULL,
  UNIQUE (camera_id, seq)
) STRICT;
CREATE INDEX movable_event_time ON movable_event (t_event_ms);

-- Per camera: every reliable seq up to acked_seq is committed (or was dropped by the edge's
-- outbox bounds, counted in lost_at_edge).
CREATE TABLE camera_ack (
  camera_id    TEXT PRIMARY KEY,
  acked_seq    INTEGER NOT NULL,
  lost_at_edge INTEGER NOT NULL,
  t_ms         INTEGER NOT NULL
) STRICT;

)sql" + rollup_table("segment_1m") + rollup_table("segment_15m") + R"sql(
CREATE INDEX segment_1m_bucket ON segment_1m (bucket_ms);
CREATE INDEX segment_15m_bucket ON segment_15m (bucket_ms);
CREATE INDEX edge_health_received ON edge_health (t_received_ms);
)sql"},
      {3, "cloud field, rejected records",
       R"sql(
-- The interpolated cloud field (hub/clouds), one row per stored update.
CREATE TABLE cloud_field (
  t_ms      INTEGER PRIMARY KEY,
  x0_m      REAL    NOT NULL,  -- site frame, south-west corner of the grid
  y0_m      REAL    NOT NULL,
  cell_m    REAL    NOT NULL,
  width     INTEGER NOT NULL,
  height    INTEGER NOT NULL,
  density   BLOB    NOT NULL,  -- width*height bytes, row 0 north, 0..255 for 0..1
  sd        BLOB    NOT NULL,  -- the same for the standard deviation
  cameras   INTEGER NOT NULL,
  samples   INTEGER NOT NULL,
  vx_mps    REAL    NOT NULL,
  vy_mps    REAL    NOT NULL
) STRICT;

-- Reliable records refused for their content; their seqs count as settled for the ack.
CREATE TABLE rejected_record (
  camera_id     TEXT    NOT NULL,
  seq           INTEGER NOT NULL,
  topic         TEXT    NOT NULL,
  reason        TEXT    NOT NULL,
  message       TEXT    NOT NULL,
  t_received_ms INTEGER NOT NULL,
  PRIMARY KEY (camera_id, seq)
) STRICT, WITHOUT ROWID;
CREATE INDEX rejected_record_received ON rejected_record (t_received_ms);
)sql"},
      {4, "traffic state of every road segment",
       R"sql(
-- The inferred traffic (hub/infer) of every road-graph segment at each stored update.
CREATE TABLE segment_state (
  t_ms         INTEGER NOT NULL,
  segment_id   TEXT    NOT NULL,
  flow_vph     REAL    NOT NULL,
  flow_sd_vph  REAL    NOT NULL,
  speed_mps    REAL    NOT NULL,
  speed_sd_mps REAL    NOT NULL,
  observed     INTEGER NOT NULL,  -- 1: a camera measured it in this window; 0: inferred
  PRIMARY KEY (t_ms, segment_id)
) STRICT, WITHOUT ROWID;
)sql"},
      {5, "the unit on its pole: tamper switch, illuminator, hub link outages",
       R"sql(
ALTER TABLE camera_status ADD COLUMN tamper_changed_ms INTEGER;  -- NULL: the switch never changed
ALTER TABLE camera_status ADD COLUMN tamper_events     INTEGER NOT NULL DEFAULT 0;
ALTER TABLE camera_status ADD COLUMN illuminator_on    INTEGER NOT NULL DEFAULT 0;
ALTER TABLE camera_status ADD COLUMN hub_outages       INTEGER NOT NULL DEFAULT 0;
ALTER TABLE camera_status ADD COLUMN last_outage_s     INTEGER NOT NULL DEFAULT 0;
ALTER TABLE edge_health   ADD COLUMN hub_outages       INTEGER NOT NULL DEFAULT 0;
)sql"},
      {6, "edge clocks: the kernel's sync state, and the correction the hub applied to each record",
       R"sql(
ALTER TABLE camera_status ADD COLUMN clock_sync          TEXT    NOT NULL DEFAULT 'unknown';
ALTER TABLE camera_status ADD COLUMN clock_max_error_ms  INTEGER NOT NULL DEFAULT 0;
-- Milliseconds the hub subtracted from the edge's times (its estimate of the edge clock's
-- offset); 0: the edge clock was within ingest.clock_correct_above_s and its times are as sent.
ALTER TABLE segment_observation ADD COLUMN clock_correction_ms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE sky_observation     ADD COLUMN clock_correction_ms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE movable_event       ADD COLUMN clock_correction_ms INTEGER NOT NULL DEFAULT 0;
-- Health history is read by the hub's receipt time, which a wrong edge clock cannot move.
CREATE INDEX edge_health_camera_received ON edge_health (camera_id, t_received_ms);
)sql"},
      {7, "rollups per camera: a segment seen by several cameras counts once", camera_rollup("segment_1m", 60'000) + camera_rollup("segment_15m", 900'000)},
      {8, "camera geometry: pose, field of view and ground coverage",
       R"sql(
-- The latest CameraInfo of each camera (the newest by the hub's receipt time).
CREATE TABLE camera_info (
  camera_id         TEXT    PRIMARY KEY,
  t_sent_ms         INTEGER NOT NULL,
  t_received_ms     INTEGER NOT NULL,
  x_m               REAL,              -- optical centre, site frame; NULL: no pose (a ground homography)
  y_m               REAL,
  z_m               REAL,
  yaw_deg           REAL,              -- bearing of the optical axis, clockwise from north
  pitch_deg         REAL,              -- elevation of the optical axis; negative: looking down
  roll_deg          REAL,
  hfov_deg          REAL    NOT NULL,
  vfov_deg          REAL    NOT NULL,
  width_px          INTEGER NOT NULL,
  height_px         INTEGER NOT NULL,
  fps               REAL    NOT NULL,
  geometry_hash     INTEGER NOT NULL,  -- the edge's hash of calibration, DSM and coverage rule (as signed 64 bits)
  coverage_area_m2  REAL    NOT NULL,
  coverage          TEXT    NOT NULL,  -- JSON [[x, y], ...], site frame metres, counter-clockwise; [] unknown
  geometry_since_ms INTEGER NOT NULL   -- receipt time of the first CameraInfo with this geometry_hash
) STRICT;
)sql"},
      {9, "object-seconds per window and bucket: the count view is the one that follows objects longest",
       R"sql(
-- The time the window's objects spent in the segment as the camera tracked them, summed over
-- objects (SegmentObservation.time_spent_ds); 0: an edge from before the field.
ALTER TABLE segment_observation ADD COLUMN time_spent_s REAL NOT NULL DEFAULT 0;
ALTER TABLE segment_1m  ADD COLUMN time_spent_s REAL NOT NULL DEFAULT 0;
ALTER TABLE segment_15m ADD COLUMN time_spent_s REAL NOT NULL DEFAULT 0;
)sql"},
      {10, "windows by receipt time: a district hub replays to its city hub what it received while the city was away",
       R"sql(
CREATE INDEX segment_observation_received ON segment_observation (t_received_ms);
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
