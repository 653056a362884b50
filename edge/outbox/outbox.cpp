#include "edge/outbox/outbox.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace livemap::edge {

using nlohmann::json;

uint64_t seq_of(const ReliableRecord& r) {
  return std::visit([](const auto& x) { return x.seq; }, r);
}

namespace {

// Rows hold the domain record as JSON: readable with sqlite3 on a unit, independent of the
// wire encoding, and a few hundred bytes per record at a few records per second.
json vec2(const Vec2& v) { return json::array({v.x, v.y}); }
Vec2 vec2(const json& j) { return {j.at(0).get<double>(), j.at(1).get<double>()}; }

json encode(const SegmentObservation& r) {
  return {{"segment", r.segment_id},      {"t0", r.window_start.ms()},   {"window_ms", r.window.count() / 1'000'000},
          {"count", r.count},             {"by_class", r.counts_by_class}, {"flow", r.flow_vph},
          {"speed", r.speed_mean_mps},    {"speed_sd", r.speed_sd_mps}, {"density", r.density_vpkm},
          {"occupancy", r.occupancy},     {"samples", r.samples}};
}
json encode(const SkyObservation& r) {
  json samples = json::array();
  for (const auto& s : r.samples) samples.push_back({s.position_in_site_m.x, s.position_in_site_m.y, s.density});
  return {{"t0", r.window_start.ms()},      {"window_ms", r.window.count() / 1'000'000},
          {"fraction", r.cloud_fraction},   {"base_m", r.cloud_base_m},
          {"velocity", vec2(r.cloud_velocity_mps)}, {"samples", samples}};
}
json encode(const MovableObjectEvent& r) {
  json fp = json::array();
  for (const auto& p : r.footprint_in_site_m) fp.push_back(vec2(p));
  return {{"object", r.object_id},        {"kind", static_cast<int>(r.kind)}, {"class", static_cast<int>(r.object_class)},
          {"t_event", r.t_event.ms()},    {"t_first", r.t_first_seen.ms()},   {"t_last", r.t_last_seen.ms()},
          {"footprint", fp}};
}

const char* kind_of(const ReliableRecord& r) {
  switch (r.index()) {
    case 0: return "segment";
    case 1: return "sky";
    default: return "movable";
  }
}

Result<ReliableRecord> decode(const std::string& camera, uint64_t seq, const std::string& kind, const std::string& body) {
  try {
    const json j = json::parse(body);
    if (kind == "segment") {
      SegmentObservation r;
      r.camera_id = camera;
      r.seq = seq;
      r.segment_id = j.at("segment").get<std::string>();
      r.window_start = UtcTime::from_ms(j.at("t0").get<int64_t>());
      r.window = std::chrono::milliseconds(j.at("window_ms").get<int64_t>());
      r.count = j.at("count").get<uint32_t>();
      r.counts_by_class = j.at("by_class").get<std::array<uint32_t, kObjectClassCount>>();
      r.flow_vph = j.at("flow").get<double>();
      r.speed_mean_mps = j.at("speed").get<double>();
      r.speed_sd_mps = j.at("speed_sd").get<double>();
      r.density_vpkm = j.at("density").get<double>();
      r.occupancy = j.at("occupancy").get<double>();
      r.samples = j.at("samples").get<uint16_t>();
      return ReliableRecord(std::move(r));
    }
    if (kind == "sky") {
      SkyObservation r;
      r.camera_id = camera;
      r.seq = seq;
      r.window_start = UtcTime::from_ms(j.at("t0").get<int64_t>());
      r.window = std::chrono::milliseconds(j.at("window_ms").get<int64_t>());
      r.cloud_fraction = j.at("fraction").get<double>();
      r.cloud_base_m = j.at("base_m").get<double>();
      r.cloud_velocity_mps = vec2(j.at("velocity"));
      for (const auto& s : j.at("samples")) {
        r.samples.push_back({{s.at(0).get<double>(), s.at(1).get<double>()}, s.at(2).get<double>()});
      }
      return ReliableRecord(std::move(r));
    }
    if (kind == "movable") {
      MovableObjectEvent r;
      r.camera_id = camera;
      r.seq = seq;
      r.object_id = j.at("object").get<uint64_t>();
      r.kind = static_cast<MovableEventKind>(j.at("kind").get<int>());
      r.object_class = static_cast<ObjectClass>(j.at("class").get<int>());
      r.t_event = UtcTime::from_ms(j.at("t_event").get<int64_t>());
      r.t_first_seen = UtcTime::from_ms(j.at("t_first").get<int64_t>());
      r.t_last_seen = UtcTime::from_ms(j.at("t_last").get<int64_t>());
      for (const auto& p : j.at("footprint")) r.footprint_in_site_m.push_back(vec2(p));
      return ReliableRecord(std::move(r));
    }
  } catch (const json::exception& e) {
    return make_error(ErrorCode::kCorrupt, fmt::format("outbox row {} ({}): {}", seq, kind, e.what()));
  }
  return make_error(ErrorCode::kCorrupt, fmt::format("outbox row {} has unknown kind \"{}\"", seq, kind));
}

}  // namespace

Outbox::Outbox(sql::Database db, int lock_fd, std::string camera_id, OutboxLimits limits, const Clock& clock)
    : db_(std::move(db)), lock_fd_(lock_fd), camera_id_(std::move(camera_id)), limits_(limits), clock_(clock) {}

Outbox::~Outbox() {
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

namespace {

// Takes the outbox's lock file; the descriptor holds the lock until closed.
Result<int> lock_outbox(const std::filesystem::path& path) {
  std::error_code ec;
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
  const std::string lock_path = path.string() + ".lock";
  const int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) return make_error(ErrorCode::kIo, fmt::format("outbox lock {}: {}", lock_path, std::strerror(errno)));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::string holder;
    std::ifstream(lock_path) >> holder;
    ::close(fd);
    if (err == EWOULDBLOCK) {
      return make_error(ErrorCode::kUnavailable,
                        fmt::format("outbox {} is in use by another process{}: two writers would hand out the same sequence numbers",
                                    path.string(), holder.empty() ? "" : " (pid " + holder + ")"));
    }
    return make_error(ErrorCode::kIo, fmt::format("outbox lock {}: {}", lock_path, std::strerror(err)));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) == 0) (void)!::write(fd, pid.data(), pid.size());
  return fd;
}

}  // namespace

Result<std::unique_ptr<Outbox>> Outbox::open(const std::filesystem::path& path, const std::string& camera_id,
                                             OutboxLimits limits, const Clock& clock) {
  auto lock = lock_outbox(path);
  if (!lock) return std::move(lock).error();
  struct Unlock {
    int fd;
    ~Unlock() { if (fd >= 0) ::close(fd); }
  } unlock{*lock};
  auto db = sql::Database::open(path);
  if (!db) return std::move(db).error().with_context("outbox");
  if (auto st = db->exec("CREATE TABLE IF NOT EXISTS outbox_meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL) STRICT;"
                         "CREATE TABLE IF NOT EXISTS outbox_camera (camera_id TEXT NOT NULL) STRICT;"
                         "CREATE TABLE IF NOT EXISTS outbox (seq INTEGER PRIMARY KEY, kind TEXT NOT NULL,"
                         " t_written_ms INTEGER NOT NULL, body TEXT NOT NULL) STRICT;"
                         "CREATE INDEX IF NOT EXISTS outbox_age ON outbox (t_written_ms);");
      !st) {
    return std::move(st).error().with_context("outbox " + path.string());
  }
  auto owner = db->query_text("SELECT COALESCE((SELECT camera_id FROM outbox_camera LIMIT 1), '')");
  if (!owner) return std::move(owner).error();
  if (owner->empty()) {
    auto ins = db->prepare("INSERT INTO outbox_camera (camera_id) VALUES (?)");
    if (!ins) return std::move(ins).error();
    if (auto st = ins->bind(1, camera_id).run(); !st) return std::move(st).error();
  } else if (*owner != camera_id) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("outbox {} belongs to camera \"{}\", not \"{}\": refusing to mix their sequence numbers",
                                  path.string(), *owner, camera_id));
  }
  std::unique_ptr<Outbox> o(new Outbox(std::move(*db), *lock, camera_id, limits, clock));
  unlock.fd = -1;  // the outbox holds it now
  if (auto st = o->load_state(); !st) return std::move(st).error();
  if (o->stats_.last_seq == 0 && limits.start_from_clock) {
    const UtcTime now = clock.utc_now();
    if (now.ms() < kOutboxClockFloorMs) {
      return make_error(ErrorCode::kUnavailable,
                        fmt::format("outbox {} is new and the clock reads {}, before 2020: a sequence start that no earlier outbox of "
                                    "camera \"{}\" used cannot be chosen until the clock is synchronised",
                                    path.string(), now.iso8601(), camera_id));
    }
    if (auto st = o->continue_after(static_cast<uint64_t>(now.ms()) * 1000); !st) return std::move(st).error();
  }
  return o;
}

Status Outbox::load_state() {
  auto last = db_.query_int("SELECT MAX(COALESCE((SELECT value FROM outbox_meta WHERE key='last_seq'), 0),"
                            " COALESCE((SELECT MAX(seq) FROM outbox), 0))");
  auto acked = db_.query_int("SELECT COALESCE((SELECT value FROM outbox_meta WHERE key='acked_seq'), 0)");
  auto dropped = db_.query_int("SELECT COALESCE((SELECT value FROM outbox_meta WHERE key='dropped'), 0)");
  auto first_seq = db_.query_int("SELECT COALESCE((SELECT value FROM outbox_meta WHERE key='first_seq'), 0)");
  if (!first_seq) return std::move(first_seq).error();
  stats_.first_seq = static_cast<uint64_t>(*first_seq);
  auto depth = db_.query_int("SELECT COUNT(*) FROM outbox");
  if (!last) return std::move(last).error();
  if (!acked) return std::move(acked).error();
  if (!dropped) return std::move(dropped).error();
  if (!depth) return std::move(depth).error();
  stats_.last_seq = static_cast<uint64_t>(*last);
  stats_.acked_seq = static_cast<uint64_t>(*acked);
  stats_.dropped = static_cast<uint64_t>(*dropped);
  stats_.depth = static_cast<uint64_t>(*depth);
  auto first = db_.query_int("SELECT COALESCE(MIN(seq), 0) FROM outbox");
  if (!first) return std::move(first).error();
  stats_.floor_seq = *first > 0 ? static_cast<uint64_t>(*first) : stats_.last_seq + 1;

  auto ins = db_.prepare("INSERT INTO outbox (seq, kind, t_written_ms, body) VALUES (?, ?, ?, ?)");
  auto del = db_.prepare("DELETE FROM outbox WHERE seq <= ?");
  auto sel = db_.prepare("SELECT seq, kind, body FROM outbox WHERE seq > ? ORDER BY seq LIMIT ?");
  auto meta = db_.prepare("INSERT INTO outbox_meta (key, value) VALUES (?, ?) ON CONFLICT (key) DO UPDATE SET value = excluded.value");
  for (auto* s : {&ins, &del, &sel, &meta}) {
    if (!*s) return std::move(*s).error();
  }
  insert_ = std::move(*ins);
  delete_upto_ = std::move(*del);
  select_after_ = std::move(*sel);
  set_meta_ = std::move(*meta);
  return ok();
}

Status Outbox::continue_after(uint64_t seq) {
  std::lock_guard lock(mu_);
  if (seq <= stats_.last_seq) return ok();
  if (auto st = set_meta_locked("last_seq", static_cast<int64_t>(seq)); !st) return st;
  stats_.last_seq = seq;
  if (stats_.depth == 0) stats_.floor_seq = seq + 1;
  return ok();
}

Status Outbox::set_meta_locked(const char* key, int64_t value) { return set_meta_.bind(1, key).bind(2, value).run(); }

Status Outbox::append(ReliableRecord& record) {
  std::vector<ReliableRecord> one{record};
  auto st = append(one);
  if (st) record = std::move(one.front());
  return st;
}

Status Outbox::append(std::vector<ReliableRecord>& records) {
  if (records.empty()) return ok();
  std::lock_guard lock(mu_);
  const int64_t now_ms = clock_.utc_now().ms();
  const uint64_t first = stats_.last_seq + 1;
  if (auto st = db_.exec("BEGIN IMMEDIATE"); !st) return st;
  auto fail = [&](Status st) {
    (void)db_.exec("ROLLBACK");
    return st;
  };
  uint64_t seq = first;
  for (auto& r : records) {
    std::visit([&](auto& x) { x.seq = seq; x.camera_id = camera_id_; }, r);
    const std::string body = std::visit([](const auto& x) { return encode(x).dump(); }, r);
    if (auto st = insert_.bind(1, static_cast<int64_t>(seq)).bind(2, std::string_view(kind_of(r))).bind(3, now_ms).bind(4, body).run();
        !st) {
      return fail(st);
    }
    ++seq;
  }
  if (auto st = set_meta_locked("last_seq", static_cast<int64_t>(seq - 1)); !st) return fail(st);
  if (stats_.first_seq == 0) {
    if (auto st = set_meta_locked("first_seq", static_cast<int64_t>(first)); !st) return fail(st);
  }
  const OutboxStats before = stats_;
  stats_.last_seq = seq - 1;
  if (stats_.first_seq == 0) stats_.first_seq = first;
  stats_.depth += records.size();
  if (before.depth == 0) stats_.floor_seq = first;
  if (auto st = enforce_bounds_locked(now_ms); !st) {
    stats_ = before;
    return fail(st);
  }
  if (auto st = db_.exec("COMMIT"); !st) {
    stats_ = before;
    return fail(st);
  }
  return ok();
}

// Inside the caller's transaction.
Status Outbox::enforce_bounds_locked(int64_t now_ms) {
  const int64_t cutoff = now_ms - std::chrono::duration_cast<std::chrono::milliseconds>(limits_.max_age).count();
  auto too_old = db_.prepare("SELECT COALESCE(MAX(seq), 0) FROM outbox WHERE t_written_ms < ?");
  if (!too_old) return std::move(too_old).error();
  too_old->bind(1, cutoff);
  auto row = too_old->step();
  if (!row) return std::move(row).error();
  uint64_t drop_upto = static_cast<uint64_t>(too_old->column_int(0));
  if (stats_.depth > limits_.max_records) {
    drop_upto = std::max(drop_upto, stats_.last_seq - limits_.max_records);
  }
  if (drop_upto < stats_.floor_seq) return ok();
  if (auto st = delete_upto_.bind(1, static_cast<int64_t>(drop_upto)).run(); !st) return st;
  const uint64_t removed = static_cast<uint64_t>(sqlite3_changes(db_.handle()));
  stats_.dropped += removed;
  stats_.depth -= std::min(stats_.depth, removed);
  stats_.floor_seq = drop_upto + 1;
  return set_meta_locked("dropped", static_cast<int64_t>(stats_.dropped));
}

Status Outbox::ack(uint64_t acked_seq) {
  std::lock_guard lock(mu_);
  acked_seq = std::min(acked_seq, stats_.last_seq);
  if (acked_seq <= stats_.acked_seq) return ok();
  if (auto st = db_.exec("BEGIN IMMEDIATE"); !st) return st;
  Status st = delete_upto_.bind(1, static_cast<int64_t>(acked_seq)).run();
  const uint64_t removed = st ? static_cast<uint64_t>(sqlite3_changes(db_.handle())) : 0;
  if (st) st = set_meta_locked("acked_seq", static_cast<int64_t>(acked_seq));
  if (st) st = db_.exec("COMMIT");
  if (!st) {
    (void)db_.exec("ROLLBACK");
    return st;
  }
  stats_.acked_seq = acked_seq;
  stats_.depth -= std::min(stats_.depth, removed);
  stats_.floor_seq = std::max(stats_.floor_seq, acked_seq + 1);
  return ok();
}

Result<std::vector<ReliableRecord>> Outbox::read_after(uint64_t after, std::size_t limit) {
  std::lock_guard lock(mu_);
  std::vector<ReliableRecord> out;
  select_after_.bind(1, static_cast<int64_t>(after)).bind(2, static_cast<int64_t>(limit));
  Status st = select_after_.each_row([&]() -> Status {
    auto r = decode(camera_id_, static_cast<uint64_t>(select_after_.column_int(0)), select_after_.column_text(1),
                    select_after_.column_text(2));
    if (!r) return std::move(r).error();
    out.push_back(std::move(*r));
    return ok();
  });
  if (!st) return std::move(st).error();
  return out;
}

OutboxStats Outbox::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

}  // namespace livemap::edge
