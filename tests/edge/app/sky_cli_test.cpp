// livemap-edge sky and sky-train as a person runs them: real WSISEG images in, the
// documented JSON, mask and model files out, clear errors for bad input.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

test::CliRun edge(const std::vector<std::string>& args, const test::TempDir& dir) { return test::run_cli("livemap-edge", args, dir); }

TEST(SkyCli, TrainsAModelThenAnalysesAnImageIntoJsonAndAMask) {
  test::TempDir dir;
  const auto root = test::shared_data("sky/wsiseg");
  // Train on six images (two of each sky type) to keep the test short.
  std::filesystem::create_directories(dir / "images");
  std::filesystem::create_directories(dir / "annotation");
  for (const char* n : {"001", "004", "008", "011", "014", "017"}) {
    const std::string name = std::string("ASC100-1006_") + n + ".png";
    std::filesystem::create_symlink(root / "images" / name, dir / "images" / name);
    std::filesystem::create_symlink(root / "annotation" / name, dir / "annotation" / name);
  }
  const auto model = (dir / "sky.yml").string();
  auto train = edge({"sky-train", "--images", (dir / "images").string(), "--annotations", (dir / "annotation").string(), "--valid-mask",
                     (root / "mask_cam.png").string(), "--trees", "12", "-o", model},
                    dir);
  ASSERT_EQ(train.rc, 0) << train.out;
  EXPECT_NE(train.out.find("12 trees"), std::string::npos) << train.out;

  const auto image = root / "images/ASC100-1006_002.png";
  const auto mask_out = (dir / "mask.png").string();
  auto run = edge({"sky", "--image", image.string(), "--valid-mask", (root / "mask_cam.png").string(), "--model", model, "--mask-out",
                   mask_out, "--json"},
                  dir);
  ASSERT_EQ(run.rc, 0) << run.out;
  const auto line = run.out.rfind("\n{");
  const json j = json::parse(line == std::string::npos ? run.out : run.out.substr(line + 1));
  const double fraction = j["cloud_fraction"];
  EXPECT_GT(fraction, 0.2);  // the annotation says 0.354
  EXPECT_LT(fraction, 0.5);
  EXPECT_EQ(j["okta"], static_cast<int>(std::lround(fraction * 8)));
  EXPECT_EQ(j["sectors"].size(), 17u);
  const cv::Mat mask = cv::imread(mask_out, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(mask.cols, 480);
  EXPECT_EQ(mask.rows, 450);
  const int cloud = cv::countNonZero(mask == 255);
  EXPECT_EQ(cloud + cv::countNonZero(mask == 0), 480 * 450) << "the mask holds only 255 and 0";
  EXPECT_NEAR(static_cast<double>(cloud) / j["sky_pixels"].get<int>(), fraction, 1e-9);

  // From the camera config: the classifier this build trained on WSISEG, or on request the
  // fixed threshold.
  const std::string config = (test::source_dir() / "config/cameras/wsiseg-sky.yaml").string();
  auto cfg = edge({"sky", "--image", image.string(), "--config", config, "--json"}, dir);
  ASSERT_EQ(cfg.rc, 0) << cfg.out;
  EXPECT_NE(cfg.out.find("random forest, 24 trees"), std::string::npos) << cfg.out;
  auto fixed = edge({"sky", "--image", image.string(), "--config", config, "--threshold", "--json"}, dir);
  ASSERT_EQ(fixed.rc, 0) << fixed.out;
  EXPECT_NE(fixed.out.find("fixed NBRR threshold"), std::string::npos) << fixed.out;
  // The command line, no model named: the default classifier.
  auto plain = edge({"sky", "--image", image.string(), "--valid-mask", (root / "mask_cam.png").string(), "--json"}, dir);
  ASSERT_EQ(plain.rc, 0) << plain.out;
  EXPECT_NE(plain.out.find("random forest"), std::string::npos) << plain.out;

  // Bad input: exit code 2 and a message naming what was wrong.
  auto missing = edge({"sky", "--image", (dir / "nope.png").string()}, dir);
  EXPECT_EQ(missing.rc, 2);
  EXPECT_NE(missing.out.find("nope.png"), std::string::npos) << missing.out;
  cv::imwrite((dir / "small.png").string(), cv::Mat(10, 10, CV_8U, cv::Scalar(255)));
  auto wrong_size = edge({"sky", "--image", image.string(), "--valid-mask", (dir / "small.png").string()}, dir);
  EXPECT_EQ(wrong_size.rc, 2);
  EXPECT_NE(wrong_size.out.find("is 10x10"), std::string::npos) << wrong_size.out;
  test::write_file(dir / "junk.yml", "not a model");
  auto junk = edge({"sky", "--image", image.string(), "--model", (dir / "junk.yml").string()}, dir);
  EXPECT_EQ(junk.rc, 2);
  EXPECT_NE(junk.out.find("junk.yml"), std::string::npos) << junk.out;
  auto street = edge({"sky", "--image", image.string(), "--config", (test::source_dir() / "config/cameras/pets-view001.yaml").string()}, dir);
  EXPECT_EQ(street.rc, 2);
  EXPECT_NE(street.out.find("role is not sky"), std::string::npos) << street.out;
  auto no_annotations = edge({"sky-train", "--images", (dir / "images").string(), "--annotations", (dir / "none").string(), "-o", model}, dir);
  EXPECT_EQ(no_annotations.rc, 2);
  EXPECT_NE(no_annotations.out.find("not a directory"), std::string::npos) << no_annotations.out;
}

}  // namespace
}  // namespace livemap
