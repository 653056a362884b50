#include "edge/perception/background_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

namespace livemap::edge {

BackgroundModel::BackgroundModel(const config::BackgroundConfig& config, cv::Size image, double fps)
    : config_(config), image_(image) {
  const int width = std::min(config.working_width, image.width);
  scale_ = static_cast<double>(image.width) / width;
  size_ = cv::Size(width, std::max(1, static_cast<int>(std::lround(image.height / scale_))));
  mature_frames_ = std::max(2, static_cast<int>(std::lround(config.movable_after_s * (fps > 0 ? fps : 10))));
  s_ = cv::Mat(size_, CV_32F, cv::Scalar(0));
  w_ = cv::Mat(size_, CV_16U, cv::Scalar(0));
  still_ = cv::Mat(size_, CV_16U, cv::Scalar(0));
  memory_ = cv::Mat(size_, CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  owner_ = cv::Mat(size_, CV_32S, cv::Scalar(0));
  excluded_ = cv::Mat(size_, CV_8U, cv::Scalar(0));
  foreground_ = cv::Mat(size_, CV_8U, cv::Scalar(0));
  first_still_.assign(static_cast<std::size_t>(size_.area()), UtcTime{});
}

void BackgroundModel::update(const cv::Mat& frame, const std::vector<cv::Rect>& tracked, UtcTime t) {
  cv::Mat small;
  if (frame.size() == size_) {
    small = frame;
  } else {
    cv::resize(frame, small, size_, 0, 0, cv::INTER_AREA);
  }
  if (small.channels() == 3) {
    cv::cvtColor(small, gray_, cv::COLOR_BGR2GRAY);
  } else {
    small.copyTo(gray_);
  }
  cv::GaussianBlur(gray_, gray_, cv::Size(3, 3), 0);
  if (frames_ == 0) {
    gray_.convertTo(s_, CV_32F);
    w_.setTo(1);
    gray_.copyTo(previous_);
  }
  excluded_.setTo(0);
  for (const auto& r : tracked) {
    const cv::Rect scaled(static_cast<int>(std::floor(r.x / scale_)), static_cast<int>(std::floor(r.y / scale_)),
                          static_cast<int>(std::ceil(r.width / scale_)) + 1, static_cast<int>(std::ceil(r.height / scale_)) + 1);
    const cv::Rect clipped = scaled & cv::Rect(cv::Point(0, 0), size_);
    if (clipped.area() > 0) excluded_(clipped).setTo(255);
  }

  const float theta_d = static_cast<float>(config_.threshold);
  const int theta_v = static_cast<int>(config_.still_threshold);
  const auto w_cap = static_cast<uint16_t>(std::min(config_.accumulate_frames, 65535));
  // While the scene settles (the first two maturing periods) ghosts of what stood in the
  // first frame are absorbed four times sooner.
  const bool settling = frames_ < static_cast<uint64_t>(2 * mature_frames_);
  const auto mature = static_cast<uint16_t>(std::min(settling ? std::max(2, mature_frames_ / 4) : mature_frames_, 65535));
  bool any_mature = false;
  for (int y = 0; y < size_.height; ++y) {
    const uint8_t* f = gray_.ptr<uint8_t>(y);
    const uint8_t* p = previous_.ptr<uint8_t>(y);
    const uint8_t* ex = excluded_.ptr<uint8_t>(y);
    float* s = s_.ptr<float>(y);
    uint16_t* w = w_.ptr<uint16_t>(y);
    uint16_t* still = still_.ptr<uint16_t>(y);
    uint8_t* fg = foreground_.ptr<uint8_t>(y);
    for (int x = 0; x < size_.width; ++x) {
      const float fv = f[x];
      const float diff = std::fabs(fv - s[x]);
      fg[x] = diff >= theta_d ? 255 : 0;
      const bool moving = std::abs(static_cast<int>(f[x]) - static_cast<int>(p[x])) >= theta_v;
      if (ex[x] || moving) {  // line 10: dynamic clusters and moving pixels do not update S
        if (moving && !ex[x]) still[x] = 0;
        continue;
      }
      if (diff < theta_d) {  // lines 11–13
        if (w[x] < w_cap) ++w[x];
        s[x] += (fv - s[x]) / static_cast<float>(w[x]);
        still[x] = 0;
        continue;
      }
      // A still change (lines 14–20): counted until it is old enough to be a movable object.
      if (still[x] == 0) first_still_[static_cast<std::size_t>(y) * size_.width + x] = t;
      if (still[x] < 65535) ++still[x];
      if (still[x] >= mature) any_mature = true;
    }
  }
  cv::morphologyEx(foreground_, foreground_, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(3, 3)));
  if (any_mature) promote(t, mature, settling);
  gray_.copyTo(previous_);
  ++frames_;
}

void BackgroundModel::promote(UtcTime t, int mature, bool settling) {
  cv::Mat ripe;
  cv::compare(still_, cv::Scalar(mature), ripe, cv::CMP_GE);
  cv::morphologyEx(ripe, ripe, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(5, 5)));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(ripe, labels, stats, centroids, 8, CV_32S);
  const float theta_d = static_cast<float>(config_.threshold);
  for (int label = 1; label < n; ++label) {
    const int area = stats.at<int>(label, cv::CC_STAT_AREA);
    const cv::Rect box(stats.at<int>(label, cv::CC_STAT_LEFT), stats.at<int>(label, cv::CC_STAT_TOP),
                       stats.at<int>(label, cv::CC_STAT_WIDTH), stats.at<int>(label, cv::CC_STAT_HEIGHT));
    // Does the region show what an earlier movable object covered? Then that object left.
    int remembered = 0, matching = 0;
    std::vector<int> owners;
    UtcTime first = t;
    std::vector<cv::Point> points;
    for (int y = box.y; y < box.y + box.height; ++y) {
      const int* l = labels.ptr<int>(y);
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (l[x] != label) continue;
        points.emplace_back(x, y);
        const std::size_t i = static_cast<std::size_t>(y) * size_.width + x;
        if (still_.at<uint16_t>(y, x) > 0) first = std::min(first, first_still_[i]);
        const float m = memory_.at<float>(y, x);
        if (!std::isnan(m)) {
          ++remembered;
          if (std::fabs(m - gray_.at<uint8_t>(y, x)) < theta_d) ++matching;
          owners.push_back(owner_.at<int>(y, x));
        }
      }
    }
    const bool removed = remembered > 0 && matching * 2 >= remembered && matching * 2 >= area;
    uint64_t id = 0;
    if (removed) {
      std::sort(owners.begin(), owners.end());
      int best = 0, best_count = 0;
      for (std::size_t i = 0; i < owners.size();) {
        std::size_t j = i;
        while (j < owners.size() && owners[j] == owners[i]) ++j;
        if (static_cast<int>(j - i) > best_count) best = owners[i], best_count = static_cast<int>(j - i);
        i = j;
      }
      id = static_cast<uint64_t>(best);
    } else {
      id = next_object_++;
    }
    // The region joins the static scene either way; an arrival remembers what it covers.
    for (const auto& pt : points) {
      const float fv = gray_.at<uint8_t>(pt);
      if (removed) {
        memory_.at<float>(pt) = std::numeric_limits<float>::quiet_NaN();
        owner_.at<int>(pt) = 0;
      } else {
        memory_.at<float>(pt) = s_.at<float>(pt);
        owner_.at<int>(pt) = static_cast<int>(id);
      }
      s_.at<float>(pt) = fv;
      w_.at<uint16_t>(pt) = 1;
      still_.at<uint16_t>(pt) = 0;
      foreground_.at<uint8_t>(pt) = 0;
    }
    // While the scene settles, still changes are ghosts of what stood in the first frame
    // walking off, not objects arriving: no event.
    if (area < config_.min_movable_area_px || settling) continue;
    MovableRegion r;
    r.object_id = id;
    r.kind = removed ? MovableEventKind::kRemoved : MovableEventKind::kAppeared;
    r.area_px = area;
    r.t_first_seen = first;
    r.t_event = t;
    std::vector<cv::Point> hull;
    cv::convexHull(points, hull);
    for (const auto& h : hull) {
      r.outline.emplace_back(static_cast<int>(std::lround((h.x + 0.5) * scale_)), static_cast<int>(std::lround((h.y + 0.5) * scale_)));
    }
    r.box = cv::Rect(static_cast<int>(box.x * scale_), static_cast<int>(box.y * scale_), static_cast<int>(std::ceil(box.width * scale_)),
                     static_cast<int>(std::ceil(box.height * scale_))) &
            cv::Rect(cv::Point(0, 0), image_);
    events_.push_back(std::move(r));
  }
}

cv::Mat BackgroundModel::background() const {
  cv::Mat out;
  s_.convertTo(out, CV_8U);
  return out;
}

std::vector<MovableRegion> BackgroundModel::take_events() {
  std::vector<MovableRegion> out;
  out.swap(events_);
  return out;
}

}  // namespace livemap::edge
