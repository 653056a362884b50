#include "hub/app/backtest_cli.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/result.hpp"
#include "hub/infer/backtest.hpp"

namespace livemap::hub {

using infer::SensorGraph;

CLI::App* add_backtest_command(CLI::App& app, BacktestCliOptions& o) {
  auto* c = app.add_subcommand("backtest", "Hide sensors of a real traffic dataset and score inference against them");
  c->add_option("--dataset", o.dataset, "metr-la (freeway speeds) or denhaag (urban counts)")
      ->required()->check(CLI::IsMember({"metr-la", "denhaag"}));
  c->add_option("--train", o.train, "Training series (CSV)")->required()->check(CLI::ExistingFile);
  c->add_option("--test", o.test, "Test series, same sensors (CSV)")->required()->check(CLI::ExistingFile);
  c->add_option("--adjacency", o.adjacency, "Sensor adjacency matrix, sensors in the series' order (metr-la)")->check(CLI::ExistingFile);
  c->add_option("--locations", o.locations, "Sensor locations: index,sensor_id,latitude,longitude,...")->check(CLI::ExistingFile);
  c->add_option("--distances", o.distances, "Road distances: from,to,...,distance (or cost); inf: no route (denhaag)")->check(CLI::ExistingFile);
  c->add_option("--sensors", o.sensors, "Sensor ids of the series' columns when the series has no header (default: --locations' order)")
      ->check(CLI::ExistingFile);
  auto* hs = c->add_option("--holdout-sensors", o.holdout_sensors, "Sensor ids to hide (comma, semicolon or newline separated)")
                 ->check(CLI::ExistingFile);
  auto* hf = c->add_option("--holdout-fraction", o.holdout_fraction, "Share of sensors to hide, drawn with --seed")->check(CLI::Range(0.01, 0.95));
  hs->excludes(hf);
  c->add_option("--seed", o.seed, "Random seed for --holdout-fraction");
  c->add_option("--cv-steps", o.cv_steps, "Training steps (the last ones) used to cross-validate the model")->check(CLI::Range(16, 1'000'000));
  c->add_option("--predictions-out", o.predictions_out, "Write livemap's predictions as step,sensor_id,value");
  c->add_flag("--json", o.json, "One JSON line");
  return c;
}

namespace {

Error bad(const std::string& file, const std::string& what) { return make_error(ErrorCode::kInvalidArgument, file + ": " + what); }

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string s = ss.str();
  if (s.rfind("\xEF\xBB\xBF", 0) == 0) s.erase(0, 3);  // UTF-8 BOM
  return s;
}

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char ch : line) {
    if (ch == sep) {
      out.push_back(cur);
      cur.clear();
    } else if (ch != '\r') {
      cur += ch;
    }
  }
  out.push_back(cur);
  return out;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string l;
  while (std::getline(ss, l)) {
    if (!l.empty() && l.back() == '\r') l.pop_back();
    if (!l.empty()) out.push_back(l);
  }
  return out;
}

bool parse_number(const std::string& s, double& v) {
  if (s.empty()) return false;
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end && *end == '\0';
}

struct Series {
  std::vector<std::string> ids;  // from a header row; empty when the file has none
  Eigen::MatrixXd values;
};

// metr-la: comma-separated, a header row of sensor ids, speeds with 0 meaning missing.
// denhaag: semicolon-separated, no header, a timestamp column first, empty cells missing.
Result<Series> read_series(const std::string& path, const std::string& dataset) {
  const std::string text = read_all(path);
  const auto lines = lines_of(text);
  if (lines.empty()) return bad(path, "empty");
  const char sep = dataset == "denhaag" ? ';' : ',';
  Series s;
  std::size_t first = 0;
  const auto head = split(lines[0], sep);
  double v = 0;
  const bool header = dataset == "metr-la" || !parse_number(head.size() > 1 ? head[1] : head[0], v);
  if (header) {
    for (std::size_t k = dataset == "denhaag" ? 1 : 0; k < head.size(); ++k) s.ids.push_back(head[k]);
    first = 1;
  }
  const std::size_t skip = dataset == "denhaag" ? 1 : 0;  // the timestamp column
  const std::size_t cols = header ? s.ids.size() : head.size() - skip;
  if (cols == 0) return bad(path, "no sensor columns");
  s.values.resize(static_cast<long>(lines.size() - first), static_cast<long>(cols));
  for (std::size_t r = first; r < lines.size(); ++r) {
    const auto cells = split(lines[r], sep);
    if (cells.size() != cols + skip) {
      return bad(path, fmt::format("line {}: {} columns, expected {}", r + 1, cells.size(), cols + skip));
    }
    for (std::size_t c = 0; c < cols; ++c) {
      const std::string& cell = cells[c + skip];
      double x = std::nan("");
      if (!cell.empty() && cell != "nan" && cell != "NaN") {
        if (!parse_number(cell, x) || !std::isfinite(x) || x < 0) {
          return bad(path, fmt::format("line {}, column {}: \"{}\" is not a non-negative number", r + 1, c + 1 + skip, cell));
        }
        if (dataset == "metr-la" && x == 0) x = std::nan("");  // METR-LA marks missing readings with 0
      }
      s.values(static_cast<long>(r - first), static_cast<long>(c)) = x;
    }
  }
  return s;
}

struct Location {
  double lat = 0, lon = 0;
};

Result<std::vector<std::pair<std::string, Location>>> read_locations(const std::string& path) {
  const auto lines = lines_of(read_all(path));
  if (lines.size() < 2) return bad(path, "no locations");
  const auto head = split(lines[0], ',');
  int id_col = -1, lat_col = -1, lon_col = -1;
  for (std::size_t k = 0; k < head.size(); ++k) {
    if (head[k] == "sensor_id") id_col = static_cast<int>(k);
    if (head[k] == "latitude") lat_col = static_cast<int>(k);
    if (head[k] == "longitude") lon_col = static_cast<int>(k);
  }
  if (id_col < 0 || lat_col < 0 || lon_col < 0) return bad(path, "needs sensor_id, latitude and longitude columns");
  std::vector<std::pair<std::string, Location>> out;
  for (std::size_t r = 1; r < lines.size(); ++r) {
    const auto c = split(lines[r], ',');
    Location l;
    if (c.size() <= static_cast<std::size_t>(std::max({id_col, lat_col, lon_col})) || !parse_number(c[lat_col], l.lat) ||
        !parse_number(c[lon_col], l.lon) || std::fabs(l.lat) > 90 || std::fabs(l.lon) > 180) {
      return bad(path, fmt::format("line {}: not a sensor_id with latitude and longitude", r + 1));
    }
    out.emplace_back(c[id_col], l);
  }
  return out;
}

Result<std::vector<std::string>> read_id_list(const std::string& path) {
  std::string text = read_all(path);
  for (char& ch : text) if (ch == ';' || ch == '\n' || ch == '\r' || ch == '\t' || ch == ' ') ch = ',';
  std::vector<std::string> ids;
  for (auto& s : split(text, ',')) if (!s.empty()) ids.push_back(s);
  if (ids.empty()) return bad(path, "no sensor ids");
  return ids;
}

Result<int> run(const BacktestCliOptions& o) {
  auto train = read_series(o.train, o.dataset);
  if (!train) return std::move(train).error();
  auto test = read_series(o.test, o.dataset);
  if (!test) return std::move(test).error();
  // Sensor ids, in column order.
  std::vector<std::string> ids = train->ids;
  std::vector<std::pair<std::string, Location>> locations;
  if (!o.locations.empty()) {
    auto l = read_locations(o.locations);
    if (!l) return std::move(l).error();
    locations = std::move(*l);
  }
  if (ids.empty() && !o.sensors.empty()) {
    auto s = read_id_list(o.sensors);
    if (!s) return std::move(s).error();
    ids = std::move(*s);
  }
  if (ids.empty()) {
    for (auto& [id, l] : locations) ids.push_back(id);
    if (ids.empty()) return bad(o.train, "has no header row: give --sensors or --locations to name its columns");
  }
  const int n = static_cast<int>(train->values.cols());
  if (static_cast<int>(ids.size()) != n) {
    return bad(o.train, fmt::format("{} columns but {} sensor ids", n, ids.size()));
  }
  if (test->values.cols() != n) return bad(o.test, fmt::format("{} sensor columns; the training file has {}", test->values.cols(), n));
  if (!test->ids.empty() && test->ids != ids) return bad(o.test, "its sensor ids differ from the training file's");
  std::map<std::string, int> col;
  for (int i = 0; i < n; ++i) {
    if (!col.emplace(ids[static_cast<std::size_t>(i)], i).second) return bad(o.train, "sensor \"" + ids[static_cast<std::size_t>(i)] + "\" appears twice");
  }

  SensorGraph g;
  g.n = n;
  if (!locations.empty()) {
    std::map<std::string, Location> by_id(locations.begin(), locations.end());
    double lat0 = 0;
    for (const auto& id : ids) {
      auto it = by_id.find(id);
      if (it == by_id.end()) return bad(o.locations, "no location for sensor \"" + id + "\"");
      lat0 += it->second.lat / n;
    }
    const double kx = std::cos(lat0 * M_PI / 180) * 111'320.0, ky = 110'574.0;  // local equirectangular metres
    for (const auto& id : ids) g.position_m.emplace_back(by_id[id].lon * kx, by_id[id].lat * ky);
  }
  if (o.dataset == "metr-la") {
    if (o.adjacency.empty()) return make_error(ErrorCode::kInvalidArgument, "--dataset metr-la needs --adjacency");
    const auto lines = lines_of(read_all(o.adjacency));
    if (static_cast<int>(lines.size()) != n) return bad(o.adjacency, fmt::format("{} rows for {} sensors", lines.size(), n));
    g.kind = SensorGraph::Kind::kAffinity;
    for (int i = 0; i < n; ++i) {
      const auto c = split(lines[static_cast<std::size_t>(i)], ',');
      if (static_cast<int>(c.size()) != n) return bad(o.adjacency, fmt::format("row {}: {} values for {} sensors", i + 1, c.size(), n));
      for (int j = 0; j < n; ++j) {
        double a = 0;
        if (!parse_number(c[static_cast<std::size_t>(j)], a) || !(a >= 0)) {
          return bad(o.adjacency, fmt::format("row {}, column {}: not a non-negative number", i + 1, j + 1));
        }
        if (a > 0 && i != j) g.edges.push_back({i, j, a});
      }
    }
  } else {
    if (o.distances.empty()) return make_error(ErrorCode::kInvalidArgument, "--dataset denhaag needs --distances");
    const auto lines = lines_of(read_all(o.distances));
    if (lines.empty()) return bad(o.distances, "empty");
    const auto head = split(lines[0], ',');
    int fc = -1, tc = -1, dc = -1;
    for (std::size_t k = 0; k < head.size(); ++k) {
      if (head[k] == "from") fc = static_cast<int>(k);
      if (head[k] == "to") tc = static_cast<int>(k);
      if (head[k] == "distance" || (dc < 0 && head[k] == "cost")) dc = static_cast<int>(k);
    }
    if (fc < 0 || tc < 0 || dc < 0) return bad(o.distances, "needs from, to and distance (or cost) columns");
    g.kind = SensorGraph::Kind::kDistance;
    for (std::size_t r = 1; r < lines.size(); ++r) {
      const auto c = split(lines[r], ',');
      if (c.size() < head.size()) return bad(o.distances, fmt::format("line {}: {} columns, expected {}", r + 1, c.size(), head.size()));
      auto a = col.find(c[fc]), b = col.find(c[tc]);
      if (a == col.end() || b == col.end()) continue;  // sensors not in the series
      if (c[dc] == "inf") continue;
      double d = 0;
      if (!parse_number(c[dc], d) || !(d >= 0)) return bad(o.distances, fmt::format("line {}: distance \"{}\" is not a number ≥ 0", r + 1, c[dc]));
      g.edges.push_back({a->second, b->second, d});
    }
  }

  std::vector<int> held;
  if (!o.holdout_sensors.empty()) {
    auto list = read_id_list(o.holdout_sensors);
    if (!list) return std::move(list).error();
    std::set<int> seen;
    for (const auto& id : *list) {
      auto it = col.find(id);
      if (it == col.end()) return bad(o.holdout_sensors, "sensor \"" + id + "\" is not in the series");
      if (seen.insert(it->second).second) held.push_back(it->second);
    }
  } else if (o.holdout_fraction > 0) {
    std::vector<int> all(static_cast<std::size_t>(n));
    std::iota(all.begin(), all.end(), 0);
    std::mt19937 rng(o.seed);
    std::shuffle(all.begin(), all.end(), rng);
    held.assign(all.begin(), all.begin() + std::lround(o.holdout_fraction * n));
    std::sort(held.begin(), held.end());
  } else {
    return make_error(ErrorCode::kInvalidArgument, "give --holdout-sensors FILE or --holdout-fraction F");
  }
  if (held.empty() || static_cast<int>(held.size()) >= n) return make_error(ErrorCode::kInvalidArgument, "hold out at least one sensor and keep one");

  infer::BacktestOptions bo;
  bo.quantity = o.dataset == "metr-la" ? infer::SensorQuantity::kSpeed : infer::SensorQuantity::kFlow;
  bo.cv_max_steps = o.cv_steps;
  const auto t0 = std::chrono::steady_clock::now();
  const infer::BacktestResult r = infer::run_backtest(g, train->values, test->values, held, bo);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  if (!o.predictions_out.empty()) {
    std::ofstream out(o.predictions_out);
    if (!out) return make_error(ErrorCode::kIo, o.predictions_out + ": cannot be written");
    out << "step,sensor_id,value\n";
    for (long t = 0; t < r.predictions.rows(); ++t) {
      for (std::size_t k = 0; k < held.size(); ++k) {
        const double v = r.predictions(t, static_cast<long>(k));
        if (std::isfinite(v)) out << t << ',' << ids[static_cast<std::size_t>(held[k])] << ',' << fmt::format("{:.4f}", v) << '\n';
      }
    }
    if (!out) return make_error(ErrorCode::kIo, o.predictions_out + ": write failed");
  }
  auto js = [](const infer::Scores& s) { return nlohmann::json{{"mae", s.mae}, {"rmse", s.rmse}, {"mape", s.mape}, {"n", s.n}}; };
  const double vs_idw = r.idw.mae > 0 ? r.livemap.mae / r.idw.mae : 0;
  const double vs_seed = r.seed.mae > 0 ? r.livemap.mae / r.seed.mae : 0;
  if (o.json) {
    nlohmann::json j{{"dataset", o.dataset}, {"sensors", n}, {"held_out", held.size()},
                     {"train_steps", train->values.rows()}, {"test_steps", test->values.rows()},
                     {"livemap", js(r.livemap)}, {"seed_spatial", js(r.seed)}, {"idw", js(r.idw)}, {"nearest", js(r.nearest)},
                     {"ratio_mae_livemap_vs_idw", vs_idw}, {"ratio_mae_livemap_vs_seed", vs_seed},
                     {"model", r.params.describe(g.kind)}, {"cv_mae", r.cv_mae}, {"cv_evaluations", r.cv_evaluations},
                     {"seconds", seconds}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("livemap-hub backtest: %s, %d sensors, %zu held out, %ld training and %ld test steps (%.1f s)\n", o.dataset.c_str(), n,
                held.size(), static_cast<long>(train->values.rows()), static_cast<long>(test->values.rows()), seconds);
    std::printf("  model: %s (cross-validated MAE %.3f over %d fits)\n", r.params.describe(g.kind).c_str(), r.cv_mae, r.cv_evaluations);
    std::printf("  %-22s %10s %10s %10s %10s\n", "method", "MAE", "RMSE", "MAPE %", "values");
    for (auto [name, s] : {std::pair{"livemap", &r.livemap}, std::pair{"seed (spatial only)", &r.seed},
                           std::pair{"inverse distance", &r.idw}, std::pair{"nearest sensor", &r.nearest}}) {
      std::printf("  %-22s %10.3f %10.3f %10.2f %10ld\n", name, s->mae, s->rmse, s->mape, s->n);
    }
    std::printf("  livemap MAE / inverse distance: %.3f; / seed: %.3f\n", vs_idw, vs_seed);
  }
  return 0;
}

}  // namespace

int run_backtest_command(const BacktestCliOptions& o) {
  auto r = run(o);
  if (!r) {
    std::fprintf(stderr, "livemap-hub backtest: %s\n", r.error().message.c_str());
    return 2;
  }
  return *r;
}

}  // namespace livemap::hub
