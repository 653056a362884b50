#include "edge/sky/sky_analyzer.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace livemap::edge::sky {
namespace {
constexpr double kDeg = M_PI / 180.0;

double median(std::vector<double>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}
}  // namespace

int okta_from_fraction(double fraction) {
  return std::clamp(static_cast<int>(std::lround(std::clamp(fraction, 0.0, 1.0) * 8.0)), 0, 8);
}

SkyAnalyzer::SkyAnalyzer(SkyGeometry geometry, cv::Mat valid, std::unique_ptr<CloudClassifier> classifier,
                         AnalyzerOptions options)
    : geometry_(std::move(geometry)), classifier_(std::move(classifier)), options_(options) {
  work_geometry_ = geometry_.resized(working_size(geometry_.size(), classifier_->working_scale()));
  const cv::Mat& zen = geometry_.zenith();
  const cv::Mat sees_sky = zen == zen;  // not NaN
  valid_ = valid.empty() ? sees_sky : ((valid > 0) & sees_sky);
  // Sector layout: rings of equal zenith width up to the sample limit; ring 0 is one disc.
  const int rings = std::max(1, options_.rings);
  const int per_ring = std::max(1, options_.sectors);
  const double dz = options_.sample_max_zenith_deg / rings;
  for (int r = 0; r < rings; ++r) {
    const int n = r == 0 ? 1 : per_ring;
    for (int s = 0; s < n; ++s) {
      SkySector sec;
      sec.zenith_lo_deg = r * dz;
      sec.zenith_hi_deg = (r + 1) * dz;
      sec.azimuth_lo_deg = 360.0 * s / n;
      sec.azimuth_hi_deg = 360.0 * (s + 1) / n;
      sec.zenith_deg = r == 0 ? 0 : (r + 0.5) * dz;
      sec.azimuth_deg = r == 0 ? 0 : 360.0 * (s + 0.5) / n;
      sector_template_.push_back(sec);
    }
  }
  sector_index_.create(zen.size(), CV_16S);
  sector_index_.setTo(-1);
  for (int y = 0; y < zen.rows; ++y) {
    for (int x = 0; x < zen.cols; ++x) {
      if (!valid_.at<uint8_t>(y, x)) continue;
      const double z = zen.at<float>(y, x) / kDeg;
      if (!(z < options_.sample_max_zenith_deg)) continue;
      const int r = std::min(rings - 1, static_cast<int>(z / dz));
      int idx = 0;
      if (r > 0) {
        const double a = geometry_.azimuth().at<float>(y, x) / kDeg;
        idx = 1 + (r - 1) * per_ring + std::min(per_ring - 1, static_cast<int>(a / (360.0 / per_ring)));
      }
      sector_index_.at<int16_t>(y, x) = static_cast<int16_t>(idx);
    }
  }
}

Result<SkyAnalysis> SkyAnalyzer::analyze(const cv::Mat& bgr) const {
  if (bgr.empty() || bgr.type() != CV_8UC3) return make_error(ErrorCode::kInvalidArgument, "sky image must be 8-bit BGR");
  if (bgr.size() != geometry_.size()) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("sky image is {}x{}, the camera is calibrated for {}x{}", bgr.cols,
                                                               bgr.rows, geometry_.size().width, geometry_.size().height));
  }
  SkyAnalysis out;
  const double lens = geometry_.scale_px();
  const double area_scale = std::pow(lens / 220.0, 2);
  out.sun = find_sun(bgr, valid_, options_.sun_level, options_.sun_min_area_px * area_scale);
  out.sky = valid_.clone();
  if (out.sun) {
    const double r = std::max(options_.sun_exclusion * out.sun->radius_px, options_.sun_min_exclusion * lens);
    cv::circle(out.sky, cv::Point(cvRound(out.sun->centre_px.x), cvRound(out.sun->centre_px.y)), cvRound(r), cv::Scalar(0), cv::FILLED);
  }
  // Classify at the classifier's working scale; probabilities come back to full size.
  const double ws = classifier_->working_scale();
  const cv::Size work = work_geometry_.size();
  std::optional<Sun> work_sun = out.sun;
  if (work_sun) {
    work_sun->centre_px = {(out.sun->centre_px.x + 0.5) * ws - 0.5, (out.sun->centre_px.y + 0.5) * ws - 0.5};
    work_sun->radius_px *= ws;
  }
  const cv::Mat work_sky = resize_labels(out.sky, work);
  const FeatureImage features = compute_features(resize_image(bgr, ws), work_sky, work_geometry_, work_sun, classifier_->nbrr_only());
  const cv::Mat p = classifier_->probability(features);
  cv::Mat work_prob = cv::Mat::zeros(work, CV_32F);
  for (std::size_t i = 0; i < features.pixel_index.size(); ++i) work_prob.ptr<float>()[features.pixel_index[i]] = p.at<float>(static_cast<int>(i));
  if (work == bgr.size()) {
    out.probability = work_prob;
  } else {
    // Normalised so that pixels next to the rim or the sun are not pulled towards zero.
    cv::Mat weight, up, up_weight;
    work_sky.convertTo(weight, CV_32F, 1.0 / 255.0);
    cv::resize(work_prob, up, bgr.size(), 0, 0, cv::INTER_LINEAR);
    cv::resize(weight, up_weight, bgr.size(), 0, 0, cv::INTER_LINEAR);
    out.probability = up / cv::max(up_weight, 1e-6f);
  }
  auto* prob = out.probability.ptr<float>();
  std::vector<int> sky_pixels;
  sky_pixels.reserve(static_cast<std::size_t>(cv::countNonZero(out.sky)));
  for (int i = 0; i < bgr.rows * bgr.cols; ++i) {
    if (out.sky.ptr<uint8_t>()[i]) sky_pixels.push_back(i);
  }
  if (options_.smoothing_px > 0) {
    // Normalised convolution: only sky pixels contribute, so the rim and the sun do not leak in.
    const double sigma = options_.smoothing_px * lens / 220.0;
    cv::Mat weight, smoothed;
    out.sky.convertTo(weight, CV_32F, 1.0 / 255.0);
    cv::GaussianBlur(out.probability, smoothed, cv::Size(), sigma);
    cv::GaussianBlur(weight, weight, cv::Size(), sigma);
    out.probability = smoothed / cv::max(weight, 1e-6f);
    prob = out.probability.ptr<float>();
  }
  out.cloud_mask = cv::Mat::zeros(bgr.size(), CV_8U);
  auto* mask = out.cloud_mask.ptr<uint8_t>();
  const auto* sector = sector_index_.ptr<int16_t>();
  out.sectors = sector_template_;
  std::vector<int> cloudy(out.sectors.size(), 0);
  int cloud = 0;
  for (const int idx : sky_pixels) {
    const bool c = prob[idx] >= options_.probability_threshold;
    mask[idx] = c ? 255 : 0;
    cloud += c;
    if (const int s = sector[idx]; s >= 0) {
      ++out.sectors[static_cast<std::size_t>(s)].valid_pixels;
      cloudy[static_cast<std::size_t>(s)] += c;
    }
  }
  out.probability.setTo(0, out.sky == 0);
  out.sky_pixels = static_cast<int>(sky_pixels.size());
  out.cloud_fraction = out.sky_pixels > 0 ? static_cast<double>(cloud) / out.sky_pixels : 0;
  out.okta = okta_from_fraction(out.cloud_fraction);
  for (std::size_t s = 0; s < out.sectors.size(); ++s) {
    if (out.sectors[s].valid_pixels > 0) out.sectors[s].cloud_fraction = static_cast<double>(cloudy[s]) / out.sectors[s].valid_pixels;
  }
  return out;
}

CloudMotion::CloudMotion(const SkyGeometry& geometry, MotionOptions options) : geometry_(geometry), options_(options) {
  scale_ = geometry_.size().width > options_.working_width ? static_cast<double>(options_.working_width) / geometry_.size().width : 1.0;
}

std::optional<CloudVelocity> CloudMotion::update(const cv::Mat& bgr, const cv::Mat& cloud_mask, MonoTime t, double cloud_base_m) {
  cv::Mat gray, small;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  if (scale_ < 1.0) {
    cv::resize(gray, small, cv::Size(), scale_, scale_, cv::INTER_AREA);
  } else {
    small = gray;
  }
  std::optional<CloudVelocity> result;
  const double dt = std::chrono::duration<double>(t - t_previous_).count();
  if (!previous_.empty() && previous_.size() == small.size() && dt > 0) {
    cv::Mat flow;
    cv::calcOpticalFlowFarneback(previous_, small, flow, 0.5, 4, 15, 3, 5, 1.1, 0);
    std::vector<double> dx, dy;
    const int step = 3;
    for (int y = 0; y < flow.rows; y += step) {
      for (int x = 0; x < flow.cols; x += step) {
        const double u = x / scale_, v = y / scale_;
        const int iu = std::min(bgr.cols - 1, cvRound(u)), iv = std::min(bgr.rows - 1, cvRound(v));
        if (!cloud_mask.empty() && !cloud_mask.at<uint8_t>(iv, iu)) continue;
        const cv::Point2f f = flow.at<cv::Point2f>(y, x);
        const auto p0 = geometry_.on_plane(u, v, cloud_base_m, options_.max_zenith_deg);
        const auto p1 = geometry_.on_plane(u + f.x / scale_, v + f.y / scale_, cloud_base_m, options_.max_zenith_deg);
        if (!p0 || !p1) continue;
        dx.push_back(p1->x - p0->x);
        dy.push_back(p1->y - p0->y);
      }
    }
    if (static_cast<int>(dx.size()) >= options_.min_points) {
      std::vector<double> x = dx, y = dy;
      const double mx = median(x), my = median(y);
      // One coherent motion, not the flow between unrelated frames: most vectors agree with
      // the median within half its length (or 0.2% of the cloud base, for slow clouds).
      const double tol = std::max(0.5 * std::hypot(mx, my), 0.002 * cloud_base_m);
      std::size_t agree = 0;
      for (std::size_t i = 0; i < dx.size(); ++i) agree += std::hypot(dx[i] - mx, dy[i] - my) <= tol;
      const double coherence = static_cast<double>(agree) / static_cast<double>(dx.size());
      const cv::Point2d v(mx / dt, my / dt);
      if (coherence >= options_.min_coherence && std::hypot(v.x, v.y) <= options_.max_speed_mps) {
        result = CloudVelocity{v, static_cast<int>(dx.size()), coherence};
      }
    }
  }
  previous_ = small.clone();
  t_previous_ = t;
  return result;
}

std::optional<SkyObservation> SkyObserver::add(const SkyAnalysis& analysis, const std::optional<CloudVelocity>& velocity, UtcTime t) {
  const int64_t w = std::chrono::duration_cast<std::chrono::milliseconds>(options_.window).count();
  const UtcTime start = UtcTime::from_ms(t.ms() - ((t.ms() % w) + w) % w);
  std::optional<SkyObservation> done;
  if (window_start_ && start != *window_start_) done = close_window();
  if (!window_start_) {
    window_start_ = start;
    frames_ = 0;
    fraction_sum_ = 0;
    sectors_ = analysis.sectors;
    sector_sum_.assign(sectors_.size(), 0);
    sector_frames_.assign(sectors_.size(), 0);
    velocities_.clear();
  }
  ++frames_;
  fraction_sum_ += analysis.cloud_fraction;
  for (std::size_t s = 0; s < sectors_.size() && s < analysis.sectors.size(); ++s) {
    // A sector mostly hidden (sun, obstruction) tells little: at least 30% of its pixels.
    if (analysis.sectors[s].valid_pixels < 0.3 * std::max(1, sectors_[s].valid_pixels)) continue;
    sector_sum_[s] += analysis.sectors[s].cloud_fraction;
    ++sector_frames_[s];
  }
  if (velocity) velocities_.push_back(velocity->velocity_mps);
  return done;
}

std::optional<SkyObservation> SkyObserver::flush() { return close_window(); }

std::optional<SkyObservation> SkyObserver::close_window() {
  if (!window_start_ || frames_ == 0) {
    window_start_.reset();
    return std::nullopt;
  }
  SkyObservation o;
  o.camera_id = options_.camera_id;
  o.window_start = *window_start_;
  o.window = options_.window;
  o.cloud_fraction = fraction_sum_ / frames_;
  o.cloud_base_m = options_.cloud_base_m;
  if (!velocities_.empty()) {
    std::vector<double> vx, vy;
    for (const auto& v : velocities_) {
      vx.push_back(v.x);
      vy.push_back(v.y);
    }
    o.cloud_velocity_mps = {median(vx), median(vy)};
  }
  for (std::size_t s = 0; s < sectors_.size(); ++s) {
    if (sector_frames_[s] == 0) continue;
    const cv::Point2d off = SkyGeometry::plane_offset(sectors_[s].zenith_deg * kDeg, sectors_[s].azimuth_deg * kDeg, options_.cloud_base_m);
    o.samples.push_back({{options_.position_in_site.x + off.x, options_.position_in_site.y + off.y},
                         sector_sum_[s] / sector_frames_[s]});
  }
  window_start_.reset();
  return o;
}

}  // namespace livemap::edge::sky
