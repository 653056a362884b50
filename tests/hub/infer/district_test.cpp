// hub/infer partition and district: the Schur-complement split equals the single solve on
// random systems; districts of a city grid, exchanging only their separators, give every
// segment the flow and speed (means and variances) of one estimator over the whole city,
// window after window; a stand-in for a silent district continues from its evidence with
// growing uncertainty; bad district graphs are refused by name.
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "hub/infer/district.hpp"
#include "hub/infer/partition.hpp"
#include "tests/support/grid.hpp"

namespace livemap::hub::infer {
namespace {

TEST(Partition, TwoPartsGiveTheSingleSolveMeansAndVariances) {
  // A chain of 30 variables with loops; part A holds factors on 0..16, part B on 14..29:
  // 14..16 are touched by both.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.3, 2.0);
  const int n = 30;
  GaussianModel whole(n), a(n), b(n);
  for (int i = 0; i < n; ++i) {
    const double m = u(rng) * 10, p = 0.1 * u(rng);
    whole.add_unary(i, m, p);
    (i < 15 ? a : b).add_unary(i, m, p);
  }
  for (int i = 0; i + 2 < n; ++i) {
    const double v = u(rng);
    whole.add_linear({i, i + 1, i + 2}, {1.0, -0.6, -0.4}, 0.0, v);
    (i + 2 <= 16 ? a : b).add_linear({i, i + 1, i + 2}, {1.0, -0.6, -0.4}, 0.0, v);
  }
  // Which part's factors touch each variable.
  std::vector<int> touch_a(n, 0), touch_b(n, 0);
  for (int i = 0; i < n; ++i) (i < 15 ? touch_a : touch_b)[i] = 1;
  for (int i = 0; i + 2 < n; ++i) {
    for (int k = 0; k < 3; ++k) (i + 2 <= 16 ? touch_a : touch_b)[i + k] = 1;
  }
  auto roles = [&](const std::vector<int>& mine, const std::vector<int>& other) {
    std::vector<VarRole> r(n, VarRole::kUnused);
    std::vector<std::string> k(n);
    for (int i = 0; i < n; ++i) {
      if (!mine[i]) continue;
      r[i] = other[i] ? VarRole::kSeparator : VarRole::kInterior;
      if (other[i]) k[i] = "v" + std::to_string(i);
    }
    return std::pair{r, k};
  };
  auto [ra, ka] = roles(touch_a, touch_b);
  auto [rb, kb] = roles(touch_b, touch_a);
  PartSolver pa, pb;
  auto ma = pa.eliminate(a.information_matrix(), a.information_vector(), ra, ka);
  auto mb = pb.eliminate(b.information_matrix(), b.information_vector(), rb, kb);
  ASSERT_TRUE(ma) << ma.error().message;
  ASSERT_TRUE(mb) << mb.error().message;
  EXPECT_GE(pa.separator_size(), 2);
  SeparatorSystem sys;
  sys.add(*ma);
  sys.add(*mb);
  ASSERT_TRUE(sys.solve());
  auto ba = sys.belief(ma->keys), bb = sys.belief(mb->keys);
  ASSERT_TRUE(ba && bb);
  auto xa = pa.complete(*ba), xb = pb.complete(*bb);
  ASSERT_TRUE(xa && xb);
  const Eigen::MatrixXd J(whole.information_matrix());
  const Eigen::MatrixXd cov = J.inverse();
  const Eigen::VectorXd mean = J.ldlt().solve(whole.information_vector());
  for (int i = 0; i < n; ++i) {
    const Marginals& x = touch_a[i] ? *xa : *xb;
    EXPECT_NEAR(x.mean[i], mean[i], 1e-9 * (1 + std::fabs(mean[i]))) << i;
    EXPECT_NEAR(x.variance[i], cov(i, i), 1e-9 * cov(i, i)) << i;
  }
  // A belief missing a key the part needs is an error, not a silent zero.
  SeparatorBelief partial = *ba;
  partial.keys.back() = "unknown";
  EXPECT_FALSE(pa.complete(partial));
}

struct City {
  RoadGraph graph;
  std::vector<std::string> districts;
  std::vector<DistrictEstimator> parts;
  std::vector<RoadGraph> part_graphs;
};

City make_city(int segments, int districts) {
  City c;
  auto g = RoadGraph::parse_geojson(test::grid_geojson(segments, districts), "grid");
  if (!g) throw std::runtime_error(g.error().message);
  c.graph = std::move(*g);
  c.districts = c.graph.districts();
  for (const std::string& d : c.districts) {
    auto dg = c.graph.district_graph(d);
    if (!dg) throw std::runtime_error(dg.error().message);
    auto est = DistrictEstimator::create(*dg, d, RoadModelParams{});
    if (!est) throw std::runtime_error(est.error().message);
    c.parts.push_back(std::move(*est));
    c.part_graphs.push_back(std::move(*dg));
  }
  return c;
}

// One federated window: sums → prior, eliminate, the separator solved, complete. Parts
// listed in `skip_measurements` get none (a stand-in has none).
std::map<std::string, SegmentEstimate> federated_window(City& c, UtcTime t, const std::map<std::string, SegmentMeasurement>& by_id) {
  std::vector<std::vector<SegmentMeasurement>> local(c.parts.size());
  MeasurementSums total;
  for (std::size_t p = 0; p < c.parts.size(); ++p) {
    for (const auto& [id, m] : by_id) {
      const int s = c.parts[p].topology().find(id);
      if (s < 0) continue;
      SegmentMeasurement lm = m;
      lm.segment = s;
      local[p].push_back(lm);
    }
    total += c.parts[p].sums(local[p]);
  }
  const WindowPrior prior = window_prior(RoadModelParams{}, total);
  SeparatorSystem flow, speed;
  std::vector<DistrictSchur> msgs;
  for (std::size_t p = 0; p < c.parts.size(); ++p) {
    auto m = c.parts[p].eliminate(t, local[p], prior);
    if (!m) throw std::runtime_error(m.error().message);
    flow.add(m->flow);
    speed.add(m->speed);
    msgs.push_back(std::move(*m));
  }
  if (!flow.solve() || !speed.solve()) throw std::runtime_error("separator not solved");
  std::map<std::string, SegmentEstimate> out;
  for (std::size_t p = 0; p < c.parts.size(); ++p) {
    auto u = c.parts[p].complete(*flow.belief(msgs[p].flow.keys), *speed.belief(msgs[p].speed.keys));
    if (!u) throw std::runtime_error(u.error().message);
    for (int s = 0; s < c.parts[p].topology().size(); ++s) {
      if (c.parts[p].owns(s)) out[c.parts[p].topology().ids[static_cast<std::size_t>(s)]] = u->segments[static_cast<std::size_t>(s)];
    }
  }
  return out;
}

std::map<std::string, SegmentMeasurement> random_measurements(const RoadGraph& g, std::mt19937& rng, double share) {
  std::uniform_real_distribution<double> u(0, 1);
  std::map<std::string, SegmentMeasurement> out;
  for (const RoadSegment& s : g.segments()) {
    if (u(rng) > share) continue;
    SegmentMeasurement m;
    m.flow_vph = 100 + 700 * u(rng);
    m.flow_sd_vph = 20 + 60 * u(rng);
    if (u(rng) < 0.8) m.speed_mps = 4 + 10 * u(rng);
    m.speed_sd_mps = 0.5 + u(rng);
    out[s.id] = m;
  }
  return out;
}

void expect_equal_to_single(const std::map<std::string, SegmentEstimate>& fed, const RoadUpdate& single, const RoadTopology& topo,
                            double* worst_rel = nullptr) {
  ASSERT_EQ(static_cast<int>(fed.size()), topo.size());
  double worst = 0;
  for (int s = 0; s < topo.size(); ++s) {
    const SegmentEstimate& a = fed.at(topo.ids[static_cast<std::size_t>(s)]);
    const SegmentEstimate& b = single.segments[static_cast<std::size_t>(s)];
    auto rel = [](double x, double y) { return std::fabs(x - y) / std::max(1e-9, std::fabs(y)); };
    worst = std::max({worst, rel(a.flow_vph, b.flow_vph), rel(a.speed_mps, b.speed_mps), rel(a.flow_sd_vph, b.flow_sd_vph),
                      rel(a.speed_sd_mps, b.speed_sd_mps)});
    EXPECT_EQ(a.observed, b.observed) << topo.ids[static_cast<std::size_t>(s)];
  }
  EXPECT_LT(worst, 1e-6);
  if (worst_rel) *worst_rel = worst;
}

TEST(District, ThreeDistrictsOfAGridEqualOneEstimatorOverTheCityWindowAfterWindow) {
  City c = make_city(2000, 3);
  ASSERT_EQ(c.districts.size(), 3u);
  for (const DistrictEstimator& d : c.parts) {
    EXPECT_GT(d.separator_count(), 10) << d.district();
    EXPECT_LT(d.separator_count(), d.owned_count() / 5) << d.district();
    std::printf("%s: %d segments, %d separators\n", d.district().c_str(), d.owned_count(), d.separator_count());
  }
  int owned = 0;
  for (const DistrictEstimator& d : c.parts) owned += d.owned_count();
  const RoadTopology topo = RoadTopology::from_graph(c.graph);
  EXPECT_EQ(owned, topo.size());
  RoadEstimator single(topo, RoadModelParams{});
  std::mt19937 rng(11);
  UtcTime t = UtcTime::from_ns(int64_t{1'790'000'000} * 1'000'000'000);
  for (int w = 0; w < 4; ++w, t = t + std::chrono::minutes(1)) {
    const auto meas = random_measurements(c.graph, rng, 0.15);
    std::vector<SegmentMeasurement> all;
    for (auto [id, m] : meas) {
      m.segment = topo.find(id);
      all.push_back(m);
    }
    auto s = single.update(t, all);
    ASSERT_TRUE(s) << s.error().message;
    const auto fed = federated_window(c, t, meas);
    SCOPED_TRACE("window " + std::to_string(w));
    expect_equal_to_single(fed, *s, topo);
  }
}

TEST(District, AStandInContinuesASilentDistrictWithGrowingUncertaintyAndEqualsTheCityWithoutItsCameras) {
  City c = make_city(1200, 3);
  const RoadTopology topo = RoadTopology::from_graph(c.graph);
  RoadEstimator single(topo, RoadModelParams{});
  std::mt19937 rng(5);
  UtcTime t = UtcTime::from_ns(int64_t{1'790'000'000} * 1'000'000'000);
  auto run = [&](const std::map<std::string, SegmentMeasurement>& meas) {
    std::vector<SegmentMeasurement> all;
    for (auto [id, m] : meas) {
      m.segment = topo.find(id);
      all.push_back(m);
    }
    auto s = single.update(t, all);
    if (!s) throw std::runtime_error(s.error().message);
    auto fed = federated_window(c, t, meas);
    expect_equal_to_single(fed, *s, topo);
    t = t + std::chrono::minutes(1);
    return fed;
  };
  for (int w = 0; w < 2; ++w) run(random_measurements(c.graph, rng, 0.2));
  // d1 goes silent: its last evidence passes to a stand-in built from the city's graph, and
  // its cameras' windows stop arriving.
  const DistrictEvidence last = c.parts[1].evidence();
  auto stand_in = DistrictEstimator::create(c.part_graphs[1], "d1", RoadModelParams{});
  ASSERT_TRUE(stand_in);
  stand_in->restore(last, t - std::chrono::minutes(1));
  c.parts[1] = std::move(*stand_in);
  std::vector<double> sd_of_silent;
  for (int w = 0; w < 4; ++w) {
    auto meas = random_measurements(c.graph, rng, 0.2);
    for (auto it = meas.begin(); it != meas.end();) {
      const RoadSegment* seg = c.graph.find(it->first);
      it = seg->district == "d1" ? meas.erase(it) : std::next(it);
    }
    const auto fed = run(meas);
    double sum = 0;
    int k = 0;
    for (const RoadSegment& s : c.graph.segments()) {
      if (s.district == "d1") sum += fed.at(s.id).flow_sd_vph, ++k;
    }
    sd_of_silent.push_back(sum / k);
  }
  for (std::size_t i = 1; i < sd_of_silent.size(); ++i) EXPECT_GT(sd_of_silent[i], sd_of_silent[i - 1]) << i;
}

TEST(District, GraphsWithoutDistrictsOrAnEmptyDistrictAreRefusedByName) {
  auto plain = RoadGraph::parse_geojson(test::grid_geojson(40), "grid");
  ASSERT_TRUE(plain);
  EXPECT_TRUE(plain->districts().empty());
  auto none = DistrictEstimator::create(*plain, "d0", RoadModelParams{});
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("names no district"), std::string::npos) << none.error().message;
  auto split = RoadGraph::parse_geojson(test::grid_geojson(40, 2), "grid");
  ASSERT_TRUE(split);
  EXPECT_FALSE(split->district_graph("d7"));
  auto d0 = split->district_graph("d0");
  ASSERT_TRUE(d0);
  auto wrong = DistrictEstimator::create(*d0, "d7", RoadModelParams{});
  ASSERT_FALSE(wrong);
  EXPECT_NE(wrong.error().message.find("owns no segment"), std::string::npos) << wrong.error().message;
}

}  // namespace
}  // namespace livemap::hub::infer
