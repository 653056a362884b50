#include "hub/api/metrics.hpp"

#include <sstream>

#include <prometheus/text_serializer.h>

namespace livemap::hub {

namespace pm = prometheus;

HubMetrics::HubMetrics() : registry_(std::make_shared<pm::Registry>()) {
  requests_ = &pm::BuildHistogram()
                   .Name("livemap_http_request_duration_seconds")
                   .Help("HTTP request handling time by method, route pattern and status")
                   .Register(*registry_);
}

namespace {

// Label values come from a fixed set, whatever a client sends: an invented method is "other"
// (a label per distinct method would let any client grow /metrics without bound).
const std::string& method_label(const std::string& method) {
  static const std::string kKnown[] = {"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH", "CONNECT", "TRACE"};
  static const std::string kOther = "other";
  for (const auto& m : kKnown) {
    if (m == method) return m;
  }
  return kOther;
}

}  // namespace

void HubMetrics::observe_request(const std::string& method, const std::string& route, int status, double seconds) {
  static const pm::Histogram::BucketBoundaries kBounds = {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1};
  // Family::Add is thread-safe and returns the existing histogram for known labels. Routes
  // are the router's patterns; statuses are the hub's own.
  const int status_label = status >= 100 && status <= 599 ? status : 0;
  requests_->Add({{"method", method_label(method)}, {"route", route.empty() ? "unmatched" : route}, {"status", std::to_string(status_label)}},
                 kBounds)
      .Observe(seconds);
}

namespace {

pm::MetricFamily family(std::string name, std::string help, pm::MetricType type) {
  return pm::MetricFamily{std::move(name), std::move(help), type, {}};
}

void add_value(pm::MetricFamily& f, double v, std::vector<pm::ClientMetric::Label> labels = {}) {
  pm::ClientMetric m;
  m.label = std::move(labels);
  if (f.type == pm::MetricType::Counter) m.counter.value = v;
  else m.gauge.value = v;
  f.metric.push_back(std::move(m));
}

}  // namespace

std::string HubMetrics::render(const IngestCounters& ingest, const StoreStats& store, const http::Broadcaster* stream,
                               const std::vector<CameraView>& cameras, std::size_t live_objects,
                               std::size_t live_segments, uint64_t live_objects_refused,
                               std::size_t dds_unmatched_writers, uint64_t privacy_overage_objects,
                               const std::vector<MetricSample>& extra) const {
  std::vector<pm::MetricFamily> out = registry_->Collect();
  std::size_t cameras_online = 0;
  for (const auto& c : cameras) cameras_online += c.online ? 1 : 0;
  const std::size_t cameras_total = cameras.size();

  // Per registered camera (a bounded set: the registry): its clock as the hub sees it.
  auto offset = family("livemap_camera_clock_offset_seconds", "Estimated offset of the camera's clock from the hub's (edge minus hub)", pm::MetricType::Gauge);
  auto fault = family("livemap_camera_clock_fault", "1 while the camera's clock is off by more than ingest.clock_correct_above_s or unsynchronised", pm::MetricType::Gauge);
  for (const auto& c : cameras) {
    if (c.clock.offset_ms) add_value(offset, static_cast<double>(*c.clock.offset_ms) / 1000.0, {{"camera", c.camera.id}});
    add_value(fault, c.clock.fault ? 1 : 0, {{"camera", c.camera.id}});
  }
  out.push_back(std::move(offset));
  out.push_back(std::move(fault));

  auto accepted = family("livemap_ingest_records_total", "Records accepted by ingest, by record type", pm::MetricType::Counter);
  for (std::size_t k = 0; k < ingest.accepted.size(); ++k) {
    add_value(accepted, static_cast<double>(ingest.accepted[k]), {{"record", to_string(static_cast<RecordKind>(k))}});
  }
  out.push_back(std::move(accepted));
  auto rejected = family("livemap_ingest_rejected_total", "Records rejected by ingest, by reason", pm::MetricType::Counter);
  for (std::size_t r = 0; r < ingest.rejected.size(); ++r) {
    add_value(rejected, static_cast<double>(ingest.rejected[r]), {{"reason", to_string(static_cast<RejectReason>(r))}});
  }
  out.push_back(std::move(rejected));

  const struct {
    const char* name;
    const char* help;
    pm::MetricType type;
    double value;
  } simple[] = {
      {"livemap_store_queued_total", "Writes queued for the database", pm::MetricType::Counter, static_cast<double>(store.queued)},
      {"livemap_store_committed_total", "Writes committed", pm::MetricType::Counter, static_cast<double>(store.committed)},
      {"livemap_store_failed_total", "Writes that could not be stored", pm::MetricType::Counter, static_cast<double>(store.failed)},
      {"livemap_store_duplicates_total", "Reliable records received again (same camera and seq)", pm::MetricType::Counter, static_cast<double>(store.duplicates)},
      {"livemap_store_lost_at_edge_total", "Sequence numbers below an edge's outbox floor never received", pm::MetricType::Counter, static_cast<double>(store.lost_at_edge)},
      {"livemap_store_floors_held_total", "Heartbeat outbox floors past every seq received, held back to it", pm::MetricType::Counter, static_cast<double>(store.floors_held)},
      {"livemap_store_batches_total", "Write transactions", pm::MetricType::Counter, static_cast<double>(store.batches)},
      {"livemap_store_retention_deleted_total", "Rows deleted by retention", pm::MetricType::Counter, static_cast<double>(store.retention_deleted)},
      {"livemap_store_fault", "1 while the store cannot write (disk full)", pm::MetricType::Gauge, store.fault.empty() ? 0.0 : 1.0},
      {"livemap_store_faults_total", "Times the store entered a fault", pm::MetricType::Counter, static_cast<double>(store.faults)},
      {"livemap_store_queue_depth", "Writes waiting for the writer thread", pm::MetricType::Gauge, static_cast<double>(store.queue_depth)},
      {"livemap_store_database_bytes", "Database file plus WAL, bytes", pm::MetricType::Gauge, static_cast<double>(store.db_bytes)},
      {"livemap_cameras_online", "Registered cameras currently online", pm::MetricType::Gauge, static_cast<double>(cameras_online)},
      {"livemap_cameras_registered", "Cameras in the registry", pm::MetricType::Gauge, static_cast<double>(cameras_total)},
      {"livemap_live_objects", "Live objects on the map", pm::MetricType::Gauge, static_cast<double>(live_objects)},
      {"livemap_live_objects_refused_total", "New live objects refused because their camera was at ingest.max_objects_per_camera", pm::MetricType::Counter, static_cast<double>(live_objects_refused)},
      {"livemap_privacy_overage_objects_total", "Live objects dropped because their track id outlived privacy.max_track_id_age_s (an edge that does not rotate its ids)", pm::MetricType::Counter, static_cast<double>(privacy_overage_objects)},
      {"livemap_dds_unmatched_writers", "DDS writers on edge topics whose type or QoS the hub's readers do not match (none of their samples are received)", pm::MetricType::Gauge, static_cast<double>(dds_unmatched_writers)},
      {"livemap_live_segments", "Segments with a live observation", pm::MetricType::Gauge, static_cast<double>(live_segments)},
      {"livemap_stream_clients", "Connected live-stream clients", pm::MetricType::Gauge, stream ? static_cast<double>(stream->subscribers()) : 0},
      {"livemap_stream_messages_total", "Live-stream messages published", pm::MetricType::Counter, stream ? static_cast<double>(stream->published()) : 0},
      {"livemap_stream_dropped_clients_total", "Live-stream clients disconnected for falling behind", pm::MetricType::Counter, stream ? static_cast<double>(stream->dropped_clients()) : 0},
  };
  for (const auto& m : simple) {
    auto f = family(m.name, m.help, m.type);
    add_value(f, m.value);
    out.push_back(std::move(f));
  }

  for (const auto& m : extra) {
    auto f = family(m.name, m.help, m.counter ? pm::MetricType::Counter : pm::MetricType::Gauge);
    add_value(f, m.value);
    out.push_back(std::move(f));
  }

  auto latency = family("livemap_store_commit_latency_seconds", "Time from queueing a write to its commit", pm::MetricType::Histogram);
  pm::ClientMetric h;
  for (std::size_t i = 0; i < kLatencyBoundsMs.size(); ++i) {
    h.histogram.bucket.push_back({store.latency_buckets[i], kLatencyBoundsMs[i] / 1000.0});
  }
  h.histogram.bucket.push_back({store.latency_buckets.back(), std::numeric_limits<double>::infinity()});
  h.histogram.sample_count = store.latency_buckets.back();
  h.histogram.sample_sum = store.latency_sum_ms / 1000.0;
  latency.metric.push_back(std::move(h));
  out.push_back(std::move(latency));

  std::ostringstream os;
  pm::TextSerializer().Serialize(os, out);
  return os.str();
}

}  // namespace livemap::hub
