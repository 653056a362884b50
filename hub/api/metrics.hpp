// Prometheus metrics of the hub: request latencies are observed as they happen (prometheus-cpp
// histograms); counters and gauges kept by ingest, store and stream are read when /metrics is
// scraped and rendered with prometheus-cpp's text serializer.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include "hub/http/http.hpp"
#include "hub/ingest/ingest.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

// A gauge or counter of another part of the hub (MQTT), read when /metrics is scraped.
struct MetricSample {
  std::string name;
  std::string help;
  bool counter = false;
  double value = 0;
};

class HubMetrics {
 public:
  HubMetrics();
  // For ServerOptions::observer.
  void observe_request(const std::string& method, const std::string& route, int status, double seconds);
  std::string render(const IngestCounters& ingest, const StoreStats& store, const http::Broadcaster* stream,
                     const std::vector<CameraView>& cameras, std::size_t live_objects,
                     std::size_t live_segments, uint64_t live_objects_refused = 0,
                     std::size_t dds_unmatched_writers = 0, uint64_t privacy_overage_objects = 0,
                     const std::vector<MetricSample>& extra = {}) const;

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Histogram>* requests_;
};

}  // namespace livemap::hub
