#include "edge/app/sky_cli.hpp"

#include <chrono>
#include <cstdio>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "edge/app/sky_stage.hpp"

namespace livemap::edge {
namespace {

int fail(const std::string& what) {
  std::fprintf(stderr, "livemap-edge: %s\n", what.c_str());
  return 2;
}

// Analyzer for `sky --image`: from a camera config, or from the image and its valid mask
// (fisheye fitted to the mask; without a mask, to the lens circle found in the image, else
// the ellipse inscribed in the image).
Result<std::unique_ptr<sky::SkyAnalyzer>> analyzer_for(const SkyCommands& c, const cv::Mat& image) {
  const cv::Size size = image.size();
  if (!c.config.empty()) {
    auto cfg = config::load_camera(c.config, c.overrides);
    if (!cfg) return cfg.error();
    if (cfg->role != config::CameraRole::kSky) return make_error(ErrorCode::kInvalidArgument, c.config + ": camera role is not sky");
    if (c.threshold) cfg->sky.classifier = config::SkyClassifier::kThreshold;
    return make_sky_analyzer(*cfg);
  }
  cv::Mat valid;
  if (!c.valid_mask.empty()) {
    valid = cv::imread(c.valid_mask, cv::IMREAD_GRAYSCALE);
    if (valid.empty()) return make_error(ErrorCode::kCorrupt, "--valid-mask " + c.valid_mask + ": not a readable image");
    if (valid.size() != size) {
      return make_error(ErrorCode::kInvalidArgument, "--valid-mask " + c.valid_mask + " is " + std::to_string(valid.cols) + "x" +
                                                         std::to_string(valid.rows) + ", the image " + std::to_string(size.width) + "x" +
                                                         std::to_string(size.height));
    }
  } else {
    valid = sky::estimate_valid_mask(image);  // no mask given: the lens circle found in the image
  }
  auto fitted = sky::fisheye_for(valid, size);
  if (!fitted) return std::move(fitted).error().with_context("--valid-mask " + c.valid_mask);
  const sky::FisheyeModel model = *fitted;
  const std::filesystem::path model_file =
      c.threshold ? std::filesystem::path() : (c.model.empty() ? default_sky_model() : std::filesystem::path(c.model));
  auto classifier = sky::make_classifier(model_file, sky::kClassicNbrrThreshold);
  if (!classifier) return std::move(classifier).error().with_context("--model");
  return std::make_unique<sky::SkyAnalyzer>(sky::SkyGeometry::fisheye(model, size), valid, std::move(*classifier));
}

int run_sky(const SkyCommands& c) {
  const cv::Mat image = cv::imread(c.image, cv::IMREAD_COLOR);
  if (image.empty()) return fail("--image " + c.image + ": missing or not a readable image");
  auto analyzer = analyzer_for(c, image);
  if (!analyzer) return fail(analyzer.error().message);
  const auto t0 = std::chrono::steady_clock::now();
  auto a = (*analyzer)->analyze(image);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!a) return fail(a.error().message);
  if (!c.mask_out.empty()) {
    try {
      if (!cv::imwrite(c.mask_out, a->cloud_mask)) return fail("--mask-out " + c.mask_out + ": cannot write");
    } catch (const cv::Exception& e) {
      return fail("--mask-out " + c.mask_out + ": " + e.what());
    }
  }
  if (c.json) {
    nlohmann::json sectors = nlohmann::json::array();
    for (const auto& s : a->sectors) {
      sectors.push_back({{"zenith_deg", {s.zenith_lo_deg, s.zenith_hi_deg}}, {"azimuth_deg", {s.azimuth_lo_deg, s.azimuth_hi_deg}},
                         {"pixels", s.valid_pixels}, {"cloud_fraction", s.cloud_fraction}});
    }
    nlohmann::json j = {{"image", c.image}, {"width", image.cols}, {"height", image.rows}, {"cloud_fraction", a->cloud_fraction},
                        {"okta", a->okta}, {"sky_pixels", a->sky_pixels}, {"classifier", (*analyzer)->classifier().describe()},
                        {"sectors", sectors}, {"analysis_ms", ms}};
    j["sun"] = a->sun ? nlohmann::json{{"x", a->sun->centre_px.x}, {"y", a->sun->centre_px.y}, {"radius_px", a->sun->radius_px}}
                      : nlohmann::json(nullptr);
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%s: cloud fraction %.3f, %d okta, %d sky pixels (%s)\n", c.image.c_str(), a->cloud_fraction, a->okta, a->sky_pixels,
                (*analyzer)->classifier().describe().c_str());
  }
  return 0;
}

int run_train(const SkyCommands& c) {
  auto data = sky::load_annotated(c.images_dir, c.annotations_dir);
  if (!data) return fail(data.error().message);
  cv::Mat valid;
  if (!c.valid_mask.empty()) {
    valid = cv::imread(c.valid_mask, cv::IMREAD_GRAYSCALE);
    if (valid.empty()) return fail("--valid-mask " + c.valid_mask + ": not a readable image");
  }
  const cv::Size size = data->front().image.bgr.size();
  for (const auto& d : *data) {
    if (d.image.bgr.size() != size) return fail(d.name + " is not the size of the first image: train one camera at a time");
  }
  if (!valid.empty() && valid.size() != size) return fail("--valid-mask is not the size of the images");
  auto model = sky::fisheye_for(valid, size);
  if (!model) return fail(model.error().message);
  std::vector<sky::AnnotatedImage> images;
  for (const auto& d : *data) images.push_back(d.image);
  auto forest = sky::ForestClassifier::train(images, valid, sky::SkyGeometry::fisheye(*model, size),
                                             sky::ForestOptions{.trees = c.trees, .working_scale = c.working_scale});
  if (!forest) return fail(forest.error().message);
  if (auto st = (*forest)->save(c.out); !st) return fail(st.error().message);
  std::printf("%s: %s\n", c.out.c_str(), (*forest)->describe().c_str());
  return 0;
}

}  // namespace

void add_sky_commands(CLI::App& app, SkyCommands& c) {
  c.sky = app.add_subcommand("sky", "Sky analysis of one image: cloud fraction, okta, sectors, cloud mask");
  c.sky->add_option("--image", c.image, "Sky image (PNG/JPEG)")->required();
  c.sky->add_option("--valid-mask", c.valid_mask, "Valid-area mask (non-zero: sky); the fisheye circle is fitted to it");
  c.sky->add_option("--model", c.model, "Cloud classifier from sky-train (default: the one this build trained, else the fixed NBRR threshold)");
  c.sky->add_flag("--threshold", c.threshold, "Use the classic fixed NBRR threshold instead of a trained classifier");
  c.sky->add_option("--config", c.config, "Sky camera config instead of --valid-mask/--model");
  c.sky->add_option("--set", c.overrides, "Config override key.path=value")->take_all();
  c.sky->add_option("--mask-out", c.mask_out, "Write the cloud mask (255 cloud, 0 not) at the image's size");
  c.sky->add_flag("--json", c.json, "One JSON line");
  c.train = app.add_subcommand("sky-train", "Train the cloud classifier from annotated sky images of one camera");
  c.train->add_option("--images", c.images_dir, "Directory of sky images")->required();
  c.train->add_option("--annotations", c.annotations_dir, "Directory of same-named annotations (255 cloud, 100 sky, 0 unused)")->required();
  c.train->add_option("--valid-mask", c.valid_mask, "Valid-area mask of the camera");
  c.train->add_option("--trees", c.trees, "Trees in the forest")->check(CLI::Range(4, 256));
  c.train->add_option("--working-scale", c.working_scale, "Image scale the classifier works at")->check(CLI::Range(0.1, 1.0));
  c.train->add_option("-o,--out", c.out, "Model file to write (YAML)")->required();
}

int run_sky_commands(const SkyCommands& c) {
  if (c.sky && c.sky->parsed()) return run_sky(c);
  if (c.train && c.train->parsed()) return run_train(c);
  return -1;
}

}  // namespace livemap::edge
