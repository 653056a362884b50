// Per-pixel cloud classification of sky images.
//
// Features per pixel come from colour (the normalised blue–red ratio NBRR = (B − R)/(B + R),
// chromaticity, saturation, brightness), local context (NBRR smoothed at two scales and its
// local spread), position (normalised radius, distance from the sun) and the whole image
// (mean NBRR, fraction under the fixed threshold). Two classifiers use them:
//
//  - ThresholdClassifier: the classic fixed NBRR threshold (cloud where NBRR < t), needs no
//    training and is the baseline;
//  - ForestClassifier: a random forest trained (cv::ml::RTrees) on annotated images of the
//    same kind of camera, flattened into arrays so one image is classified in a few ms
//    (cv::ml's per-sample predict costs ~0.5 s for a 480x450 image).
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace cv::ml {
class RTrees;
}

#include "common/core/result.hpp"
#include "edge/sky/sky_geometry.hpp"

namespace livemap::edge::sky {

inline constexpr int kFeatureCount = 13;
inline constexpr float kClassicNbrrThreshold = 0.145f;  // fixed threshold tuned on WSISEG (pixel F1)

struct Sun {
  cv::Point2d centre_px;
  double radius_px = 0;  // radius of the saturated disc
};

// The sun as the largest saturated blob (all channels ≥ `level`) of at least `min_area_px`.
std::optional<Sun> find_sun(const cv::Mat& bgr, const cv::Mat& valid, int level, double min_area_px);

// Features for the pixels where `valid` is non-zero: one row of kFeatureCount floats per
// valid pixel, in row-major pixel order.
struct FeatureImage {
  cv::Mat rows;                    // N x kFeatureCount, CV_32F
  std::vector<int> pixel_index;    // y * width + x of each row
  cv::Size size;
};
// With `nbrr_only`, only column 0 (NBRR) is filled: all a threshold needs.
FeatureImage compute_features(const cv::Mat& bgr, const cv::Mat& valid, const SkyGeometry& geometry,
                              const std::optional<Sun>& sun, bool nbrr_only = false);

class CloudClassifier {
 public:
  virtual ~CloudClassifier() = default;
  // Probability of cloud (0..1) per feature row, CV_32F N x 1.
  virtual cv::Mat probability(const FeatureImage& features) const = 0;
  virtual std::string describe() const = 0;
  // Image scale the classifier was made for (features are computed on the image resized by
  // it, and the probabilities brought back to full size).
  virtual double working_scale() const { return 1.0; }
  // Whether probability() reads only the NBRR column.
  virtual bool nbrr_only() const { return false; }
};

class ThresholdClassifier final : public CloudClassifier {
 public:
  explicit ThresholdClassifier(float nbrr_threshold = kClassicNbrrThreshold) : t_(nbrr_threshold) {}
  cv::Mat probability(const FeatureImage& features) const override;
  std::string describe() const override;
  bool nbrr_only() const override { return true; }

 private:
  float t_;
};

struct ForestOptions {
  // 24 trees on 6000 pixels per image: on WSISEG's cross-validation as good as 32 or 64 trees
  // on 3000 (F1 0.945) and 30% faster to evaluate.
  int trees = 24;
  int max_depth = 12;
  int min_samples = 10;
  int samples_per_image = 6000;
  double working_scale = 0.5;  // classify at half size: 4x fewer pixels, F1 within noise
  unsigned seed = 1;
};

// One annotated training image: annotation 255 cloud, 100 clear sky, anything else unused
// (the WSISEG convention).
struct AnnotatedImage {
  cv::Mat bgr;
  cv::Mat annotation;
};

class ForestClassifier final : public CloudClassifier {
 public:
  // Trains with cv::ml::RTrees; `valid` is the camera's valid-area mask (may be empty).
  static Result<std::unique_ptr<ForestClassifier>> train(const std::vector<AnnotatedImage>& images, const cv::Mat& valid,
                                                         const SkyGeometry& geometry, const ForestOptions& options);
  static Result<std::unique_ptr<ForestClassifier>> load(const std::filesystem::path& file);
  Status save(const std::filesystem::path& file) const;

  cv::Mat probability(const FeatureImage& features) const override;
  std::string describe() const override;
  double working_scale() const override { return working_scale_; }
  std::size_t node_count() const { return feature_.size(); }
  int tree_count() const { return static_cast<int>(roots_.size()); }
  // The cv::ml forest this one was flattened from (null for a loaded model): tests check
  // that both vote alike.
  const cv::Ptr<cv::ml::RTrees>& source_model() const { return source_; }

 private:
  // Node i: leaf when feature_[i] < 0 (value_[i] is the vote); otherwise go to left_[i]
  // when x[feature_[i]] <= threshold_[i], else right_[i].
  std::vector<int> roots_;
  std::vector<int> feature_;
  std::vector<float> threshold_;
  std::vector<int> left_, right_;
  std::vector<float> value_;
  std::string trained_on_;
  double working_scale_ = 1.0;
  cv::Ptr<cv::ml::RTrees> source_;
  // The same nodes packed for evaluation (16 bytes each; a leaf keeps its vote in threshold).
  struct Node {
    int feature;
    float threshold;
    int left, right;
  };
  std::vector<Node> nodes_;
  void pack();
};

// Resizes an image (area), a mask or annotation (nearest) by `scale`; scale 1 returns it.
cv::Mat resize_image(const cv::Mat& image, double scale);
// The size resize_image gives an image of `size`.
cv::Size working_size(cv::Size size, double scale);
cv::Mat resize_labels(const cv::Mat& labels, cv::Size size);

// The classifier a camera config names: a forest model file, or the fixed threshold.
Result<std::unique_ptr<CloudClassifier>> make_classifier(const std::filesystem::path& model_file, float nbrr_threshold);

}  // namespace livemap::edge::sky

namespace livemap::edge::sky {

// Pairs the images of `images_dir` with same-named annotations in `annotation_dir`
// (PNG/JPEG; annotation 255 cloud, 100 clear sky, 0 unused). Sorted by name.
struct NamedAnnotatedImage {
  std::string name;
  AnnotatedImage image;
};
Result<std::vector<NamedAnnotatedImage>> load_annotated(const std::filesystem::path& images_dir,
                                                        const std::filesystem::path& annotation_dir);

// Scores a cloud mask (non-zero: cloud) against an annotation over its labelled pixels.
struct MaskScore {
  double tp = 0, fp = 0, fn = 0, tn = 0;
  double f1() const { return 2 * tp / std::max(1.0, 2 * tp + fp + fn); }
  double truth_fraction() const { return (tp + fn) / std::max(1.0, tp + fp + fn + tn); }
  MaskScore& operator+=(const MaskScore& o) {
    tp += o.tp; fp += o.fp; fn += o.fn; tn += o.tn;
    return *this;
  }
};
MaskScore score_mask(const cv::Mat& cloud_mask, const cv::Mat& annotation);

}  // namespace livemap::edge::sky
