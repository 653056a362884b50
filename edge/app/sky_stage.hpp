// The sky camera's stage of the capture loop: every analysis period it classifies a frame,
// measures cloud motion against the previous analysed frame, and closes SkyObservation
// windows.
#pragma once

#include <memory>
#include <optional>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "edge/capture/frame_source.hpp"
#include "edge/sky/sky_analyzer.hpp"

namespace livemap::edge {

// The cloud classifier this build trained (LIVEMAP_SKY_MODEL in the environment, else the
// build tree's, else the installed one); empty when there is none.
std::filesystem::path default_sky_model();

// Geometry, valid mask and classifier of a sky camera, from its config (shared by the edge
// process and `livemap-edge sky --config`).
Result<std::unique_ptr<sky::SkyAnalyzer>> make_sky_analyzer(const config::CameraConfig& config);

class SkyStage {
 public:
  static Result<std::unique_ptr<SkyStage>> create(const config::CameraConfig& config);
  // An observation when this frame closed a window.
  Result<std::optional<SkyObservation>> on_frame(const Frame& frame);
  std::optional<SkyObservation> flush() { return observer_.flush(); }
  const sky::SkyAnalyzer& analyzer() const { return *analyzer_; }
  std::optional<double> last_fraction() const { return last_fraction_; }

 private:
  SkyStage(const config::CameraConfig& config, std::unique_ptr<sky::SkyAnalyzer> analyzer, sky::ObserverOptions options);
  std::unique_ptr<sky::SkyAnalyzer> analyzer_;
  sky::CloudMotion motion_;
  sky::SkyObserver observer_;
  Duration period_;
  double cloud_base_m_;
  bool motion_on_ = true;
  std::optional<MonoTime> last_analysis_;
  std::optional<double> last_fraction_;
};

}  // namespace livemap::edge
