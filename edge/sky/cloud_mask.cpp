#include "edge/sky/cloud_mask.hpp"

#include <cmath>
#include <random>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ml.hpp>

namespace livemap::edge::sky {

std::optional<Sun> find_sun(const cv::Mat& bgr, const cv::Mat& valid, int level, double min_area_px) {
  std::vector<cv::Mat> ch;
  cv::split(bgr, ch);
  cv::Mat saturated = cv::min(cv::min(ch[0], ch[1]), ch[2]) >= level;
  if (!valid.empty()) saturated &= valid;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(saturated, labels, stats, centroids, 8, CV_32S);
  int best = -1;
  double best_area = min_area_px;
  for (int i = 1; i < n; ++i) {
    const double area = stats.at<int>(i, cv::CC_STAT_AREA);
    if (area >= best_area) {
      best_area = area;
      best = i;
    }
  }
  if (best < 0) return std::nullopt;
  return Sun{{centroids.at<double>(best, 0), centroids.at<double>(best, 1)}, std::sqrt(best_area / M_PI)};
}

FeatureImage compute_features(const cv::Mat& bgr, const cv::Mat& valid, const SkyGeometry& geometry,
                              const std::optional<Sun>& sun, bool nbrr_only) {
  CV_Assert(bgr.type() == CV_8UC3 && bgr.size() == geometry.size());
  CV_Assert(valid.empty() || (valid.type() == CV_8UC1 && valid.size() == bgr.size()));
  const cv::Size size = bgr.size();
  if (nbrr_only) {
    FeatureImage out;
    out.size = size;
    for (int y = 0; y < size.height; ++y) {
      const uint8_t* m = valid.empty() ? nullptr : valid.ptr<uint8_t>(y);
      for (int x = 0; x < size.width; ++x) {
        if (!m || m[x]) out.pixel_index.push_back(y * size.width + x);
      }
    }
    out.rows = cv::Mat::zeros(static_cast<int>(out.pixel_index.size()), kFeatureCount, CV_32F);
    for (std::size_t i = 0; i < out.pixel_index.size(); ++i) {
      const int idx = out.pixel_index[i];
      const cv::Vec3b p = bgr.at<cv::Vec3b>(idx / size.width, idx % size.width);
      const float b = p[0] / 255.0f, r = p[2] / 255.0f;
      out.rows.at<float>(static_cast<int>(i), 0) = (b - r) / (b + r + 1e-3f);
    }
    return out;
  }
  cv::Mat f;
  bgr.convertTo(f, CV_32F, 1.0 / 255.0);
  std::vector<cv::Mat> ch;
  cv::split(f, ch);
  const cv::Mat &b = ch[0], &g = ch[1], &r = ch[2];
  const cv::Mat nbrr = (b - r) / (b + r + 1e-3f);
  const cv::Mat sum = b + g + r + 1e-3f;
  const cv::Mat rn = r / sum, gn = g / sum;
  const cv::Mat mx = cv::max(cv::max(b, g), r), mn = cv::min(cv::min(b, g), r);
  const cv::Mat sat = (mx - mn) / (mx + 1e-3f);
  // Context filters scale with the lens radius (3 and 12 px at the 220 px of WSISEG).
  const double s = geometry.scale_px() / 220.0;
  cv::Mat near, far, sq;
  cv::GaussianBlur(nbrr, near, cv::Size(), 3 * s);
  cv::GaussianBlur(nbrr, far, cv::Size(), 12 * s);
  cv::GaussianBlur(nbrr.mul(nbrr), sq, cv::Size(), 3 * s);
  cv::Mat spread = cv::max(sq - near.mul(near), 0.0f);
  cv::sqrt(spread, spread);
  cv::Mat in = valid.empty() ? cv::Mat(size, CV_8U, cv::Scalar(255)) : valid;
  const double valid_count = std::max(1, cv::countNonZero(in));
  const float mean_nbrr = static_cast<float>(cv::mean(nbrr, in)[0]);
  const float under = static_cast<float>(cv::countNonZero((nbrr < kClassicNbrrThreshold) & in) / valid_count);
  const float mean_v = static_cast<float>(cv::mean(mx, in)[0]) + 1e-3f;
  const cv::Mat& radial = geometry.radial();

  FeatureImage out;
  out.size = size;
  out.pixel_index.reserve(static_cast<std::size_t>(valid_count));
  for (int y = 0; y < size.height; ++y) {
    const uint8_t* m = in.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) {
      if (m[x]) out.pixel_index.push_back(y * size.width + x);
    }
  }
  out.rows.create(static_cast<int>(out.pixel_index.size()), kFeatureCount, CV_32F);
  const float scale = static_cast<float>(geometry.scale_px());
  const float sun_x = sun ? static_cast<float>(sun->centre_px.x) : 0, sun_y = sun ? static_cast<float>(sun->centre_px.y) : 0;
  float* row = out.rows.ptr<float>();
  for (const int idx : out.pixel_index) {
    const int y = idx / size.width, x = idx % size.width;
    const float v = mx.ptr<float>()[idx];
    row[0] = nbrr.ptr<float>()[idx];
    row[1] = rn.ptr<float>()[idx];
    row[2] = gn.ptr<float>()[idx];
    row[3] = sat.ptr<float>()[idx];
    row[4] = v;
    row[5] = near.ptr<float>()[idx];
    row[6] = far.ptr<float>()[idx];
    row[7] = spread.ptr<float>()[idx];
    row[8] = radial.ptr<float>()[idx];
    row[9] = mean_nbrr;
    row[10] = under;
    row[11] = sun ? std::hypot(static_cast<float>(x) - sun_x, static_cast<float>(y) - sun_y) / scale : 2.0f;
    row[12] = v / mean_v;
    row += kFeatureCount;
  }
  return out;
}

cv::Mat ThresholdClassifier::probability(const FeatureImage& features) const {
  cv::Mat p(features.rows.rows, 1, CV_32F);
  for (int i = 0; i < features.rows.rows; ++i) p.at<float>(i) = features.rows.at<float>(i, 0) < t_ ? 1.0f : 0.0f;
  return p;
}

std::string ThresholdClassifier::describe() const { return fmt::format("fixed NBRR threshold {:.3f}", t_); }

Result<std::unique_ptr<ForestClassifier>> ForestClassifier::train(const std::vector<AnnotatedImage>& images,
                                                                  const cv::Mat& valid, const SkyGeometry& geometry,
                                                                  const ForestOptions& options) {
  if (images.empty()) return make_error(ErrorCode::kInvalidArgument, "no training images");
  if (!(options.working_scale > 0.05 && options.working_scale <= 1.0)) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("working scale {} outside (0.05, 1]", options.working_scale));
  }
  std::mt19937 rng(options.seed);
  cv::Mat x, y;
  const cv::Mat full_valid = valid;
  const cv::Size work = working_size(geometry.size(), options.working_scale);
  const SkyGeometry work_geometry = geometry.resized(work);
  const cv::Mat work_valid = full_valid.empty() ? cv::Mat() : resize_labels(full_valid, work);
  for (std::size_t k = 0; k < images.size(); ++k) {
    const AnnotatedImage& full = images[k];
    if (full.bgr.size() != geometry.size() || full.annotation.size() != geometry.size()) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("training image {} is {}x{}, annotation {}x{}, camera {}x{}", k, full.bgr.cols, full.bgr.rows,
                                    full.annotation.cols, full.annotation.rows, geometry.size().width, geometry.size().height));
    }
    const AnnotatedImage im{resize_image(full.bgr, options.working_scale), resize_labels(full.annotation, work)};
    cv::Mat labelled = (im.annotation == 255) | (im.annotation == 100);
    if (!work_valid.empty()) labelled &= work_valid;
    const auto sun = find_sun(im.bgr, work_valid, 245, 40 * std::pow(work_geometry.scale_px() / 220.0, 2));
    const FeatureImage f = compute_features(im.bgr, labelled, work_geometry, sun);
    if (f.rows.rows == 0) return make_error(ErrorCode::kInvalidArgument, fmt::format("training image {} has no labelled pixel", k));
    std::uniform_int_distribution<int> pick(0, f.rows.rows - 1);
    for (int n = 0; n < options.samples_per_image; ++n) {
      const int i = pick(rng);
      x.push_back(f.rows.row(i));
      const int idx = f.pixel_index[static_cast<std::size_t>(i)];
      y.push_back(im.annotation.at<uint8_t>(idx / f.size.width, idx % f.size.width) == 255 ? 1 : 0);
    }
  }
  if (cv::countNonZero(y) == 0 || cv::countNonZero(y) == y.rows) {
    return make_error(ErrorCode::kInvalidArgument, "training pixels are all one class: annotate both cloud and clear sky");
  }
  cv::theRNG().state = options.seed;
  auto rt = cv::ml::RTrees::create();
  rt->setMaxDepth(options.max_depth);
  rt->setMinSampleCount(options.min_samples);
  rt->setActiveVarCount(4);
  rt->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER, options.trees, 0));
  if (!rt->train(cv::ml::TrainData::create(x, cv::ml::ROW_SAMPLE, y))) {
    return make_error(ErrorCode::kInternal, "random forest training failed");
  }
  auto out = std::unique_ptr<ForestClassifier>(new ForestClassifier());
  const auto& nodes = rt->getNodes();
  const auto& splits = rt->getSplits();
  // Renumber the nodes of every tree into flat arrays.
  std::vector<int> map(nodes.size(), -1);
  for (int root : rt->getRoots()) {
    std::vector<int> stack{root};
    while (!stack.empty()) {
      const int n = stack.back();
      stack.pop_back();
      map[static_cast<std::size_t>(n)] = static_cast<int>(out->feature_.size());
      const auto& node = nodes[static_cast<std::size_t>(n)];
      if (node.split < 0) {
        out->feature_.push_back(-1);
        out->threshold_.push_back(0);
        out->value_.push_back(static_cast<float>(node.value));
      } else {
        const auto& sp = splits[static_cast<std::size_t>(node.split)];
        out->feature_.push_back(sp.varIdx);
        out->threshold_.push_back(sp.c);
        out->value_.push_back(0);
        stack.push_back(node.right);
        stack.push_back(node.left);
      }
      out->left_.push_back(-1);
      out->right_.push_back(-1);
    }
    out->roots_.push_back(map[static_cast<std::size_t>(root)]);
  }
  for (std::size_t n = 0; n < nodes.size(); ++n) {
    if (map[n] < 0 || nodes[n].split < 0) continue;
    const auto& sp = splits[static_cast<std::size_t>(nodes[n].split)];
    int l = map[static_cast<std::size_t>(nodes[n].left)], r = map[static_cast<std::size_t>(nodes[n].right)];
    if (sp.inversed) std::swap(l, r);
    out->left_[static_cast<std::size_t>(map[n])] = l;
    out->right_[static_cast<std::size_t>(map[n])] = r;
  }
  // cv::ml goes left when x <= c, and the other way for an inversed split.
  out->trained_on_ = fmt::format("{} images, {} pixels", images.size(), x.rows);
  out->source_ = rt;
  out->working_scale_ = options.working_scale;
  out->pack();
  return out;
}

cv::Mat ForestClassifier::probability(const FeatureImage& features) const {
  cv::Mat p(features.rows.rows, 1, CV_32F);
  const float inv = 1.0f / static_cast<float>(roots_.size());
  cv::parallel_for_(cv::Range(0, features.rows.rows), [&](const cv::Range& range) {
    const Node* nodes = nodes_.data();
    for (int i = range.start; i < range.end; ++i) {
      const float* x = features.rows.ptr<float>(i);
      float votes = 0;
      for (int root : roots_) {
        const Node* n = nodes + root;
        while (n->feature >= 0) n = nodes + (x[n->feature] <= n->threshold ? n->left : n->right);
        votes += n->threshold;
      }
      p.at<float>(i) = votes * inv;
    }
  }, 8);
  return p;
}

std::string ForestClassifier::describe() const {
  return fmt::format("random forest, {} trees, {} nodes, at {:.2f}x, trained on {}", roots_.size(), feature_.size(), working_scale_, trained_on_);
}

cv::Mat resize_image(const cv::Mat& image, double scale) {
  if (scale == 1.0) return image;
  cv::Mat out;
  cv::resize(image, out, cv::Size(), scale, scale, cv::INTER_AREA);
  return out;
}

cv::Size working_size(cv::Size size, double scale) {
  if (scale == 1.0) return size;
  return {cvRound(size.width * scale), cvRound(size.height * scale)};  // as cv::resize rounds
}

cv::Mat resize_labels(const cv::Mat& labels, cv::Size size) {
  if (labels.size() == size) return labels;
  cv::Mat out;
  cv::resize(labels, out, size, 0, 0, cv::INTER_NEAREST);
  return out;
}

namespace {
template <class T>
cv::Mat as_mat(const std::vector<T>& v) {
  return cv::Mat(v, true).reshape(1, 1);
}
template <class T>
std::vector<T> from_mat(const cv::Mat& m) {
  std::vector<T> v;
  if (!m.empty()) m.reshape(1, 1).copyTo(v);
  return v;
}
}  // namespace

Status ForestClassifier::save(const std::filesystem::path& file) const {
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::WRITE);
    if (!fs.isOpened()) return make_error(ErrorCode::kIo, "cannot write " + file.string());
    fs << "format" << "livemap-sky-forest-1";
    fs << "features" << kFeatureCount;
    fs << "trained_on" << trained_on_;
    fs << "working_scale" << working_scale_;
    fs << "roots" << as_mat(roots_) << "feature" << as_mat(feature_) << "threshold" << as_mat(threshold_)
       << "left" << as_mat(left_) << "right" << as_mat(right_) << "value" << as_mat(value_);
  } catch (const cv::Exception& e) {
    return make_error(ErrorCode::kIo, "writing " + file.string() + ": " + e.what());
  }
  return ok();
}

Result<std::unique_ptr<ForestClassifier>> ForestClassifier::load(const std::filesystem::path& file) {
  auto out = std::unique_ptr<ForestClassifier>(new ForestClassifier());
  const std::string where = "cloud model " + file.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) return make_error(ErrorCode::kNotFound, where + ": no such file");
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::READ);
    if (!fs.isOpened()) return make_error(ErrorCode::kNotFound, where + ": cannot open");
    if (static_cast<std::string>(fs["format"]) != "livemap-sky-forest-1") {
      return make_error(ErrorCode::kCorrupt, where + ": not a livemap sky forest (format livemap-sky-forest-1)");
    }
    if (static_cast<int>(fs["features"]) != kFeatureCount) {
      return make_error(ErrorCode::kCorrupt, fmt::format("{}: made for {} features, this build computes {}", where,
                                                         static_cast<int>(fs["features"]), kFeatureCount));
    }
    cv::Mat m;
    fs["roots"] >> m; out->roots_ = from_mat<int>(m);
    fs["feature"] >> m; out->feature_ = from_mat<int>(m);
    fs["threshold"] >> m; out->threshold_ = from_mat<float>(m);
    fs["left"] >> m; out->left_ = from_mat<int>(m);
    fs["right"] >> m; out->right_ = from_mat<int>(m);
    fs["value"] >> m; out->value_ = from_mat<float>(m);
    out->trained_on_ = static_cast<std::string>(fs["trained_on"]);
    out->working_scale_ = static_cast<double>(fs["working_scale"]);
    if (!(out->working_scale_ > 0.05 && out->working_scale_ <= 1.0)) {
      return make_error(ErrorCode::kCorrupt, fmt::format("{}: working_scale {} outside (0.05, 1]", where, out->working_scale_));
    }
  } catch (const cv::Exception& e) {
    return make_error(ErrorCode::kCorrupt, where + ": " + e.what());
  }
  // Every index must stay inside the arrays, and every walk must end at a leaf: child
  // indices only point forward (trees are stored root first), so walks cannot loop.
  const std::size_t n = out->feature_.size();
  if (n == 0 || out->roots_.empty() || out->threshold_.size() != n || out->left_.size() != n || out->right_.size() != n ||
      out->value_.size() != n) {
    return make_error(ErrorCode::kCorrupt, where + ": arrays missing or of different lengths");
  }
  for (int r : out->roots_) {
    if (r < 0 || static_cast<std::size_t>(r) >= n) return make_error(ErrorCode::kCorrupt, where + ": root index out of range");
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (out->feature_[i] < 0) continue;
    if (out->feature_[i] >= kFeatureCount) return make_error(ErrorCode::kCorrupt, fmt::format("{}: node {} uses feature {}", where, i, out->feature_[i]));
    for (int c : {out->left_[i], out->right_[i]}) {
      if (c <= static_cast<int>(i) || static_cast<std::size_t>(c) >= n) {
        return make_error(ErrorCode::kCorrupt, fmt::format("{}: node {} has child {} out of order", where, i, c));
      }
    }
  }
  out->pack();
  return out;
}

void ForestClassifier::pack() {
  nodes_.resize(feature_.size());
  for (std::size_t i = 0; i < feature_.size(); ++i) {
    nodes_[i] = {feature_[i], feature_[i] < 0 ? value_[i] : threshold_[i], left_[i], right_[i]};
  }
}

Result<std::unique_ptr<CloudClassifier>> make_classifier(const std::filesystem::path& model_file, float nbrr_threshold) {
  if (model_file.empty()) return std::unique_ptr<CloudClassifier>(std::make_unique<ThresholdClassifier>(nbrr_threshold));
  auto forest = ForestClassifier::load(model_file);
  if (!forest) return forest.error();
  return std::unique_ptr<CloudClassifier>(std::move(*forest));
}

}  // namespace livemap::edge::sky

#include <opencv2/imgcodecs.hpp>

namespace livemap::edge::sky {

Result<std::vector<NamedAnnotatedImage>> load_annotated(const std::filesystem::path& images_dir,
                                                        const std::filesystem::path& annotation_dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(images_dir, ec)) return make_error(ErrorCode::kNotFound, images_dir.string() + ": not a directory");
  if (!std::filesystem::is_directory(annotation_dir, ec)) {
    return make_error(ErrorCode::kNotFound, annotation_dir.string() + ": not a directory");
  }
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(images_dir)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".PNG" || ext == ".JPG")) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  std::vector<NamedAnnotatedImage> out;
  for (const auto& f : files) {
    NamedAnnotatedImage n;
    n.name = f.filename().string();
    auto ann = annotation_dir / f.filename();
    if (!std::filesystem::exists(ann)) ann = annotation_dir / f.filename().replace_extension(".png");
    if (!std::filesystem::exists(ann)) return make_error(ErrorCode::kNotFound, "no annotation for " + f.string() + " in " + annotation_dir.string());
    n.image.bgr = cv::imread(f.string(), cv::IMREAD_COLOR);
    n.image.annotation = cv::imread(ann.string(), cv::IMREAD_GRAYSCALE);
    if (n.image.bgr.empty()) return make_error(ErrorCode::kCorrupt, f.string() + ": not a readable image");
    if (n.image.annotation.empty()) return make_error(ErrorCode::kCorrupt, ann.string() + ": not a readable image");
    if (n.image.bgr.size() != n.image.annotation.size()) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("{} is {}x{} but its annotation is {}x{}", f.string(), n.image.bgr.cols,
                                                                 n.image.bgr.rows, n.image.annotation.cols, n.image.annotation.rows));
    }
    out.push_back(std::move(n));
  }
  if (out.empty()) return make_error(ErrorCode::kNotFound, images_dir.string() + ": no PNG or JPEG images");
  return out;
}

MaskScore score_mask(const cv::Mat& cloud_mask, const cv::Mat& annotation) {
  CV_Assert(cloud_mask.size() == annotation.size() && cloud_mask.type() == CV_8UC1 && annotation.type() == CV_8UC1);
  MaskScore s;
  for (int y = 0; y < annotation.rows; ++y) {
    const uint8_t* a = annotation.ptr<uint8_t>(y);
    const uint8_t* m = cloud_mask.ptr<uint8_t>(y);
    for (int x = 0; x < annotation.cols; ++x) {
      if (a[x] != 255 && a[x] != 100) continue;
      const bool truth = a[x] == 255, pred = m[x] != 0;
      (truth ? (pred ? s.tp : s.fn) : (pred ? s.fp : s.tn)) += 1;
    }
  }
  return s;
}

}  // namespace livemap::edge::sky
