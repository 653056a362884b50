// hub/infer: the exact solver's marginals against a dense inverse, belief propagation against
// the exact solve, the seed's conservation on a road graph, the graph filter in time, the
// parameter fit, and the backtest on real METR-LA and Den Haag series.
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "hub/infer/backtest.hpp"
#include "hub/infer/gaussian.hpp"
#include "hub/infer/road_model.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub::infer {
namespace {

GaussianModel random_loopy_model(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.2, 2.0);
  GaussianModel m(n);
  for (int i = 0; i < n; ++i) m.add_unary(i, u(rng) * 10, 0.05);
  for (int i = 0; i + 1 < n; ++i) m.add_linear({i, i + 1}, {1.0, -1.0}, 0.0, u(rng));
  for (int i = 0; i + 7 < n; i += 3) m.add_linear({i, i + 3, i + 7}, {1.0, -0.5, -0.5}, 0.0, u(rng));  // loops
  return m;
}

TEST(ExactSolver, MeansAndMarginalVariancesMatchTheDenseInverse) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const GaussianModel m = random_loopy_model(60, seed);
    const Eigen::MatrixXd J = Eigen::MatrixXd(m.information_matrix());
    const Eigen::MatrixXd S = J.inverse();
    const Eigen::VectorXd mean = J.ldlt().solve(m.information_vector());
    ExactSolver solver;
    auto r = solver.solve(m.information_matrix(), m.information_vector());
    ASSERT_TRUE(r) << r.error().message;
    for (int i = 0; i < 60; ++i) {
      EXPECT_NEAR(r->mean[i], mean[i], 1e-9 * (1 + std::fabs(mean[i])));
      EXPECT_NEAR(r->variance[i], S(i, i), 1e-9 * S(i, i)) << "variable " << i;
    }
    // A second solve with the same pattern reuses the analysis and agrees.
    auto again = solver.solve(m.information_matrix(), m.information_vector());
    ASSERT_TRUE(again);
    EXPECT_NEAR((again->variance - r->variance).cwiseAbs().maxCoeff(), 0.0, 1e-12);
  }
}

TEST(ExactSolver, RefusesAVariableNothingConstrains) {
  GaussianModel m(3);
  m.add_unary(0, 1, 1);
  m.add_linear({0, 1}, {1, -1}, 0, 1);  // x2 is free
  ExactSolver solver;
  auto r = solver.solve(m.information_matrix(), m.information_vector());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("positive definite"), std::string::npos) << r.error().message;
}

TEST(Gabp, ExactOnATreeAndConvergesToTheExactMeansOnAWalkSummableLoop) {
  GaussianModel chain(40);
  for (int i = 0; i < 40; i += 5) chain.add_unary(i, i * 2.0, 1.0);
  for (int i = 0; i + 1 < 40; ++i) chain.add_linear({i, i + 1}, {1, -1}, 0, 0.5);
  chain.add_unary(39, 0, 1e-3);
  ExactSolver solver;
  auto exact = solver.solve(chain.information_matrix(), chain.information_vector());
  ASSERT_TRUE(exact);
  GabpResult bp = solve_gabp(chain.information_matrix(), chain.information_vector(), {.max_iterations = 500, .tolerance = 1e-12, .damping = 0});
  ASSERT_TRUE(bp.converged);
  for (int i = 0; i < 40; ++i) {
    EXPECT_NEAR(bp.marginals.mean[i], exact->mean[i], 1e-6);
    EXPECT_NEAR(bp.marginals.variance[i], exact->variance[i], 1e-6 * exact->variance[i]);  // exact on a tree
  }
  // A 2-D grid of pairwise smoothness factors: loopy and walk-summable.
  GaussianModel loopy(100);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0.5, 2.0);
  for (int r = 0; r < 10; ++r) {
    for (int c = 0; c < 10; ++c) {
      const int i = r * 10 + c;
      if ((r * 7 + c * 3) % 5 == 0) loopy.add_unary(i, u(rng) * 50, 0.2);
      loopy.add_unary(i, 20, 1e-3);
      if (c + 1 < 10) loopy.add_linear({i, i + 1}, {1, -1}, 0, u(rng));
      if (r + 1 < 10) loopy.add_linear({i, i + 10}, {1, -1}, 0, u(rng));
    }
  }
  auto ex = solver.solve(loopy.information_matrix(), loopy.information_vector());
  ASSERT_TRUE(ex);
  GabpResult lb = solve_gabp(loopy.information_matrix(), loopy.information_vector(), {.max_iterations = 2000, .tolerance = 1e-12});
  ASSERT_TRUE(lb.converged) << lb.iterations << " sweeps, last change " << lb.last_change;
  EXPECT_LT((lb.marginals.mean - ex->mean).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(Gabp, FactorGraphFormConvergesToTheExactMeansWhereThePairwiseFormDiverges) {
  // Three-variable factors with near-exact ties, as the junction model has: the pairwise
  // form's message precisions turn negative, the factor form's cannot.
  const int n = 60;
  std::vector<Relation> factors;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0.5, 2.0);
  for (int i = 0; i + 1 < n; ++i) factors.push_back({{i, i + 1}, {1.0, -1.0}, u(rng)});
  for (int i = 0; i + 7 < n; i += 3) factors.push_back({{i, i + 3, i + 7}, {1.0, -0.5, -0.5}, 1e-6});
  Eigen::VectorXd P = Eigen::VectorXd::Zero(n), h = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; i += 4) {
    P[i] = 0.5;
    h[i] = 0.5 * u(rng) * 40;
  }
  GaussianModel m(n);
  for (const auto& f : factors) m.add_linear(f.vars, f.coeffs, 0.0, f.variance);
  for (int i = 0; i < n; ++i) if (P[i] > 0) m.add_unary(i, h[i] / P[i], P[i]);
  ExactSolver solver;
  auto exact = solver.solve(m.information_matrix(), m.information_vector());
  ASSERT_TRUE(exact);
  EXPECT_FALSE(solve_gabp(m.information_matrix(), m.information_vector()).converged);
  GabpResult fb = solve_factor_gabp(n, factors, P, h, {.max_iterations = 5000, .tolerance = 1e-10, .damping = 0});
  ASSERT_TRUE(fb.converged) << fb.iterations << " sweeps, last change " << fb.last_change;
  EXPECT_LT((fb.marginals.mean - exact->mean).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_TRUE((fb.marginals.variance.array() > 0).all());
}

RoadGraph graph_of(const std::string& features) {
  auto g = RoadGraph::parse_geojson(R"({"type": "FeatureCollection", "features": [)" + features + "]}", "test");
  EXPECT_TRUE(g) << g.error().message;
  return *g;
}

std::string seg(const std::string& id, const std::string& from, const std::string& to, int lanes = 1, double len = 200) {
  return R"({"type": "Feature", "properties": {"id": ")" + id + R"(", "from": ")" + from + R"(", "to": ")" + to +
         R"(", "lanes": )" + std::to_string(lanes) + R"(, "length_m": )" + std::to_string(len) +
         R"(}, "geometry": {"type": "LineString", "coordinates": [[4.30, 52.09], [4.301, 52.09]]}})";
}

TEST(RoadModel, ConservesFlowThroughMergesAndSplitsAndAveragesSpeed) {
  // a, b merge into m; m splits into x (2 lanes) and y (1 lane).
  const RoadGraph g = graph_of(seg("a", "1", "3") + "," + seg("b", "2", "3") + "," + seg("m", "3", "4", 3) + "," +
                               seg("x", "4", "5", 2) + "," + seg("y", "4", "6", 1));
  const RoadTopology t = RoadTopology::from_graph(g);
  ASSERT_EQ(t.junctions.size(), 2u);
  RoadEstimator est(t, RoadModelParams{});
  auto u = est.update(UtcTime::from_ms(0), {{t.find("a"), 600, 20, 10.0, 0.5}, {t.find("b"), 300, 20, 14.0, 0.5}});
  ASSERT_TRUE(u) << u.error().message;
  const auto& m = u->segments[static_cast<std::size_t>(t.find("m"))];
  const auto& x = u->segments[static_cast<std::size_t>(t.find("x"))];
  const auto& y = u->segments[static_cast<std::size_t>(t.find("y"))];
  EXPECT_FALSE(m.observed);
  EXPECT_NEAR(m.flow_vph, 900, 3 * m.flow_sd_vph);
  EXPECT_NEAR(m.flow_vph, 900, 60);
  EXPECT_NEAR(x.flow_vph / y.flow_vph, 2.0, 0.1);       // lane shares
  EXPECT_NEAR(x.flow_vph + y.flow_vph, m.flow_vph, 60);
  EXPECT_NEAR(m.speed_mps, 12.0, 1.0);                  // mean of the incoming speeds
  EXPECT_GT(x.flow_sd_vph, m.flow_sd_vph);              // uncertainty grows away from the cameras
  EXPECT_TRUE(u->segments[static_cast<std::size_t>(t.find("a"))].observed);
  // Belief propagation gives the same means when it converges, or says it fell back.
  RoadEstimator bp(t, RoadModelParams{});
  auto ub = bp.update(UtcTime::from_ms(0), {{t.find("a"), 600, 20, 10.0, 0.5}, {t.find("b"), 300, 20, 14.0, 0.5}},
                      SolveMethod::kBeliefPropagation);
  ASSERT_TRUE(ub);
  EXPECT_TRUE(ub->used_bp);  // factor-graph belief propagation converges on the junction model
  for (int s = 0; s < t.size(); ++s) {
    EXPECT_NEAR(ub->segments[static_cast<std::size_t>(s)].flow_vph, u->segments[static_cast<std::size_t>(s)].flow_vph, 0.05);
    EXPECT_NEAR(ub->segments[static_cast<std::size_t>(s)].speed_mps, u->segments[static_cast<std::size_t>(s)].speed_mps, 1e-3);
  }
}

TEST(RoadModel, ASegmentWithoutProfileOrNeighboursTakesTheObservedSegmentsMeanAsItsPrior) {
  // Three observed streets and one no relation ties to them: before any history its best guess
  // is a street like the ones seen (their mean), not the generic 300 veh/h.
  const RoadGraph g = graph_of(seg("a", "1", "2") + "," + seg("b", "3", "4") + "," + seg("c", "5", "6") + "," + seg("far", "7", "8"));
  RoadEstimator est(RoadTopology::from_graph(g), RoadModelParams{});
  const auto& t = est.topology();
  auto u = est.update(UtcTime::from_ms(0), {{t.find("a"), 80, 10, 6.0, 0.3}, {t.find("b"), 120, 10, 8.0, 0.3}, {t.find("c"), 100, 10, 10.0, 0.3}});
  ASSERT_TRUE(u);
  const auto& far = u->segments[static_cast<std::size_t>(t.find("far"))];
  EXPECT_FALSE(far.observed);
  EXPECT_NEAR(far.flow_vph, 100, 1);
  EXPECT_NEAR(far.speed_mps, 8, 0.05);
  EXPECT_NEAR(far.flow_sd_vph, 90, 1);     // the spread's floor: a tenth of the generic prior's sd
  EXPECT_NEAR(far.speed_sd_mps, 2, 0.05);  // the observed speeds' sd
  // With fewer than three windows the generic prior stands.
  RoadEstimator few(RoadTopology::from_graph(g), RoadModelParams{});
  auto v = few.update(UtcTime::from_ms(0), {{t.find("a"), 80, 10, 6.0, 0.3}});
  ASSERT_TRUE(v);
  EXPECT_NEAR(v->segments[static_cast<std::size_t>(t.find("far"))].flow_vph, RoadModelParams{}.prior_flow_vph, 1);
}

TEST(RoadModel, RandomWalkCarriesAnUnobservedWindowAndWidensItsSd) {
  const RoadGraph g = graph_of(seg("a", "1", "2") + "," + seg("b", "2", "3"));
  RoadEstimator est(RoadTopology::from_graph(g), RoadModelParams{});
  const int a = est.topology().find("a");
  auto u1 = est.update(UtcTime::from_ms(0), {{a, 500, 10, 12.0, 0.3}});
  ASSERT_TRUE(u1);
  auto u2 = est.update(UtcTime::from_ms(600'000), {});  // ten minutes later, nothing seen
  ASSERT_TRUE(u2);
  EXPECT_NEAR(u2->segments[static_cast<std::size_t>(a)].flow_vph, 500, 60);  // remembered, pulled weakly to the prior
  EXPECT_GT(u2->segments[static_cast<std::size_t>(a)].flow_sd_vph, 3 * u1->segments[static_cast<std::size_t>(a)].flow_sd_vph);
  EXPECT_FALSE(u2->segments[static_cast<std::size_t>(a)].observed);
}

TEST(RoadModel, FitLearnsSplitRatiosAndProfilesFromHistory) {
  const RoadGraph g = graph_of(seg("m", "1", "2", 1) + "," + seg("x", "2", "3", 1) + "," + seg("y", "2", "4", 1));
  const RoadTopology t = RoadTopology::from_graph(g);
  std::vector<HistoryPoint> h;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 10);
  for (int w = 0; w < 96 * 3; ++w) {
    const UtcTime at = UtcTime::from_ms(int64_t{w} * 900'000);
    const double inflow = 400 + 300 * std::sin(w * 2 * M_PI / 96);
    h.push_back({t.find("m"), at, inflow + noise(rng), 10.0});
    h.push_back({t.find("x"), at, 0.7 * inflow + noise(rng), 10.0});
    h.push_back({t.find("y"), at, 0.3 * inflow + noise(rng), 10.0});
  }
  FitReport rep;
  const RoadModelParams p = fit_road_model(t, h, {}, std::chrono::minutes(15), &rep);
  EXPECT_EQ(rep.split_ratios, 2);
  EXPECT_NEAR(p.split.at(t.find("x")), 0.7, 0.02);  // not the lanes' 0.5
  EXPECT_NEAR(p.split.at(t.find("y")), 0.3, 0.02);
  ASSERT_TRUE(p.flow_profile.count(t.find("m")));
  const Profile& pm = p.flow_profile.at(t.find("m"));
  EXPECT_NEAR(pm.mean[24], 700, 30);  // 06:00 UTC, the sine's peak
  EXPECT_EQ(pm.n[24], 3);
}

// METR-LA: the first four days train, the fifth tests (the held-back later days are not here).
struct Metr {
  SensorGraph g;
  Eigen::MatrixXd train, test;
};

Metr load_metr(long train_rows, long test_rows) {
  Metr m;
  const auto dir = test::shared_data("traffic/metr-la");
  std::ifstream speeds(dir / "los_speed_train.csv");
  std::string line;
  std::getline(speeds, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(speeds, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  const int n = static_cast<int>(rows[0].size());
  m.g.n = n;
  m.train.resize(train_rows, n);
  m.test.resize(test_rows, n);
  for (long t = 0; t < train_rows; ++t) for (int i = 0; i < n; ++i) m.train(t, i) = rows[static_cast<std::size_t>(t)][static_cast<std::size_t>(i)];
  for (long t = 0; t < test_rows; ++t) for (int i = 0; i < n; ++i) m.test(t, i) = rows[rows.size() - static_cast<std::size_t>(test_rows) + static_cast<std::size_t>(t)][static_cast<std::size_t>(i)];
  std::ifstream adj(dir / "los_adj.csv");
  for (int i = 0; std::getline(adj, line); ++i) {
    std::stringstream ss(line);
    std::string cell;
    for (int j = 0; std::getline(ss, cell, ','); ++j) {
      const double a = std::stod(cell);
      if (a > 0 && i != j) m.g.edges.push_back({i, j, a});
    }
  }
  std::ifstream loc(dir / "graph_sensor_locations.csv");
  std::getline(loc, line);
  while (std::getline(loc, line)) {
    std::stringstream ss(line);
    std::string idx, id, lat, lon;
    std::getline(ss, idx, ',');
    std::getline(ss, id, ',');
    std::getline(ss, lat, ',');
    std::getline(ss, lon, ',');
    m.g.position_m.emplace_back(std::stod(lon) * 111'320 * std::cos(34.1 * M_PI / 180), std::stod(lat) * 110'574);
  }
  return m;
}

TEST(Backtest, OnMetrLaLivemapBeatsInverseDistanceAndTheSeedOnHiddenSensors) {
  const Metr m = load_metr(1152, 288);
  ASSERT_EQ(m.g.n, 207);
  std::vector<int> hidden;
  std::mt19937 rng(11);
  std::vector<int> all(207);
  std::iota(all.begin(), all.end(), 0);
  std::shuffle(all.begin(), all.end(), rng);
  hidden.assign(all.begin(), all.begin() + 62);  // 30 %
  const BacktestResult r = run_backtest(m.g, m.train, m.test, hidden, BacktestOptions{});  // the CLI's defaults
  EXPECT_EQ(r.livemap.n, 62L * 288);
  EXPECT_LT(r.livemap.mae, 0.85 * r.idw.mae) << "livemap " << r.livemap.mae << ", idw " << r.idw.mae;
  EXPECT_LT(r.livemap.mae, r.seed.mae);
  EXPECT_LT(r.idw.mae, r.nearest.mae);
  EXPECT_GT(r.livemap.mae, 1.0);  // a real error, not a leak of the held-out values
}

TEST(Backtest, HeldOutValuesNeverReachTheModel) {
  // Replacing every held-out value of the training and test data with garbage must leave
  // livemap's predictions unchanged.
  const Metr m = load_metr(300, 60);
  const std::vector<int> hidden{3, 50, 100, 150};
  BacktestOptions o;
  o.cv_max_steps = 72;
  o.cv_folds = 3;
  const BacktestResult a = run_backtest(m.g, m.train, m.test, hidden, o);
  Eigen::MatrixXd train = m.train, test = m.test;
  for (int h : hidden) {
    train.col(h).setConstant(1000);
    test.col(h).setConstant(1000);
  }
  const BacktestResult b = run_backtest(m.g, train, test, hidden, o);
  EXPECT_LT((a.predictions - b.predictions).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT(b.livemap.mae, 900);  // scored against the garbage: it was never seen
}

}  // namespace
}  // namespace livemap::hub::infer
