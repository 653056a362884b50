#include "hub/app/streets_cli.hpp"

#include <cstdio>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/geometry/crs.hpp"
#include "common/geometry/dsm.hpp"
#include "hub/graph/road_graph.hpp"

namespace livemap::hub {

CLI::App* add_streets_command(CLI::App& app, StreetsCliOptions& o) {
  auto* c = app.add_subcommand("streets", "Derive a road graph from a DSM and a DEM (streets are where they meet between buildings)");
  c->add_option("--dsm", o.dsm, "GeoTIFF DSM")->required()->check(CLI::ExistingFile);
  c->add_option("--dem", o.dem, "GeoTIFF DEM on the same grid")->required()->check(CLI::ExistingFile);
  c->add_option("--epsg", o.epsg, "The rasters' (and site's) EPSG code")->required()->check(CLI::Range(1024, 999999));
  c->add_option("--origin", o.origin, "Site origin in the CRS: east north up")->expected(3);
  c->add_option("-o,--out", o.out, "GeoJSON road graph to write")->required();
  c->add_option("--preview", o.preview, "PNG of the streets over the surface, to check by eye");
  c->add_option("--max-height", o.streets.max_height_m, "Open ground: DSM at most this above the DEM (m)");
  c->add_option("--min-width", o.streets.min_width_m, "Narrower gaps are not streets (m)");
  c->add_option("--min-area", o.streets.min_area_m2, "Smaller open areas are dropped (m²)");
  c->add_option("--min-spur", o.streets.min_spur_m, "Shorter dead ends are dropped (m)");
  c->add_option("--two-lane-width", o.two_lane_width_m, "Streets at least this wide get two lanes each way (m)");
  c->add_option("--name-prefix", o.name_prefix, "Segment ids are PREFIX-<n>-ab / -ba");
  c->add_flag("--json", o.json, "One JSON line");
  return c;
}

int run_streets_command(const StreetsCliOptions& o) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "livemap-hub streets: %s\n", m.c_str());
    return 2;
  };
  const config::SiteConfig site{.name = "streets", .crs_epsg = o.epsg, .origin_in_crs = o.origin};
  auto dsm = geo::Dsm::load(o.dsm, site);
  if (!dsm) return fail("--dsm: " + dsm.error().message);
  auto dem = geo::Dsm::load(o.dem, site);
  if (!dem) return fail("--dem: " + dem.error().message);
  auto proj = geometry::SiteProjection::create(site);
  if (!proj) return fail(proj.error().message);
  auto g = streets_from_surface(*dsm, *dem, o.streets);
  if (!g) return fail(g.error().message);
  nlohmann::json features = nlohmann::json::array();
  double total_m = 0;
  for (std::size_t k = 0; k < g->streets.size(); ++k) {
    const Street& st = g->streets[k];
    nlohmann::json coords = nlohmann::json::array();
    for (const auto& p : st.line) {
      auto ll = proj->to_lonlat(p);
      if (!ll) return fail(ll.error().message);
      coords.push_back({std::round(ll->x() * 1e7) / 1e7, std::round(ll->y() * 1e7) / 1e7});
    }
    double len = 0;
    for (std::size_t i = 1; i < st.line.size(); ++i) len += (st.line[i] - st.line[i - 1]).norm();
    total_m += len;
    const int lanes = st.width_m >= o.two_lane_width_m ? 2 : 1;
    for (int dir = 0; dir < 2; ++dir) {
      nlohmann::json c = coords;
      if (dir == 1) std::reverse(c.begin(), c.end());
      const int a = dir == 0 ? st.from : st.to, b = dir == 0 ? st.to : st.from;
      // Where a street crosses the map's edge traffic comes in and goes out: the edge end is
      // a source for the segment leaving it and a sink for the one reaching it.
      const auto node_id = [&](int n, bool start) {
        return g->node_at_edge[static_cast<std::size_t>(n)] ? fmt::format("edge{}-{}", n, start ? "in" : "out") : fmt::format("n{}", n);
      };
      features.push_back({{"type", "Feature"},
                          {"geometry", {{"type", "LineString"}, {"coordinates", c}}},
                          {"properties", {{"id", fmt::format("{}-{}-{}", o.name_prefix, k, dir == 0 ? "ab" : "ba")},
                                          {"from", node_id(a, true)}, {"to", node_id(b, false)},
                                          {"lanes", lanes}, {"oneway", true}, {"mode", "road"},
                                          {"name", fmt::format("Street {} ({:.0f} m wide)", k, st.width_m)}}}});
    }
  }
  {
    std::ofstream out(o.out);
    out << nlohmann::json{{"type", "FeatureCollection"}, {"name", o.name_prefix}, {"features", features}}.dump(1) << '\n';
    if (!out) return fail(o.out + " cannot be written");
  }
  // The hub must load what was written.
  auto loaded = RoadGraph::load(o.out);
  if (!loaded) return fail("the graph written does not load: " + loaded.error().message);
  if (!o.preview.empty()) {
    cv::Mat img(dsm->height(), dsm->width(), CV_8UC3);
    const double lo = dsm->min_z(), span = std::max(1.0, dsm->max_z() - dsm->min_z());
    for (int j = 0; j < dsm->height(); ++j) {
      for (int i = 0; i < dsm->width(); ++i) {
        const float z = dsm->node(i, j);
        const auto v = static_cast<uint8_t>(std::isnan(z) ? 0 : 60 + 180 * (z - lo) / span);
        img.at<cv::Vec3b>(j, i) = {v, v, v};
      }
    }
    cv::resize(img, img, {}, 2, 2, cv::INTER_NEAREST);
    for (const Street& st : g->streets) {
      for (std::size_t i = 1; i < st.line.size(); ++i) {
        const Eigen::Vector2d a = dsm->grid_from_site(st.line[i - 1].x(), st.line[i - 1].y()) * 2, b = dsm->grid_from_site(st.line[i].x(), st.line[i].y()) * 2;
        cv::line(img, {static_cast<int>(a.x()), static_cast<int>(a.y())}, {static_cast<int>(b.x()), static_cast<int>(b.y())},
                 st.width_m >= o.two_lane_width_m ? cv::Scalar(0, 0, 230) : cv::Scalar(0, 140, 255), 2, cv::LINE_AA);
      }
    }
    for (const auto& n : g->nodes) {
      const Eigen::Vector2d p = dsm->grid_from_site(n.x(), n.y()) * 2;
      cv::circle(img, {static_cast<int>(p.x()), static_cast<int>(p.y())}, 3, {255, 80, 0}, -1, cv::LINE_AA);
    }
    if (!cv::imwrite(o.preview, img)) return fail(o.preview + " cannot be written");
  }
  const GraphSummary sum = loaded->summary();
  nlohmann::json j{{"streets", g->streets.size()}, {"segments", sum.segments}, {"nodes", sum.nodes}, {"crossings", sum.crossings},
                   {"splits", sum.splits}, {"sinks", sum.sinks}, {"sources", sum.sources}, {"street_km", std::round(total_m) / 1000},
                   {"open_share", std::round(g->open_share * 1000) / 1000}};
  std::printf("%s\n", o.json ? j.dump().c_str() : j.dump(2).c_str());
  return 0;
}

}  // namespace livemap::hub
