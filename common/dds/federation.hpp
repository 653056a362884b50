// DDS links between district hubs and a city hub (common/dds/livemap_federation.idl) in the
// federation's domain. Each side writes in a partition of its own: a district D in
// "city/d/D", the city hub in "city/hub"; each reads the other side's. With DDS Security a
// hub identity's permissions grant exactly its role's partition (edge/provision/site_ca.cpp),
// so the partition a sample arrives from names its sender, and the city refuses a record that
// claims another district than its partition's (CityHandlers::on_impersonation). Callers see
// the domain types of common/records/federation.hpp only. Handlers run on the link's reader
// thread.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "common/core/result.hpp"
#include "common/dds/link.hpp"
#include "common/records/federation.hpp"
#include "common/records/records.hpp"

namespace livemap::dds {

// The city hub's partition, and every district's (the city reads them all).
inline constexpr const char* kCityHubPartition = "city/hub";
inline constexpr const char* kDistrictPartitions = "city/d/*";
std::string district_partition(const std::string& district_id);

inline constexpr const char* kTopicDistrictHealth = "livemap_DistrictHealth";
inline constexpr const char* kTopicDistrictTraffic = "livemap_DistrictTraffic";
inline constexpr const char* kTopicWindowSums = "livemap_WindowSums";
inline constexpr const char* kTopicWindowPrior = "livemap_WindowPrior";
inline constexpr const char* kTopicSeparatorShare = "livemap_SeparatorShare";
inline constexpr const char* kTopicSeparatorBelief = "livemap_SeparatorBelief";
inline constexpr const char* kTopicDistrictParams = "livemap_DistrictParams";
// What a district writes (the federation's records and the edge records it forwards), and
// what the city hub writes. A district also reads the windows other districts forward
// (SegmentObservation, for its border cameras).
inline constexpr const char* kDistrictTopics[] = {kTopicDistrictHealth, kTopicDistrictTraffic,    kTopicWindowSums,     kTopicSeparatorShare,
                                                  kTopicSegmentObservation, kTopicSkyObservation, kTopicObjectState};
inline constexpr const char* kCityTopics[] = {kTopicWindowPrior, kTopicSeparatorBelief, kTopicDistrictParams};

struct DistrictHandlers {
  std::function<void(const federation::WindowPrior&)> on_prior;
  std::function<void(const federation::SeparatorBelief&)> on_belief;  // this district's only
  std::function<void(const federation::DistrictParams&)> on_params;    // this district's only
  // A segment window another district accepted and forwarded (for a segment this district may
  // own: a camera at the border that sees across it). Not set: the link does not read them.
  std::function<void(const SegmentObservation&)> on_window;
};

class DistrictLink {
 public:
  static Result<std::unique_ptr<DistrictLink>> open(const LinkOptions& options, std::string district_id, DistrictHandlers handlers);
  ~DistrictLink();
  Status start();
  void stop();
  Status publish(const federation::DistrictHealth& r);
  Status publish(const federation::DistrictTraffic& r);
  Status publish(const federation::WindowSums& r);
  Status publish(const federation::SeparatorShare& r);
  // A sky camera's window the district accepted, forwarded for the city's cloud field (the
  // edge topic's type, in the district's partition).
  Status publish(const SkyObservation& r);
  // A segment window the district accepted, forwarded for the city's windows and rollups.
  Status publish(const SegmentObservation& r);
  // One of the district's fused live objects, as a track of the district: camera_id the
  // district's id, track_id the fused object's (random) id. The edge topic's type and QoS (keep
  // last, one instance per object), in the district's partition.
  Status publish(const ObjectState& r);
  // An object the district no longer holds: its instance is unregistered, so the city's reader
  // lets it go.
  void retire_object(uint64_t track_id);
  // True while a city hub reads this district's shares.
  bool city_connected() const;
  // City hub readers matched since the link opened: it grows when a city hub (re)appears, even
  // before DDS notices that a killed one is gone.
  uint32_t city_matches() const;

  struct Impl;

 private:
  explicit DistrictLink(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

struct CityHandlers {
  std::function<void(const federation::DistrictHealth&)> on_health;
  std::function<void(const federation::DistrictTraffic&)> on_traffic;
  std::function<void(const federation::WindowSums&)> on_sums;
  std::function<void(const federation::SeparatorShare&)> on_share;
  std::function<void(const SkyObservation&)> on_sky;  // forwarded by a district
  std::function<void(const SegmentObservation&)> on_window;  // forwarded by a district
  std::function<void(const ObjectState&)> on_object;  // a district's fused object (camera_id: the district)
  // A sample that cannot be converted (an unterminated id, sizes that disagree).
  std::function<void(std::string_view topic, const Error& why)> on_malformed;
  // A sample whose district (or, for a forwarded window, its camera's district: the first
  // that forwarded the camera) is not the one its writer's partition names: refused.
  std::function<void(std::string_view topic, const std::string& claimed, const std::string& partition)> on_impersonation;
};

class CityLink {
 public:
  static Result<std::unique_ptr<CityLink>> open(const LinkOptions& options, std::string city_id, CityHandlers handlers);
  ~CityLink();
  Status start();
  void stop();
  Status publish(const federation::WindowPrior& r);
  Status publish(const federation::SeparatorBelief& r);
  Status publish(const federation::DistrictParams& r);

  struct Impl;

 private:
  explicit CityLink(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace livemap::dds
