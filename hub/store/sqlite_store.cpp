#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <set>
#include <tuple>
#include <unordered_map>
#include <thread>
#include <variant>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/sqlite/sqlite.hpp"
#include "hub/store/migrations.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

const char* to_string(SeriesSource s) {
  switch (s) {
    case SeriesSource::kRaw: return "raw";
    case SeriesSource::kRollup1m: return "1m";
    case SeriesSource::kRollup15m: return "15m";
  }
  return "raw";
}

namespace {

using nlohmann::json;

struct HealthWrite {
  EdgeHealth health;
  UtcTime t_received;
};
struct InfoWrite {
  CameraInfo info;
  UtcTime t_received;
};
struct SegmentWrite {
  SegmentObservation r;
  UtcTime t_received;
  int64_t clock_correction_ms = 0;
};
struct SkyWrite {
  SkyObservation r;
  UtcTime t_received;
  int64_t clock_correction_ms = 0;
};
struct MovableWrite {
  MovableObjectEvent r;
  UtcTime t_received;
  int64_t clock_correction_ms = 0;
};
using WriteBody = std::variant<HealthWrite, InfoWrite, SegmentWrite, SkyWrite, MovableWrite, StoredCloudField, RejectedRecord, StoredTrafficState>;
struct Write {
  WriteBody body;
  MonoTime queued;
};

inline constexpr uint64_t kSequenceRestartSkip = 1ULL << 32;

// Per camera: everything up to `acked` is committed; `above` holds committed seqs past a gap.
struct SeqTracker {
  uint64_t acked = 0;
  uint64_t lost_at_edge = 0;
  std::set<uint64_t> above;

  void advance() {
    while (!above.empty() && *above.begin() <= acked + 1) {
      acked = std::max(acked, *above.begin());
      above.erase(above.begin());
    }
  }
  void note(uint64_t seq) {
    if (seq <= acked) return;
    above.insert(seq);
    advance();
  }
  uint64_t highest() const { return above.empty() ? acked : std::max(acked, *above.rbegin()); }
  // The edge can no longer send anything below `floor_seq`: stop waiting for it. The floor
  // only skips gaps below a seq this hub has stored: a heartbeat's floor past everything
  // received (one no real edge sends, or one racing its records) waits for the records, so
  // a forged floor cannot make the hub acknowledge seqs it never held. Returns whether the
  // floor was held back.
  bool floor(uint64_t floor_seq) {
    if (floor_seq == 0) return false;
    const bool held = floor_seq - 1 > highest();
    const uint64_t target = std::min(floor_seq - 1, highest());
    if (target <= acked) return held;
    uint64_t present = 0;
    while (!above.empty() && *above.begin() <= target) {
      ++present;
      above.erase(above.begin());
    }
    // A skip no outbox's bounds can make (2^32 seqs: decades of records) is a new outbox
    // starting from the clock (edge/outbox), not a loss.
    const uint64_t skipped = (target - acked) - present;
    if (skipped < kSequenceRestartSkip) lost_at_edge += skipped;
    acked = target;
    advance();
    return held;
  }
};

struct RollupSums {
  int64_t observations = 0, count = 0, window_ms = 0, samples = 0;
  double flow_w = 0, density_w = 0, occupancy_w = 0, speed_n = 0, speed2_n = 0, time_spent_s = 0;
  void add(const SegmentObservation& o) {
    time_spent_s += o.time_spent_s;
    const auto w = static_cast<double>(std::chrono::duration_cast<std::chrono::milliseconds>(o.window).count());
    observations += 1;
    count += o.count;
    window_ms += static_cast<int64_t>(w);
    flow_w += o.flow_vph * w;
    density_w += o.density_vpkm * w;
    occupancy_w += o.occupancy * w;
    samples += o.samples;
    speed_n += o.speed_mean_mps * o.samples;
    speed2_n += (o.speed_sd_mps * o.speed_sd_mps + o.speed_mean_mps * o.speed_mean_mps) * o.samples;
  }
};

// (segment, bucket start, camera): per camera, so that reading can take one camera's count.
using RollupKey = std::tuple<std::string, int64_t, std::string>;
struct RollupKeyHash {
  std::size_t operator()(const RollupKey& k) const noexcept {
    return std::hash<std::string>()(std::get<0>(k)) ^ (std::hash<int64_t>()(std::get<1>(k)) * 0x9e3779b97f4a7c15ULL) ^
           (std::hash<std::string>()(std::get<2>(k)) * 0xc2b2ae3d27d4eb4fULL);
  }
};

int64_t floor_to(int64_t t, int64_t step) { return t >= 0 ? t - t % step : t - ((t % step) + step) % step; }

const char* class_name(ObjectClass c) { return to_string(c); }

std::string footprint_json(const std::vector<Vec2>& pts) {
  json a = json::array();
  for (const auto& p : pts) a.push_back({p.x, p.y});
  return a.dump();
}

class SqliteStore final : public Store {
 public:
  SqliteStore(SqliteStoreOptions options, sql::Database writer, sql::Database reader, const Clock& clock)
      : options_(std::move(options)), writer_(std::move(writer)), reader_(std::move(reader)), clock_(clock),
        log_(log::component("hub.store")) {}
  ~SqliteStore() override { stop(); }

  Status prepare() {
    struct Spec {
      sql::Statement* target;
      const char* sql;
    };
    const Spec specs[] = {
        {&insert_health_,
         "INSERT INTO edge_health (camera_id, t_sent_ms, t_received_ms, state, fps, frames_total, drops_total,"
         " uptime_s, temperature_c, tamper, outbox_depth, hub_outages) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)"},
        {&upsert_status_,
         "INSERT INTO camera_status (camera_id, t_sent_ms, t_received_ms, state, fps, frames_total, drops_total,"
         " uptime_s, temperature_c, tamper, outbox_depth, hub_outages, source_reconnects, last_seq, software_version, board,"
         " tamper_changed_ms, tamper_events, illuminator_on, last_outage_s, clock_sync, clock_max_error_ms)"
         " VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"
         " ON CONFLICT (camera_id) DO UPDATE SET state=excluded.state, fps=excluded.fps,"
         " frames_total=excluded.frames_total, drops_total=excluded.drops_total, uptime_s=excluded.uptime_s,"
         " temperature_c=excluded.temperature_c, tamper=excluded.tamper, outbox_depth=excluded.outbox_depth,"
         " source_reconnects=excluded.source_reconnects, last_seq=excluded.last_seq,"
         " software_version=excluded.software_version, board=excluded.board, t_sent_ms=excluded.t_sent_ms,"
         " hub_outages=excluded.hub_outages, tamper_changed_ms=excluded.tamper_changed_ms,"
         " tamper_events=excluded.tamper_events, illuminator_on=excluded.illuminator_on, last_outage_s=excluded.last_outage_s,"
         " t_received_ms=excluded.t_received_ms, clock_sync=excluded.clock_sync, clock_max_error_ms=excluded.clock_max_error_ms"
         // By the hub's clock: an edge clock stepping back must not freeze the status.
         " WHERE excluded.t_received_ms >= camera_status.t_received_ms"},
        {&upsert_info_,
         "INSERT INTO camera_info (camera_id, t_sent_ms, t_received_ms, x_m, y_m, z_m, yaw_deg, pitch_deg, roll_deg,"
         " hfov_deg, vfov_deg, width_px, height_px, fps, geometry_hash, coverage_area_m2, coverage, geometry_since_ms)"
         " VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11,?12,?13,?14,?15,?16,?17,?3)"
         " ON CONFLICT (camera_id) DO UPDATE SET t_sent_ms=excluded.t_sent_ms, t_received_ms=excluded.t_received_ms,"
         " x_m=excluded.x_m, y_m=excluded.y_m, z_m=excluded.z_m, yaw_deg=excluded.yaw_deg, pitch_deg=excluded.pitch_deg,"
         " roll_deg=excluded.roll_deg, hfov_deg=excluded.hfov_deg, vfov_deg=excluded.vfov_deg, width_px=excluded.width_px,"
         " height_px=excluded.height_px, fps=excluded.fps, coverage_area_m2=excluded.coverage_area_m2,"
         " coverage=excluded.coverage,"
         " geometry_since_ms=CASE WHEN excluded.geometry_hash = camera_info.geometry_hash THEN camera_info.geometry_since_ms"
         " ELSE excluded.t_received_ms END, geometry_hash=excluded.geometry_hash"
         " WHERE excluded.t_received_ms >= camera_info.t_received_ms"},
        {&insert_segment_,
         "INSERT OR IGNORE INTO segment_observation (camera_id, seq, segment_id, window_start_ms, window_ms, count,"
         " n_unknown, n_person, n_bicycle, n_car, n_motorcycle, n_bus, n_truck, flow_vph, speed_mean_mps,"
         " speed_sd_mps, density_vpkm, occupancy, samples, t_received_ms, clock_correction_ms, time_spent_s)"
         " VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"},
        {&insert_sky_,
         "INSERT OR IGNORE INTO sky_observation (camera_id, seq, window_start_ms, window_ms, cloud_fraction,"
         " cloud_base_m, cloud_vx_mps, cloud_vy_mps, samples, t_received_ms, clock_correction_ms) VALUES (?,?,?,?,?,?,?,?,?,?,?)"},
        {&insert_movable_,
         "INSERT OR IGNORE INTO movable_event (camera_id, seq, object_id, kind, object_class, t_event_ms,"
         " t_first_seen_ms, t_last_seen_ms, footprint, t_received_ms, clock_correction_ms) VALUES (?,?,?,?,?,?,?,?,?,?,?)"},
        {&insert_cloud_,
         "INSERT OR REPLACE INTO cloud_field (t_ms, x0_m, y0_m, cell_m, width, height, density, sd, cameras, samples,"
         " vx_mps, vy_mps) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)"},
        {&insert_state_,
         "INSERT OR REPLACE INTO segment_state (t_ms, segment_id, flow_vph, flow_sd_vph, speed_mps, speed_sd_mps, observed)"
         " VALUES (?,?,?,?,?,?,?)"},
        {&insert_rejected_,
         "INSERT OR IGNORE INTO rejected_record (camera_id, seq, topic, reason, message, t_received_ms) VALUES (?,?,?,?,?,?)"},
        {&upsert_ack_,
         "INSERT INTO camera_ack (camera_id, acked_seq, lost_at_edge, t_ms) VALUES (?,?,?,?)"
         " ON CONFLICT (camera_id) DO UPDATE SET acked_seq=excluded.acked_seq, lost_at_edge=excluded.lost_at_edge,"
         " t_ms=excluded.t_ms"},
    };
    for (const auto& s : specs) {
      auto st = writer_.prepare(s.sql);
      if (!st) return std::move(st).error();
      *s.target = std::move(*st);
    }
    for (int i = 0; i < 2; ++i) {
      auto st = writer_.prepare(fmt::format(
          "INSERT INTO {} (segment_id, bucket_ms, camera_id, observations, count, window_ms, flow_w, density_w, occupancy_w,"
          " samples, speed_n, speed2_n, time_spent_s) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)"
          " ON CONFLICT (segment_id, bucket_ms, camera_id) DO UPDATE SET observations=observations+excluded.observations,"
          " time_spent_s=time_spent_s+excluded.time_spent_s,"
          " count=count+excluded.count, window_ms=window_ms+excluded.window_ms, flow_w=flow_w+excluded.flow_w,"
          " density_w=density_w+excluded.density_w, occupancy_w=occupancy_w+excluded.occupancy_w,"
          " samples=samples+excluded.samples, speed_n=speed_n+excluded.speed_n, speed2_n=speed2_n+excluded.speed2_n",
          i == 0 ? "segment_1m" : "segment_15m"));
      if (!st) return std::move(st).error();
      upsert_rollup_[i] = std::move(*st);
    }
    // The committed acks: where each camera's contiguous prefix stands.
    auto acks = writer_.prepare("SELECT camera_id, acked_seq, lost_at_edge FROM camera_ack");
    if (!acks) return std::move(acks).error();
    if (auto st = acks->each_row([&] {
      SeqTracker& t = trackers_[acks->column_text(0)];
      t.acked = static_cast<uint64_t>(acks->column_int(1));
      t.lost_at_edge = static_cast<uint64_t>(acks->column_int(2));
      committed_acks_[acks->column_text(0)] = t.acked;
    });
        !st) {
      return std::move(st).error();
    }
    return ok();
  }

  void set_ack_listener(AckListener listener) override { ack_listener_ = std::move(listener); }

  Status start() override {
    std::lock_guard lock(mu_);
    if (running_) return make_error(ErrorCode::kInternal, "store started twice");
    running_ = true;
    stopping_ = false;
    thread_ = std::thread([this] { writer_loop(); });
    return ok();
  }

  void stop() override {
    {
      std::lock_guard lock(mu_);
      if (!running_) return;
      stopping_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
    std::lock_guard lock(mu_);
    running_ = false;
  }

  Status put(const EdgeHealth& health, UtcTime t_received) override { return enqueue(HealthWrite{health, t_received}); }
  Status put(const CameraInfo& info, UtcTime t_received) override { return enqueue(InfoWrite{info, t_received}); }
  Status put(const SegmentObservation& r, Receipt receipt) override {
    return enqueue(SegmentWrite{r, receipt.t_received, correction_ms(receipt)});
  }
  Status put(const SkyObservation& r, Receipt receipt) override { return enqueue(SkyWrite{r, receipt.t_received, correction_ms(receipt)}); }
  Status put(const StoredCloudField& f) override {
    if (f.width <= 0 || f.height <= 0 || f.density.size() != static_cast<std::size_t>(f.width) * static_cast<std::size_t>(f.height) ||
        f.sd.size() != f.density.size()) {
      return make_error(ErrorCode::kInvalidArgument, "cloud field arrays do not match its grid");
    }
    return enqueue(f);
  }
  Status put(const MovableObjectEvent& r, Receipt receipt) override {
    return enqueue(MovableWrite{r, receipt.t_received, correction_ms(receipt)});
  }
  Status put(const StoredTrafficState& state) override {
    for (const auto& r : state.segments) {
      if (r.segment_id.empty() || !std::isfinite(r.flow_vph) || !std::isfinite(r.speed_mps) || !std::isfinite(r.flow_sd_vph) ||
          !std::isfinite(r.speed_sd_mps)) {
        return make_error(ErrorCode::kInvalidArgument, "traffic state of segment \"" + r.segment_id + "\" is not finite");
      }
    }
    return enqueue(state);
  }

  Status flush() override {
    std::unique_lock lock(mu_);
    if (!running_) return make_error(ErrorCode::kUnavailable, "store is not running");
    const uint64_t target = stats_.queued;
    done_.wait(lock, [&] { return stats_.committed + stats_.failed >= target || !running_; });
    return ok();
  }

  // What read_rows() reads, in its order: the shared heartbeat columns, then the status-only
  // ones (edge_health has no such columns and selects constants in their place).
  static constexpr const char* kShared =
      "camera_id, state, fps, frames_total, drops_total, uptime_s, temperature_c, tamper, outbox_depth, hub_outages, ";

  Result<std::vector<CameraStatusRow>> camera_status() override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kShared +
                             "source_reconnects, last_seq, software_version, board, t_sent_ms, t_received_ms,"
                             " tamper_changed_ms, tamper_events, illuminator_on, last_outage_s, clock_sync, clock_max_error_ms"
                             " FROM camera_status ORDER BY camera_id");
    if (!s) return std::move(s).error();
    return read_rows(*s);
  }

  Result<std::vector<StoredCameraInfo>> camera_info() override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(
        "SELECT camera_id, t_sent_ms, t_received_ms, x_m, y_m, z_m, yaw_deg, pitch_deg, roll_deg, hfov_deg, vfov_deg,"
        " width_px, height_px, fps, geometry_hash, coverage_area_m2, coverage, geometry_since_ms FROM camera_info ORDER BY camera_id");
    if (!s) return std::move(s).error();
    std::vector<StoredCameraInfo> out;
    if (auto st = s->each_row([&] {
      StoredCameraInfo r;
      CameraInfo& c = r.info;
      c.camera_id = s->column_text(0);
      c.t_sent = UtcTime::from_ms(s->column_int(1));
      r.t_received = UtcTime::from_ms(s->column_int(2));
      if (!s->column_is_null(3)) {
        c.pose = CameraPose{.position_in_site_m = {s->column_double(3), s->column_double(4), s->column_double(5)},
                            .yaw_deg = s->column_double(6), .pitch_deg = s->column_double(7), .roll_deg = s->column_double(8)};
      }
      c.hfov_deg = s->column_double(9);
      c.vfov_deg = s->column_double(10);
      c.width_px = static_cast<int>(s->column_int(11));
      c.height_px = static_cast<int>(s->column_int(12));
      c.fps = s->column_double(13);
      c.geometry_hash = static_cast<uint64_t>(s->column_int(14));
      c.coverage_area_m2 = s->column_double(15);
      const json ring = json::parse(s->column_text(16), nullptr, false);
      if (ring.is_array()) {
        for (const auto& p : ring) {
          if (p.is_array() && p.size() == 2 && p[0].is_number() && p[1].is_number()) c.coverage_in_site_m.push_back({p[0].get<double>(), p[1].get<double>()});
        }
      }
      r.geometry_since = UtcTime::from_ms(s->column_int(17));
      out.push_back(std::move(r));
    });
        !st) {
      return std::move(st).error();
    }
    return out;
  }

  Result<std::vector<CameraStatusRow>> health_history(const std::string& camera_id, UtcTime from, UtcTime to,
                                                      std::size_t limit) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kShared +
                             "0, 0, '', '', t_sent_ms, t_received_ms, NULL, 0, 0, 0, 'unknown', 0 FROM edge_health"
                             // By the hub's clock, which an edge's wrong clock cannot move.
                             " WHERE camera_id = ? AND t_received_ms >= ? AND t_received_ms < ? ORDER BY t_received_ms LIMIT ?");
    if (!s) return std::move(s).error();
    s->bind(1, camera_id).bind(2, from.ms()).bind(3, to.ms()).bind(4, static_cast<int64_t>(limit));
    return read_rows(*s);
  }

  Result<std::vector<SegmentPoint>> segment_series(const std::string& segment_id, UtcTime from, UtcTime to,
                                                   SeriesSource source, Duration step, std::size_t limit) override {
    std::lock_guard lock(read_mu_);
    std::vector<SegmentPoint> out;
    if (source == SeriesSource::kRaw) {
      auto s = reader_.prepare(
          "SELECT window_start_ms, window_ms, count, flow_vph, speed_mean_mps, speed_sd_mps, density_vpkm, occupancy,"
          " samples FROM segment_observation WHERE window_start_ms >= ?2 AND window_start_ms < ?3 AND segment_id = ?1"
          " ORDER BY window_start_ms, camera_id LIMIT ?4");
      if (!s) return std::move(s).error();
      s->bind(1, segment_id).bind(2, from.ms()).bind(3, to.ms()).bind(4, static_cast<int64_t>(limit));
      if (auto st = s->each_row([&] {
        SegmentPoint p;
        p.t = UtcTime::from_ms(s->column_int(0));
        p.span = std::chrono::milliseconds(s->column_int(1));
        p.observations = 1;
        p.count = static_cast<uint64_t>(s->column_int(2));
        p.flow_vph = s->column_double(3);
        p.speed_mean_mps = s->column_double(4);
        p.speed_sd_mps = s->column_double(5);
        p.density_vpkm = s->column_double(6);
        p.occupancy = s->column_double(7);
        p.samples = static_cast<uint64_t>(s->column_int(8));
        out.push_back(p);
      });
          !st) {
        return std::move(st).error();
      }
      return out;
    }
    const int64_t step_ms = std::chrono::duration_cast<std::chrono::milliseconds>(step).count();
    auto s = reader_.prepare(fmt::format(
        // Per step and camera first, then one camera per step: the chosen view when it has
        // a row (?6, fusion.count_views), else the best view as hub/live's better_count_view
        // ranks them (views with at least 80 % of the step's most objects first, then the
        // longest time per object, views without times after; then more objects, the larger
        // count). SQLite takes the other columns from the row with the MAX, so a segment seen
        // by two cameras counts once.
        "WITH per_camera AS (SELECT (bucket_ms / ?1) * ?1 AS b, camera_id, SUM(observations) AS o, SUM(count) AS c,"
        " SUM(window_ms) AS w, SUM(flow_w) AS fw, SUM(density_w) AS dw, SUM(occupancy_w) AS ow, SUM(samples) AS n,"
        " SUM(speed_n) AS sn, SUM(speed2_n) AS s2, SUM(time_spent_s) AS ts FROM {}"
        " WHERE segment_id = ?2 AND bucket_ms >= ?3 AND bucket_ms < ?4 GROUP BY b, camera_id),"
        " ranked AS (SELECT *, MAX(n) OVER (PARTITION BY b) AS most FROM per_camera)"
        " SELECT b, o, c, w, fw, dw, ow, n, sn, s2, MAX((camera_id = ?6) * 1e18 + (n * 5 >= most * 4) * 1e16"
        " + (CASE WHEN n > 0 AND ts > 0 THEN 1e15 + ts * 1e9 / n ELSE 0 END) + MIN(n, 99999) * 10000 + MIN(c, 9999))"
        " FROM ranked GROUP BY b ORDER BY b LIMIT ?5",
        source == SeriesSource::kRollup1m ? "segment_1m" : "segment_15m"));
    if (!s) return std::move(s).error();
    const auto view = options_.count_views.find(segment_id);
    s->bind(1, step_ms).bind(2, segment_id).bind(3, from.ms()).bind(4, to.ms()).bind(5, static_cast<int64_t>(limit))
        .bind(6, view == options_.count_views.end() ? std::string() : view->second);
    if (auto st = s->each_row([&] {
      SegmentPoint p;
      p.t = UtcTime::from_ms(s->column_int(0));
      p.span = step;
      p.observations = static_cast<uint32_t>(s->column_int(1));
      p.count = static_cast<uint64_t>(s->column_int(2));
      const double w = static_cast<double>(s->column_int(3));
      if (w > 0) {
        p.flow_vph = s->column_double(4) / w;
        p.density_vpkm = s->column_double(5) / w;
        p.occupancy = s->column_double(6) / w;
      }
      p.samples = static_cast<uint64_t>(s->column_int(7));
      if (p.samples > 0) {
        const double n = static_cast<double>(p.samples);
        p.speed_mean_mps = s->column_double(8) / n;
        p.speed_sd_mps = std::sqrt(std::max(0.0, s->column_double(9) / n - p.speed_mean_mps * p.speed_mean_mps));
      }
      out.push_back(p);
    });
        !st) {
      return std::move(st).error();
    }
    return out;
  }

  // The columns every read of segment_observation selects, and one row of them.
  static constexpr const char* kObservationColumns =
      "o.camera_id, o.seq, o.segment_id, o.window_start_ms, o.window_ms, o.count, o.flow_vph,"
      " o.speed_mean_mps, o.speed_sd_mps, o.density_vpkm, o.occupancy, o.samples,"
      " o.n_unknown, o.n_person, o.n_bicycle, o.n_car, o.n_motorcycle, o.n_bus, o.n_truck, o.time_spent_s";
  template <class Stmt>
  static SegmentObservation observation_row(Stmt& s) {
    SegmentObservation o;
    o.camera_id = s.column_text(0);
    o.seq = static_cast<uint64_t>(s.column_int(1));
    o.segment_id = s.column_text(2);
    o.window_start = UtcTime::from_ms(s.column_int(3));
    o.window = std::chrono::milliseconds(s.column_int(4));
    o.count = static_cast<uint32_t>(s.column_int(5));
    o.flow_vph = s.column_double(6);
    o.speed_mean_mps = s.column_double(7);
    o.speed_sd_mps = s.column_double(8);
    o.density_vpkm = s.column_double(9);
    o.occupancy = s.column_double(10);
    o.samples = static_cast<uint16_t>(s.column_int(11));
    for (std::size_t c = 0; c < kObjectClassCount; ++c) o.counts_by_class[c] = static_cast<uint32_t>(s.column_int(12 + static_cast<int>(c)));
    o.time_spent_s = s.column_double(19);
    return o;
  }

  Result<std::vector<SegmentObservation>> latest_segment_observations(UtcTime since) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kObservationColumns +
                             " FROM segment_observation o WHERE o.window_start_ms >= ? ORDER BY o.window_start_ms");
    if (!s) return std::move(s).error();
    s->bind(1, since.ms());
    std::vector<SegmentObservation> out;
    std::map<std::pair<std::string, std::string>, SegmentObservation> latest;  // (segment, camera)
    if (auto st = s->each_row([&] {
          SegmentObservation o = observation_row(*s);
          latest[{o.segment_id, o.camera_id}] = std::move(o);  // rows come in window order: the last one wins
        });
        !st) {
      return std::move(st).error();
    }
    for (auto& [key, o] : latest) out.push_back(std::move(o));
    return out;
  }

  Result<std::vector<SegmentObservation>> segment_observations_received(UtcTime from, std::size_t offset, std::size_t limit) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kObservationColumns +
                             " FROM segment_observation o WHERE o.t_received_ms >= ? ORDER BY o.t_received_ms, o.camera_id, o.seq LIMIT ? OFFSET ?");
    if (!s) return std::move(s).error();
    s->bind(1, from.ms()).bind(2, static_cast<int64_t>(limit)).bind(3, static_cast<int64_t>(offset));
    std::vector<SegmentObservation> out;
    if (auto st = s->each_row([&] { out.push_back(observation_row(*s)); }); !st) return std::move(st).error();
    return out;
  }

  Result<std::vector<MovableObjectEvent>> movable_events(UtcTime from, UtcTime to, std::size_t limit) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(
        "SELECT camera_id, seq, object_id, kind, object_class, t_event_ms, t_first_seen_ms, t_last_seen_ms, footprint"
        " FROM movable_event WHERE t_event_ms >= ? AND t_event_ms < ? ORDER BY t_event_ms LIMIT ?");
    if (!s) return std::move(s).error();
    s->bind(1, from.ms()).bind(2, to.ms()).bind(3, static_cast<int64_t>(limit));
    std::vector<MovableObjectEvent> out;
    if (auto st = s->each_row([&] {
      MovableObjectEvent e;
      e.camera_id = s->column_text(0);
      e.seq = static_cast<uint64_t>(s->column_int(1));
      e.object_id = static_cast<uint64_t>(s->column_int(2));
      e.kind = s->column_text(3) == "removed" ? MovableEventKind::kRemoved : MovableEventKind::kAppeared;
      const std::string cls = s->column_text(4);
      for (std::size_t c = 0; c < kObjectClassCount; ++c) {
        if (cls == to_string(static_cast<ObjectClass>(c))) e.object_class = static_cast<ObjectClass>(c);
      }
      e.t_event = UtcTime::from_ms(s->column_int(5));
      e.t_first_seen = UtcTime::from_ms(s->column_int(6));
      e.t_last_seen = UtcTime::from_ms(s->column_int(7));
      for (const auto& p : json::parse(s->column_text(8))) e.footprint_in_site_m.push_back({p.at(0).get<double>(), p.at(1).get<double>()});
      out.push_back(std::move(e));
    });
        !st) {
      return std::move(st).error();
    }
    return out;
  }

  Result<std::vector<SkyObservation>> latest_sky_observations() override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(
        "SELECT o.camera_id, o.seq, o.window_start_ms, o.window_ms, o.cloud_fraction, o.cloud_base_m, o.cloud_vx_mps,"
        " o.cloud_vy_mps, o.samples FROM sky_observation o JOIN (SELECT camera_id, MAX(window_start_ms) AS m"
        " FROM sky_observation GROUP BY camera_id) l ON o.camera_id = l.camera_id AND o.window_start_ms = l.m");
    if (!s) return std::move(s).error();
    std::vector<SkyObservation> out;
    if (auto st = s->each_row([&] {
      SkyObservation o;
      o.camera_id = s->column_text(0);
      o.seq = static_cast<uint64_t>(s->column_int(1));
      o.window_start = UtcTime::from_ms(s->column_int(2));
      o.window = std::chrono::milliseconds(s->column_int(3));
      o.cloud_fraction = s->column_double(4);
      o.cloud_base_m = s->column_double(5);
      o.cloud_velocity_mps = {s->column_double(6), s->column_double(7)};
      for (const auto& p : json::parse(s->column_text(8))) {
        o.samples.push_back({{p.at(0).get<double>(), p.at(1).get<double>()}, p.at(2).get<double>()});
      }
      out.push_back(std::move(o));
    });
        !st) {
      return std::move(st).error();
    }
    return out;
  }

  Status put(const RejectedRecord& r) override {
    if (r.seq == 0) return make_error(ErrorCode::kInvalidArgument, "a rejected record without a seq cannot be settled");
    return enqueue(r);
  }

  Result<std::optional<StoredCloudField>> cloud_field_at(UtcTime t) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(
        "SELECT t_ms, x0_m, y0_m, cell_m, width, height, density, sd, cameras, samples, vx_mps, vy_mps FROM cloud_field"
        " WHERE t_ms <= ? ORDER BY t_ms DESC LIMIT 1");
    if (!s) return std::move(s).error();
    s->bind(1, t.ms());
    std::optional<StoredCloudField> out;
    if (auto st = s->each_row([&] {
          StoredCloudField f;
          f.t = UtcTime::from_ms(s->column_int(0));
          f.x0_m = s->column_double(1);
          f.y0_m = s->column_double(2);
          f.cell_m = s->column_double(3);
          f.width = static_cast<int>(s->column_int(4));
          f.height = static_cast<int>(s->column_int(5));
          f.density = s->column_blob(6);
          f.sd = s->column_blob(7);
          f.cameras = static_cast<int>(s->column_int(8));
          f.samples = static_cast<int>(s->column_int(9));
          f.velocity_mps = {s->column_double(10), s->column_double(11)};
          out = std::move(f);
        });
        !st) {
      return std::move(st).error();
    }
    if (out && (out->density.size() != static_cast<std::size_t>(out->width) * static_cast<std::size_t>(out->height) ||
                out->sd.size() != out->density.size())) {
      return make_error(ErrorCode::kCorrupt, fmt::format("cloud_field row {}: blobs do not match its {}x{} grid", out->t.ms(), out->width, out->height));
    }
    return out;
  }

  Result<std::optional<StoredTrafficState>> traffic_state_at(UtcTime t) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(
        "SELECT t_ms, segment_id, flow_vph, flow_sd_vph, speed_mps, speed_sd_mps, observed FROM segment_state"
        " WHERE t_ms = (SELECT MAX(t_ms) FROM segment_state WHERE t_ms <= ?) ORDER BY segment_id");
    if (!s) return std::move(s).error();
    s->bind(1, t.ms());
    std::optional<StoredTrafficState> out;
    if (auto st = s->each_row([&] {
          if (!out) out.emplace().t = UtcTime::from_ms(s->column_int(0));
          out->segments.push_back({s->column_text(1), s->column_double(2), s->column_double(3), s->column_double(4),
                                   s->column_double(5), s->column_int(6) != 0});
        });
        !st) {
      return std::move(st).error();
    }
    return out;
  }

  std::map<std::string, uint64_t> acked_seqs() const override {
    std::lock_guard lock(mu_);
    return committed_acks_;
  }

  StoreStats stats() const override {
    StoreStats out;
    {
      std::lock_guard lock(mu_);
      out = stats_;
      out.queue_depth = queue_.size();
      out.fault = fault_;
      if (fault_since_) out.fault_for_s = std::chrono::duration<double>(clock_.mono_now() - *fault_since_).count();
    }
    std::error_code ec;
    const auto main_size = std::filesystem::file_size(options_.path, ec);
    if (!ec) out.db_bytes = static_cast<int64_t>(main_size);
    const auto wal_size = std::filesystem::file_size(options_.path.string() + "-wal", ec);
    if (!ec) out.db_bytes += static_cast<int64_t>(wal_size);
    return out;
  }

 private:
  static int64_t correction_ms(const Receipt& r) {
    return std::chrono::duration_cast<std::chrono::milliseconds>(r.clock_correction).count();
  }

  Status enqueue(WriteBody w) {
    {
      std::lock_guard lock(mu_);
      if (!running_ || stopping_) return make_error(ErrorCode::kUnavailable, "store is not running");
      if (!fault_.empty()) return make_error(ErrorCode::kUnavailable, "store cannot write: " + fault_);
      if (queue_.size() >= options_.max_queue) {
        return make_error(ErrorCode::kUnavailable, fmt::format("store queue is full ({} writes)", queue_.size()));
      }
      queue_.push_back(Write{std::move(w), clock_.mono_now()});
      ++stats_.queued;
    }
    wake_.notify_one();
    return ok();
  }

  static Result<std::vector<CameraStatusRow>> read_rows(sql::Statement& s) {
    std::vector<CameraStatusRow> rows;
    if (auto st = s.each_row([&] {
      CameraStatusRow r;
      EdgeHealth& h = r.health;
      h.camera_id = s.column_text(0);
      h.state = edge_state_from_string(s.column_text(1)).value_or(EdgeState::kFault);
      h.fps = s.column_double(2);
      h.frames_total = static_cast<uint64_t>(s.column_int(3));
      h.drops_total = static_cast<uint64_t>(s.column_int(4));
      h.uptime_s = static_cast<uint64_t>(s.column_int(5));
      if (!s.column_is_null(6)) h.temperature_c = s.column_double(6);
      h.tamper = s.column_int(7) != 0;
      h.outbox_depth = static_cast<uint32_t>(s.column_int(8));
      h.hub_outages = static_cast<uint32_t>(s.column_int(9));
      h.source_reconnects = static_cast<uint32_t>(s.column_int(10));
      h.last_seq = static_cast<uint64_t>(s.column_int(11));
      h.software_version = s.column_text(12);
      h.board = s.column_text(13);
      h.t_sent = UtcTime::from_ms(s.column_int(14));
      r.t_received = UtcTime::from_ms(s.column_int(15));
      if (!s.column_is_null(16)) h.tamper_changed = UtcTime::from_ms(s.column_int(16));
      h.tamper_events = static_cast<uint32_t>(s.column_int(17));
      h.illuminator_on = s.column_int(18) != 0;
      h.last_outage_s = static_cast<uint32_t>(s.column_int(19));
      h.clock_sync = clock_sync_from_string(s.column_text(20)).value_or(ClockSync::kUnknown);
      h.clock_max_error_ms = static_cast<uint32_t>(s.column_int(21));
      rows.push_back(std::move(r));
    });
        !st) {
      return std::move(st).error();
    }
    return rows;
  }

  // The twelve columns edge_health and camera_status share, in the same order, as ?1..?12.
  static sql::Statement& bind_heartbeat(sql::Statement& st, const HealthWrite& w) {
    const EdgeHealth& h = w.health;
    return st.bind(1, h.camera_id)
        .bind(2, h.t_sent.ms())
        .bind(3, w.t_received.ms())
        .bind(4, std::string_view(to_string(h.state)))
        .bind(5, h.fps)
        .bind(6, static_cast<int64_t>(h.frames_total))
        .bind(7, static_cast<int64_t>(h.drops_total))
        .bind(8, static_cast<int64_t>(h.uptime_s))
        .bind(9, h.temperature_c)
        .bind(10, int64_t{h.tamper})
        .bind(11, int64_t{h.outbox_depth})
        .bind(12, int64_t{h.hub_outages});
  }

  // The state one transaction changes, kept so a rollback can restore it.
  struct BatchState {
    std::map<std::string, SeqTracker> saved;       // trackers as they were before the batch
    std::set<std::string> re_ack;                  // cameras that sent duplicates: tell them again
    std::unordered_map<RollupKey, RollupSums, RollupKeyHash> rollup[2];
    uint64_t duplicates = 0;
    uint64_t floors_held = 0;
    std::string last_camera;
    SeqTracker* last_tracker = nullptr;
  };

  SeqTracker& tracker(BatchState& b, const std::string& camera) {
    // Batches hold long runs from one camera: skip the map lookups for a repeat.
    if (b.last_tracker && b.last_camera == camera) return *b.last_tracker;
    SeqTracker& t = trackers_[camera];
    b.saved.try_emplace(camera, t);
    b.last_camera = camera;
    b.last_tracker = &t;
    return t;
  }

  // After an INSERT OR IGNORE of (camera, seq): whether it inserted. Either way the seq is
  // committed with this batch.
  bool note_reliable(BatchState& b, const std::string& camera, uint64_t seq) {
    const bool inserted = sqlite3_changes(writer_.handle()) > 0;
    if (!inserted) {
      ++b.duplicates;
      b.re_ack.insert(camera);
    }
    tracker(b, camera).note(seq);
    return inserted;
  }

  Status apply(BatchState& b, const HealthWrite& w) {
    if (auto st = bind_heartbeat(insert_health_, w).run(); !st) return st;
    const EdgeHealth& h = w.health;
    if (h.outbox_floor_seq > 0 && tracker(b, h.camera_id).floor(h.outbox_floor_seq)) ++b.floors_held;
    bind_heartbeat(upsert_status_, w)
        .bind(13, int64_t{h.source_reconnects})
        .bind(14, static_cast<int64_t>(h.last_seq))
        .bind(15, h.software_version)
        .bind(16, h.board)
        .bind(18, int64_t{h.tamper_events})
        .bind(19, int64_t{h.illuminator_on})
        .bind(20, int64_t{h.last_outage_s})
        .bind(21, std::string_view(to_string(h.clock_sync)))
        .bind(22, int64_t{h.clock_max_error_ms});
    if (h.tamper_changed) {
      upsert_status_.bind(17, h.tamper_changed->ms());
    } else {
      upsert_status_.bind_null(17);
    }
    return upsert_status_.run();
  }

  Status apply(BatchState&, const InfoWrite& w) {
    const CameraInfo& c = w.info;
    upsert_info_.bind(1, c.camera_id).bind(2, c.t_sent.ms()).bind(3, w.t_received.ms());
    if (c.pose) {
      const CameraPose& p = *c.pose;
      upsert_info_.bind(4, p.position_in_site_m.x).bind(5, p.position_in_site_m.y).bind(6, p.position_in_site_m.z)
          .bind(7, p.yaw_deg).bind(8, p.pitch_deg).bind(9, p.roll_deg);
    } else {
      for (int i = 4; i <= 9; ++i) upsert_info_.bind_null(i);
    }
    return upsert_info_.bind(10, c.hfov_deg)
        .bind(11, c.vfov_deg)
        .bind(12, int64_t{c.width_px})
        .bind(13, int64_t{c.height_px})
        .bind(14, c.fps)
        .bind(15, static_cast<int64_t>(c.geometry_hash))
        .bind(16, c.coverage_area_m2)
        .bind(17, footprint_json(c.coverage_in_site_m))
        .run();
  }

  Status apply(BatchState& b, const SegmentWrite& w) {
    const SegmentObservation& o = w.r;
    const int64_t window_ms = std::chrono::duration_cast<std::chrono::milliseconds>(o.window).count();
    insert_segment_.bind(1, o.camera_id)
        .bind(2, static_cast<int64_t>(o.seq))
        .bind(3, o.segment_id)
        .bind(4, o.window_start.ms())
        .bind(5, window_ms)
        .bind(6, int64_t{o.count});
    for (std::size_t c = 0; c < kObjectClassCount; ++c) insert_segment_.bind(7 + static_cast<int>(c), int64_t{o.counts_by_class[c]});
    insert_segment_.bind(14, o.flow_vph)
        .bind(15, o.speed_mean_mps)
        .bind(16, o.speed_sd_mps)
        .bind(17, o.density_vpkm)
        .bind(18, o.occupancy)
        .bind(19, int64_t{o.samples})
        .bind(20, w.t_received.ms())
        .bind(21, w.clock_correction_ms)
        .bind(22, o.time_spent_s);
    if (auto st = insert_segment_.run(); !st) return st;
    if (note_reliable(b, o.camera_id, o.seq)) {
      b.rollup[0][{o.segment_id, floor_to(o.window_start.ms(), 60'000), o.camera_id}].add(o);
      b.rollup[1][{o.segment_id, floor_to(o.window_start.ms(), 900'000), o.camera_id}].add(o);
    }
    return ok();
  }

  Status apply(BatchState& b, const SkyWrite& w) {
    const SkyObservation& o = w.r;
    json samples = json::array();
    for (const auto& s : o.samples) samples.push_back({s.position_in_site_m.x, s.position_in_site_m.y, s.density});
    if (auto st = insert_sky_.bind(1, o.camera_id)
                      .bind(2, static_cast<int64_t>(o.seq))
                      .bind(3, o.window_start.ms())
                      .bind(4, static_cast<int64_t>(std::chrono::duration_cast<std::chrono::milliseconds>(o.window).count()))
                      .bind(5, o.cloud_fraction)
                      .bind(6, o.cloud_base_m)
                      .bind(7, o.cloud_velocity_mps.x)
                      .bind(8, o.cloud_velocity_mps.y)
                      .bind(9, samples.dump())
                      .bind(10, w.t_received.ms())
                      .bind(11, w.clock_correction_ms)
                      .run();
        !st) {
      return st;
    }
    note_reliable(b, o.camera_id, o.seq);
    return ok();
  }

  Status apply(BatchState&, const StoredTrafficState& st) {
    for (const auto& r : st.segments) {
      if (auto s = insert_state_.bind(1, st.t.ms())
                       .bind(2, r.segment_id)
                       .bind(3, r.flow_vph)
                       .bind(4, r.flow_sd_vph)
                       .bind(5, r.speed_mps)
                       .bind(6, r.speed_sd_mps)
                       .bind(7, int64_t{r.observed})
                       .run();
          !s) {
        return s;
      }
    }
    return ok();
  }

  Status apply(BatchState&, const StoredCloudField& f) {
    return insert_cloud_.bind(1, f.t.ms())
        .bind(2, f.x0_m)
        .bind(3, f.y0_m)
        .bind(4, f.cell_m)
        .bind(5, int64_t{f.width})
        .bind(6, int64_t{f.height})
        .bind(7, std::span<const uint8_t>(f.density))
        .bind(8, std::span<const uint8_t>(f.sd))
        .bind(9, int64_t{f.cameras})
        .bind(10, int64_t{f.samples})
        .bind(11, f.velocity_mps.x)
        .bind(12, f.velocity_mps.y)
        .run();
  }

  Status apply(BatchState& b, const RejectedRecord& r) {
    if (auto st = insert_rejected_.bind(1, r.camera_id)
                      .bind(2, static_cast<int64_t>(r.seq))
                      .bind(3, r.topic)
                      .bind(4, r.reason)
                      .bind(5, r.message)
                      .bind(6, r.t_received.ms())
                      .run();
        !st) {
      return st;
    }
    // Settled like a stored record (a repeat of a seq already stored or refused is a duplicate).
    note_reliable(b, r.camera_id, r.seq);
    return ok();
  }

  Status apply(BatchState& b, const MovableWrite& w) {
    const MovableObjectEvent& e = w.r;
    if (auto st = insert_movable_.bind(1, e.camera_id)
                      .bind(2, static_cast<int64_t>(e.seq))
                      .bind(3, static_cast<int64_t>(e.object_id))
                      .bind(4, std::string_view(e.kind == MovableEventKind::kRemoved ? "removed" : "appeared"))
                      .bind(5, std::string_view(class_name(e.object_class)))
                      .bind(6, e.t_event.ms())
                      .bind(7, e.t_first_seen.ms())
                      .bind(8, e.t_last_seen.ms())
                      .bind(9, footprint_json(e.footprint_in_site_m))
                      .bind(10, w.t_received.ms())
                      .bind(11, w.clock_correction_ms)
                      .run();
        !st) {
      return st;
    }
    note_reliable(b, e.camera_id, e.seq);
    return ok();
  }

  Status write_rollups(BatchState& b) {
    for (int i = 0; i < 2; ++i) {
      for (const auto& [key, v] : b.rollup[i]) {
        if (auto st = upsert_rollup_[i]
                          .bind(1, std::get<0>(key))
                          .bind(2, std::get<1>(key))
                          .bind(3, std::get<2>(key))
                          .bind(4, v.observations)
                          .bind(5, v.count)
                          .bind(6, v.window_ms)
                          .bind(7, v.flow_w)
                          .bind(8, v.density_w)
                          .bind(9, v.occupancy_w)
                          .bind(10, v.samples)
                          .bind(11, v.speed_n)
                          .bind(12, v.speed2_n)
                          .bind(13, v.time_spent_s)
                          .run();
            !st) {
          return st;
        }
      }
    }
    return ok();
  }

  // Commits a batch in one transaction; on failure, retries busy databases and isolates a
  // bad write by committing the rest one by one.
  void commit(std::vector<Write>& batch) {
    Status st = commit_all(batch);
    for (int attempt = 0; !st && st.error().code == ErrorCode::kUnavailable && attempt < 50; ++attempt) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      st = commit_all(batch);
    }
    uint64_t committed = 0, failed = 0;
    if (!st && st.error().code == ErrorCode::kNoSpace) {
      committed = commit_through_full_disk(batch, st.error().message);
      failed = batch.size() - committed;
    } else if (st) {
      committed = batch.size();
    } else {
      log_->error("batch of {} writes failed ({}); retrying them one by one", batch.size(), st.error().message);
      for (auto& w : batch) {
        std::vector<Write> one{w};
        if (auto s1 = commit_all(one); s1) {
          ++committed;
        } else {
          ++failed;
          log_->error("write not stored: {}", s1.error().message);
        }
      }
    }
    // The latency histogram is filled outside the lock that put() takes, and merged in once.
    const MonoTime now = clock_.mono_now();
    std::array<uint64_t, kLatencyBoundsMs.size() + 1> per_bucket{};
    double sum_ms = 0;
    for (const Write& w : batch) {
      const double ms = std::chrono::duration<double, std::milli>(now - w.queued).count();
      const auto i = static_cast<std::size_t>(std::lower_bound(kLatencyBoundsMs.begin(), kLatencyBoundsMs.end(), ms) - kLatencyBoundsMs.begin());
      ++per_bucket[i];
      sum_ms += ms;
    }
    std::lock_guard lock(mu_);
    stats_.committed += committed;
    stats_.failed += failed;
    ++stats_.batches;
    uint64_t cumulative = 0;
    for (std::size_t i = 0; i < per_bucket.size(); ++i) {
      cumulative += per_bucket[i];
      stats_.latency_buckets[i] += cumulative;
    }
    stats_.latency_sum_ms += sum_ms;
    done_.notify_all();
  }

  // The disk is full: the store enters its fault (put() refuses, /healthz says so), and until
  // space returns it checkpoints the WAL into the main file (a WAL only shrinks at a
  // checkpoint) and retries the batch in small pieces, so the first freed megabyte is used.
  // Logs once on entering, every 30 s while it lasts, and once on leaving. Returns how many
  // writes of the batch were committed (all of them, unless the store stops first).
  std::size_t commit_through_full_disk(std::vector<Write>& batch, const std::string& first_error) {
    const MonoTime since = clock_.mono_now();
    {
      std::lock_guard lock(mu_);
      fault_ = "database disk full: " + first_error;
      fault_since_ = since;
      ++stats_.faults;
    }
    log_->error("the database disk is full ({}): refusing new writes (the edges keep their records) and retrying every {} ms",
                first_error, std::chrono::duration_cast<std::chrono::milliseconds>(options_.full_retry).count());
    constexpr std::size_t kPiece = 64;
    std::size_t done = 0;
    MonoTime next_report = since + std::chrono::seconds(30);
    for (;;) {
      (void)writer_.exec("PRAGMA wal_checkpoint(TRUNCATE)");
      while (done < batch.size()) {
        const std::size_t n = std::min(kPiece, batch.size() - done);
        std::vector<Write> piece(batch.begin() + static_cast<std::ptrdiff_t>(done), batch.begin() + static_cast<std::ptrdiff_t>(done + n));
        const Status st = commit_all(piece);
        if (!st) {
          if (st.error().code != ErrorCode::kNoSpace && st.error().code != ErrorCode::kUnavailable) {
            // Not the disk: that write is bad; leave it (logged) and go on with the rest.
            log_->error("write not stored: {}", st.error().message);
            batch.erase(batch.begin() + static_cast<std::ptrdiff_t>(done));
            std::lock_guard lock(mu_);
            ++stats_.failed;
            continue;
          }
          break;
        }
        done += n;
      }
      if (done == batch.size()) break;
      std::unique_lock lock(mu_);
      if (stopping_) break;
      if (clock_.mono_now() >= next_report) {
        next_report = clock_.mono_now() + std::chrono::seconds(30);
        log_->warn("the database disk is still full after {:.0f} s: {} writes held, {} queued",
                   std::chrono::duration<double>(clock_.mono_now() - since).count(), batch.size() - done, queue_.size());
      }
      wake_.wait_for(lock, options_.full_retry, [this] { return stopping_; });
    }
    const double lasted_s = std::chrono::duration<double>(clock_.mono_now() - since).count();
    {
      std::lock_guard lock(mu_);
      fault_.clear();
      fault_since_.reset();
    }
    if (done == batch.size()) {
      log_->info("the database can write again after {:.1f} s; accepting writes", lasted_s);
    } else {
      log_->error("stopping with the disk still full: {} writes not stored (their records are not acknowledged and stay at the edges)",
                  batch.size() - done);
    }
    return done;
  }

  Status commit_all(std::vector<Write>& batch) {
    BatchState b;
    auto rollback = [&](Status st) {
      (void)writer_.exec("ROLLBACK");
      for (auto& [camera, t] : b.saved) trackers_[camera] = std::move(t);
      return st;
    };
    if (auto st = writer_.exec("BEGIN IMMEDIATE"); !st) return st;
    for (auto& w : batch) {
      Status st = std::visit([&](const auto& x) { return apply(b, x); }, w.body);
      if (!st) return rollback(st);
    }
    if (auto st = write_rollups(b); !st) return rollback(st);
    const int64_t now_ms = clock_.utc_now().ms();
    std::vector<std::pair<std::string, uint64_t>> acks;
    for (const auto& [camera, before] : b.saved) {
      const SeqTracker& t = trackers_[camera];
      if (t.acked != before.acked || t.lost_at_edge != before.lost_at_edge) {
        if (auto st = upsert_ack_.bind(1, camera)
                          .bind(2, static_cast<int64_t>(t.acked))
                          .bind(3, static_cast<int64_t>(t.lost_at_edge))
                          .bind(4, now_ms)
                          .run();
            !st) {
          return rollback(st);
        }
      }
      if (t.acked != before.acked || b.re_ack.count(camera)) acks.emplace_back(camera, t.acked);
    }
    if (auto st = writer_.exec("COMMIT"); !st) return rollback(st);
    uint64_t lost_delta = 0;
    for (const auto& [camera, before] : b.saved) {
      const uint64_t lost = trackers_[camera].lost_at_edge - before.lost_at_edge;
      if (lost == 0 && trackers_[camera].acked - before.acked >= kSequenceRestartSkip) {
        log_->info("camera \"{}\" started a new outbox sequence at {}", camera, trackers_[camera].acked + 1);
      }
      if (lost > 0) {
        log_->warn("camera \"{}\": its outbox floor moved the ack past {} seqs never received (to {}): dropped by the edge's "
                   "bounds, a new outbox, or a heartbeat no real edge sent",
                   camera, lost, trackers_[camera].acked);
      }
      lost_delta += lost;
    }
    {
      std::lock_guard lock(mu_);
      stats_.duplicates += b.duplicates;
      stats_.floors_held += b.floors_held;
      stats_.lost_at_edge += lost_delta;
      for (const auto& [camera, seq] : acks) committed_acks_[camera] = seq;
    }
    if (ack_listener_) {
      for (const auto& [camera, seq] : acks) ack_listener_(camera, seq);
    }
    return ok();
  }

  // Deletes rows older than the policy, a chunk per transaction so ingest never waits long.
  void apply_retention() {
    const int64_t now_ms = clock_.utc_now().ms();
    auto ms = [](Duration d) { return std::chrono::duration_cast<std::chrono::milliseconds>(d).count(); };
    const RetentionPolicy& r = options_.retention;
    const struct {
      const char* sql;
      int64_t cutoff;
    } rules[] = {
        {"DELETE FROM segment_observation WHERE (camera_id, seq) IN (SELECT camera_id, seq FROM segment_observation"
         " WHERE window_start_ms < ? LIMIT 5000)", now_ms - ms(r.raw)},
        {"DELETE FROM sky_observation WHERE id IN (SELECT id FROM sky_observation WHERE t_received_ms < ? LIMIT 5000)", now_ms - ms(r.raw)},
        {"DELETE FROM rejected_record WHERE (camera_id, seq) IN (SELECT camera_id, seq FROM rejected_record WHERE t_received_ms < ? LIMIT 5000)", now_ms - ms(r.raw)},
        {"DELETE FROM segment_state WHERE (t_ms, segment_id) IN (SELECT t_ms, segment_id FROM segment_state WHERE t_ms < ? LIMIT 20000)", now_ms - ms(r.raw)},
        {"DELETE FROM cloud_field WHERE t_ms IN (SELECT t_ms FROM cloud_field WHERE t_ms < ? LIMIT 5000)", now_ms - ms(r.raw)},
        {"DELETE FROM movable_event WHERE id IN (SELECT id FROM movable_event WHERE t_received_ms < ? LIMIT 5000)", now_ms - ms(r.raw)},
        {"DELETE FROM edge_health WHERE id IN (SELECT id FROM edge_health WHERE t_received_ms < ? LIMIT 5000)", now_ms - ms(r.health)},
        {"DELETE FROM segment_1m WHERE (segment_id, bucket_ms) IN (SELECT segment_id, bucket_ms FROM segment_1m WHERE bucket_ms < ? LIMIT 5000)", now_ms - ms(r.rollup_1m)},
        {"DELETE FROM segment_15m WHERE (segment_id, bucket_ms) IN (SELECT segment_id, bucket_ms FROM segment_15m WHERE bucket_ms < ? LIMIT 5000)", now_ms - ms(r.rollup_15m)},
    };
    uint64_t deleted = 0;
    for (const auto& rule : rules) {
      auto st = writer_.prepare(rule.sql);
      if (!st) {
        log_->error("retention: {}", st.error().message);
        continue;
      }
      for (int chunk = 0; chunk < 20; ++chunk) {
        if (auto s = st->bind(1, rule.cutoff).run(); !s) {
          log_->warn("retention: {}", s.error().message);
          break;
        }
        const int n = sqlite3_changes(writer_.handle());
        deleted += static_cast<uint64_t>(n);
        if (n < 5000) break;
      }
    }
    if (deleted > 0) log_->info("retention deleted {} rows", deleted);
    std::lock_guard lock(mu_);
    stats_.retention_deleted += deleted;
  }

  void writer_loop() {
    std::vector<Write> batch;
    MonoTime next_retention = clock_.mono_now() + options_.retention.every;
    for (;;) {
      {
        std::unique_lock lock(mu_);
        wake_.wait_for(lock, options_.retention.every, [this] { return stopping_ || !queue_.empty(); });
        if (queue_.empty() && stopping_) break;
        const std::size_t n = std::min(queue_.size(), options_.max_batch);
        batch.assign(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.begin() + static_cast<std::ptrdiff_t>(n)));
        queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
      }
      if (!batch.empty()) commit(batch);
      batch.clear();
      if (clock_.mono_now() >= next_retention) {
        apply_retention();
        next_retention = clock_.mono_now() + options_.retention.every;
      }
    }
    done_.notify_all();
  }

  SqliteStoreOptions options_;
  sql::Database writer_;
  sql::Database reader_;
  const Clock& clock_;
  std::mutex read_mu_;
  sql::Statement insert_health_, upsert_status_, upsert_info_, insert_segment_, insert_sky_, insert_movable_, insert_cloud_, insert_rejected_, insert_state_, upsert_ack_;
  sql::Statement upsert_rollup_[2];
  log::Logger log_;
  AckListener ack_listener_;
  std::map<std::string, SeqTracker> trackers_;  // writer thread only

  mutable std::mutex mu_;
  std::condition_variable wake_;
  std::condition_variable done_;
  std::deque<Write> queue_;
  StoreStats stats_;
  std::map<std::string, uint64_t> committed_acks_;
  std::string fault_;
  std::optional<MonoTime> fault_since_;
  bool running_ = false;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace

Result<std::unique_ptr<Store>> open_sqlite_store(const SqliteStoreOptions& options, const Clock& clock) {
  auto writer = sql::Database::open(options.path);
  if (!writer) return std::move(writer).error();
  if (auto st = migrate(*writer, clock.utc_now().ms()); !st) return std::move(st).error();
  // The writer keeps the hot B-tree pages in memory (64 MiB cache, reads through mmap) and
  // checkpoints the WAL every 8192 pages rather than 1000, so bursts are not slowed by it.
  if (auto st = writer->exec("PRAGMA cache_size=-65536; PRAGMA mmap_size=268435456; PRAGMA wal_autocheckpoint=8192;"
                             " PRAGMA temp_store=MEMORY");
      !st) {
    return std::move(st).error();
  }
  auto reader = sql::Database::open(options.path);
  if (!reader) return std::move(reader).error();
  auto store = std::make_unique<SqliteStore>(options, std::move(*writer), std::move(*reader), clock);
  if (auto st = store->prepare(); !st) return std::move(st).error();
  return std::unique_ptr<Store>(std::move(store));
}

}  // namespace livemap::hub
