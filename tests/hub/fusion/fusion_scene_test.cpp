// The fusion stage on the simulated Wildtrack scene (livemap-bench fusion, a minute of scene
// time): a quality guard set below the figures measured on five minutes, so that a change
// that makes fusion worse fails here, not on a pole.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "edge/sim/scene.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

// The simulator's traffic: cars keep their distance, stop at the red signal, and arrive at
// about the flow asked for.
TEST(Simulator, DrivenCarsKeepTheirGapsAndStopAtRed) {
  const sim::Road road{.from = {0, 0}, .to = {0, 200}, .flow_vph = 720, .speed_mps = 12, .signal_at_m = 120, .red_s = 30, .green_s = 30};
  const auto cars = sim::drive(road, 1800, 11, 1);
  EXPECT_NEAR(static_cast<double>(cars.size()), 360, 60) << "720 veh/h for half an hour";
  int run_red = 0, queued = 0;
  for (std::size_t i = 0; i < cars.size(); ++i) {
    const auto& c = cars[i];
    EXPECT_EQ(c.object_class, ObjectClass::kCar);
    const double tc = sim::crossing_time(c, {-2, 120}, {2, 120});
    ASSERT_GE(tc, 0) << "every car passes the stop line";
    // Well into a red phase (a car that could not stop in time crosses in its first 2 s).
    if (std::fmod(tc, 60.0) < 29.0 && std::fmod(tc, 60.0) > 2.5) ++run_red;
    for (std::size_t k = 1; k < c.t.size(); ++k) {
      if ((c.xy[k] - c.xy[k - 1]).norm() < 1e-3) ++queued;
    }
    if (i == 0) continue;
    // The car ahead (entered earlier) is always ahead by more than its length.
    const auto& ahead = cars[i - 1];
    for (std::size_t k = 0; k < c.t.size(); ++k) {
      if (!ahead.active(c.t[k])) continue;
      EXPECT_GT(ahead.position(c.t[k]).y() - c.xy[k].y(), ahead.length_m) << "car " << i << " at " << c.t[k];
      break;
    }
  }
  EXPECT_EQ(run_red, 0) << "no car crosses well into the red phase";
  EXPECT_GT(queued, 1000) << "cars stand in queues at the red signal";
}

TEST(FusionScene, FusedTracksBeatTheBestSingleCameraAndTheChecksFindTheFaults) {
  test::TempDir dir;
  const auto run = test::run_cli("livemap-bench", {"fusion", "--link", "in-process", "--data", (test::shared_dir() / "data").string(), "--seconds", "300",
                                                   "--check-seconds", "90", "--count-seconds", "900", "--json"},
                                 dir);
  ASSERT_EQ(run.rc, 0) << run.out;
  const auto j = nlohmann::json::parse(run.out.substr(run.out.find('{')));
  // Five minutes: identity figures over a minute or two swing by ±0.05 with one or two long
  // identities. Measured on these seconds: MOTA 0.926, IDF1 0.899, duplicates 0.45 %.
  EXPECT_GE(j["fused_mota"].get<double>(), 0.90) << j.dump();
  EXPECT_GE(j["fused_idf1"].get<double>(), 0.86) << j.dump();
  EXPECT_GT(j["fused_mota"].get<double>(), j["best_single_mota"].get<double>() + 0.05);
  EXPECT_GT(j["fused_idf1"].get<double>(), j["best_single_idf1"].get<double>()) << "fusion keeps identities better than any one camera";
  EXPECT_LE(j["duplicate_fraction"].get<double>(), 0.008);
  EXPECT_LE(j["rmse_ratio_vs_best_single"].get<double>(), 0.8);
  EXPECT_LE(j["clock_offset_error_ms"].get<double>(), 30.0);
  EXPECT_GE(j["clock_offset_error_ms"].get<double>(), 0.0) << "the offset camera was estimated";
  EXPECT_LE(j["bias_error_m"].get<double>(), 0.1);
  for (const auto& c : j["checks"]) {
    const bool offset_cam = c["camera"] == "wt-CVLab2", bias_cam = c["camera"] == "wt-CVLab4";
    EXPECT_EQ(c["offset_flagged"].get<bool>(), offset_cam) << c.dump();
    EXPECT_EQ(c["bias_flagged"].get<bool>(), bias_cam) << c.dump();
  }
  // Counts: two cameras on the street count its cars once, not twice, within 2 % (measured
  // 0.2-0.8 % over an hour), and the scene had traffic to count.
  EXPECT_GT(j["count"]["truth"].get<int>(), 80) << j["count"].dump();
  EXPECT_LE(j["count_error_two_cameras"].get<double>(), 0.025) << j["count"].dump();
  EXPECT_GT(j["count"]["summed_error"].get<double>(), 0.8) << "a sum over the two views would count every car twice";
}

// The same scene with every camera an edge process sending its records through the edge's
// DDS link to a real livemap-hub, the fused objects read from /api/v1/objects: it scores as
// the in-process pipeline does on the same seconds of the same scene.
TEST(FusionScene, OverDdsWithAnEdgeProcessPerCameraItScoresAsInProcess) {
  test::TempDir dir;
  auto bench = [&](const char* link) {
    const auto run = test::run_cli("livemap-bench", {"fusion", "--link", link, "--data", (test::shared_dir() / "data").string(), "--seconds", "30",
                                                     "--check-seconds", "30", "--count-seconds", "60", "--json"},
                                   dir, std::chrono::seconds(200));
    EXPECT_EQ(run.rc, 0) << run.out;
    return nlohmann::json::parse(run.out.substr(run.out.find('{')), nullptr, false);
  };
  const auto dds = bench("dds");
  const auto local = bench("in-process");
  ASSERT_TRUE(dds.is_object() && local.is_object());
  EXPECT_EQ(dds["link"], "dds");
  // The hub's /metrics count what its fusion did: objects started, and two-camera objects joined.
  EXPECT_GT(dds["fusion"]["born"].get<double>(), 10) << dds["fusion"].dump();
  EXPECT_GT(dds["fusion"]["merged"].get<double>(), 0) << dds["fusion"].dump();
  // The cameras kept real time, and about as many records crossed as the pipeline makes.
  EXPECT_LT(dds["camera_late_max_ms"].get<double>(), 100.0) << dds.dump();
  EXPECT_NEAR(dds["object_states"].get<double>(), local["object_states"].get<double>(), 0.05 * local["object_states"].get<double>());
  EXPECT_NEAR(dds["fused_mota"].get<double>(), local["fused_mota"].get<double>(), 0.05) << dds["fused"].dump() << local["fused"].dump();
  EXPECT_NEAR(dds["fused_idf1"].get<double>(), local["fused_idf1"].get<double>(), 0.08);
  EXPECT_GT(dds["fused_mota"].get<double>(), dds["best_single_mota"].get<double>() + 0.05);
  EXPECT_LE(dds["rmse_ratio_vs_best_single"].get<double>(), 0.9);
  // The hub's own camera checks, read from /api/v1/cameras, find the injected faults.
  EXPECT_LE(dds["clock_offset_error_ms"].get<double>(), 40.0);
  EXPECT_GE(dds["clock_offset_error_ms"].get<double>(), 0.0);
  EXPECT_LE(dds["bias_error_m"].get<double>(), 0.15);
  for (const auto& c : dds["checks"]) {
    if (c["camera"] == "wt-CVLab2") {
      EXPECT_TRUE(c["offset_flagged"].get<bool>()) << c.dump();
    }
    if (c["camera"] == "wt-CVLab4") {
      EXPECT_TRUE(c["bias_flagged"].get<bool>()) << c.dump();
    }
  }
}

}  // namespace
}  // namespace livemap
