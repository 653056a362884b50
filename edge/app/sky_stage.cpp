#include "edge/app/sky_stage.hpp"

#include <cstdlib>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "common/core/paths.hpp"
#include "common/geometry/camera.hpp"

namespace livemap::edge {

std::filesystem::path default_sky_model() {
  if (const char* env = std::getenv("LIVEMAP_SKY_MODEL"); env && *env) return env;
  for (const std::filesystem::path& p : {installed_share_dir() / "sky/default-forest.yml", std::filesystem::path(LIVEMAP_BUILD_SKY_MODEL)}) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(p, ec)) return p;
  }
  return {};
}

Result<std::unique_ptr<sky::SkyAnalyzer>> make_sky_analyzer(const config::CameraConfig& c) {
  const config::SkyConfig& k = c.sky;
  const cv::Size size(c.image.width, c.image.height);
  cv::Mat valid;
  if (!k.valid_mask.empty()) {
    valid = cv::imread(k.valid_mask.string(), cv::IMREAD_GRAYSCALE);
    if (valid.empty()) return make_error(ErrorCode::kCorrupt, "sky.valid_mask " + k.valid_mask.string() + ": not a readable image");
    if (valid.size() != size) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("sky.valid_mask {} is {}x{}, the camera image is {}x{}", k.valid_mask.string(),
                                                                 valid.cols, valid.rows, size.width, size.height));
    }
  }
  std::optional<sky::SkyGeometry> geometry;
  if (k.projection == config::SkyProjection::kFisheye) {
    sky::FisheyeModel model;
    if (!k.centre_px.empty()) {
      model.centre_px = {k.centre_px[0], k.centre_px[1]};
      model.radius_px = {k.radius_px[0], k.radius_px[1]};
      model.max_zenith_deg = k.max_zenith_deg;
    } else {
      auto fitted = sky::fisheye_from_mask(valid, k.max_zenith_deg);
      if (!fitted) return std::move(fitted).error().with_context("sky.valid_mask " + k.valid_mask.string());
      model = *fitted;
    }
    model.azimuth_of_up_deg = k.azimuth_of_up_deg;
    model.east_is_left = k.east_is_left;
    geometry = sky::SkyGeometry::fisheye(model, size);
  } else {
    auto camera = geo::CameraModel::from_config(c);
    if (!camera) return std::move(camera).error().with_context("sky camera model");
    geometry = sky::SkyGeometry::calibrated(*camera);
  }
  const std::filesystem::path model =
      k.classifier == config::SkyClassifier::kThreshold ? std::filesystem::path() : (k.model.empty() ? default_sky_model() : k.model);
  auto classifier = sky::make_classifier(model, static_cast<float>(k.nbrr_threshold));
  if (!classifier) return std::move(classifier).error().with_context("sky.model");
  sky::AnalyzerOptions options;
  options.rings = k.rings;
  options.sectors = k.sectors;
  options.sample_max_zenith_deg = k.sample_max_zenith_deg;
  return std::make_unique<sky::SkyAnalyzer>(std::move(*geometry), valid, std::move(*classifier), options);
}

Result<std::unique_ptr<SkyStage>> SkyStage::create(const config::CameraConfig& c) {
  auto analyzer = make_sky_analyzer(c);
  if (!analyzer) return analyzer.error();
  sky::ObserverOptions o;
  o.camera_id = c.id;
  o.cloud_base_m = c.sky.cloud_base_m;
  o.window = from_seconds(c.sky.window_s);
  if (!c.sky.position_in_site.empty()) {
    o.position_in_site = {c.sky.position_in_site[0], c.sky.position_in_site[1]};
  } else {
    auto camera = geo::CameraModel::from_config(c);
    if (!camera) return std::move(camera).error().with_context("sky camera position");
    o.position_in_site = {camera->centre_in_site().x(), camera->centre_in_site().y()};
  }
  return std::unique_ptr<SkyStage>(new SkyStage(c, std::move(*analyzer), o));
}

SkyStage::SkyStage(const config::CameraConfig& c, std::unique_ptr<sky::SkyAnalyzer> analyzer, sky::ObserverOptions options)
    : analyzer_(std::move(analyzer)),
      motion_(analyzer_->geometry(), sky::MotionOptions{.max_zenith_deg = c.sky.motion_max_zenith_deg}),
      observer_(std::move(options)),
      period_(from_seconds(c.sky.analysis_period_s)),
      cloud_base_m_(c.sky.cloud_base_m),
      motion_on_(c.sky.motion) {}

Result<std::optional<SkyObservation>> SkyStage::on_frame(const Frame& frame) {
  // Frames may arrive far faster than the sky changes: analyse one per period.
  if (last_analysis_ && frame.t_capture_mono - *last_analysis_ < period_) return std::optional<SkyObservation>{};
  last_analysis_ = frame.t_capture_mono;
  auto analysis = analyzer_->analyze(frame.image);
  if (!analysis) return analysis.error();
  last_fraction_ = analysis->cloud_fraction;
  const auto velocity = motion_on_ ? motion_.update(frame.image, analysis->cloud_mask, frame.t_capture_mono, cloud_base_m_)
                                   : std::optional<sky::CloudVelocity>{};
  return observer_.add(*analysis, velocity, frame.t_capture);
}

}  // namespace livemap::edge
