// Detectors behind one interface (ARCHITECTURE.md, Edge): each turns a frame into boxes in the
// original image's pixels with a class and a score. Which one runs is the camera config's
// `detector.kind`; all of them honour the region-of-interest mask.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "common/geometry/object_geometry.hpp"
#include "common/records/records.hpp"
#include "edge/perception/appearance.hpp"

namespace livemap::edge {

struct Detection {
  geo::BoxPx box;  // original image pixels
  ObjectClass object_class = ObjectClass::kUnknown;
  double confidence = 0;  // 0..1
  Appearance appearance;  // RAM only: see appearance.hpp
};

// A frame source that knows what the camera's detector finds in each frame it delivers (a
// simulated camera, edge/sim): the street pipeline takes these detections instead of running
// the background model and the detector on the frame.
class DetectionFeed {
 public:
  virtual ~DetectionFeed() = default;
  // The detections of the frame with this index (the last one read); empty for any other.
  virtual std::vector<Detection> detections_of(uint64_t frame_index) const = 0;
};

// What a detector may use besides the frame: the background model's foreground mask at its
// working resolution (empty when there is none).
struct DetectionInput {
  const cv::Mat& frame;       // BGR, the original image
  const cv::Mat& foreground;  // 8-bit, non-zero = foreground; any size (scaled to the frame)
};

class Detector {
 public:
  virtual ~Detector() = default;
  virtual std::string describe() const = 0;
  virtual Result<std::vector<Detection>> detect(const DetectionInput& in) = 0;
};

// The detector a camera config names, for images of `image` size. Missing or unreadable
// models, a mask of the wrong size: an error naming the config field.
Result<std::unique_ptr<Detector>> make_detector(const config::DetectorConfig& config, cv::Size image);

// COCO class name → livemap class; nullopt for classes the map does not carry.
std::optional<ObjectClass> object_class_from_name(std::string_view name);
// The 80 COCO class names in the order of the usual detectors' outputs.
const std::vector<std::string>& coco_class_names();

// Detectors confuse the classes within a family with each other (a van boxed as car, then as
// truck; bicycle and motorcycle): 1 for vehicles (car, bus, truck), 2 for two-wheelers, 3 for
// persons, 0 for unknown.
int class_family(ObjectClass c);
// Whether a detection of class `a` may be the same object as one of class `b`: either is
// unknown, or both are of one family.
bool classes_compatible(ObjectClass a, ObjectClass b);

// Non-maximum suppression (cv::dnn::NMSBoxes) per class family, highest scores kept: a vehicle
// boxed both as car and as truck keeps one box.
std::vector<Detection> suppress_overlaps(std::vector<Detection> detections, double score_threshold, double nms_iou);

// Drops detections whose foot point (centre of the lower edge) falls where `mask` is zero.
// An empty mask keeps all.
void apply_roi(const cv::Mat& mask, std::vector<Detection>& detections);

double intersection_area(const geo::BoxPx& a, const geo::BoxPx& b);  // pixels², 0 when apart
double intersection_over_union(const geo::BoxPx& a, const geo::BoxPx& b);

}  // namespace livemap::edge
