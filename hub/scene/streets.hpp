// Streets from a city's surface: where the DSM (roofs, trees, ground) meets the DEM (bare
// ground) between buildings, the open ground's centre lines become a road graph. Used to make
// a site's road graph where no map data are at hand (livemap-hub streets-from-dsm); check the
// result by eye against the relief before using it.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/geometry/dsm.hpp"

namespace livemap::hub {

struct StreetOptions {
  double max_height_m = 2.0;        // open ground: the DSM at most this above the DEM
  double min_width_m = 3.0;         // narrower gaps between buildings are not streets
  double min_area_m2 = 400;         // open areas enclosed by buildings smaller than this are courtyards
  double min_spur_m = 40;           // dead ends shorter than this (inside the raster) are dropped: passages into courtyards
  double simplify_m = 1.0;          // polyline simplification (Douglas-Peucker)
};

struct Street {
  std::vector<Eigen::Vector2d> line;  // site frame, from one junction (or the raster's edge) to the next
  int from = -1, to = -1;             // node indices
  double width_m = 0;                 // the open ground's width at the street's middle
};

struct StreetGraph {
  std::vector<Eigen::Vector2d> nodes;  // site frame
  std::vector<bool> node_at_edge;      // a street's end at the raster's edge: it goes on beyond
  std::vector<Street> streets;
  double open_share = 0;               // share of the raster that is open ground
};

// `dsm` and `dem` on the same grid (same size and placement).
Result<StreetGraph> streets_from_surface(const geo::Dsm& dsm, const geo::Dsm& dem, const StreetOptions& o = {});

}  // namespace livemap::hub
