// A city-like road grid for tests and benches: two-way streets near the bench sites' origin,
// one feature per direction, added in both directions at once row by row from one corner, so
// every prefix of the grid is connected and the road-graph loader's check (no one-way trap)
// holds at any size (an odd count gets one segment more than asked); a way in ("probe", the segment stream latency is timed on) and a way out
// ("exit") cross the map's edge. With districts > 0 every segment names its district
// ("d0", "d1", …), in bands of grid columns, west to east.
#pragma once

#include <filesystem>
#include <string>

namespace livemap::test {

std::string grid_geojson(int segments, int districts = 0);
void write_grid(const std::filesystem::path& file, int segments, int districts = 0);

}  // namespace livemap::test
