// The interfaces through which edge and hub code send and receive records. The DDS
// implementations live in common/dds (link.hpp); tests use in-memory fakes.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "common/core/result.hpp"
#include "common/records/records.hpp"

namespace livemap {

struct SampleOrigin {
  std::string camera_id;
  uint64_t seq = 0;
};

class RecordPublisher {
 public:
  virtual ~RecordPublisher() = default;
  virtual Status publish(const EdgeHealth& r) = 0;
  virtual Status publish(const ObjectState& r) = 0;
  virtual Status publish(const SegmentObservation& r) = 0;
  virtual Status publish(const SkyObservation& r) = 0;
  virtual Status publish(const MovableObjectEvent& r) = 0;
  virtual Status publish(const CameraInfo& r) = 0;
  // True while at least one hub subscribes to the reliable topics.
  virtual bool hub_connected() const = 0;
  // Sends what batching publishers hold back; a no-op for the others.
  virtual void flush() {}
};

// The hub's side: called on the link's thread for every sample that arrives.
class RecordSink {
 public:
  virtual ~RecordSink() = default;
  virtual void on_record(const EdgeHealth& r) = 0;
  virtual void on_record(const ObjectState& r) = 0;
  virtual void on_record(const SegmentObservation& r) = 0;
  virtual void on_record(const SkyObservation& r) = 0;
  virtual void on_record(const MovableObjectEvent& r) = 0;
  virtual void on_record(const CameraInfo& r) = 0;
  // A sample that arrived but cannot be converted (unknown enum value, unterminated id).
  // `origin` names its camera and, for reliable topics, its seq where the sample still
  // carries them readably (empty id, seq 0: it does not), so a reliable record can be
  // settled rather than resent for ever.
  virtual void on_malformed(std::string_view topic, const SampleOrigin& origin, const Error& why) = 0;
  // A sample whose camera_id is not the camera its sender may speak as: it arrived in
  // another camera's DDS partition (with DDS Security, the one its identity is allowed).
  // Never stored or settled: it is not that camera's record.
  virtual void on_impersonation(std::string_view topic, const SampleOrigin& origin, std::string_view sender_partition) = 0;
};

}  // namespace livemap
