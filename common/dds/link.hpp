// DDS links between edge and hub, behind the ports in common/records/ports.hpp. Nothing
// outside common/dds includes a DDS header: callers see domain types only.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/records/ports.hpp"

namespace livemap::dds {

// DDS Security (OMG DDS Security 1.1 builtin plugins, as Cyclone ships them): this
// participant's identity and the site's signed documents, all PEM / S/MIME files written by
// `livemap-provision ca` and `identity`. Empty identity_certificate: no security.
struct SecurityFiles {
  std::filesystem::path identity_ca;           // the site CA that issued every identity
  std::filesystem::path identity_certificate;  // this participant's (subject names the camera or hub)
  std::filesystem::path private_key;
  std::filesystem::path permissions_ca;        // signs governance and permissions
  std::filesystem::path governance;            // signed governance document (.p7s)
  std::filesystem::path permissions;           // this participant's signed permissions (.p7s)
  std::filesystem::path crl;                   // revoked identities (PEM CRL); empty: none
  bool enabled() const { return !identity_certificate.empty(); }
  // The files as `livemap-provision identity` lays them out in `dir` (crl.pem only if present).
  static SecurityFiles in_dir(const std::filesystem::path& dir);
};

// The DDS partition an edge's records travel in: "cam/<camera id>". With security on, a unit's
// permissions allow it to publish in its own partition only, so the partition a sample
// arrives in names the identity that sent it. Acks travel in kAckPartition.
std::string camera_partition(const std::string& camera_id);
inline constexpr const char* kAckPartition = "hub";

struct LinkOptions {
  int domain_id = 0;
  std::filesystem::path config_xml;  // empty: CYCLONEDDS_URI / Cyclone default
  // Edge only: pack reliable records into fewer packets until flush() (Cyclone's write
  // batching, which is process-wide). Heartbeats and live objects are always sent at once.
  bool write_batch = false;
  SecurityFiles security;
};

// Topic names on the wire.
inline constexpr const char* kTopicObjectState = "livemap_ObjectState";
inline constexpr const char* kTopicSegmentObservation = "livemap_SegmentObservation";
inline constexpr const char* kTopicSkyObservation = "livemap_SkyObservation";
inline constexpr const char* kTopicMovableObjectEvent = "livemap_MovableObjectEvent";
inline constexpr const char* kTopicEdgeHealth = "livemap_EdgeHealth";
inline constexpr const char* kTopicCameraInfo = "livemap_CameraInfo";
inline constexpr const char* kTopicHubAck = "livemap_HubAck";

// Live-object instances a hub's reader holds at most (all cameras): past it, samples of new
// tracks are rejected by DDS until old instances go (edges unregister ended tracks).
inline constexpr int kMaxLiveInstances = 50'000;

// The edge's side: writers for every edge topic and a reader of the hub's acks for this
// camera. Acks are delivered on the link's own thread after start().
class EdgeLink final : public RecordPublisher {
 public:
  static Result<std::unique_ptr<EdgeLink>> open(const LinkOptions& options, std::string camera_id,
                                                std::function<void(const HubAck&)> on_ack);
  ~EdgeLink() override;
  Status start();
  void stop();

  Status publish(const EdgeHealth& r) override;
  Status publish(const ObjectState& r) override;
  Status publish(const SegmentObservation& r) override;
  Status publish(const SkyObservation& r) override;
  Status publish(const MovableObjectEvent& r) override;
  Status publish(const CameraInfo& r) override;
  bool hub_connected() const override;
  void flush() override;

  struct Impl;

 private:
  explicit EdgeLink(std::unique_ptr<Impl> impl);
  // Unregisters the ObjectState instances of tracks silent for 10 s (checked once a second),
  // so that readers do not keep an instance for every track this edge ever published.
  void retire_silent_tracks(uint64_t published);
  std::unique_ptr<Impl> impl_;
};

// A writer on a livemap edge topic that the hub's reader has not matched: its type (an id
// bound, a field) or its QoS differs from the hub's, so none of its samples reach the hub.
// DDS drops them before any application code sees them; this is how they are counted.
struct UnmatchedWriter {
  std::string topic;
  std::string type_name;
  std::string writer_guid;       // hex, as in Cyclone's traces
  std::string participant_guid;
};

// The hub's side: readers for every edge topic feeding a RecordSink, and the ack writer.
class HubLink {
 public:
  static Result<std::unique_ptr<HubLink>> open(const LinkOptions& options, RecordSink& sink);
  ~HubLink();
  Status start();
  void stop();
  Status publish_ack(const HubAck& ack);
  // Writers discovered on the edge topics that no hub reader matches (see UnmatchedWriter).
  // Reads DDS's discovery data: call it every few seconds, not per record. A writer just
  // discovered may be listed once before matching completes.
  std::vector<UnmatchedWriter> unmatched_writers() const;

  struct Impl;

 private:
  explicit HubLink(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace livemap::dds
