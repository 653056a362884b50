// livemap-hub backtest and graph as an operator runs them: real METR-LA and Den Haag files,
// the predictions file, and bad input refused with a message naming the file and the fault.
#include <fstream>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;

test::CliRun hub(const std::vector<std::string>& args, const test::TempDir& dir) { return test::run_cli("livemap-hub", args, dir); }

// The first `train` rows after the header for training, the next `test` rows for testing.
void split_file(const std::filesystem::path& in, bool header, int train, int test, const std::filesystem::path& a,
                const std::filesystem::path& b) {
  std::ifstream f(in);
  std::ofstream fa(a), fb(b);
  std::string line, head;
  if (header) {
    std::getline(f, head);
    fa << head << '\n';
    fb << head << '\n';
  }
  for (int r = 0; r < train + test && std::getline(f, line); ++r) (r < train ? fa : fb) << line << '\n';
}

TEST(BacktestCli, MetrLaScoresEveryMethodAndWritesPredictions) {
  test::TempDir dir;
  const auto d = test::shared_data("traffic/metr-la");
  split_file(d / "los_speed_train.csv", true, 576, 96, dir / "train.csv", dir / "test.csv");
  const auto r = hub({"backtest", "--dataset", "metr-la", "--train", (dir / "train.csv").string(), "--test", (dir / "test.csv").string(),
                      "--adjacency", (d / "los_adj.csv").string(), "--locations", (d / "graph_sensor_locations.csv").string(),
                      "--holdout-fraction", "0.3", "--seed", "5", "--cv-steps", "72", "--predictions-out", (dir / "pred.csv").string(),
                      "--json"},
                     dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const json j = json::parse(r.out.substr(r.out.find('{')));
  EXPECT_EQ(j["sensors"], 207);
  EXPECT_EQ(j["held_out"], 62);
  EXPECT_EQ(j["test_steps"], 96);
  for (const char* m : {"livemap", "seed_spatial", "idw", "nearest"}) {
    EXPECT_GT(j[m]["mae"].get<double>(), 0.5) << m;
    EXPECT_GE(j[m]["rmse"].get<double>(), j[m]["mae"].get<double>()) << m;
    EXPECT_GT(j[m]["mape"].get<double>(), 0) << m;
  }
  EXPECT_LT(j["ratio_mae_livemap_vs_idw"].get<double>(), 1.0);
  std::ifstream pred(dir / "pred.csv");
  std::string line;
  std::getline(pred, line);
  EXPECT_EQ(line, "step,sensor_id,value");
  std::set<std::string> sensors;
  int rows = 0, max_step = 0;
  while (std::getline(pred, line)) {
    ++rows;
    const auto c1 = line.find(','), c2 = line.find(',', c1 + 1);
    max_step = std::max(max_step, std::stoi(line.substr(0, c1)));
    sensors.insert(line.substr(c1 + 1, c2 - c1 - 1));
    EXPECT_GT(std::stod(line.substr(c2 + 1)), 0);
  }
  EXPECT_EQ(rows, 62 * 96);
  EXPECT_EQ(sensors.size(), 62u);
  EXPECT_EQ(max_step, 95);
}

TEST(BacktestCli, DenHaagCountsWithRoadDistances) {
  test::TempDir dir;
  const auto d = test::shared_data("traffic/denhaag");
  split_file(d / "counts_train.csv", false, 480, 96, dir / "train.csv", dir / "test.csv");
  test::write_file(dir / "hidden.txt", "120022;134021\n405641,701021\n");
  const auto r = hub({"backtest", "--dataset", "denhaag", "--train", (dir / "train.csv").string(), "--test", (dir / "test.csv").string(),
                      "--distances", (d / "denhaag_all_distances.csv").string(), "--locations", (d / "graph_sensor_locations.csv").string(),
                      "--holdout-sensors", (dir / "hidden.txt").string(), "--cv-steps", "72", "--json"},
                     dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const json j = json::parse(r.out.substr(r.out.find('{')));
  EXPECT_EQ(j["sensors"], 123);
  EXPECT_EQ(j["held_out"], 4);
  EXPECT_GT(j["livemap"]["n"].get<long>(), 300);  // missing counts are not scored
  EXPECT_GT(j["livemap"]["mae"].get<double>(), 0);
}

TEST(BacktestCli, BadInputIsRefusedWithTheReason) {
  test::TempDir dir;
  const auto d = test::shared_data("traffic/metr-la");
  split_file(d / "los_speed_train.csv", true, 50, 20, dir / "train.csv", dir / "test.csv");
  test::write_file(dir / "short.csv", "773869,767541\n60,61\n");
  test::write_file(dir / "ragged.csv", "773869,767541\n60,61\n60\n");
  test::write_file(dir / "unknown.txt", "999999");
  const std::vector<std::string> base{"backtest", "--dataset", "metr-la", "--adjacency", (d / "los_adj.csv").string()};
  struct Case {
    std::vector<std::string> args;
    std::string expect;
  } cases[] = {
      {{"--train", (dir / "train.csv").string(), "--test", (dir / "short.csv").string(), "--holdout-fraction", "0.3"}, "2 sensor columns"},
      {{"--train", (dir / "ragged.csv").string(), "--test", (dir / "ragged.csv").string(), "--holdout-fraction", "0.3"}, "line 3: 1 columns"},
      {{"--train", (dir / "train.csv").string(), "--test", (dir / "test.csv").string(), "--holdout-sensors", (dir / "unknown.txt").string()},
       "sensor \"999999\" is not in the series"},
      {{"--train", (dir / "train.csv").string(), "--test", (dir / "test.csv").string()}, "--holdout-sensors FILE or --holdout-fraction"},
  };
  for (const auto& c : cases) {
    std::vector<std::string> args = base;
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = hub(args, dir);
    EXPECT_EQ(r.rc, 2) << c.expect << "\n" << r.out;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << r.out;
  }
  const auto no_adj = hub({"backtest", "--dataset", "metr-la", "--train", (dir / "train.csv").string(), "--test",
                           (dir / "test.csv").string(), "--holdout-fraction", "0.3"},
                          dir);
  EXPECT_EQ(no_adj.rc, 2);
  EXPECT_NE(no_adj.out.find("needs --adjacency"), std::string::npos) << no_adj.out;
}

TEST(HubCli, CheckConfigLoadsTheRoadGraphAndNamesItsFault) {
  test::TempDir dir;
  // "type" not a string: once an uncaught exception (exit 134, a crash loop under Restart=always).
  test::write_file(dir / "roads.geojson", R"({"type": {"no": "string"}, "features": []})");
  test::write_file(dir / "hub.yaml", "id: hub-x\nsite: {name: x, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                                     "database: {path: " + (dir / "hub.sqlite3").string() + "}\n"
                                     "road_graph: " + (dir / "roads.geojson").string() + "\ncameras: [{id: a}]\n");
  auto r = hub({"--config", (dir / "hub.yaml").string(), "--check-config"}, dir);
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("road_graph: " + (dir / "roads.geojson").string() + ": not a GeoJSON FeatureCollection"), std::string::npos) << r.out;
  // And the hub itself refuses to start with the same message instead of aborting.
  r = hub({"--config", (dir / "hub.yaml").string()}, dir);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("not a GeoJSON FeatureCollection"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace livemap
