#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <variant>

#include <fmt/format.h>

#include "common/core/log.hpp"
#include "hub/store/migrations.hpp"
#include "common/sqlite/sqlite.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {
namespace {

struct HealthWrite {
  EdgeHealth health;
  UtcTime t_received;
};
using Write = std::variant<HealthWrite>;

class SqliteStore final : public Store {
 public:
  SqliteStore(SqliteStoreOptions options, sql::Database writer, sql::Database reader)
      : options_(std::move(options)), writer_(std::move(writer)), reader_(std::move(reader)),
        log_(log::component("hub.store")) {}
  ~SqliteStore() override { stop(); }

  Status prepare() {
    auto ins = writer_.prepare(
        "INSERT INTO edge_health (camera_id, t_sent_ms, t_received_ms, state, fps, frames_total, drops_total,"
        " uptime_s, temperature_c, tamper, outbox_depth) VALUES (?,?,?,?,?,?,?,?,?,?,?)");
    if (!ins) return std::move(ins).error();
    insert_health_ = std::move(*ins);
    auto up = writer_.prepare(
        "INSERT INTO camera_status (camera_id, t_sent_ms, t_received_ms, state, fps, frames_total, drops_total,"
        " uptime_s, temperature_c, tamper, outbox_depth, source_reconnects, last_seq, software_version, board)"
        " VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"
        " ON CONFLICT (camera_id) DO UPDATE SET state=excluded.state, fps=excluded.fps,"
        " frames_total=excluded.frames_total, drops_total=excluded.drops_total, uptime_s=excluded.uptime_s,"
        " temperature_c=excluded.temperature_c, tamper=excluded.tamper, outbox_depth=excluded.outbox_depth,"
        " source_reconnects=excluded.source_reconnects, last_seq=excluded.last_seq,"
        " software_version=excluded.software_version, board=excluded.board, t_sent_ms=excluded.t_sent_ms,"
        " t_received_ms=excluded.t_received_ms"
        " WHERE excluded.t_sent_ms >= camera_status.t_sent_ms");
    if (!up) return std::move(up).error();
    upsert_status_ = std::move(*up);
    return ok();
  }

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
      "camera_id, state, fps, frames_total, drops_total, uptime_s, temperature_c, tamper, outbox_depth, ";

  Result<std::vector<CameraStatusRow>> camera_status() override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kShared +
                             "source_reconnects, last_seq, software_version, board, t_sent_ms, t_received_ms"
                             " FROM camera_status ORDER BY camera_id");
    if (!s) return std::move(s).error();
    return read_rows(*s);
  }

  Result<std::vector<CameraStatusRow>> health_history(const std::string& camera_id, UtcTime from, UtcTime to,
                                                      std::size_t limit) override {
    std::lock_guard lock(read_mu_);
    auto s = reader_.prepare(std::string("SELECT ") + kShared +
                             "0, 0, '', '', t_sent_ms, t_received_ms FROM edge_health"
                             " WHERE camera_id = ? AND t_sent_ms >= ? AND t_sent_ms < ? ORDER BY t_sent_ms LIMIT ?");
    if (!s) return std::move(s).error();
    s->bind(1, camera_id).bind(2, from.ms()).bind(3, to.ms()).bind(4, static_cast<int64_t>(limit));
    return read_rows(*s);
  }

  StoreStats stats() const override {
    StoreStats out;
    {
      std::lock_guard lock(mu_);
      out = stats_;
      out.queue_depth = queue_.size();
    }
    std::error_code ec;
    const auto main_size = std::filesystem::file_size(options_.path, ec);
    if (!ec) out.db_bytes = static_cast<int64_t>(main_size);
    const auto wal_size = std::filesystem::file_size(options_.path.string() + "-wal", ec);
    if (!ec) out.db_bytes += static_cast<int64_t>(wal_size);
    return out;
  }

 private:
  Status enqueue(Write w) {
    {
      std::lock_guard lock(mu_);
      if (!running_ || stopping_) return make_error(ErrorCode::kUnavailable, "store is not running");
      if (queue_.size() >= options_.max_queue) {
        return make_error(ErrorCode::kUnavailable, fmt::format("store queue is full ({} writes)", queue_.size()));
      }
      queue_.push_back(std::move(w));
      ++stats_.queued;
    }
    wake_.notify_one();
    return ok();
  }

  static Result<std::vector<CameraStatusRow>> read_rows(sql::Statement& s) {
    std::vector<CameraStatusRow> rows;
    for (;;) {
      auto more = s.step();
      if (!more) return std::move(more).error();
      if (!*more) break;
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
      h.source_reconnects = static_cast<uint32_t>(s.column_int(9));
      h.last_seq = static_cast<uint64_t>(s.column_int(10));
      h.software_version = s.column_text(11);
      h.board = s.column_text(12);
      h.t_sent = UtcTime::from_ms(s.column_int(13));
      r.t_received = UtcTime::from_ms(s.column_int(14));
      rows.push_back(std::move(r));
    }
    return rows;
  }

  // The eleven columns edge_health and camera_status share, in the same order, as ?1..?11.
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
        .bind(11, int64_t{h.outbox_depth});
  }

  Status apply(const HealthWrite& w) {
    if (auto st = bind_heartbeat(insert_health_, w).run(); !st) return st;
    const EdgeHealth& h = w.health;
    return bind_heartbeat(upsert_status_, w)
        .bind(12, int64_t{h.source_reconnects})
        .bind(13, static_cast<int64_t>(h.last_seq))
        .bind(14, h.software_version)
        .bind(15, h.board)
        .run();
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
    if (st) {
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
    {
      std::lock_guard lock(mu_);
      stats_.committed += committed;
      stats_.failed += failed;
      ++stats_.batches;
    }
    done_.notify_all();
  }

  Status commit_all(std::vector<Write>& batch) {
    if (auto st = writer_.exec("BEGIN IMMEDIATE"); !st) return st;
    for (auto& w : batch) {
      Status st = std::visit([this](const auto& x) { return apply(x); }, w);
      if (!st) {
        (void)writer_.exec("ROLLBACK");
        return st;
      }
    }
    if (auto st = writer_.exec("COMMIT"); !st) {
      (void)writer_.exec("ROLLBACK");
      return st;
    }
    return ok();
  }

  void writer_loop() {
    std::vector<Write> batch;
    for (;;) {
      {
        std::unique_lock lock(mu_);
        wake_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
        if (queue_.empty() && stopping_) break;
        const std::size_t n = std::min(queue_.size(), options_.max_batch);
        batch.assign(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.begin() + static_cast<std::ptrdiff_t>(n)));
        queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
      }
      commit(batch);
      batch.clear();
    }
    done_.notify_all();
  }

  SqliteStoreOptions options_;
  sql::Database writer_;
  sql::Database reader_;
  std::mutex read_mu_;
  sql::Statement insert_health_;
  sql::Statement upsert_status_;
  log::Logger log_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  std::condition_variable done_;
  std::deque<Write> queue_;
  StoreStats stats_;
  bool running_ = false;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace

Result<std::unique_ptr<Store>> open_sqlite_store(const SqliteStoreOptions& options, const Clock& clock) {
  auto writer = sql::Database::open(options.path);
  if (!writer) return std::move(writer).error();
  if (auto st = migrate(*writer, clock.utc_now().ms()); !st) return std::move(st).error();
  auto reader = sql::Database::open(options.path);
  if (!reader) return std::move(reader).error();
  auto store = std::make_unique<SqliteStore>(options, std::move(*writer), std::move(*reader));
  if (auto st = store->prepare(); !st) return std::move(st).error();
  return std::unique_ptr<Store>(std::move(store));
}

}  // namespace livemap::hub
