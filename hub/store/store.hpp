// The hub's storage behind one interface (ARCHITECTURE.md, Store). Writes are queued and
// committed in batches by one writer thread; reads run on their own connection.
//
// Reliable records (segment, sky, movable) are idempotent by (camera, seq). After each commit
// the store works out, per camera, the highest seq below which everything is committed, keeps
// it in camera_ack in the same transaction, and then calls the ack listener: an ack is never
// sent for something not on disk.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::hub {

struct CameraStatusRow {
  EdgeHealth health;
  UtcTime t_received;
};

// A camera's stored geometry: its latest CameraInfo, when it arrived, and since when the
// geometry (its hash) has been what it is.
struct StoredCameraInfo {
  CameraInfo info;
  UtcTime t_received;
  UtcTime geometry_since;
};

// Commit latency (queued to committed) histogram bounds, milliseconds.
inline constexpr std::array<double, 12> kLatencyBoundsMs = {1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000};

struct StoreStats {
  uint64_t queued = 0;       // writes accepted into the queue, ever
  uint64_t committed = 0;    // writes committed, ever
  uint64_t failed = 0;       // writes that could not be stored (logged with the reason)
  uint64_t duplicates = 0;   // reliable records already stored (same camera and seq)
  uint64_t lost_at_edge = 0; // seqs an edge's outbox dropped by its bounds (never sent)
  uint64_t floors_held = 0;  // heartbeat floors past every seq received, held back to it
  uint64_t batches = 0;
  uint64_t retention_deleted = 0;
  std::size_t queue_depth = 0;
  int64_t db_bytes = 0;
  // Cumulative counts per kLatencyBoundsMs bucket, plus the +Inf bucket; sum in ms.
  std::array<uint64_t, kLatencyBoundsMs.size() + 1> latency_buckets{};
  double latency_sum_ms = 0;
  // Why the store cannot write right now (disk full); empty while it can. While set, put()
  // refuses new writes (the edges keep their records) and the writer retries what it holds.
  std::string fault;
  double fault_for_s = 0;
  uint64_t faults = 0;       // times the store entered a fault, ever
};

// One point of a segment's time series: raw observations or a rollup bucket (all cameras).
struct SegmentPoint {
  UtcTime t;                  // window or bucket start
  Duration span{};            // window or bucket length
  uint32_t observations = 0;  // observations merged into the point
  uint64_t count = 0;
  double flow_vph = 0;
  double speed_mean_mps = 0;
  double speed_sd_mps = 0;
  double density_vpkm = 0;
  double occupancy = 0;
  uint64_t samples = 0;
};

enum class SeriesSource { kRaw, kRollup1m, kRollup15m };
const char* to_string(SeriesSource s);

struct RetentionPolicy {
  Duration raw = std::chrono::hours(24 * 7);          // segment/sky observations, movable events, cloud fields
  Duration rollup_1m = std::chrono::hours(24 * 90);
  Duration rollup_15m = std::chrono::hours(24 * 730);
  Duration health = std::chrono::hours(24 * 30);
  Duration every = std::chrono::minutes(1);           // how often the writer applies it
};

// The hub's cloud field at one instant (hub/clouds): a north-up grid over the site frame,
// density and its standard deviation quantised to 0..255 for 0..1.
struct StoredCloudField {
  UtcTime t;
  double x0_m = 0, y0_m = 0;   // site-frame corner of the grid's south-west cell
  double cell_m = 0;
  int width = 0, height = 0;
  std::vector<uint8_t> density;  // row-major, row 0 the northernmost
  std::vector<uint8_t> sd;
  int cameras = 0, samples = 0;
  Vec2 velocity_mps;
};

// A reliable record the hub refused for its content (out of range, malformed, too old...):
// resending it cannot help, so its seq is settled (acknowledged) and the refusal kept for
// the operator in rejected_record.
struct RejectedRecord {
  std::string camera_id;
  uint64_t seq = 0;
  std::string topic;
  std::string reason;
  std::string message;
  UtcTime t_received;
};

// The traffic state of every road segment at one update (hub/infer).
struct StoredSegmentState {
  std::string segment_id;
  double flow_vph = 0, flow_sd_vph = 0;
  double speed_mps = 0, speed_sd_mps = 0;
  bool observed = false;
};
struct StoredTrafficState {
  UtcTime t;
  std::vector<StoredSegmentState> segments;
};

// How the hub received a reliable record: when, and by how much it corrected the edge's
// times (the edge clock's estimated offset, subtracted; zero when none was applied).
struct Receipt {
  Receipt(UtcTime t) : t_received(t) {}  // NOLINT(google-explicit-constructor): most records need no correction
  Receipt(UtcTime t, Duration correction) : t_received(t), clock_correction(correction) {}
  UtcTime t_received;
  Duration clock_correction{};
};

using AckListener = std::function<void(const std::string& camera_id, uint64_t acked_seq)>;

class Store {
 public:
  virtual ~Store() = default;
  // The listener is set before start() and called on the writer thread after commits.
  virtual void set_ack_listener(AckListener listener) = 0;
  virtual Status start() = 0;
  // Commits what is queued and stops the writer.
  virtual void stop() = 0;
  // Queues a heartbeat: the history row and the camera's latest status; its outbox floor
  // lets the camera's ack move past seqs the edge dropped.
  virtual Status put(const EdgeHealth& health, UtcTime t_received) = 0;
  virtual Status put(const SegmentObservation& r, Receipt receipt) = 0;
  // Queues a camera's geometry (camera_info keeps the latest by receipt).
  virtual Status put(const CameraInfo& info, UtcTime t_received) = 0;
  virtual Status put(const SkyObservation& r, Receipt receipt) = 0;
  virtual Status put(const MovableObjectEvent& r, Receipt receipt) = 0;
  virtual Status put(const StoredCloudField& field) = 0;
  virtual Status put(const RejectedRecord& rejected) = 0;
  virtual Status put(const StoredTrafficState& state) = 0;
  // Waits until everything queued before the call is committed (or failed).
  virtual Status flush() = 0;

  virtual Result<std::vector<CameraStatusRow>> camera_status() = 0;
  virtual Result<std::vector<StoredCameraInfo>> camera_info() = 0;
  virtual Result<std::vector<CameraStatusRow>> health_history(const std::string& camera_id, UtcTime from,
                                                              UtcTime to, std::size_t limit) = 0;
  // Points with t in [from, to). Raw rows, or rollup buckets merged into `step` buckets
  // (step a multiple of the rollup's bucket).
  virtual Result<std::vector<SegmentPoint>> segment_series(const std::string& segment_id, UtcTime from, UtcTime to,
                                                           SeriesSource source, Duration step, std::size_t limit) = 0;
  // The latest observation of each (segment, camera) with a window starting at or after
  // `since`, to restore live state on start.
  virtual Result<std::vector<SegmentObservation>> latest_segment_observations(UtcTime since) = 0;
  // Stored windows received at or after `from` (the hub's clock), in receipt order: `limit` of
  // them after the first `offset`.
  virtual Result<std::vector<SegmentObservation>> segment_observations_received(UtcTime from, std::size_t offset, std::size_t limit) = 0;
  virtual Result<std::vector<MovableObjectEvent>> movable_events(UtcTime from, UtcTime to, std::size_t limit) = 0;
  virtual Result<std::vector<SkyObservation>> latest_sky_observations() = 0;
  // The stored cloud field at or before `t` (nullopt: none).
  virtual Result<std::optional<StoredCloudField>> cloud_field_at(UtcTime t) = 0;
  // The stored traffic state at or before `t` (nullopt: none).
  virtual Result<std::optional<StoredTrafficState>> traffic_state_at(UtcTime t) = 0;
  // Per camera, the committed ack (from camera_ack).
  virtual std::map<std::string, uint64_t> acked_seqs() const = 0;
  virtual StoreStats stats() const = 0;
};

struct SqliteStoreOptions {
  std::filesystem::path path;
  // put() refuses beyond this (back-pressure, not loss: unacknowledged records stay at the
  // edges). About 300 bytes a write: 200 000 is some 60 MB.
  std::size_t max_queue = 200'000;
  Duration full_retry = std::chrono::seconds(1);  // disk full: checkpoint and retry this often
  std::size_t max_batch = 20'000;     // writes per transaction
  RetentionPolicy retention;
  // Segments whose rollup series take a chosen camera's counts rather than the best view's
  // (segment → camera; fusion.count_views).
  std::map<std::string, std::string> count_views;
};

// Opens the database, runs migrations. Threads start in start().
Result<std::unique_ptr<Store>> open_sqlite_store(const SqliteStoreOptions& options, const Clock& clock);

}  // namespace livemap::hub
