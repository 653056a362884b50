// livemap-calib: calibrating a camera when provisioning an edge unit.
#include <cstdio>
#include <fstream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "edge/calib/calib.hpp"
#include "edge/calib/camera_yaml.hpp"

namespace {

using namespace livemap;
using nlohmann::json;

int fail(const Error& e) {
  std::fprintf(stderr, "livemap-calib: %s\n", e.message.c_str());
  return 1;
}

void print_yaml(const YAML::Node& n) {
  YAML::Emitter em;
  em.SetDoublePrecision(12);
  em << n;
  std::printf("%s\n", em.c_str());
}

json residuals_json(const std::vector<calib::PointResidual>& rs) {
  json j = json::object();
  for (const auto& r : rs) j[r.name] = r.residual_px;
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"livemap-calib: camera calibration for provisioning an edge unit"};
  app.require_subcommand(1);
  bool as_json = false;

  // intrinsics
  auto* intr = app.add_subcommand("intrinsics", "Zhang calibration from chessboard images");
  std::string images, board;
  double square_mm = 0;
  std::string intr_camera;
  intr->add_option("--images", images, "Directory of chessboard images")->required();
  intr->add_option("--board", board, "Inner corners, COLSxROWS (e.g. 9x6)")->required();
  intr->add_option("--square-mm", square_mm, "Square size (mm)")->required();
  intr->add_option("--camera", intr_camera, "Camera config to write the result into");
  intr->add_flag("--json", as_json, "One JSON line");

  // extrinsics
  auto* extr = app.add_subcommand("extrinsics", "Pose from surveyed ground control points (EPnP + LM)");
  std::string gcps_file, intrinsics_from, axes = "enu", update;
  double fx = 0, fy = 0, cx = 0, cy = 0, skew = 0;
  std::vector<double> dist;
  extr->add_option("--gcps", gcps_file, "CSV name,u,v,x,y,z")->required();
  auto* from = extr->add_option("--intrinsics", intrinsics_from, "Camera config holding the intrinsics");
  extr->add_option("--fx", fx)->excludes(from);
  extr->add_option("--fy", fy)->excludes(from);
  extr->add_option("--cx", cx)->excludes(from);
  extr->add_option("--cy", cy)->excludes(from);
  extr->add_option("--skew", skew)->excludes(from);
  extr->add_option("--dist", dist, "k1,k2,p1,p2,k3")->delimiter(',')->excludes(from);
  extr->add_option("--axes", axes, "Survey axis order: enu (x east) or neu (x north)")->check(CLI::IsMember({"enu", "neu"}));
  extr->add_option("--update", update, "Camera config whose cam_from_site is replaced");
  extr->add_flag("--json", as_json, "One JSON line");

  // homography
  auto* homog = app.add_subcommand("homography", "Ground-plane homography (normalised DLT in RANSAC)");
  double threshold = 3.0;
  homog->add_option("--gcps", gcps_file, "CSV name,u,v,x,y,z (z ignored)")->required();
  homog->add_option("--threshold", threshold, "RANSAC threshold (px)");
  homog->add_flag("--json", as_json, "One JSON line");

  // importers
  auto* tsai = app.add_subcommand("import-tsai", "Camera config keys from a Tsai calibration XML (PETS)");
  std::string xml;
  tsai->add_option("--xml", xml)->required();
  auto* ocv = app.add_subcommand("import-opencv", "Camera config keys from OpenCV XMLs (Wildtrack)");
  std::string intr_xml, extr_xml;
  int width = 1920, height = 1080;
  double unit_m = 1.0;
  ocv->add_option("--intrinsics", intr_xml)->required();
  ocv->add_option("--extrinsics", extr_xml)->required();
  ocv->add_option("--width", width);
  ocv->add_option("--height", height);
  ocv->add_option("--unit-m", unit_m, "Metres per world unit of the extrinsics (Wildtrack: 0.01)");
  auto* hom = app.add_subcommand("import-homography", "A plain 3x3 image-to-ground homography (ETH H.txt)");
  std::string htxt;
  hom->add_option("--h", htxt)->required();
  auto* ll = app.add_subcommand("import-latlon", "Lat/lon ground control points (Seattle points.json) to the site CRS");
  std::string points_json, key, gcps_out;
  int epsg = 0;
  ll->add_option("--points", points_json)->required();
  ll->add_option("--camera", key, "Camera key in the file")->required();
  ll->add_option("--epsg", epsg, "Site CRS")->required();
  ll->add_option("--gcps-out", gcps_out, "Write the converted points as CSV");

  // DSM tile
  auto* tile = app.add_subcommand("dsm-tile", "Crop and reproject a DSM to what a camera sees");
  std::string dsm_in, camera_yaml_path, tile_out;
  double max_range = 300;
  tile->add_option("--dsm", dsm_in)->required();
  tile->add_option("--camera", camera_yaml_path)->required();
  tile->add_option("-o,--output", tile_out)->required();
  tile->add_option("--max-range", max_range, "How far the tile reaches from the camera (m)");

  CLI11_PARSE(app, argc, argv);

  if (intr->parsed()) {
    int cols = 0, rows = 0;
    if (std::sscanf(board.c_str(), "%dx%d", &cols, &rows) != 2) return fail(make_error(ErrorCode::kInvalidArgument, "--board must look like 9x6"));
    auto r = calib::calibrate_intrinsics(images, cols, rows, square_mm);
    if (!r) return fail(r.error());
    const geo::CameraModel cam(r->width, r->height, r->k, r->d, {});
    if (as_json) {
      json per = json::object();
      for (const auto& [n, e] : r->per_image_rms) per[n] = e;
      std::printf("%s\n", json{{"rms_px", r->rms_px}, {"fx", r->k.fx}, {"fy", r->k.fy}, {"cx", r->k.cx}, {"cy", r->k.cy},
                               {"dist", {r->d.k1, r->d.k2, r->d.p1, r->d.p2, r->d.k3}}, {"per_image_rms_px", per},
                               {"dropped", r->dropped}}.dump().c_str());
    } else {
      std::printf("RMS reprojection error %.3f px over %zu images\n", r->rms_px, r->per_image_rms.size());
      for (const auto& [n, e] : r->per_image_rms) std::printf("  %-24s %.3f px\n", n.c_str(), e);
      for (const auto& d : r->dropped) std::printf("  dropped %s\n", d.c_str());
      print_yaml(calib::camera_yaml(cam, calib::kImage | calib::kIntrinsics | calib::kDistortion));
    }
    if (!intr_camera.empty()) {
      if (auto st = calib::update_camera_file(intr_camera, calib::camera_yaml(cam, calib::kImage | calib::kIntrinsics | calib::kDistortion)); !st) return fail(st.error());
    }
    return 0;
  }
  if (extr->parsed()) {
    geo::PinholeIntrinsics k{fx, fy, cx, cy, skew};
    geo::BrownDistortion d;
    if (!intrinsics_from.empty()) {
      auto c = config::load_camera(intrinsics_from);
      if (!c) return fail(c.error());
      k = {c->intrinsics.fx, c->intrinsics.fy, c->intrinsics.cx, c->intrinsics.cy, c->intrinsics.skew};
      d = {c->distortion.k1, c->distortion.k2, c->distortion.k3, c->distortion.p1, c->distortion.p2};
    } else if (!dist.empty()) {
      if (dist.size() != 5 && dist.size() != 4) return fail(make_error(ErrorCode::kInvalidArgument, "--dist takes k1,k2,p1,p2[,k3]"));
      d = {dist[0], dist[1], dist.size() == 5 ? dist[4] : 0.0, dist[2], dist[3]};
    }
    if (intrinsics_from.empty() && !(fx > 0 && fy > 0)) {
      return fail(make_error(ErrorCode::kInvalidArgument, "give --intrinsics CAMERA.yaml or --fx --fy --cx --cy"));
    }
    auto g = calib::read_gcps(gcps_file);
    if (!g) return fail(g.error());
    auto r = calib::solve_extrinsics(*g, k, d, axes == "neu" ? calib::AxisOrder::kNeu : calib::AxisOrder::kEnu);
    if (!r) return fail(r.error());
    const Eigen::Vector3d& c = r->camera_centre_input_axes;
    if (as_json) {
      std::printf("%s\n", json{{"camera_centre", {c.x(), c.y(), c.z()}}, {"rms_px", r->rms_px}, {"axes", axes},
                               {"residuals_px", residuals_json(r->residuals)}}.dump().c_str());
    } else {
      std::printf("camera centre (%s): %.4f %.4f %.4f\n", axes.c_str(), c.x(), c.y(), c.z());
      for (const auto& p : r->residuals) std::printf("  %-16s %.3f px\n", p.name.c_str(), p.residual_px);
      std::printf("RMS %.3f px\n", r->rms_px);
      print_yaml(calib::camera_yaml(geo::CameraModel(1, 1, k, d, r->cam_from_site), calib::kPose));
    }
    if (!update.empty()) {
      if (auto st = calib::update_camera_file(update, calib::camera_yaml(geo::CameraModel(1, 1, k, d, r->cam_from_site), calib::kPose)); !st) {
        return fail(st.error());
      }
    }
    return 0;
  }
  if (homog->parsed()) {
    auto g = calib::read_gcps(gcps_file);
    if (!g) return fail(g.error());
    auto r = calib::solve_homography(*g, threshold);
    if (!r) return fail(r.error());
    json h = json::array();
    for (int i = 0; i < 9; ++i) h.push_back(r->ground_from_image(i / 3, i % 3));
    if (as_json) {
      std::printf("%s\n", json{{"ground_from_image", h}, {"rms_px", r->rms_px}, {"residuals_px", residuals_json(r->residuals)},
                               {"outliers", r->outliers}, {"inliers", r->inliers}}.dump().c_str());
    } else {
      std::printf("ground_from_image: %s\n", h.dump().c_str());
      for (const auto& p : r->residuals) std::printf("  %-16s %.3f px\n", p.name.c_str(), p.residual_px);
      for (const auto& o : r->outliers) std::printf("  outlier %s\n", o.c_str());
      std::printf("RMS (inliers) %.3f px\n", r->rms_px);
    }
    if (r->inliers <= 4) {
      std::fprintf(stderr, "livemap-calib: warning: only %d inliers; a homography needs 4, so nothing checks this fit. "
                   "Check the points or raise --threshold (now %.1f px).\n", r->inliers, threshold);
    }
    return 0;
  }
  if (tsai->parsed()) {
    auto cam = calib::import_tsai_xml(xml);
    if (!cam) return fail(cam.error());
    print_yaml(calib::camera_yaml(*cam));
    return 0;
  }
  if (ocv->parsed()) {
    auto cam = calib::import_opencv_xml(intr_xml, extr_xml, width, height, unit_m);
    if (!cam) return fail(cam.error());
    print_yaml(calib::camera_yaml(*cam));
    return 0;
  }
  if (hom->parsed()) {
    auto h = calib::import_homography_txt(htxt);
    if (!h) return fail(h.error());
    json j = json::array();
    for (int i = 0; i < 9; ++i) j.push_back((*h)(i / 3, i % 3));
    std::printf("%s\n", json{{"ground_from_image", j}}.dump().c_str());
    return 0;
  }
  if (ll->parsed()) {
    auto g = calib::import_latlon_gcps(points_json, key, epsg);
    if (!g) return fail(g.error());
    std::string csv = "name,u,v,x,y,z\n";
    for (const auto& p : *g) {
      char line[256];
      std::snprintf(line, sizeof line, "%s,%.3f,%.3f,%.4f,%.4f,%.4f\n", p.name.c_str(), p.pixel.x(), p.pixel.y(), p.point.x(),
                    p.point.y(), p.point.z());
      csv += line;
    }
    if (!gcps_out.empty()) {
      std::ofstream(gcps_out) << csv;
    } else {
      std::fputs(csv.c_str(), stdout);
    }
    return 0;
  }
  if (tile->parsed()) {
    auto c = config::load_camera(camera_yaml_path);
    if (!c) return fail(c.error());
    auto cam = geo::CameraModel::from_config(*c);
    if (!cam) return fail(cam.error());
    const Eigen::Vector3d origin(c->site.origin_in_crs[0], c->site.origin_in_crs[1], c->site.origin_in_crs[2]);
    auto r = calib::make_dsm_tile(dsm_in, *cam, c->site.crs_epsg, origin, tile_out, {.max_range_m = max_range});
    if (!r) return fail(r.error());
    std::printf("%s: %dx%d cells, EPSG:%d bounds %.1f %.1f %.1f %.1f\n", tile_out.c_str(), r->width, r->height, c->site.crs_epsg,
                r->bounds_in_crs[0], r->bounds_in_crs[1], r->bounds_in_crs[2], r->bounds_in_crs[3]);
    return 0;
  }
  return 2;
}
