#include "hub/infer/backtest.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>

#include <fmt/format.h>

#include "hub/infer/robust.hpp"

namespace livemap::hub::infer {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

constexpr std::size_t kDistanceNeighbours = 8;

// One weight per unordered pair: the strongest affinity or the shortest distance of either
// direction. Road distances between all pairs would make J dense: each sensor keeps its
// kDistanceNeighbours nearest by road (the union over both ends), as a road graph would.
std::map<std::pair<int, int>, double> undirected(const SensorGraph& g) {
  std::vector<bool> keep(g.edges.size(), true);
  if (g.kind == SensorGraph::Kind::kDistance) {
    std::vector<std::vector<std::pair<double, std::size_t>>> by_node(static_cast<std::size_t>(g.n));
    for (std::size_t k = 0; k < g.edges.size(); ++k) {
      const SensorEdge& e = g.edges[k];
      if (e.from == e.to || !std::isfinite(e.value)) continue;
      by_node[static_cast<std::size_t>(e.from)].emplace_back(e.value, k);
      by_node[static_cast<std::size_t>(e.to)].emplace_back(e.value, k);
    }
    std::fill(keep.begin(), keep.end(), false);
    for (auto& list : by_node) {
      const std::size_t m = std::min(list.size(), kDistanceNeighbours);
      std::partial_sort(list.begin(), list.begin() + static_cast<std::ptrdiff_t>(m), list.end());
      for (std::size_t k = 0; k < m; ++k) keep[list[k].second] = true;
    }
  }
  std::map<std::pair<int, int>, double> pairs;
  for (std::size_t k = 0; k < g.edges.size(); ++k) {
    const SensorEdge& e = g.edges[k];
    if (!keep[k] || e.from == e.to || !std::isfinite(e.value)) continue;
    const auto key = std::minmax(e.from, e.to);
    auto [it, inserted] = pairs.emplace(key, e.value);
    if (!inserted) it->second = g.kind == SensorGraph::Kind::kAffinity ? std::max(it->second, e.value) : std::min(it->second, e.value);
  }
  return pairs;
}

double edge_weight(const SensorGraph& g, double value, double kernel) {
  if (g.kind == SensorGraph::Kind::kAffinity) return value > 0 ? std::pow(std::min(value, 1.0), kernel) : 0.0;
  const double r = value / kernel;
  return std::exp(-r * r);
}

double row_mean(const Eigen::MatrixXd& m, int t, const std::vector<bool>& visible) {
  double s = 0;
  int n = 0;
  for (int i = 0; i < m.cols(); ++i) {
    if (visible[static_cast<std::size_t>(i)] && std::isfinite(m(t, i))) {
      s += m(t, i);
      ++n;
    }
  }
  return n ? s / n : kNaN;
}

}  // namespace

std::string SensorModelParams::describe(SensorGraph::Kind kind) const {
  return fmt::format("{} {:g}, learned correlation power {:g}, edge ×{:g}, {} background ×{:g}, random walk {}; measurement sd {:.3g}, step sd {:.3g}",
                     kind == SensorGraph::Kind::kAffinity ? "affinity power β" : "distance kernel ℓ (m)", kernel, correlation_power, edge_scale,
                     spatial_background ? "inverse-distance" : "network-mean", background_scale, temporal ? fmt::format("×{:g}", q_scale) : std::string("off"), std::sqrt(obs_var),
                     std::sqrt(q_var));
}

double EdgeCorrelation::at(double value, double distance_m) const {
  if (median.empty()) return 1;
  const std::size_t a = static_cast<std::size_t>(std::lower_bound(value_bins.begin(), value_bins.end() - 1, value) - value_bins.begin());
  const std::size_t d = static_cast<std::size_t>(std::lower_bound(distance_bins.begin(), distance_bins.end() - 1, distance_m) - distance_bins.begin());
  const double c = median[a * distance_bins.size() + d];
  return std::isfinite(c) ? c : 0.0;
}

EdgeCorrelation learn_edge_correlation(const SensorGraph& g, const Eigen::MatrixXd& x, const std::vector<int>& observed) {
  EdgeCorrelation ec;
  std::vector<bool> vis(static_cast<std::size_t>(g.n), false);
  for (int i : observed) vis[static_cast<std::size_t>(i)] = true;
  struct Pair {
    double value, distance, corr;
  };
  std::vector<Pair> pairs;
  const bool has_pos = g.position_m.size() == static_cast<std::size_t>(g.n);
  for (const auto& [key, value] : undirected(g)) {
    const auto [i, j] = key;
    if (!vis[static_cast<std::size_t>(i)] || !vis[static_cast<std::size_t>(j)]) continue;
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    long n = 0;
    for (long t = 0; t < x.rows(); ++t) {
      const double a = x(t, i), b = x(t, j);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      sx += a; sy += b; sxx += a * a; syy += b * b; sxy += a * b;
      ++n;
    }
    if (n < 10) continue;
    const double vx = sxx - sx * sx / n, vy = syy - sy * sy / n;
    if (!(vx > 0) || !(vy > 0)) continue;
    const double dist = has_pos ? (g.position_m[static_cast<std::size_t>(i)] - g.position_m[static_cast<std::size_t>(j)]).norm() : 0.0;
    pairs.push_back({value, dist, (sxy - sx * sy / n) / std::sqrt(vx * vy)});
  }
  if (pairs.size() < 20) return ec;
  // Value bins at the quintiles of the observed pairs' values; distance bins fixed.
  std::vector<double> values;
  for (const auto& p : pairs) values.push_back(p.value);
  std::sort(values.begin(), values.end());
  for (int q = 1; q < 5; ++q) ec.value_bins.push_back(values[values.size() * static_cast<std::size_t>(q) / 5]);
  ec.value_bins.push_back(std::numeric_limits<double>::infinity());
  ec.distance_bins = has_pos ? std::vector<double>{30, 100, 300, 1000, 3000, std::numeric_limits<double>::infinity()}
                             : std::vector<double>{std::numeric_limits<double>::infinity()};
  std::vector<std::vector<double>> cells(ec.value_bins.size() * ec.distance_bins.size());
  std::vector<std::vector<double>> by_value(ec.value_bins.size());
  for (const auto& p : pairs) {
    const std::size_t a = static_cast<std::size_t>(std::lower_bound(ec.value_bins.begin(), ec.value_bins.end() - 1, p.value) - ec.value_bins.begin());
    const std::size_t d = static_cast<std::size_t>(std::lower_bound(ec.distance_bins.begin(), ec.distance_bins.end() - 1, p.distance) - ec.distance_bins.begin());
    cells[a * ec.distance_bins.size() + d].push_back(p.corr);
    by_value[a].push_back(p.corr);
  }
  ec.median.resize(cells.size());
  for (std::size_t a = 0; a < ec.value_bins.size(); ++a) {
    for (std::size_t d = 0; d < ec.distance_bins.size(); ++d) {
      const auto& c = cells[a * ec.distance_bins.size() + d];
      // Too few pairs in a cell: the value bin's median over all distances.
      ec.median[a * ec.distance_bins.size() + d] = c.size() >= 3 ? median(c) : median(by_value[a]);
    }
  }
  return ec;
}

std::vector<Relation> sensor_relations(const SensorGraph& g, const SensorModelParams& p) {
  // Weights are scaled to a mean of one over the edges, so the kernel shapes which edges
  // matter and edge_scale alone sets how strongly they bind.
  const auto pairs = undirected(g);
  std::vector<std::pair<std::pair<int, int>, double>> kept;
  double sum = 0;
  const bool has_pos = g.position_m.size() == static_cast<std::size_t>(g.n);
  for (const auto& [key, value] : pairs) {
    double w = edge_weight(g, value, p.kernel);
    if (p.correlation_power > 0 && !p.correlation.empty()) {
      const double dist = has_pos ? (g.position_m[static_cast<std::size_t>(key.first)] - g.position_m[static_cast<std::size_t>(key.second)]).norm() : 0.0;
      w *= std::pow(std::max(0.0, p.correlation.at(value, dist)), p.correlation_power);
    }
    if (!(w > 1e-10)) continue;
    kept.emplace_back(key, w);
    sum += w;
  }
  std::vector<Relation> out;
  const double mean = kept.empty() ? 1.0 : sum / static_cast<double>(kept.size());
  for (const auto& [key, w] : kept) out.push_back({{key.first, key.second}, {1.0, -1.0}, p.edge_var * p.edge_scale * mean / w});
  return out;
}

std::vector<Relation> seed_sensor_relations(const SensorGraph& g, SensorQuantity q) {
  // In-neighbours: every edge for an adjacency; road distances up to 400 m (not zero: lanes at one
  // stop line are side by side, not upstream of each other) for distances.
  std::vector<std::vector<int>> in(static_cast<std::size_t>(g.n));
  std::vector<int> outdeg(static_cast<std::size_t>(g.n), 0);
  for (const SensorEdge& e : g.edges) {
    if (e.from == e.to) continue;
    const bool keep = g.kind == SensorGraph::Kind::kAffinity ? e.value > 0 : (e.value > 0 && e.value <= 400);
    if (!keep) continue;
    in[static_cast<std::size_t>(e.to)].push_back(e.from);
    ++outdeg[static_cast<std::size_t>(e.from)];
  }
  std::vector<Relation> out;
  for (int i = 0; i < g.n; ++i) {
    const auto& I = in[static_cast<std::size_t>(i)];
    if (I.empty()) continue;
    Relation r;
    r.vars.push_back(i);
    r.coeffs.push_back(1.0);
    for (int j : I) {
      r.vars.push_back(j);
      r.coeffs.push_back(q == SensorQuantity::kSpeed ? -1.0 / static_cast<double>(I.size())
                                                     : -1.0 / static_cast<double>(outdeg[static_cast<std::size_t>(j)]));
    }
    r.variance = 1.0;
    out.push_back(std::move(r));
  }
  return out;
}

SensorModelParams estimate_sensor_variances(const SensorGraph& g, const Eigen::MatrixXd& x, const std::vector<int>& observed) {
  SensorModelParams p;
  std::vector<double> qs, rs, bg;
  const long T = x.rows();
  for (int i : observed) {
    double s1 = 0, s2 = 0;
    long n1 = 0, n2 = 0;
    for (long t = 2; t < T; ++t) {
      if (std::isfinite(x(t, i)) && std::isfinite(x(t - 1, i))) { s1 += std::pow(x(t, i) - x(t - 1, i), 2); ++n1; }
      if (std::isfinite(x(t, i)) && std::isfinite(x(t - 2, i))) { s2 += std::pow(x(t, i) - x(t - 2, i), 2); ++n2; }
    }
    if (n1 < 10 || n2 < 10) continue;
    const double v1 = s1 / n1, v2 = s2 / n2;
    // Local level: var(Δ₁) = 2r + q, var(Δ₂) = 2r + 2q.
    qs.push_back(std::max(v2 - v1, 0.05 * v1));
    rs.push_back(std::max((2 * v1 - v2) / 2, 0.05 * v1));
  }
  std::vector<bool> vis(static_cast<std::size_t>(x.cols()), false);
  for (int i : observed) vis[static_cast<std::size_t>(i)] = true;
  for (long t = 0; t < T; ++t) {
    const double m = row_mean(x, static_cast<int>(t), vis);
    double s = 0;
    int n = 0;
    for (int i : observed) if (std::isfinite(x(t, i))) { s += std::pow(x(t, i) - m, 2); ++n; }
    if (n > 1) bg.push_back(s / (n - 1));
  }
  std::vector<double> ev;
  for (const auto& [key, value] : undirected(g)) {
    if (!vis[static_cast<std::size_t>(key.first)] || !vis[static_cast<std::size_t>(key.second)]) continue;
    const double w = edge_weight(g, value, g.kind == SensorGraph::Kind::kAffinity ? 1.0 : 1000.0);
    if (!(w > 1e-10)) continue;
    double s = 0;
    long n = 0;
    for (long t = 0; t < T; ++t) {
      if (std::isfinite(x(t, key.first)) && std::isfinite(x(t, key.second))) { s += std::pow(x(t, key.first) - x(t, key.second), 2); ++n; }
    }
    if (n) ev.push_back(w * s / n);
  }
  auto pick = [](const std::vector<double>& v, double fallback) { const double m = median(v); return std::isfinite(m) && m > 0 ? m : fallback; };
  p.q_var = pick(qs, 1.0);
  p.obs_var = pick(rs, 1.0);
  p.background_var = pick(bg, 1.0);
  p.edge_var = pick(ev, p.background_var);
  return p;
}

namespace {

// Runs a filter over the steps of x: the visible sensors' values are the observations (variance
// obs_var), every node's background is the visible sensors' mean at that step, or the
// `spatial` prediction where it has one; returns every node's posterior mean per step.
Eigen::MatrixXd run_filter(GraphFilter& filter, const Eigen::MatrixXd& x, const std::vector<bool>& visible, double obs_var,
                           double background_var, const Eigen::MatrixXd* spatial) {
  const int n = filter.size();
  Eigen::MatrixXd out = Eigen::MatrixXd::Constant(x.rows(), n, kNaN);
  std::vector<double> bm(static_cast<std::size_t>(n)), bv(static_cast<std::size_t>(n), background_var);
  std::vector<Observation> obs;
  double level = kNaN;
  for (long t = 0; t < x.rows(); ++t) {
    const double m = row_mean(x, static_cast<int>(t), visible);
    if (std::isfinite(m)) level = m;
    if (!std::isfinite(level)) continue;
    for (int i = 0; i < n; ++i) {
      const double b = spatial ? (*spatial)(t, i) : kNaN;
      bm[static_cast<std::size_t>(i)] = std::isfinite(b) ? b : level;
    }
    obs.clear();
    for (int i = 0; i < n; ++i) {
      if (visible[static_cast<std::size_t>(i)] && std::isfinite(x(t, i))) obs.push_back({i, x(t, i), obs_var});
    }
    auto st = filter.step(1.0, obs, bm, bv);
    if (st) out.row(t) = st->state.mean.transpose();
  }
  return out;
}

}  // namespace

Eigen::MatrixXd predict_sensors(const SensorGraph& g, const SensorModelParams& p, const Eigen::MatrixXd& x, const std::vector<bool>& visible) {
  GraphFilter filter(g.n, sensor_relations(g, p), p.temporal ? p.q_var * p.q_scale : std::numeric_limits<double>::infinity());
  // The spatial background is inverse-distance weighting (power 2) of the visible sensors.
  const bool spatial = p.spatial_background && g.position_m.size() == static_cast<std::size_t>(g.n);
  const Eigen::MatrixXd idw = spatial ? predict_idw(g, x, visible, 2.0) : Eigen::MatrixXd();
  return run_filter(filter, x, visible, p.obs_var, p.background_var * p.background_scale, spatial ? &idw : nullptr);
}

Eigen::MatrixXd predict_seed(const SensorGraph& g, SensorQuantity q, const Eigen::MatrixXd& x, const std::vector<bool>& visible) {
  GraphFilter filter(g.n, seed_sensor_relations(g, q), std::numeric_limits<double>::infinity());
  // Observed sensors nearly clamped; nodes the relations leave unconstrained fall back to the
  // observed mean (an almost flat prior).
  return run_filter(filter, x, visible, 1e-2, 1e8, nullptr);
}

Eigen::MatrixXd predict_idw(const SensorGraph& g, const Eigen::MatrixXd& x, const std::vector<bool>& visible, double power) {
  Eigen::MatrixXd out = Eigen::MatrixXd::Constant(x.rows(), g.n, kNaN);
  if (g.position_m.size() != static_cast<std::size_t>(g.n)) return out;
  for (int i = 0; i < g.n; ++i) {
    std::vector<std::pair<int, double>> w;
    for (int j = 0; j < g.n; ++j) {
      if (j == i || !visible[static_cast<std::size_t>(j)]) continue;
      const double d = std::max(1.0, (g.position_m[static_cast<std::size_t>(i)] - g.position_m[static_cast<std::size_t>(j)]).norm());
      w.emplace_back(j, std::pow(d, -power));
    }
    for (long t = 0; t < x.rows(); ++t) {
      double s = 0, sw = 0;
      for (auto [j, wj] : w) if (std::isfinite(x(t, j))) { s += wj * x(t, j); sw += wj; }
      if (sw > 0) out(t, i) = s / sw;
    }
  }
  return out;
}

Eigen::MatrixXd predict_nearest(const SensorGraph& g, const Eigen::MatrixXd& x, const std::vector<bool>& visible) {
  Eigen::MatrixXd out = Eigen::MatrixXd::Constant(x.rows(), g.n, kNaN);
  if (g.position_m.size() != static_cast<std::size_t>(g.n)) return out;
  for (int i = 0; i < g.n; ++i) {
    std::vector<std::pair<double, int>> order;
    for (int j = 0; j < g.n; ++j) {
      if (j != i && visible[static_cast<std::size_t>(j)]) {
        order.emplace_back((g.position_m[static_cast<std::size_t>(i)] - g.position_m[static_cast<std::size_t>(j)]).norm(), j);
      }
    }
    std::sort(order.begin(), order.end());
    for (long t = 0; t < x.rows(); ++t) {
      for (auto [d, j] : order) {
        if (std::isfinite(x(t, j))) { out(t, i) = x(t, j); break; }
      }
    }
  }
  return out;
}

Scores score(const Eigen::MatrixXd& truth, const Eigen::MatrixXd& pred, const std::vector<int>& cols, double mape_min_value) {
  Scores s;
  double ae = 0, se = 0, pe = 0;
  for (int c : cols) {
    for (long t = 0; t < truth.rows(); ++t) {
      const double y = truth(t, c), p = pred(t, c);
      if (!std::isfinite(y) || !std::isfinite(p)) continue;
      ae += std::fabs(p - y);
      se += (p - y) * (p - y);
      ++s.n;
      if (std::fabs(y) >= mape_min_value) {
        pe += std::fabs(p - y) / std::fabs(y);
        ++s.n_mape;
      }
    }
  }
  if (s.n) {
    s.mae = ae / s.n;
    s.rmse = std::sqrt(se / s.n);
  }
  if (s.n_mape) s.mape = 100.0 * pe / s.n_mape;
  return s;
}

BacktestResult run_backtest(const SensorGraph& g, const Eigen::MatrixXd& train, const Eigen::MatrixXd& test,
                            const std::vector<int>& held_out, const BacktestOptions& o) {
  BacktestResult r;
  std::vector<bool> visible(static_cast<std::size_t>(g.n), true);
  for (int h : held_out) visible[static_cast<std::size_t>(h)] = false;
  std::vector<int> observed;
  for (int i = 0; i < g.n; ++i) if (visible[static_cast<std::size_t>(i)]) observed.push_back(i);

  // Fit on the training data of the observed sensors only: held-out columns are never read.
  Eigen::MatrixXd fit = train;
  for (int h : held_out) fit.col(h).setConstant(kNaN);
  SensorModelParams p = estimate_sensor_variances(g, fit, observed);
  p.correlation = learn_edge_correlation(g, fit, observed);
  p.kernel = g.kind == SensorGraph::Kind::kAffinity ? 2.0 : 300.0;
  // Cross-validation steps: blocks spread evenly over the whole training period, so every
  // day and hour it holds weighs in (the last day alone is a poor sample of conditions).
  std::vector<Eigen::MatrixXd> cv_blocks;
  {
    const long block = std::min<long>(36, fit.rows());
    const long nblocks = std::max<long>(1, std::min<long>(fit.rows() / block, o.cv_max_steps / block));
    for (long b = 0; b < nblocks; ++b) {
      const long start = nblocks == 1 ? fit.rows() - block : b * (fit.rows() - block) / (nblocks - 1);
      cv_blocks.push_back(fit.middleRows(start, block));
    }
  }
  std::vector<int> shuffled = observed;
  std::mt19937 rng(1);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  const int folds = std::max(2, std::min<int>(o.cv_folds, static_cast<int>(observed.size())));
  auto cv_mae = [&](const SensorModelParams& q) {
    double ae = 0;
    long n = 0;
    for (int f = 0; f < folds; ++f) {
      std::vector<bool> vis = visible;
      std::vector<int> hidden;
      for (std::size_t k = static_cast<std::size_t>(f); k < shuffled.size(); k += static_cast<std::size_t>(folds)) {
        vis[static_cast<std::size_t>(shuffled[k])] = false;
        hidden.push_back(shuffled[k]);
      }
      for (const Eigen::MatrixXd& cv : cv_blocks) {
        const Scores s = score(cv, predict_sensors(g, q, cv, vis), hidden, o.mape_min_value);
        ae += s.mae * static_cast<double>(s.n);
        n += s.n;
      }
    }
    ++r.cv_evaluations;
    return n ? ae / static_cast<double>(n) : std::numeric_limits<double>::infinity();
  };
  const std::vector<double> kernels = g.kind == SensorGraph::Kind::kAffinity ? std::vector<double>{1, 2, 4, 8, 16}
                                                                             : std::vector<double>{100, 300, 1000, 3000};
  double best = cv_mae(p);
  for (int pass = 0; pass < 2; ++pass) {
    auto try_values = [&](auto setter, const std::vector<double>& values) {
      for (double v : values) {
        SensorModelParams q = p;
        setter(q, v);
        const double e = cv_mae(q);
        if (e < best) {
          best = e;
          p = q;
        }
      }
    };
    try_values([](SensorModelParams& q, double v) { q.kernel = v; }, kernels);
    if (!p.correlation.empty()) try_values([](SensorModelParams& q, double v) { q.correlation_power = v; }, {0, 2, 4, 8});
    try_values([](SensorModelParams& q, double v) { q.edge_scale = v; }, {0.1, 0.3, 1, 3, 10});
    try_values([](SensorModelParams& q, double v) { q.background_scale = v; }, {0.1, 1, 10, 100});
    try_values([](SensorModelParams& q, double v) { q.temporal = v > 0; q.q_scale = v > 0 ? v : q.q_scale; }, {0, 0.3, 1, 3});
    if (!g.position_m.empty()) try_values([](SensorModelParams& q, double v) { q.spatial_background = v > 0; }, {0, 1});
  }
  r.params = p;
  r.cv_mae = best;

  // Predict every test step; held-out values are only read by score().
  Eigen::MatrixXd visible_test = test;
  for (int h : held_out) visible_test.col(h).setConstant(kNaN);
  const Eigen::MatrixXd lm = predict_sensors(g, p, visible_test, visible);
  r.livemap = score(test, lm, held_out, o.mape_min_value);
  r.seed = score(test, predict_seed(g, o.quantity, visible_test, visible), held_out, o.mape_min_value);
  r.idw = score(test, predict_idw(g, visible_test, visible, o.idw_power), held_out, o.mape_min_value);
  r.nearest = score(test, predict_nearest(g, visible_test, visible), held_out, o.mape_min_value);
  r.predictions.resize(test.rows(), static_cast<long>(held_out.size()));
  for (std::size_t k = 0; k < held_out.size(); ++k) r.predictions.col(static_cast<long>(k)) = lm.col(held_out[k]);
  return r;
}

}  // namespace livemap::hub::infer
