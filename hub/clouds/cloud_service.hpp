// The cloud field kept live in the hub: the latest SkyObservation of every sky camera (from
// ingest, and from the store after a restart), a field recomputed and advected every
// update period, written to the cloud_field table every store period, and cloud cover per
// district.
#pragma once

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/geometry/crs.hpp"
#include "hub/clouds/cloud_field.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub::clouds {

// Reads district polygons (GeoJSON Polygon / MultiPolygon features in WGS84, properties
// "id" and "name") into the site frame. A MultiPolygon contributes its outer rings.
Result<std::vector<District>> load_districts(const std::filesystem::path& file, const geometry::SiteProjection& projection);

StoredCloudField to_stored(const Field& f);
Field from_stored(const StoredCloudField& s);

class CloudService {
 public:
  CloudService(config::CloudsConfig config, Store& store, std::vector<District> districts, const Clock& clock);
  ~CloudService();
  // The latest stored observation of each camera, and the latest stored field.
  Status restore();
  void on_sky(const SkyObservation& o);
  // Recomputes the field at `now`; stores it when the store period has passed.
  Status update(UtcTime now);
  void start();
  void stop();

  std::shared_ptr<const Field> latest() const;
  const std::vector<District>& districts() const { return districts_; }
  FieldOptions field_options() const;

 private:
  void loop();
  config::CloudsConfig config_;
  Store& store_;
  std::vector<District> districts_;
  const Clock& clock_;
  log::Logger log_;
  mutable std::mutex mu_;
  std::map<std::string, SkyObservation> latest_obs_;
  std::shared_ptr<const Field> field_;
  std::optional<UtcTime> last_stored_;
  std::condition_variable wake_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace livemap::hub::clouds
