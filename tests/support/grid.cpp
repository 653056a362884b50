#include "tests/support/grid.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace livemap::test {

using nlohmann::json;

std::string grid_geojson(int segments, int districts) {
  const int side = std::max(2, static_cast<int>(std::ceil(std::sqrt(segments / 4.0))) + 1);
  json features = json::array();
  const double lon0 = -0.9425, lat0 = 51.4388, d = 0.0012;
  int n = 0;
  auto district_of = [&](int column) { return fmt::format("d{}", std::min(districts - 1, column * districts / side)); };
  auto feature = [&](json coords, json props, int column) {
    if (districts > 0) props["district"] = district_of(column);
    features.push_back({{"type", "Feature"}, {"geometry", {{"type", "LineString"}, {"coordinates", std::move(coords)}}}, {"properties", std::move(props)}});
  };
  auto street = [&](int i, int j, int i2, int j2) {
    feature({{lon0 + i * d, lat0 + j * d}, {lon0 + i2 * d, lat0 + j2 * d}},
            {{"id", "seg-" + std::to_string(n)}, {"from", fmt::format("n{}_{}", i, j)}, {"to", fmt::format("n{}_{}", i2, j2)},
             {"lanes", 1 + n % 2}, {"name", fmt::format("Street {}", n % 97)}},
            std::min(i, i2));
    ++n;
  };
  for (int i = 0; i < side && n < segments; ++i) {
    for (int j = 0; j < side && n < segments; ++j) {
      for (auto [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
        const int i2 = i + di, j2 = j + dj;
        if (n >= segments || i2 >= side || j2 >= side) continue;
        street(i, j, i2, j2);
        street(i2, j2, i, j);
      }
    }
  }
  feature({{lon0 - d, lat0}, {lon0, lat0}}, {{"id", "probe"}, {"from", "p0"}, {"to", "n0_0"}}, 0);
  feature({{lon0, lat0}, {lon0 - d, lat0 - d}}, {{"id", "exit"}, {"from", "n0_0"}, {"to", "p1"}}, 0);
  return json{{"type", "FeatureCollection"}, {"features", features}}.dump();
}

void write_grid(const std::filesystem::path& file, int segments, int districts) { std::ofstream(file) << grid_geojson(segments, districts); }

}  // namespace livemap::test
