#include <unistd.h>

#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>

#include <cpl_minixml.h>
#include <fmt/format.h>
#include <gdal_priv.h>
#include <gdal_utils.h>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>

#include "common/geometry/crs.hpp"
#include <proj.h>

#include "edge/calib/calib.hpp"
#include "common/geometry/crs.hpp"

namespace livemap::calib {
namespace {

Error invalid(std::string message) { return make_error(ErrorCode::kInvalidArgument, std::move(message)); }

struct XmlDeleter {
  void operator()(CPLXMLNode* n) const { CPLDestroyXMLNode(n); }
};

Result<double> xml_number(CPLXMLNode* root, const char* path, const std::string& file) {
  const char* v = CPLGetXMLValue(root, path, nullptr);
  if (!v) return invalid(fmt::format("{}: missing {}", file, path));
  char* end = nullptr;
  const double d = std::strtod(v, &end);
  if (end == v || !std::isfinite(d)) return invalid(fmt::format("{}: {} = \"{}\" is not a number", file, path, v));
  return d;
}

void gdal_init() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);
  });
}

}  // namespace

Result<geo::CameraModel> import_tsai_xml(const std::filesystem::path& xml) {
  std::unique_ptr<CPLXMLNode, XmlDeleter> doc(CPLParseXMLFile(xml.c_str()));
  if (!doc) return invalid(xml.string() + " is not readable XML");
  CPLXMLNode* cam = CPLGetXMLNode(doc.get(), "=Camera");
  if (!cam) return invalid(xml.string() + ": no <Camera> element (not a Tsai calibration?)");
  const std::string f = xml.string();
  double v[15];
  const char* paths[15] = {"Geometry.width", "Geometry.height", "Geometry.dpx", "Geometry.dpy", "Intrinsic.focal",
                           "Intrinsic.kappa1", "Intrinsic.cx", "Intrinsic.cy", "Intrinsic.sx", "Extrinsic.tx",
                           "Extrinsic.ty", "Extrinsic.tz", "Extrinsic.rx", "Extrinsic.ry", "Extrinsic.rz"};
  for (int i = 0; i < 15; ++i) {
    auto r = xml_number(cam, paths[i], f);
    if (!r) return std::move(r).error();
    v[i] = *r;
  }
  const double width = v[0], height = v[1], dpx = v[2], dpy = v[3], focal = v[4], kappa1 = v[5], cx = v[6], cy = v[7], sx = v[8];
  if (!(dpx > 0 && dpy > 0 && focal > 0 && sx > 0 && width > 0 && height > 0)) return invalid(f + ": non-positive geometry");
  // Tsai: x_u = x_d (1 + a r_d²) on normalised coordinates, a = κ1·f²; its series inverse
  // x_d = x_u (1 − a r² + 3a² r⁴ − 12a³ r⁶) gives the Brown–Conrady radial terms.
  const double a = kappa1 * focal * focal;
  const geo::PinholeIntrinsics k{sx * focal / dpx, focal / dpy, cx, cy, 0};
  const geo::BrownDistortion d{-a, 3 * a * a, -12 * a * a * a, 0, 0};
  // R = Rz(rz) Ry(ry) Rx(rx) as in Tsai's code; the world is in millimetres.
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(v[14], Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(v[13], Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(v[12], Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  geo::Rigid3 pose{R, Eigen::Vector3d(v[9], v[10], v[11]) / 1000.0};
  return geo::CameraModel(static_cast<int>(width), static_cast<int>(height), k, d, pose);
}

namespace {

// Whitespace-separated numbers, at most `max`.
Result<std::vector<double>> numbers(const char* text, std::size_t max, const std::string& what) {
  std::vector<double> out;
  const char* p = text ? text : "";
  for (;;) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') ++p;
    if (*p == '\0') return out;
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    if (end == p || !std::isfinite(v)) return invalid(fmt::format("{}: \"{:.20}\" is not a number", what, p));
    if (out.size() == max) return invalid(fmt::format("{}: more than {} numbers", what, max));
    out.push_back(v);
    p = end;
  }
}

// An OpenCV FileStorage value in XML: an opencv-matrix element (rows, cols, data) or a plain
// list of numbers. Read with GDAL's XML parser rather than cv::FileStorage, whose 4.6 parser
// crashes on malformed files (a NULL dereference, and allocations of what rows x cols claim;
// both found by fuzz_calib) — a calibration file from elsewhere must not take the tool down.
Result<std::vector<double>> opencv_values(CPLXMLNode* storage, const char* name, std::size_t max, const std::filesystem::path& file) {
  CPLXMLNode* node = CPLGetXMLNode(storage, name);
  const std::string what = fmt::format("{}: {}", file.string(), name);
  if (!node) return std::vector<double>{};
  if (!CPLGetXMLNode(node, "data")) return numbers(CPLGetXMLValue(node, nullptr, ""), max, what);
  auto rows = numbers(CPLGetXMLValue(node, "rows", ""), 1, what + ".rows");
  auto cols = numbers(CPLGetXMLValue(node, "cols", ""), 1, what + ".cols");
  if (!rows || !cols || rows->size() != 1 || cols->size() != 1 || (*rows)[0] < 0 || (*cols)[0] < 0) {
    return invalid(what + " is not an opencv-matrix (rows, cols, data)");
  }
  const double claimed = (*rows)[0] * (*cols)[0];
  if (claimed > static_cast<double>(max)) {
    return invalid(fmt::format("{} claims {} x {} values; at most {} are expected", what, (*rows)[0], (*cols)[0], max));
  }
  auto data = numbers(CPLGetXMLValue(node, "data", ""), max, what + ".data");
  if (!data) return std::move(data).error();
  if (static_cast<double>(data->size()) != claimed) {
    return invalid(fmt::format("{} holds {} values for {} x {}", what, data->size(), (*rows)[0], (*cols)[0]));
  }
  return data;
}

Result<std::unique_ptr<CPLXMLNode, XmlDeleter>> opencv_storage(const std::filesystem::path& file) {
  std::unique_ptr<CPLXMLNode, XmlDeleter> doc(CPLParseXMLFile(file.c_str()));
  if (!doc) {
    if (!std::filesystem::exists(file)) return make_error(ErrorCode::kNotFound, "cannot open " + file.string());
    return invalid(file.string() + " is not readable XML");
  }
  if (!CPLGetXMLNode(doc.get(), "=opencv_storage")) return invalid(file.string() + ": no <opencv_storage> element (not an OpenCV file?)");
  return doc;
}

}  // namespace

Result<geo::CameraModel> import_opencv_xml(const std::filesystem::path& intrinsics_xml, const std::filesystem::path& extrinsics_xml,
                                           int width, int height, double unit_m) {
  gdal_init();
  auto fi = opencv_storage(intrinsics_xml);
  if (!fi) return std::move(fi).error();
  auto fe = opencv_storage(extrinsics_xml);
  if (!fe) return std::move(fe).error();
  CPLXMLNode* si = CPLGetXMLNode(fi->get(), "=opencv_storage");
  CPLXMLNode* se = CPLGetXMLNode(fe->get(), "=opencv_storage");
  auto K = opencv_values(si, "camera_matrix", 9, intrinsics_xml);
  if (!K) return std::move(K).error();
  auto D = opencv_values(si, "distortion_coefficients", 14, intrinsics_xml);
  if (!D) return std::move(D).error();
  auto rvec = opencv_values(se, "rvec", 3, extrinsics_xml);
  if (!rvec) return std::move(rvec).error();
  auto tvec = opencv_values(se, "tvec", 3, extrinsics_xml);
  if (!tvec) return std::move(tvec).error();
  if (K->size() != 9) return invalid(intrinsics_xml.string() + ": no 3x3 camera_matrix");
  if (rvec->size() != 3 || tvec->size() != 3) return invalid(extrinsics_xml.string() + ": rvec and tvec must hold 3 numbers each");
  if (!(unit_m > 0)) return invalid("--unit-m must be positive");
  auto dc = [&](std::size_t i) { return D->size() > i ? (*D)[i] : 0.0; };
  cv::Matx33d R;
  cv::Rodrigues(cv::Vec3d((*rvec)[0], (*rvec)[1], (*rvec)[2]), R);
  geo::Rigid3 pose;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) pose.rotation(r, c) = R(r, c);
    pose.translation(r) = (*tvec)[static_cast<std::size_t>(r)] * unit_m;
  }
  const auto& k = *K;  // row-major 3x3
  return geo::CameraModel(width, height, {k[0], k[4], k[2], k[5], k[1]}, {dc(0), dc(1), dc(4), dc(2), dc(3)}, pose);
}

Result<Eigen::Matrix3d> import_homography_txt(const std::filesystem::path& txt) {
  std::ifstream in(txt);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read " + txt.string());
  Eigen::Matrix3d h;
  for (int i = 0; i < 9; ++i) {
    std::string tok;
    if (!(in >> tok)) return invalid(fmt::format("{} holds {} numbers; a homography needs 9", txt.string(), i));
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (*end != '\0' || !std::isfinite(v)) return invalid(fmt::format("{}: \"{}\" is not a number", txt.string(), tok));
    h(i / 3, i % 3) = v;
  }
  std::string extra;
  if (in >> extra) return invalid(txt.string() + " holds more than 9 numbers");
  if (std::fabs(h.determinant()) < 1e-15) return invalid(txt.string() + ": the matrix is singular");
  return h;
}

Result<std::vector<Eigen::Vector2d>> transform_xy(const std::vector<Eigen::Vector2d>& xy, int from_epsg, int to_epsg) {
  auto t = geometry::CrsTransform::create(from_epsg, to_epsg);
  if (!t) return invalid(t.error().message);
  std::vector<Eigen::Vector2d> out;
  for (const auto& p : xy) {
    auto q = t->forward(p);
    if (!q) return invalid(q.error().message);
    out.push_back(*q);
  }
  return out;
}

Result<std::vector<Eigen::Vector2d>> latlon_to_crs(const std::vector<Eigen::Vector2d>& lat_lon, int epsg) {
  std::vector<Eigen::Vector2d> lon_lat;
  for (const auto& ll : lat_lon) {
    if (!(std::fabs(ll.x()) <= 90 && std::fabs(ll.y()) <= 180)) {
      return invalid(fmt::format("({}, {}) is not a latitude/longitude", ll.x(), ll.y()));
    }
    lon_lat.emplace_back(ll.y(), ll.x());
  }
  return transform_xy(lon_lat, 4326, epsg);
}

Result<std::vector<Gcp>> import_latlon_gcps(const std::filesystem::path& json_file, const std::string& key, int epsg) {
  std::ifstream in(json_file);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read " + json_file.string());
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    return invalid(json_file.string() + " is not JSON: " + e.what());
  }
  if (!j.contains("points") || !j["points"].contains(key)) return invalid(json_file.string() + ": no camera \"" + key + "\" under \"points\"");
  const auto& cam = j["points"][key];
  if (!cam.contains("pts") || !cam.contains("2dpts") || cam["pts"].size() != cam["2dpts"].size()) {
    return invalid(json_file.string() + ": camera \"" + key + "\" needs \"pts\" and \"2dpts\" of equal length");
  }
  // Every point is a pair of numbers; anything else is named, not thrown.
  auto pair_at = [&](const char* list, std::size_t i) -> Result<Eigen::Vector2d> {
    const auto& p = cam[list][i];
    if (!p.is_array() || p.size() < 2 || !p[0].is_number() || !p[1].is_number()) {
      return invalid(fmt::format("{}: camera \"{}\": \"{}\"[{}] is not a pair of numbers", json_file.string(), key, list, i));
    }
    return Eigen::Vector2d(p[0].get<double>(), p[1].get<double>());
  };
  if (!cam["pts"].is_array()) return invalid(json_file.string() + ": camera \"" + key + "\": \"pts\" is not a list");
  std::vector<Eigen::Vector2d> ll, uv;
  for (std::size_t i = 0; i < cam["pts"].size(); ++i) {
    auto a = pair_at("pts", i);
    if (!a) return std::move(a).error();
    auto b = pair_at("2dpts", i);
    if (!b) return std::move(b).error();
    ll.push_back(*a);
    uv.push_back(*b);
  }
  auto xy = latlon_to_crs(ll, epsg);
  if (!xy) return std::move(xy).error();
  std::vector<Gcp> out;
  for (std::size_t i = 0; i < ll.size(); ++i) {
    out.push_back({"p" + std::to_string(i + 1), uv[i], {(*xy)[i].x(), (*xy)[i].y(), 0}});
  }
  return out;
}

Result<DsmTileResult> make_dsm_tile(const std::filesystem::path& dsm_in, const geo::CameraModel& camera, int site_epsg,
                                    const Eigen::Vector3d& origin, const std::filesystem::path& tile_out,
                                    const DsmTileOptions& options) {
  gdal_init();
  std::error_code ec;
  if (std::filesystem::exists(tile_out, ec) && std::filesystem::equivalent(dsm_in, tile_out, ec)) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("-o {} is the input DSM: refusing to replace the DSM with its crop", tile_out.string()));
  }
  GDALDatasetH src = GDALOpen(dsm_in.c_str(), GA_ReadOnly);
  if (!src) return make_error(ErrorCode::kCorrupt, fmt::format("{} cannot be read as a raster: {}", dsm_in.string(), CPLGetLastErrorMsg()));
  double gt[6];
  GDALGetGeoTransform(src, gt);
  double zmin = 0, zmax = 0;
  int ok_min = 0, ok_max = 0;
  GDALRasterBandH band = GDALGetRasterBand(src, 1);
  zmin = GDALGetRasterMinimum(band, &ok_min);
  zmax = GDALGetRasterMaximum(band, &ok_max);
  if (!ok_min || !ok_max) {
    double mm[2];
    GDALComputeRasterMinMax(band, FALSE, mm);
    zmin = mm[0];
    zmax = mm[1];
  }
  // What the camera can see: every border and grid pixel's ray to the lowest surface, or to
  // the maximum range when it never gets there.
  const double ground = zmin - origin.z();
  const Eigen::Vector3d c = camera.centre_in_site();
  double x0 = c.x(), x1 = c.x(), y0 = c.y(), y1 = c.y();
  for (int gy = 0; gy <= 16; ++gy) {
    for (int gx = 0; gx <= 16; ++gx) {
      const geo::Ray r = camera.ray_through({gx / 16.0 * (camera.width() - 1), gy / 16.0 * (camera.height() - 1)});
      double t = options.max_range_m;
      if (r.direction.z() < 0) t = std::min(t, (ground - r.origin.z()) / r.direction.z());
      const Eigen::Vector3d p = r.at(std::max(0.0, t));
      x0 = std::min(x0, p.x());
      x1 = std::max(x1, p.x());
      y0 = std::min(y0, p.y());
      y1 = std::max(y1, p.y());
    }
  }
  const double m = options.margin_m;
  const Eigen::Vector4d bounds(x0 - m + origin.x(), y0 - m + origin.y(), x1 + m + origin.x(), y1 + m + origin.y());
  const double res = std::fabs(gt[1]);
  std::vector<std::string> args = {"-t_srs", "EPSG:" + std::to_string(site_epsg), "-te", fmt::format("{:.3f}", bounds[0]),
                                   fmt::format("{:.3f}", bounds[1]), fmt::format("{:.3f}", bounds[2]),
                                   fmt::format("{:.3f}", bounds[3]), "-tr", fmt::format("{}", res), fmt::format("{}", res),
                                   "-tap", "-r", "bilinear", "-dstnodata", "-9999", "-of", "GTiff", "-co", "COMPRESS=DEFLATE",
                                   "-overwrite"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  GDALWarpAppOptions* wopts = GDALWarpAppOptionsNew(argv.data(), nullptr);
  int usage_error = 0;
  // Written beside the output and renamed over it once complete: a failed run leaves an
  // existing tile as it was and no partial file behind.
  const std::filesystem::path tmp =
      tile_out.parent_path() / fmt::format(".{}.{}.partial.tif", tile_out.filename().string(), static_cast<long>(::getpid()));
  auto discard = [&] {
    std::filesystem::remove(tmp, ec);
    std::filesystem::remove(tmp.string() + ".aux.xml", ec);
  };
  GDALDatasetH out = GDALWarp(tmp.c_str(), nullptr, 1, &src, wopts, &usage_error);
  GDALWarpAppOptionsFree(wopts);
  if (!out) {
    const std::string why = CPLGetLastErrorMsg();
    GDALClose(src);
    discard();
    return make_error(ErrorCode::kIo, "warping " + dsm_in.string() + " to " + tile_out.string() + ": " + why);
  }
  DsmTileResult result{bounds, GDALGetRasterXSize(out), GDALGetRasterYSize(out)};
  CPLErrorReset();
  GDALClose(out);  // writes the file out (GDAL 3.6's GDALClose reports failures only through CPLGetLastErrorType)
  const bool flushed = CPLGetLastErrorType() < CE_Failure;
  GDALClose(src);
  (void)zmax;
  if (!flushed) {
    const std::string why = CPLGetLastErrorMsg();
    discard();
    return make_error(ErrorCode::kIo, "writing " + tile_out.string() + ": " + why);
  }
  std::filesystem::rename(tmp, tile_out, ec);
  if (ec) {
    discard();
    return make_error(ErrorCode::kIo, fmt::format("moving the tile into place at {}: {}", tile_out.string(), ec.message()));
  }
  std::filesystem::remove(tmp.string() + ".aux.xml", ec);
  return result;
}

}  // namespace livemap::calib
