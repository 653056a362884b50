// livemap-bench sky and clouds: sky-image analysis throughput and the cloud field's update time.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "edge/sky/sky_analyzer.hpp"
#include "hub/clouds/cloud_field.hpp"
#include "tests/bench/bench.hpp"

namespace livemap::bench {
namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
}  // namespace

int run_sky(const SkyOptions& o) {
  using namespace edge::sky;
  std::vector<cv::Mat> images;
  std::vector<NamedAnnotatedImage> annotated;
  if (!o.annotations.empty()) {
    auto a = load_annotated(o.images, o.annotations);
    if (!a) {
      std::fprintf(stderr, "livemap-bench sky: %s\n", a.error().message.c_str());
      return 2;
    }
    annotated = std::move(*a);
    for (const auto& x : annotated) images.push_back(x.image.bgr);
  } else {
    for (const auto& e : std::filesystem::directory_iterator(o.images)) {
      cv::Mat m = cv::imread(e.path().string(), cv::IMREAD_COLOR);
      if (!m.empty()) images.push_back(m);
    }
  }
  if (images.empty()) {
    std::fprintf(stderr, "livemap-bench sky: no images in %s\n", o.images.string().c_str());
    return 2;
  }
  const cv::Size size = images.front().size();
  cv::Mat valid;
  if (!o.valid_mask.empty()) valid = cv::imread(o.valid_mask.string(), cv::IMREAD_GRAYSCALE);
  auto model = fisheye_for(valid, size);
  if (!model) {
    std::fprintf(stderr, "livemap-bench sky: %s\n", model.error().message.c_str());
    return 2;
  }
  const SkyGeometry geometry = SkyGeometry::fisheye(*model, size);
  std::unique_ptr<CloudClassifier> forest;
  double train_s = 0;
  if (!o.model.empty()) {
    auto f = ForestClassifier::load(o.model);
    if (!f) {
      std::fprintf(stderr, "livemap-bench sky: %s\n", f.error().message.c_str());
      return 2;
    }
    forest = std::move(*f);
  } else if (!annotated.empty()) {
    std::vector<AnnotatedImage> train;
    for (const auto& a : annotated) train.push_back(a.image);
    const auto t0 = Clock::now();
    auto f = ForestClassifier::train(train, valid, geometry, {});
    train_s = seconds_since(t0);
    if (!f) {
      std::fprintf(stderr, "livemap-bench sky: %s\n", f.error().message.c_str());
      return 2;
    }
    forest = std::move(*f);
  }
  auto time_analyzer = [&](std::unique_ptr<CloudClassifier> c, MaskScore* score, double* mae) {
    SkyAnalyzer analyzer(geometry, valid, std::move(c));
    (void)analyzer.analyze(images.front());  // warm the thread pool
    std::vector<double> passes;
    for (int r = 0; r < o.repeats; ++r) {
      const auto t0 = Clock::now();
      for (std::size_t i = 0; i < images.size(); ++i) {
        auto a = analyzer.analyze(images[i]);
        if (r == 0 && score && a && i < annotated.size()) {
          const MaskScore s = score_mask(a->cloud_mask, annotated[i].image.annotation);
          *score += s;
          *mae += std::fabs(a->cloud_fraction - s.truth_fraction()) / static_cast<double>(annotated.size());
        }
      }
      passes.push_back(seconds_since(t0));
    }
    return static_cast<double>(images.size()) / median(passes);
  };
  MaskScore fixed_score, forest_score;
  double fixed_mae = 0, forest_mae = 0;
  const double fixed_ips = time_analyzer(std::make_unique<ThresholdClassifier>(), &fixed_score, &fixed_mae);
  nlohmann::json j = {{"bench", "sky"}, {"images", images.size()}, {"width", size.width}, {"height", size.height},
                      {"threshold_images_per_s", fixed_ips}, {"threads", cv::getNumThreads()}};
  if (forest) {
    const std::string what = forest->describe();
    const double forest_ips = time_analyzer(std::move(forest), &forest_score, &forest_mae);
    j["forest"] = what;
    j["forest_images_per_s"] = forest_ips;
    j["forest_vs_threshold_time_ratio"] = fixed_ips / forest_ips;
    if (train_s > 0) j["forest_train_s"] = train_s;
  }
  if (!annotated.empty()) {
    j["threshold_pixel_f1"] = fixed_score.f1();
    j["threshold_fraction_mae"] = fixed_mae;
    if (j.contains("forest")) {
      j["forest_pixel_f1"] = forest_score.f1();
      j["forest_fraction_mae"] = forest_mae;
      j["forest_trained_in_this_run"] = o.model.empty();  // then F1 and MAE are in-sample
    }
  }
  std::printf("%s\n", o.json ? j.dump().c_str() : j.dump(2).c_str());
  return 0;
}

int run_cloud_field(const CloudFieldOptions& o) {
  using namespace hub::clouds;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> pos(-20'000, 20'000), dens(0, 1);
  std::vector<SkyObservation> obs;
  const UtcTime t = UtcTime::from_ms(1'800'000'000'000);
  for (int c = 0; c < o.cameras; ++c) {
    SkyObservation s;
    s.camera_id = "sky-" + std::to_string(c);
    s.window_start = t - std::chrono::seconds(60);
    s.window = std::chrono::seconds(60);
    const double x = pos(rng), y = pos(rng);
    for (int k = 0; k < 17; ++k) s.samples.push_back({{x + 2000 * std::cos(k), y + 2000 * std::sin(k)}, dens(rng)});
    obs.push_back(s);
  }
  Grid g{-25'000, -25'000, 50'000.0 / o.grid, o.grid, o.grid};
  std::vector<double> runs;
  for (int r = 0; r < 5; ++r) {
    const auto t0 = Clock::now();
    auto f = interpolate(obs, g, t, {});
    runs.push_back(seconds_since(t0));
    if (!f) {
      std::fprintf(stderr, "livemap-bench clouds: %s\n", f.error().message.c_str());
      return 1;
    }
  }
  nlohmann::json j = {{"bench", "clouds"}, {"cameras", o.cameras}, {"samples", o.cameras * 17}, {"cells", g.cells()},
                      {"update_ms", 1000 * median(runs)}};
  std::printf("%s\n", o.json ? j.dump().c_str() : j.dump(2).c_str());
  return 0;
}

}  // namespace livemap::bench
