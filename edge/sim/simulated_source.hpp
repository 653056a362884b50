// A simulated street camera (`source.kind: simulated`): the camera of a config (its pose,
// intrinsics and image) looking at the agents of a scenario (edge/sim/scenario.hpp) and giving,
// in real time at its frame rate, the detections its detector would: the agents whose body
// is in the image and not hidden by the surface (the DSM, ray cast), with the detector's
// misses, box noise and false alarms (edge/sim/scene.hpp, View). Frames carry no pixels: the
// street pipeline takes the detections (edge/perception/detection.hpp, DetectionFeed) and
// runs the real georeferencing, tracker and segment meter on them.
#pragma once

#include <memory>
#include <random>

#include "common/config/livemap_config.hpp"
#include "edge/capture/frame_source.hpp"
#include "edge/perception/detection.hpp"
#include "edge/sim/scenario.hpp"
#include "edge/sim/scene.hpp"

namespace livemap::edge::sim {

class SimulatedSource final : public FrameSource, public DetectionFeed {
 public:
  // Loads the scenario the camera's source names; its site must be the camera's.
  static Result<std::unique_ptr<SimulatedSource>> create(const config::CameraConfig& camera, const Clock& clock);

  Status open() override;
  Result<Frame> read() override;
  void close() override {}
  double fps() const override { return fps_; }
  std::string describe() const override;
  std::vector<Detection> detections_of(uint64_t frame_index) const override;

  livemap::sim::Scenario& scenario() { return *scenario_; }

 private:
  SimulatedSource(const config::CameraConfig& camera, const Clock& clock, std::unique_ptr<livemap::sim::Scenario> scenario,
                  livemap::sim::View view);

  config::CameraConfig camera_;
  const Clock& clock_;
  std::unique_ptr<livemap::sim::Scenario> scenario_;
  livemap::sim::View view_;
  livemap::sim::Area false_alarm_area_;
  double fps_ = 10;
  UtcTime epoch_;
  int64_t next_frame_ = -1;  // frames counted from the epoch
  uint64_t index_ = 0;
  std::vector<Detection> last_;
  uint64_t last_index_ = 0;
  std::mt19937_64 rng_;
};

}  // namespace livemap::edge::sim
