// /api/v1/scene: the site's surface for the map page (hub/scene). Public: a DSM holds no one's
// data. Tiles do not change while the hub runs, so clients may cache them for an hour.
#include <charconv>
#include <fstream>
#include <iterator>

#include "hub/api/api.hpp"

namespace livemap::hub {

namespace {

// A whole non-negative decimal integer, with an optional suffix (".png").
std::optional<int> tile_index(const std::string& text, std::string_view suffix = {}) {
  std::string_view s(text);
  if (!suffix.empty()) {
    if (s.size() <= suffix.size() || s.substr(s.size() - suffix.size()) != suffix) return std::nullopt;
    s.remove_suffix(suffix.size());
  }
  int v = -1;
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || v < 0) return std::nullopt;
  return v;
}

http::Response cached(std::string content_type) {
  http::Response r;
  r.content_type = std::move(content_type);
  r.headers.emplace_back("Cache-Control", "public, max-age=3600");
  return r;
}

}  // namespace

void add_scene_routes(http::Router& router, Scene* scene) {
  // A simulated city's truth (scene.truth_file), for the map's truth layer: the file as the
  // simulation last wrote it, checked to be a JSON object.
  router.add("GET", "/api/v1/scene/truth", [scene](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/scene/truth takes no query parameters");
    if (!scene || scene->truth_file().empty()) return http::error_response(404, "this hub knows no simulated truth (scene.truth_file): its site is real");
    std::ifstream in(scene->truth_file(), std::ios::binary);
    if (!in) return http::error_response(503, "the simulated truth has not been written yet");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto parsed = nlohmann::json::parse(text, nullptr, false);
    if (parsed.is_discarded() || !parsed.is_object()) return http::error_response(503, "the simulated truth file is being written or is not JSON; try again");
    http::Response r;
    r.headers.emplace_back("Cache-Control", "no-store");
    r.body = std::move(text);
    return r;
  });
  router.add("GET", "/api/v1/scene", [scene](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/scene takes no query parameters");
    if (!scene) return http::error_response(404, "this hub serves no scene");
    http::Response r;
    r.body = scene->meta().dump();
    return r;
  });
  router.add("GET", "/api/v1/scene/terrain/{level}/{col}/{row}", [scene](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "terrain tiles take no query parameters");
    if (!scene || !scene->pyramid()) return http::error_response(404, "this hub has no DSM (scene.dsm): its ground is the plane z = 0");
    const auto level = tile_index(req.params.at("level")), col = tile_index(req.params.at("col")), row = tile_index(req.params.at("row"));
    if (!level || !col || !row) return http::error_response(400, "level, col and row must be non-negative integers");
    const TerrainPyramid& p = *scene->pyramid();
    auto tile = p.tile(*level, *col, *row);
    if (!tile) {
      return http::error_response(404, *level >= p.levels() ? "level " + std::to_string(*level) + " is past the finest, " + std::to_string(p.levels() - 1)
                                                           : "level " + std::to_string(*level) + " has tiles 0.." + std::to_string(p.tiles_per_side(*level) - 1) + " each way");
    }
    http::Response r = cached("application/octet-stream");
    r.body = std::move(*tile);
    return r;
  });
  router.add("GET", "/api/v1/scene/relief/{z}/{x}/{y}", [scene](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "relief tiles take no query parameters");
    if (!scene || !scene->has_dsm()) return http::error_response(404, "this hub has no DSM (scene.dsm): no relief");
    const auto z = tile_index(req.params.at("z")), x = tile_index(req.params.at("x")), y = tile_index(req.params.at("y"), ".png");
    if (!z || !x || !y) return http::error_response(400, "relief tiles are /api/v1/scene/relief/{z}/{x}/{y}.png with non-negative integers");
    auto tile = scene->relief_tile(*z, *x, *y);
    if (!tile) return http::error_response(tile.error().code == ErrorCode::kInvalidArgument ? 400 : 500, tile.error().message);
    if (!*tile) return http::error_response(404, "the DSM does not reach this tile");
    http::Response r = cached("image/png");
    r.shared_body = std::move(**tile);
    return r;
  });
}

}  // namespace livemap::hub
