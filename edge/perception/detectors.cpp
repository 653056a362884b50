// The three detectors: motion blobs, HOG people and a cv::dnn network.
#include <algorithm>
#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "edge/perception/detection.hpp"

namespace livemap::edge {
namespace {

// Blobs of the background model's foreground. Parts of one person (head, torso, legs split by
// clothing the colour of the background) are joined by a closing taller than it is wide.
class MotionDetector final : public Detector {
 public:
  explicit MotionDetector(const config::DetectorConfig& c) : config_(c) {}
  std::string describe() const override { return fmt::format("motion blobs (≥ {} px)", config_.min_box_area_px); }
  Result<std::vector<Detection>> detect(const DetectionInput& in) override {
    std::vector<Detection> out;
    if (in.foreground.empty()) return make_error(ErrorCode::kInvalidArgument, "motion detector: no foreground mask");
    const double sx = static_cast<double>(in.frame.cols) / in.foreground.cols;
    const double sy = static_cast<double>(in.frame.rows) / in.foreground.rows;
    cv::morphologyEx(in.foreground, joined_, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 7)));
    const int n = cv::connectedComponentsWithStats(joined_, labels_, stats_, centroids_, 8, CV_32S);
    for (int label = 1; label < n; ++label) {
      const double w = stats_.at<int>(label, cv::CC_STAT_WIDTH) * sx;
      const double h = stats_.at<int>(label, cv::CC_STAT_HEIGHT) * sy;
      if (w * h < config_.min_box_area_px) continue;
      const double fill = stats_.at<int>(label, cv::CC_STAT_AREA) * sx * sy / (w * h);
      Detection d;
      d.box = {stats_.at<int>(label, cv::CC_STAT_LEFT) * sx, stats_.at<int>(label, cv::CC_STAT_TOP) * sy, w, h};
      d.confidence = std::clamp(fill * 1.5, 0.05, 1.0);
      out.push_back(d);
    }
    return out;
  }

 private:
  config::DetectorConfig config_;
  cv::Mat joined_, labels_, stats_, centroids_;
};

// OpenCV's Dalal–Triggs people detector (64x128 window); the frame is upscaled for people
// smaller than that, as in PETS-like views.
class HogDetector final : public Detector {
 public:
  explicit HogDetector(const config::DetectorConfig& c) : config_(c) {
    hog_.setSVMDetector(cv::HOGDescriptor::getDefaultPeopleDetector());
  }
  std::string describe() const override { return fmt::format("HOG people (upscale {}, scale {})", config_.hog_upscale, config_.hog_scale); }
  Result<std::vector<Detection>> detect(const DetectionInput& in) override {
    const double up = config_.hog_upscale;
    if (up != 1) {
      cv::resize(in.frame, scaled_, cv::Size(), up, up, cv::INTER_LINEAR);
    } else {
      scaled_ = in.frame;
    }
    std::vector<cv::Rect> found;
    std::vector<double> weights;
    hog_.detectMultiScale(scaled_, found, weights, 0.0, cv::Size(8, 8), cv::Size(0, 0), config_.hog_scale, 2.0, false);
    std::vector<Detection> out;
    for (std::size_t i = 0; i < found.size(); ++i) {
      // The window holds the person with a margin: about 1/16 each side, 1/16 above, 1/16 below.
      const cv::Rect& r = found[i];
      Detection d;
      d.box = {(r.x + r.width * 0.1) / up, (r.y + r.height * 0.06) / up, r.width * 0.8 / up, r.height * 0.88 / up};
      d.object_class = ObjectClass::kPerson;
      d.confidence = 1.0 / (1.0 + std::exp(-weights[i]));  // SVM margin → (0, 1)
      out.push_back(d);
    }
    return suppress_overlaps(std::move(out), config_.confidence, config_.nms_iou);
  }

 private:
  config::DetectorConfig config_;
  cv::HOGDescriptor hog_;
  cv::Mat scaled_;
};

enum class DnnLayout { kFastestDet, kYolo };

// A network through cv::dnn: FastestDet's single 85×H×W map (ONNX) or Darknet YOLO heads.
class DnnDetector final : public Detector {
 public:
  DnnDetector(const config::DetectorConfig& c, cv::dnn::Net net, DnnLayout layout, std::vector<std::optional<ObjectClass>> classes)
      : config_(c), net_(std::move(net)), layout_(layout), classes_(std::move(classes)) {
    net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    outputs_ = net_.getUnconnectedOutLayersNames();
  }
  std::string describe() const override {
    return fmt::format("{} {} ({}x{})", layout_ == DnnLayout::kFastestDet ? "FastestDet" : "Darknet YOLO", config_.model.filename().string(),
                       config_.input_width, config_.input_height);
  }
  Result<std::vector<Detection>> detect(const DetectionInput& in) override {
    const cv::Size input(config_.input_width, config_.input_height);
    // FastestDet was trained on OpenCV's BGR frames; Darknet models on RGB.
    cv::dnn::blobFromImage(in.frame, blob_, 1.0 / 255.0, input, cv::Scalar(), layout_ == DnnLayout::kYolo, false);
    net_.setInput(blob_);
    std::vector<cv::Mat> outs;
    try {
      net_.forward(outs, outputs_);
    } catch (const cv::Exception& e) {
      return make_error(ErrorCode::kInternal, std::string("dnn forward: ") + e.what());
    }
    std::vector<Detection> found;
    const double W = in.frame.cols, H = in.frame.rows;
    auto add = [&](int cls, double score, double cx, double cy, double w, double h) {
      if (cls < 0 || cls >= static_cast<int>(classes_.size()) || !classes_[cls]) return;
      // Clipped to the image: a box past its edge shows part of an object (the size check
      // knows a box cut by the border).
      const double x0 = std::clamp((cx - w / 2) * W, 0.0, W), x1 = std::clamp((cx + w / 2) * W, 0.0, W);
      const double y0 = std::clamp((cy - h / 2) * H, 0.0, H), y1 = std::clamp((cy + h / 2) * H, 0.0, H);
      if (x1 - x0 < 1 || y1 - y0 < 1) return;
      Detection d;
      d.box = {x0, y0, x1 - x0, y1 - y0};
      d.object_class = *classes_[cls];
      d.confidence = score;
      found.push_back(d);
    };
    if (layout_ == DnnLayout::kFastestDet) {
      // 1 × (1 + 4 + C) × h × w: objectness, tanh offsets, sigmoid sizes, class scores.
      const cv::Mat& m = outs.at(0);
      if (m.dims != 4 || m.size[1] < 6) {
        return make_error(ErrorCode::kInvalidArgument, "detector.model: the network's output is not FastestDet's 1×(5+C)×H×W map");
      }
      const int channels = m.size[1], gh = m.size[2], gw = m.size[3];
      if (channels - 5 != static_cast<int>(classes_.size())) {
        return make_error(ErrorCode::kInvalidArgument, fmt::format("detector.class_names: {} names for a network of {} classes", classes_.size(), channels - 5));
      }
      const float* data = m.ptr<float>();
      const std::size_t plane = static_cast<std::size_t>(gh) * gw;
      for (int gy = 0; gy < gh; ++gy) {
        for (int gx = 0; gx < gw; ++gx) {
          const std::size_t at = static_cast<std::size_t>(gy) * gw + gx;
          const float obj = data[at];
          if (obj <= 0) continue;
          int best = -1;
          float best_score = 0;
          for (int c = 5; c < channels; ++c) {
            const float v = data[c * plane + at];
            if (v > best_score) best_score = v, best = c - 5;
          }
          if (best < 0) continue;
          const double score = std::pow(obj, 0.6) * std::pow(best_score, 0.4);
          if (score < config_.confidence) continue;
          const double cx = (gx + std::tanh(data[plane + at])) / gw;
          const double cy = (gy + std::tanh(data[2 * plane + at])) / gh;
          const double w = 1.0 / (1.0 + std::exp(-data[3 * plane + at]));
          const double h = 1.0 / (1.0 + std::exp(-data[4 * plane + at]));
          add(best, score, cx, cy, w, h);
        }
      }
    } else {
      // Each head: N × (4 + 1 + C) rows of normalised cx, cy, w, h, objectness, class scores.
      int heads = 0;
      for (const auto& m : outs) {
        if (m.dims != 2 || m.cols < 6) continue;
        ++heads;
        if (m.cols - 5 != static_cast<int>(classes_.size())) {
          return make_error(ErrorCode::kInvalidArgument, fmt::format("detector.class_names: {} names for a network of {} classes", classes_.size(), m.cols - 5));
        }
        for (int r = 0; r < m.rows; ++r) {
          const float* row = m.ptr<float>(r);
          if (row[4] <= 0) continue;
          int best = -1;
          float best_score = 0;
          for (int c = 5; c < m.cols; ++c) {
            if (row[c] > best_score) best_score = row[c], best = c - 5;
          }
          const double score = row[4] * best_score;
          if (best < 0 || score < config_.confidence) continue;
          add(best, score, row[0], row[1], row[2], row[3]);
        }
      }
      if (heads == 0) return make_error(ErrorCode::kInvalidArgument, "detector.model: none of the network's outputs are YOLO rows (N×(5+C))");
    }
    return suppress_overlaps(std::move(found), config_.confidence, config_.nms_iou);
  }

 private:
  config::DetectorConfig config_;
  cv::dnn::Net net_;
  DnnLayout layout_;
  std::vector<std::optional<ObjectClass>> classes_;
  std::vector<std::string> outputs_;
  cv::Mat blob_;
};

// A network's boxes with the motion foreground's help: a moving blob that no box of the
// network covers (a cyclist or a half-hidden walker it missed) is added as a detection of no
// class with score detector.motion_score (the size check and the tracker's size classes judge
// it then). Blobs that overlap a box are left to the box: a blob often merges neighbours or
// holds a shadow, the network's box does not.
class MotionFusedDetector final : public Detector {
 public:
  MotionFusedDetector(const config::DetectorConfig& c, std::unique_ptr<Detector> network)
      : config_(c), network_(std::move(network)), motion_(c) {}
  std::string describe() const override {
    return fmt::format("{} + motion blobs it misses (score {})", network_->describe(), config_.motion_score);
  }
  Result<std::vector<Detection>> detect(const DetectionInput& in) override {
    auto found = network_->detect(in);
    if (!found || in.foreground.empty()) return found;
    auto blobs = motion_.detect(in);
    if (!blobs) return found;
    const std::size_t from_network = found->size();
    for (auto& b : *blobs) {
      const double area = b.box.width * b.box.height;
      bool covered = false;
      for (std::size_t i = 0; i < from_network && !covered; ++i) {
        const auto& n = (*found)[i].box;
        covered = intersection_area(b.box, n) >= kCoveredShare * std::min(area, n.width * n.height);
      }
      if (covered) continue;
      b.object_class = ObjectClass::kUnknown;
      b.confidence = config_.motion_score;
      found->push_back(b);
    }
    return found;
  }

 private:
  static constexpr double kCoveredShare = 0.2;  // of the smaller box's area
  config::DetectorConfig config_;
  std::unique_ptr<Detector> network_;
  MotionDetector motion_;
};

// Wraps a detector with the ROI mask: detections whose foot point lies outside are dropped.
class MaskedDetector final : public Detector {
 public:
  MaskedDetector(std::unique_ptr<Detector> inner, cv::Mat mask) : inner_(std::move(inner)), mask_(std::move(mask)) {}
  std::string describe() const override { return inner_->describe() + ", ROI mask"; }
  Result<std::vector<Detection>> detect(const DetectionInput& in) override {
    auto found = inner_->detect(in);
    if (found) apply_roi(mask_, *found);
    return found;
  }

 private:
  std::unique_ptr<Detector> inner_;
  cv::Mat mask_;
};

Result<std::vector<std::string>> read_names(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "detector.class_names: cannot read " + file.string());
  std::vector<std::string> names;
  for (std::string line; std::getline(in, line);) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) names.push_back(line);
  }
  if (names.empty()) return make_error(ErrorCode::kInvalidArgument, "detector.class_names: " + file.string() + " holds no names");
  return names;
}

}  // namespace

const std::vector<std::string>& coco_class_names() {
  static const std::vector<std::string> names = {
      "person", "bicycle", "car", "motorbike", "aeroplane", "bus", "train", "truck", "boat", "traffic light", "fire hydrant",
      "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow", "elephant", "bear", "zebra",
      "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
      "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle", "wine glass", "cup", "fork",
      "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut",
      "cake", "chair", "sofa", "pottedplant", "bed", "diningtable", "toilet", "tvmonitor", "laptop", "mouse", "remote",
      "keyboard", "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
      "teddy bear", "hair drier", "toothbrush"};
  return names;
}

std::optional<ObjectClass> object_class_from_name(std::string_view name) {
  if (name == "person" || name == "body" || name == "pedestrian" || name == "people") return ObjectClass::kPerson;
  if (name == "bicycle") return ObjectClass::kBicycle;
  if (name == "car") return ObjectClass::kCar;
  if (name == "motorbike" || name == "motorcycle") return ObjectClass::kMotorcycle;
  if (name == "bus") return ObjectClass::kBus;
  if (name == "truck") return ObjectClass::kTruck;
  return std::nullopt;
}

double intersection_area(const geo::BoxPx& a, const geo::BoxPx& b) {
  const double x0 = std::max(a.left, b.left), y0 = std::max(a.top, b.top);
  const double x1 = std::min(a.left + a.width, b.left + b.width), y1 = std::min(a.top + a.height, b.top + b.height);
  return std::max(0.0, x1 - x0) * std::max(0.0, y1 - y0);
}

double intersection_over_union(const geo::BoxPx& a, const geo::BoxPx& b) {
  const double inter = intersection_area(a, b);
  const double uni = a.width * a.height + b.width * b.height - inter;
  return uni > 0 ? inter / uni : 0;
}

int class_family(ObjectClass c) {
  switch (c) {
    case ObjectClass::kCar:
    case ObjectClass::kBus:
    case ObjectClass::kTruck: return 1;
    case ObjectClass::kBicycle:
    case ObjectClass::kMotorcycle: return 2;
    case ObjectClass::kPerson: return 3;
    case ObjectClass::kUnknown: return 0;
  }
  return 0;
}

bool classes_compatible(ObjectClass a, ObjectClass b) {
  if (a == ObjectClass::kUnknown || b == ObjectClass::kUnknown || a == b) return true;
  return class_family(a) == class_family(b);
}

std::vector<Detection> suppress_overlaps(std::vector<Detection> detections, double score_threshold, double nms_iou) {
  std::vector<Detection> kept;
  for (int family = 0; family <= 3; ++family) {
    std::vector<cv::Rect2d> boxes;
    std::vector<float> scores;
    std::vector<std::size_t> index;
    for (std::size_t i = 0; i < detections.size(); ++i) {
      if (class_family(detections[i].object_class) != family) continue;
      const auto& b = detections[i].box;
      boxes.emplace_back(b.left, b.top, b.width, b.height);
      scores.push_back(static_cast<float>(detections[i].confidence));
      index.push_back(i);
    }
    if (boxes.empty()) continue;
    std::vector<int> keep;
    cv::dnn::NMSBoxes(boxes, scores, static_cast<float>(score_threshold), static_cast<float>(nms_iou), keep);
    for (int k : keep) kept.push_back(detections[index[static_cast<std::size_t>(k)]]);
  }
  std::sort(kept.begin(), kept.end(), [](const Detection& a, const Detection& b) { return a.confidence > b.confidence; });
  return kept;
}

void apply_roi(const cv::Mat& mask, std::vector<Detection>& detections) {
  if (mask.empty()) return;
  std::erase_if(detections, [&](const Detection& d) {
    const int u = static_cast<int>(std::lround(d.box.left + d.box.width / 2));
    const int v = static_cast<int>(std::lround(d.box.top + d.box.height)) - 1;
    if (u < 0 || v < 0 || u >= mask.cols || v >= mask.rows) return true;
    return mask.at<uint8_t>(v, u) == 0;
  });
}

Result<std::unique_ptr<Detector>> make_detector(const config::DetectorConfig& config, cv::Size image) {
  std::unique_ptr<Detector> detector;
  switch (config.kind) {
    case config::DetectorKind::kMotion:
      detector = std::make_unique<MotionDetector>(config);
      break;
    case config::DetectorKind::kHog:
      detector = std::make_unique<HogDetector>(config);
      break;
    case config::DetectorKind::kDnn: {
      if (config.model.empty()) return make_error(ErrorCode::kInvalidArgument, "detector.model: is required with kind: dnn");
      const bool darknet = config.model.extension() == ".weights";
      if (darknet && config.model_config.empty()) {
        return make_error(ErrorCode::kInvalidArgument, "detector.model_config: is required with a Darknet .weights model");
      }
      cv::dnn::Net net;
      try {
        net = darknet ? cv::dnn::readNetFromDarknet(config.model_config.string(), config.model.string())
                      : cv::dnn::readNetFromONNX(config.model.string());
      } catch (const cv::Exception& e) {
        return make_error(ErrorCode::kInvalidArgument, "detector.model: cannot load " + config.model.string() + ": " + e.what());
      }
      if (net.empty()) return make_error(ErrorCode::kInvalidArgument, "detector.model: " + config.model.string() + " holds no network");
      std::vector<std::string> names = coco_class_names();
      if (!config.class_names.empty()) {
        auto read = read_names(config.class_names);
        if (!read) return std::move(read).error();
        names = std::move(*read);
      }
      std::vector<std::optional<ObjectClass>> classes;
      bool any = false;
      for (const auto& n : names) {
        classes.push_back(object_class_from_name(n));
        any = any || classes.back().has_value();
      }
      if (!any) return make_error(ErrorCode::kInvalidArgument, "detector.class_names: none of the network's classes is one the map carries");
      auto dnn = std::make_unique<DnnDetector>(config, std::move(net), darknet ? DnnLayout::kYolo : DnnLayout::kFastestDet, std::move(classes));
      // One forward pass now: a network whose shape does not fit is refused at start, not on the first frame.
      cv::Mat probe(image, CV_8UC3, cv::Scalar(90, 90, 90));
      cv::Mat none;
      auto first = dnn->detect({probe, none});
      if (!first) return std::move(first).error().with_context("detector.model " + config.model.string());
      detector = std::move(dnn);
      if (config.fuse_motion) detector = std::make_unique<MotionFusedDetector>(config, std::move(detector));
      break;
    }
  }
  // The region of interest: the mask file and the polygon, both when both are given.
  cv::Mat roi;
  if (!config.roi_mask.empty()) {
    roi = cv::imread(config.roi_mask.string(), cv::IMREAD_GRAYSCALE);
    if (roi.empty()) return make_error(ErrorCode::kInvalidArgument, "detector.roi_mask: cannot read " + config.roi_mask.string() + " as an image");
    if (roi.size() != image) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("detector.roi_mask: {} is {}x{}, the image is {}x{}", config.roi_mask.string(),
                                                                 roi.cols, roi.rows, image.width, image.height));
    }
  }
  if (!config.roi_polygon.empty()) {
    cv::Mat inside = cv::Mat::zeros(image, CV_8UC1);
    std::vector<cv::Point> polygon;
    for (const auto& [u, v] : config.roi_polygon) polygon.emplace_back(static_cast<int>(std::lround(u)), static_cast<int>(std::lround(v)));
    cv::fillPoly(inside, std::vector<std::vector<cv::Point>>{polygon}, cv::Scalar(255));
    if (cv::countNonZero(inside) == 0) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("detector.roi_polygon: covers no pixel of the {}x{} image", image.width, image.height));
    }
    if (roi.empty()) {
      roi = inside;
    } else {
      cv::bitwise_and(roi, inside, roi);
    }
  }
  if (!roi.empty()) detector = std::make_unique<MaskedDetector>(std::move(detector), std::move(roi));
  return detector;
}

}  // namespace livemap::edge
