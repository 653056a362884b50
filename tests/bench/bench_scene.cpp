// livemap-bench scene: the site's surface for the map page. Builds the terrain pyramid and the
// shaded relief from a DSM (the median of --repeats builds), then serves them through the
// hub's own routes (add_scene_routes) on a real HTTP server and times GETs on one keep-alive
// connection: every terrain tile, the relief tiles over the DSM at --zoom (first their
// rendering, then again from the cache), and a trivial route as the baseline of the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "hub/api/api.hpp"
#include "hub/http/http.hpp"
#include "hub/scene/scene.hpp"
#include "tests/bench/bench.hpp"

namespace livemap::bench {

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = beast::http;
using asio::ip::tcp;
using nlohmann::json;
using hub::Scene;
using hub::TerrainPyramid;
namespace http = hub::http;

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - (q > 0 ? 1 : 0))];
}

// GETs on one keep-alive connection; the latency of each, and the bytes.
class Client {
 public:
  explicit Client(uint16_t port) : stream_(ioc_) { stream_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port)); }
  std::pair<int, std::size_t> get(const std::string& target, std::vector<double>& times) {
    const auto t0 = std::chrono::steady_clock::now();
    bhttp::request<bhttp::empty_body> req{bhttp::verb::get, target, 11};
    req.set(bhttp::field::host, "127.0.0.1");
    req.keep_alive(true);
    bhttp::write(stream_, req);
    bhttp::response<bhttp::string_body> res;
    bhttp::read(stream_, buffer_, res);
    times.push_back(ms_since(t0));
    return {static_cast<int>(res.result_int()), res.body().size()};
  }

 private:
  asio::io_context ioc_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
};

json stats(const std::vector<double>& t) {
  return {{"requests", t.size()}, {"p50_ms", std::round(percentile(t, 0.5) * 1000) / 1000}, {"p99_ms", std::round(percentile(t, 0.99) * 1000) / 1000}};
}

}  // namespace

int run_scene(const SceneBenchOptions& o) {
  const config::SiteConfig site{.name = "bench", .crs_epsg = o.crs_epsg, .origin_in_crs = o.origin};
  auto projection = geometry::SiteProjection::create(site);
  if (!projection) {
    std::fprintf(stderr, "livemap-bench scene: %s\n", projection.error().message.c_str());
    return 2;
  }
  const config::SceneConfig cfg{.dsm = o.dsm, .tile_samples = o.tile_samples};
  std::vector<double> builds;
  std::unique_ptr<Scene> scene;
  for (int r = 0; r < o.repeats; ++r) {
    auto s = Scene::create(cfg, site, *projection, {-1, -1, 1, 1});
    if (!s) {
      std::fprintf(stderr, "livemap-bench scene: %s\n", s.error().message.c_str());
      return 2;
    }
    builds.push_back((*s)->build_ms());
    scene = std::move(*s);
  }
  http::Router router;
  hub::add_scene_routes(router, scene.get());
  router.add("GET", "/baseline", [](const http::Request&) {
    http::Response r;
    r.body = "{\"ok\":true}";
    return r;
  });
  auto server = http::Server::create(http::ServerOptions{.port = 0, .threads = 1}, std::move(router));
  if (!server || !(*server)->start()) {
    std::fprintf(stderr, "livemap-bench scene: the HTTP server did not start\n");
    return 2;
  }
  Client client((*server)->port());
  const TerrainPyramid& p = *scene->pyramid();
  std::vector<double> terrain, baseline, relief_first, relief_cached;
  std::size_t terrain_tiles = 0, terrain_bytes = 0, bad = 0;
  for (int pass = 0; pass < o.passes; ++pass) {
    for (int level = 0; level < p.levels(); ++level) {
      for (int row = 0; row < p.tiles_per_side(level); ++row) {
        for (int col = 0; col < p.tiles_per_side(level); ++col) {
          auto [status, bytes] = client.get(fmt::format("/api/v1/scene/terrain/{}/{}/{}", level, col, row), terrain);
          if (status != 200) ++bad;
          if (pass == 0) ++terrain_tiles, terrain_bytes += bytes;
          client.get("/baseline", baseline);
        }
      }
    }
  }
  // Relief tiles over the DSM's bounds at the zoom asked.
  const auto b = scene->meta().at("relief").at("bounds_lonlat");
  const double n = std::ldexp(1.0, o.zoom);
  auto tx = [n](double lon) { return static_cast<int>((lon + 180) / 360 * n); };
  auto ty = [n](double lat) { return static_cast<int>((1 - std::asinh(std::tan(lat * M_PI / 180)) / M_PI) / 2 * n); };
  const int x0 = tx(b[0].get<double>()), x1 = tx(b[2].get<double>()), y0 = ty(b[3].get<double>()), y1 = ty(b[1].get<double>());
  std::size_t relief_tiles = 0;
  for (int pass = 0; pass <= o.passes; ++pass) {
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        auto [status, bytes] = client.get(fmt::format("/api/v1/scene/relief/{}/{}/{}.png", o.zoom, x, y), pass == 0 ? relief_first : relief_cached);
        if (status != 200) ++bad;
        if (pass == 0) ++relief_tiles;
      }
    }
  }
  (*server)->stop();
  const double base_p99 = percentile(baseline, 0.99);
  json out{{"mode", "scene"},
           {"dsm", o.dsm.string()},
           {"build_ms_median", std::round(percentile(builds, 0.5) * 10) / 10},
           {"builds", builds.size()},
           {"levels", p.levels()},
           {"tile_samples", p.samples()},
           {"terrain_tiles", terrain_tiles},
           {"terrain_bytes", terrain_bytes},
           {"terrain", stats(terrain)},
           {"relief_zoom", o.zoom},
           {"relief_tiles", relief_tiles},
           {"relief_render", stats(relief_first)},
           {"relief_cached", stats(relief_cached)},
           {"baseline", stats(baseline)},
           {"terrain_p99_over_baseline", base_p99 > 0 ? std::round(percentile(terrain, 0.99) / base_p99 * 100) / 100 : 0.0},
           {"relief_cached_p99_over_baseline", base_p99 > 0 ? std::round(percentile(relief_cached, 0.99) / base_p99 * 100) / 100 : 0.0},
           {"failed_requests", bad}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return bad == 0 ? 0 : 1;
}

}  // namespace livemap::bench
