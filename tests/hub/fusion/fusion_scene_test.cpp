// The fusion stage on the simulated Wildtrack scene (livemap-bench fusion, a minute of scene
// time): a quality guard set below the figures measured on five minutes, so that a change
// that makes fusion worse fails here, not on a pole.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/support.hpp"

namespace livemap {
namespace {

TEST(FusionScene, FusedTracksBeatTheBestSingleCameraAndTheChecksFindTheFaults) {
  test::TempDir dir;
  const auto run = test::run_cli("livemap-bench", {"fusion", "--data", (test::shared_dir() / "data").string(), "--seconds", "90",
                                                   "--check-seconds", "90", "--json"},
                                 dir);
  ASSERT_EQ(run.rc, 0) << run.out;
  const auto j = nlohmann::json::parse(run.out.substr(run.out.find('{')));
  EXPECT_GE(j["fused_mota"].get<double>(), 0.85) << j.dump();
  EXPECT_GE(j["fused_idf1"].get<double>(), 0.78) << j.dump();
  EXPECT_GT(j["fused_mota"].get<double>(), j["best_single_mota"].get<double>() + 0.05);
  EXPECT_LE(j["duplicate_fraction"].get<double>(), 0.06);
  EXPECT_LE(j["rmse_ratio_vs_best_single"].get<double>(), 0.8);
  EXPECT_LE(j["clock_offset_error_ms"].get<double>(), 30.0);
  EXPECT_GE(j["clock_offset_error_ms"].get<double>(), 0.0) << "the offset camera was estimated";
  EXPECT_LE(j["bias_error_m"].get<double>(), 0.1);
  for (const auto& c : j["checks"]) {
    const bool offset_cam = c["camera"] == "wt-CVLab2", bias_cam = c["camera"] == "wt-CVLab4";
    EXPECT_EQ(c["offset_flagged"].get<bool>(), offset_cam) << c.dump();
    EXPECT_EQ(c["bias_flagged"].get<bool>(), bias_cam) << c.dump();
  }
}

}  // namespace
}  // namespace livemap
