// livemap-calib: calibrating a camera when provisioning an edge unit.
#include <cstdio>
#include <fstream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "edge/calib/calib.hpp"
#include "edge/calib/camera_yaml.hpp"
#include "edge/calib/surfaces.hpp"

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

  // Surfaces from point clouds
  auto* dfp = app.add_subcommand("dsm-from-points", "A DSM (and DEM) GeoTIFF in metres from a LAS point cloud");
  calib::DsmFromPointsOptions dp;
  std::vector<int> dsm_classes;
  bool all_returns = false;
  dfp->add_option("--points", dp.points, "LAS 1.0-1.4 file (LAZ must be decompressed first)")->required();
  dfp->add_option("-o,--output", dp.dsm_out, "DSM GeoTIFF to write")->required();
  dfp->add_option("--dem-out", dp.dem_out, "Also write the DEM (ground, class 2, interpolated)");
  dfp->add_option("--cell", dp.raster.cell_m, "Cell size (m)")->check(CLI::Range(0.01, 1000.0));
  dfp->add_option("--classes", dsm_classes, "ASPRS classes that make the DSM (default: all but noise 7, 18)")->delimiter(',');
  dfp->add_flag("--all-returns", all_returns, "Use every return for the DSM, not only first returns");
  dfp->add_option("--fill-radius", dp.raster.fill_radius_m, "DSM holes filled up to this far (m; default 3 cells)");
  dfp->add_option("--dem-radius", dp.raster.dem_radius_m, "DEM holes (under buildings) filled up to this far (m)");
  dfp->add_option("--srs", dp.srs, "The file's CRS, replacing what it declares (EPSG:N, WKT or PROJ)");
  dfp->add_option("--t-srs", dp.t_srs, "Output CRS (projected, metres); default: the file's projection in metres");

  auto* cmp = app.add_subcommand("compare-surfaces", "Register two surfaces (LAS or DSM) and report how far they disagree");
  calib::CompareOptions co;
  cmp->add_option("--reference", co.reference, "Reference surface: LAS or DSM GeoTIFF")->required();
  cmp->add_option("--test", co.test, "Surface to register onto it: LAS or DSM GeoTIFF")->required();
  cmp->add_option("--srs-reference", co.srs_reference, "CRS of the reference, replacing what it declares");
  cmp->add_option("--srs-test", co.srs_test, "CRS of the test, replacing what it declares");
  cmp->add_option("--voxel", co.registration.voxel_m, "Coarse scale (m; default from the extent)");
  cmp->add_flag("!--no-coarse", co.registration.coarse, "Start ICP from no motion, without the feature search");
  cmp->add_flag("!--no-register", co.registration.align, "Measure the distances as the surfaces stand, without registering them");
  cmp->add_option("--plot", co.plot_out, "PNG of the distance histogram");
  cmp->add_option("--changes", co.changes_out, "GeoTIFF of where the aligned surfaces differ by more than --threshold");
  cmp->add_option("--threshold", co.change_threshold_m, "Height difference that counts as a change (m)")->check(CLI::PositiveNumber);
  cmp->add_option("--change-cell", co.change_cell_m, "Cell of the change raster (m)")->check(CLI::PositiveNumber);
  for (auto* sub : {dfp, cmp}) sub->add_flag("--json", as_json, "One JSON object");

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
  if (dfp->parsed()) {
    dp.raster.dsm_classes = dsm_classes;
    dp.raster.first_returns_only = !all_returns;
    auto r = calib::dsm_from_points(dp);
    if (!r) return fail(r.error());
    const auto& g = r->grid;
    const double mpts = r->seconds > 0 ? static_cast<double>(g.points_read) / r->seconds : 0;
    if (as_json) {
      json j{{"dsm", dp.dsm_out.string()}, {"width", g.width}, {"height", g.height}, {"cell_m", g.cell},
             {"bounds", {g.x0, g.y_top - g.height * g.cell, g.x0 + g.width * g.cell, g.y_top}}, {"epsg", g.epsg},
             {"units", "metre"}, {"crs", r->crs_note}, {"points_read", g.points_read}, {"points_dsm", g.points_used_dsm},
             {"points_withheld", g.points_withheld}, {"dsm_cells_measured", g.dsm_cells_measured},
             {"dsm_cells_filled", g.dsm_cells_filled}, {"dsm_cells_nodata", g.dsm_cells_nodata}, {"seconds", r->seconds},
             {"points_per_s", mpts}};
      if (!dp.dem_out.empty()) {
        j["dem"] = dp.dem_out.string();
        j["points_ground"] = g.points_ground;
        j["dem_cells_measured"] = g.dem_cells_measured;
        j["dem_cells_filled"] = g.dem_cells_filled;
        j["dem_cells_nodata"] = g.dem_cells_nodata;
      }
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("%s: %dx%d cells of %g m, %s, x, y and z in metres\n", dp.dsm_out.c_str(), g.width, g.height, g.cell,
                  g.epsg ? ("EPSG:" + std::to_string(g.epsg)).c_str() : "a CRS without EPSG code");
      std::printf("  %s\n", r->crs_note.c_str());
      std::printf("  %llu points read, %llu in the DSM; cells measured %llu, filled %llu, nodata %llu\n",
                  static_cast<unsigned long long>(g.points_read), static_cast<unsigned long long>(g.points_used_dsm),
                  static_cast<unsigned long long>(g.dsm_cells_measured), static_cast<unsigned long long>(g.dsm_cells_filled),
                  static_cast<unsigned long long>(g.dsm_cells_nodata));
      if (!dp.dem_out.empty()) {
        std::printf("%s: DEM from %llu ground points; cells measured %llu, filled %llu, nodata %llu\n", dp.dem_out.c_str(),
                    static_cast<unsigned long long>(g.points_ground), static_cast<unsigned long long>(g.dem_cells_measured),
                    static_cast<unsigned long long>(g.dem_cells_filled), static_cast<unsigned long long>(g.dem_cells_nodata));
      }
    }
    return 0;
  }
  if (cmp->parsed()) {
    auto r = calib::compare_surfaces(co);
    if (!r) return fail(r.error());
    const auto& g = r->registration;
    const Eigen::Vector3d t = g.translation();
    json m = json::array();
    for (int i = 0; i < 4; ++i) m.push_back({g.test_to_reference(i, 0), g.test_to_reference(i, 1), g.test_to_reference(i, 2), g.test_to_reference(i, 3)});
    const auto& d = r->distances;
    json j{{"reference", co.reference.string()}, {"test", co.test.string()}, {"reference_kind", r->reference_kind},
           {"test_kind", r->test_kind}, {"crs", r->crs_name}, {"reference_points", r->reference_points},
           {"test_points", r->test_points}, {"coarse", g.coarse}, {"test_to_reference", m},
           {"rotation_deg", g.rotation_deg()}, {"translation_m", {t.x(), t.y(), t.z()}}, {"rmse_m", g.rmse_m},
           {"fitness", g.fitness}, {"compared_points", d.compared}, {"within_5cm", d.within_5cm},
           {"within_10cm", d.within_10cm}, {"within_20cm", d.within_20cm}, {"mean_m", d.mean_m}, {"median_m", d.median_m},
           {"p95_m", d.p95_m}, {"plane_within_5cm", d.plane_within_5cm}, {"plane_within_10cm", d.plane_within_10cm},
           {"plane_within_20cm", d.plane_within_20cm}, {"plane_median_m", d.plane_median_m}, {"histogram_bin_m", d.bin_m}, {"histogram", d.histogram},
           {"seconds", {{"normals", g.seconds_normals}, {"coarse", g.seconds_coarse}, {"icp", g.seconds_icp}}}};
    if (!co.changes_out.empty()) {
      j["changes"] = {{"file", co.changes_out.string()}, {"threshold_m", co.change_threshold_m}, {"cells_compared", r->cells_compared},
                      {"cells_changed", r->cells_changed}, {"changed_area_m2", r->changed_area_m2}};
    }
    if (as_json) {
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("test %s (%s, %zu points) onto reference %s (%s, %zu points), %s\n", co.test.c_str(), r->test_kind.c_str(),
                  r->test_points, co.reference.c_str(), r->reference_kind.c_str(), r->reference_points, r->crs_name.c_str());
      std::printf("  rotation %.4f deg, translation %.4f %.4f %.4f m (coarse start: %s)\n", g.rotation_deg(), t.x(), t.y(), t.z(), g.coarse.c_str());
      std::printf("  ICP inlier RMSE %.4f m, fitness %.3f\n", g.rmse_m, g.fitness);
      std::printf("  %zu test points over the reference: within 5 cm %.1f %%, 10 cm %.1f %%, 20 cm %.1f %%; median %.3f m, p95 %.3f m\n",
                  d.compared, 100 * d.within_5cm, 100 * d.within_10cm, 100 * d.within_20cm, d.median_m, d.p95_m);
      std::printf("  to the reference's local plane: within 5 cm %.1f %%, 10 cm %.1f %%, 20 cm %.1f %%; median %.3f m\n",
                  100 * d.plane_within_5cm, 100 * d.plane_within_10cm, 100 * d.plane_within_20cm, d.plane_median_m);
      if (!co.changes_out.empty()) {
        std::printf("  %s: %zu of %zu cells differ by more than %g m (%.0f m²)\n", co.changes_out.c_str(), r->cells_changed,
                    r->cells_compared, co.change_threshold_m, r->changed_area_m2);
      }
    }
    return 0;
  }
  return 2;
}
