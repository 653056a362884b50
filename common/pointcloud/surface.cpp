#include "common/pointcloud/surface.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <mutex>

#include <fmt/format.h>
#include <gdal_priv.h>
#include <tiffio.h>
#include <unistd.h>
#include <ogr_spatialref.h>

namespace livemap::pointcloud {
namespace {

void register_gdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);
  });
}

// Metres per unit of the EPSG linear units a VerticalUnitsGeoKey names.
double epsg_unit_metres(int code) {
  switch (code) {
    case 9001: return 1.0;                 // metre
    case 9002: return 0.3048;              // international foot
    case 9003: return 1200.0 / 3937.0;     // US survey foot
    case 9036: return 1000.0;              // kilometre
    default: return 0;
  }
}

std::string srs_name(const OGRSpatialReference& s) {
  const char* n = s.GetName();
  return n ? n : "unnamed CRS";
}

std::string srs_wkt(const OGRSpatialReference& s) {
  char* w = nullptr;
  const char* opts[] = {"FORMAT=WKT2_2019", nullptr};
  s.exportToWkt(&w, opts);
  std::string out = w ? w : "";
  CPLFree(w);
  return out;
}

// The EPSG code of a CRS when PROJ's database holds one it is fully equivalent to.
int identify_epsg(OGRSpatialReference& s, const Eigen::Vector2d& inside) {
  if (const char* code = s.GetAuthorityCode(nullptr); code && s.GetAuthorityName(nullptr) &&
                                                      std::strcmp(s.GetAuthorityName(nullptr), "EPSG") == 0) {
    return std::atoi(code);
  }
  int n = 0;
  int* confidence = nullptr;
  OGRSpatialReferenceH* matches = s.FindMatches(nullptr, &n, &confidence);
  int epsg = 0;
  for (int i = 0; i < n && epsg == 0; ++i) {
    auto* m = OGRSpatialReference::FromHandle(matches[i]);
    const char* auth = m->GetAuthorityName(nullptr);
    if (confidence[i] == 100 && auth && std::strcmp(auth, "EPSG") == 0) epsg = std::atoi(m->GetAuthorityCode(nullptr));
  }
  OSRFreeSRSArray(matches);
  CPLFree(confidence);
  if (epsg != 0 || !s.IsProjected()) return epsg;
  // PROJ matches by name too, and files written by ESRI-flavoured tools name datums their own
  // way. Second try: the EPSG projected CRSs used where the data lies whose projection
  // (as a PROJ string) and datum code are the same.
  const char* datum = s.GetAuthorityCode("DATUM");
  char* mine_c = nullptr;
  if (s.exportToProj4(&mine_c) != OGRERR_NONE) return 0;
  const std::string mine = mine_c ? mine_c : "";
  CPLFree(mine_c);
  OGRSpatialReference geo;
  geo.CopyGeogCSFrom(&s);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_geo(OGRCreateCoordinateTransformation(&s, &geo));
  double lon = inside[0], lat = inside[1];
  if (!to_geo || !to_geo->Transform(1, &lon, &lat)) return 0;
  int count = 0;
  OSRCRSInfo** list = OSRGetCRSInfoListFromDatabase("EPSG", nullptr, &count);
  for (int i = 0; i < count && epsg == 0; ++i) {
    const OSRCRSInfo* c = list[i];
    if (c->eType != OSR_CRS_TYPE_PROJECTED || c->bDeprecated || !c->bBboxValid) continue;
    if (lon < c->dfWestLongitudeDeg || lon > c->dfEastLongitudeDeg || lat < c->dfSouthLatitudeDeg || lat > c->dfNorthLatitudeDeg) continue;
    OGRSpatialReference cand;
    if (cand.importFromEPSG(std::atoi(c->pszCode)) != OGRERR_NONE) continue;
    const char* cand_datum = cand.GetAuthorityCode("DATUM");
    if (datum && (!cand_datum || std::strcmp(datum, cand_datum) != 0)) continue;
    char* theirs = nullptr;
    if (cand.exportToProj4(&theirs) == OGRERR_NONE && theirs && mine == theirs) epsg = std::atoi(c->pszCode);
    CPLFree(theirs);
  }
  OSRDestroyCRSInfoList(list);
  return epsg;
}

// GDAL reads GeoTIFF keys only from a TIFF. The file's key directory, double and ASCII
// parameters are written as those tags into a 1×1 TIFF (libtiff, with the three tags
// registered), which GDAL's GTiff driver then interprets with libgeotiff — user-defined
// projections included — into an SRS.
void register_geotiff_tags(TIFF* tif) {
  static const TIFFFieldInfo kInfo[] = {
      {34735, -1, -1, TIFF_SHORT, FIELD_CUSTOM, 1, 1, const_cast<char*>("GeoKeyDirectoryTag")},
      {34736, -1, -1, TIFF_DOUBLE, FIELD_CUSTOM, 1, 1, const_cast<char*>("GeoDoubleParamsTag")},
      {34737, -1, -1, TIFF_ASCII, FIELD_CUSTOM, 1, 0, const_cast<char*>("GeoAsciiParamsTag")},
  };
  TIFFMergeFieldInfo(tif, kInfo, 3);
}
TIFFExtendProc previous_extender = nullptr;
void geotiff_tag_extender(TIFF* tif) {
  register_geotiff_tags(tif);
  if (previous_extender) previous_extender(tif);
}

Result<std::string> wkt_from_geokeys(const LasHeader& h, const std::string& file) {
  const LasVlr *keys = nullptr, *doubles = nullptr, *ascii = nullptr;
  for (const auto& v : h.vlrs) {
    if (v.user_id != "LASF_Projection") continue;
    if (v.record_id == 34735) keys = &v;
    if (v.record_id == 34736) doubles = &v;
    if (v.record_id == 34737) ascii = &v;
  }
  if (!keys || keys->data.size() < 8 || keys->data.size() % 2 != 0) {
    return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: its GeoKeyDirectory (LASF_Projection 34735) is empty or broken", file));
  }
  static std::once_flag once;
  std::call_once(once, [] { previous_extender = TIFFSetTagExtender(geotiff_tag_extender); });
  char name[] = "/tmp/livemap-geokeys-XXXXXX";
  const int fd = ::mkstemp(name);
  if (fd < 0) return make_error(ErrorCode::kIo, "cannot create a temporary file for the GeoTIFF keys");
  ::close(fd);
  struct Remove {
    const char* path;
    ~Remove() { ::unlink(path); }
  } remove_file{name};
  TIFF* tif = TIFFOpen(name, "w");
  if (!tif) return make_error(ErrorCode::kIo, "libtiff cannot write the GeoTIFF keys");
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, 1);
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, 1);
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 8);
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
  TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  std::vector<uint16_t> k(keys->data.size() / 2);
  std::memcpy(k.data(), keys->data.data(), keys->data.size());
  TIFFSetField(tif, 34735, static_cast<uint32_t>(k.size()), k.data());
  std::vector<double> d;
  if (doubles && doubles->data.size() >= 8) {
    d.resize(doubles->data.size() / 8);
    std::memcpy(d.data(), doubles->data.data(), d.size() * 8);
    TIFFSetField(tif, 34736, static_cast<uint32_t>(d.size()), d.data());
  }
  std::string a;
  if (ascii && !ascii->data.empty()) {
    a.assign(ascii->data.begin(), ascii->data.end());
    while (!a.empty() && a.back() == '\0') a.pop_back();
    TIFFSetField(tif, 34737, a.c_str());
  }
  uint8_t pixel = 0;
  TIFFWriteScanline(tif, &pixel, 0, 0);
  TIFFClose(tif);
  CPLErrorReset();
  std::unique_ptr<GDALDataset, void (*)(GDALDataset*)> ds(static_cast<GDALDataset*>(GDALOpen(name, GA_ReadOnly)),
                                                          [](GDALDataset* x) { if (x) GDALClose(x); });
  const OGRSpatialReference* srs = ds ? ds->GetSpatialRef() : nullptr;
  if (!srs) {
    return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: GDAL finds no CRS in its GeoTIFF keys (LASF_Projection 34735): {}", file,
                                                       CPLGetLastErrorMsg()));
  }
  return srs_wkt(*srs);
}

}  // namespace

struct PointTransform::Impl {
  double h_factor = 1, v_factor = 1;
  std::string wkt, name, source, note;
  int epsg = 0;
  std::unique_ptr<OGRCoordinateTransformation> reproject;  // null: scale only
  mutable std::vector<double> xs, ys;
};

Result<PointTransform> PointTransform::create(const LasReader& reader, const std::string& srs_override,
                                              const std::string& target_srs) {
  register_gdal();
  const std::string file = reader.path().string();
  auto impl = std::make_shared<Impl>();
  OGRSpatialReference src;
  src.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  const LasCrs crs = reader.crs();
  std::string from;
  double vertical_unit = 0;
  std::string vertical_from;
  if (!srs_override.empty()) {
    if (src.SetFromUserInput(srs_override.c_str()) != OGRERR_NONE) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("--srs \"{}\" is not a CRS GDAL can read", srs_override));
    }
    from = "--srs";
  } else if (!crs.wkt.empty()) {
    if (src.importFromWkt(crs.wkt.c_str()) != OGRERR_NONE || (!src.IsProjected() && !src.IsGeographic())) {
      return make_error(ErrorCode::kCorrupt,
                        fmt::format("LAS {}: the CRS in its {} cannot be read (\"{}…\"); give the CRS with --srs", file,
                                    crs.wkt_source, crs.wkt.substr(0, 60)));
    }
    from = crs.wkt_source;
  } else if (crs.has_geokeys) {
    // GDAL (libgeotiff) interprets the keys, EPSG codes and user-defined projections alike.
    auto wkt = wkt_from_geokeys(reader.header(), file);
    if (!wkt) return wkt.error();
    if (src.importFromWkt(wkt->c_str()) != OGRERR_NONE || (!src.IsProjected() && !src.IsGeographic())) {
      return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: the CRS of its GeoTIFF keys (LASF_Projection 34735) cannot be "
                                                         "read; give the CRS with --srs", file));
    }
    from = crs.geokey_projected > 0 && crs.geokey_projected < 32767 ? fmt::format("GeoTIFF keys (EPSG:{})", crs.geokey_projected)
                                                                    : std::string("GeoTIFF keys (user-defined projection)");
    if (crs.geokey_vertical_units != 0) {
      vertical_unit = epsg_unit_metres(crs.geokey_vertical_units);
      if (vertical_unit == 0) {
        return make_error(ErrorCode::kInvalidArgument, fmt::format("LAS {}: VerticalUnitsGeoKey {} is not a unit livemap knows "
                                                                   "(9001 metre, 9002 foot, 9003 US survey foot)", file,
                                                                   crs.geokey_vertical_units));
      }
      vertical_from = fmt::format("VerticalUnitsGeoKey {}", crs.geokey_vertical_units);
    }
  } else {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("LAS {}: declares no CRS (no WKT record 2112 and no GeoTIFF keys 34735); give it with --srs "
                                  "EPSG:N", file));
  }
  src.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  impl->source = srs_name(src);
  // z units: a compound CRS's vertical part, else the vertical-units key, else the
  // horizontal unit (the convention of LAS files that declare no vertical CRS).
  if (src.IsCompound()) {
    const char* unit = nullptr;
    vertical_unit = src.GetTargetLinearUnits("VERT_CS", &unit);
    vertical_from = fmt::format("the vertical CRS ({})", unit ? unit : "?");
  }
  OGRSpatialReference horizontal(src);
  if (horizontal.IsCompound()) horizontal.StripVertical();
  horizontal.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  const char* unit_name = nullptr;
  const double h_unit = horizontal.IsProjected() ? horizontal.GetLinearUnits(&unit_name) : 0;
  if (vertical_unit == 0) {
    vertical_unit = h_unit > 0 ? h_unit : 1.0;
    vertical_from = h_unit > 0 ? fmt::format("the horizontal unit ({}); the file names no vertical CRS", unit_name ? unit_name : "?")
                               : "assumed metres; the file names no vertical CRS";
  }
  impl->v_factor = vertical_unit;

  OGRSpatialReference out;
  out.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  if (!target_srs.empty()) {
    if (out.SetFromUserInput(target_srs.c_str()) != OGRERR_NONE) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("--t-srs \"{}\" is not a CRS GDAL can read", target_srs));
    }
    if (out.IsCompound()) out.StripVertical();
    out.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    if (!out.IsProjected() || std::fabs(out.GetLinearUnits() - 1.0) > 1e-12) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("--t-srs \"{}\" must be a projected CRS in metres", target_srs));
    }
  } else {
    if (!horizontal.IsProjected()) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("LAS {}: its CRS ({}) is geographic; a DSM needs a projected CRS in metres: give one with "
                                    "--t-srs EPSG:N", file, impl->source));
    }
    out = horizontal;
    if (std::fabs(h_unit - 1.0) > 1e-12) out.SetLinearUnitsAndUpdateParameters(SRS_UL_METER, 1.0);
    out.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  }
  // A point of the data in the output CRS, to find the EPSG codes used there.
  const LasHeader& hd = reader.header();
  Eigen::Vector2d inside((hd.min[0] + hd.max[0]) / 2, (hd.min[1] + hd.max[1]) / 2);
  if (!target_srs.empty()) {
    std::unique_ptr<OGRCoordinateTransformation> ct(OGRCreateCoordinateTransformation(&horizontal, &out));
    if (ct) ct->Transform(1, &inside[0], &inside[1]);
  } else {
    inside *= h_unit;
  }
  impl->epsg = identify_epsg(out, inside);
  if (impl->epsg != 0) {
    OGRSpatialReference coded;
    if (coded.importFromEPSG(impl->epsg) == OGRERR_NONE) {
      coded.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
      out = coded;
    }
  }
  impl->name = srs_name(out);
  impl->wkt = srs_wkt(out);
  OGRSpatialReference horizontal_metres(horizontal);
  if (horizontal_metres.IsProjected() && std::fabs(h_unit - 1.0) > 1e-12) horizontal_metres.SetLinearUnitsAndUpdateParameters(SRS_UL_METER, 1.0);
  const char* ignore_names[] = {"IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES", "CRITERION=EQUIVALENT", nullptr};
  // The default output is the file's own projection in metres (its EPSG code found by an
  // equivalence): scaling is exact. A target CRS equal to it gets the same.
  if (horizontal.IsProjected() && (target_srs.empty() || horizontal_metres.IsSame(&out, ignore_names))) {
    impl->h_factor = h_unit;
  } else {
    impl->h_factor = 1;
    impl->reproject.reset(OGRCreateCoordinateTransformation(&horizontal, &out));
    if (!impl->reproject) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("LAS {}: PROJ has no transformation from {} to {}", file,
                                                                 impl->source, impl->name));
    }
  }
  impl->note = fmt::format("CRS from {}: {}; output {}{} in metres ({}); z ×{} from {}", from, impl->source, impl->name,
                           impl->epsg ? fmt::format(" (EPSG:{})", impl->epsg) : std::string(),
                           impl->reproject ? "reprojected through PROJ" : fmt::format("x, y ×{}", impl->h_factor),
                           impl->v_factor, vertical_from);
  return PointTransform(std::move(impl));
}

Status PointTransform::apply(std::span<LasPoint> pts) const {
  const Impl& m = *impl_;
  if (!m.reproject) {
    const double h = m.h_factor, v = m.v_factor;
    for (auto& p : pts) p.x *= h, p.y *= h, p.z *= v;
    return ok();
  }
  m.xs.resize(pts.size());
  m.ys.resize(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) m.xs[i] = pts[i].x, m.ys[i] = pts[i].y;
  std::vector<int> success(pts.size());
  m.reproject->Transform(static_cast<int>(pts.size()), m.xs.data(), m.ys.data(), nullptr, success.data());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (!success[i]) return make_error(ErrorCode::kInvalidArgument, fmt::format("point {:.3f} {:.3f} cannot be reprojected to {}", pts[i].x, pts[i].y, m.name));
    pts[i].x = m.xs[i], pts[i].y = m.ys[i], pts[i].z *= m.v_factor;
  }
  return ok();
}

Eigen::Vector4d PointTransform::output_bounds(const LasHeader& h) const {
  const Impl& m = *impl_;
  if (!m.reproject) return {h.min[0] * m.h_factor, h.min[1] * m.h_factor, h.max[0] * m.h_factor, h.max[1] * m.h_factor};
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  m.reproject->TransformBounds(h.min[0], h.min[1], h.max[0], h.max[1], &x0, &y0, &x1, &y1, 21);
  return {x0, y0, x1, y1};
}

const std::string& PointTransform::output_wkt() const { return impl_->wkt; }
int PointTransform::output_epsg() const { return impl_->epsg; }
const std::string& PointTransform::output_name() const { return impl_->name; }
const std::string& PointTransform::source_name() const { return impl_->source; }
double PointTransform::horizontal_factor() const { return impl_->h_factor; }
double PointTransform::vertical_factor() const { return impl_->v_factor; }
const std::string& PointTransform::units_note() const { return impl_->note; }

namespace {

// Fills NaN cells of `grid` from the measured cells within `radius` cells by inverse-distance
// weighting (power 2), ring by ring: a hole takes the measured cells of the nearest rings
// until it has at least 6 (or the radius ends), so a small gap is filled from its rim and a
// large one from the closest measurements around it. Reads the measured cells only, so the
// result does not depend on the order holes are visited.
uint64_t fill_holes(std::vector<float>& grid, int w, int h, int radius, uint64_t* left_empty) {
  const std::vector<float> src = grid;
  uint64_t filled = 0, empty = 0;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const std::size_t at = static_cast<std::size_t>(j) * static_cast<std::size_t>(w) + static_cast<std::size_t>(i);
      if (!std::isnan(src[at])) continue;
      double sw = 0, swz = 0;
      int found = 0;
      for (int r = 1; r <= radius && found < 6; ++r) {
        const double r2max = static_cast<double>(r) * r;
        for (int dj = -r; dj <= r; ++dj) {
          const int jj = j + dj;
          if (jj < 0 || jj >= h) continue;
          // Only the ring r: the cells whose Chebyshev distance is r.
          const int step = (dj == -r || dj == r) ? 1 : 2 * r;
          for (int di = -r; di <= r; di += step) {
            const int ii = i + di;
            if (ii < 0 || ii >= w) continue;
            const double d2 = static_cast<double>(di) * di + static_cast<double>(dj) * dj;
            if (d2 > r2max * 2.0 || d2 > static_cast<double>(radius) * radius) continue;
            const float v = src[static_cast<std::size_t>(jj) * static_cast<std::size_t>(w) + static_cast<std::size_t>(ii)];
            if (std::isnan(v)) continue;
            sw += 1.0 / d2;
            swz += v / d2;
            ++found;
          }
        }
      }
      if (found > 0) {
        grid[at] = static_cast<float>(swz / sw);
        ++filled;
      } else {
        ++empty;
      }
    }
  }
  *left_empty = empty;
  return filled;
}

}  // namespace

Result<SurfaceGrid> rasterize(LasReader& reader, const PointTransform& transform, const RasterOptions& o) {
  const std::string file = reader.path().string();
  if (!(o.cell_m > 0) || !std::isfinite(o.cell_m)) return make_error(ErrorCode::kInvalidArgument, "--cell must be a positive size in metres");
  const LasHeader& hd = reader.header();
  const Eigen::Vector4d b = transform.output_bounds(hd);
  if (!(b[2] >= b[0]) || !(b[3] >= b[1]) || !b.allFinite()) {
    return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: header bounds (min/max x, y) {:.3f} {:.3f} {:.3f} {:.3f} are not "
                                                       "an extent", file, hd.min[0], hd.min[1], hd.max[0], hd.max[1]));
  }
  SurfaceGrid g;
  g.cell = o.cell_m;
  g.wkt = transform.output_wkt();
  g.epsg = transform.output_epsg();
  // Cell edges on multiples of the cell size, so rasters of one area line up.
  g.x0 = std::floor(b[0] / o.cell_m) * o.cell_m;
  g.y_top = std::ceil(b[3] / o.cell_m) * o.cell_m;
  if (g.y_top == b[3]) g.y_top += o.cell_m;
  const double w = std::floor((b[2] - g.x0) / o.cell_m) + 1, hgt = std::floor((g.y_top - b[1]) / o.cell_m) + 1;
  constexpr double kMaxCells = 256.0 * 1024 * 1024;
  if (w * hgt > kMaxCells) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("LAS {}: its extent at {} m cells is {:.0f} x {:.0f} cells, more than "
                                                               "{:.0f}; use a larger --cell", file, o.cell_m, w, hgt, kMaxCells));
  }
  g.width = static_cast<int>(w);
  g.height = static_cast<int>(hgt);
  const std::size_t cells = static_cast<std::size_t>(g.width) * static_cast<std::size_t>(g.height);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  g.dsm.assign(cells, -std::numeric_limits<float>::infinity());
  std::vector<float> ground_sum;
  std::vector<uint32_t> ground_n;
  if (o.want_dem) ground_sum.assign(cells, 0.f), ground_n.assign(cells, 0);
  bool use_class[256];
  if (o.dsm_classes.empty()) {
    std::fill(use_class, use_class + 256, true);
    use_class[7] = use_class[18] = false;  // low and high noise
  } else {
    std::fill(use_class, use_class + 256, false);
    for (int c : o.dsm_classes) {
      if (c < 0 || c > 255) return make_error(ErrorCode::kInvalidArgument, fmt::format("--classes: {} is not an ASPRS class (0–255)", c));
      use_class[c] = true;
    }
  }
  // The header's bounds are in file units; a point outside them by more than rounding means
  // the header is wrong and the grid would not hold it.
  const double inv = 1.0 / o.cell_m;
  const double slack = 0.5 * o.cell_m;
  uint64_t outside = 0;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<LasPoint> chunk(std::max<std::size_t>(o.chunk_points, 1));
  if (auto st = reader.rewind(); !st) return st.error();
  for (;;) {
    auto n = reader.read(chunk);
    if (!n) return n.error();
    if (*n == 0) break;
    std::span<LasPoint> pts(chunk.data(), *n);
    if (auto st = transform.apply(pts); !st) return make_error(st.error().code, fmt::format("LAS {}: {}", file, st.error().message));
    g.points_read += *n;
    for (const LasPoint& p : pts) {
      if (p.withheld) {
        ++g.points_withheld;
        continue;
      }
      const double fi = (p.x - g.x0) * inv, fj = (g.y_top - p.y) * inv;
      int i = static_cast<int>(fi), j = static_cast<int>(fj);
      if (fi < 0 || fj < 0 || i >= g.width || j >= g.height) {
        if (p.x < b[0] - slack || p.x > b[2] + slack || p.y < b[1] - slack || p.y > b[3] + slack) {
          ++outside;
          continue;
        }
        i = std::clamp(i, 0, g.width - 1);
        j = std::clamp(j, 0, g.height - 1);
      }
      const std::size_t at = static_cast<std::size_t>(j) * static_cast<std::size_t>(g.width) + static_cast<std::size_t>(i);
      if (use_class[p.classification] && (!o.first_returns_only || p.return_number <= 1)) {
        const float z = static_cast<float>(p.z);
        if (z > g.dsm[at]) g.dsm[at] = z;
        ++g.points_used_dsm;
      }
      if (o.want_dem && p.classification == 2) {
        ground_sum[at] += static_cast<float>(p.z);
        ++ground_n[at];
        ++g.points_ground;
      }
    }
  }
  g.seconds_binning = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (outside > 0) {
    return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: {} points lie outside the header's bounds (min/max x, y); the header "
                                                       "is wrong", file, outside));
  }
  for (float& v : g.dsm) {
    if (std::isinf(v)) {
      v = nan;
    } else {
      ++g.dsm_cells_measured;
    }
  }
  const double fill_r = o.fill_radius_m < 0 ? 3 * o.cell_m : o.fill_radius_m;
  g.dsm_cells_filled = fill_holes(g.dsm, g.width, g.height, static_cast<int>(std::floor(fill_r / o.cell_m)), &g.dsm_cells_nodata);
  if (o.want_dem) {
    g.dem.assign(cells, nan);
    for (std::size_t c = 0; c < cells; ++c) {
      if (ground_n[c] > 0) {
        g.dem[c] = ground_sum[c] / static_cast<float>(ground_n[c]);
        ++g.dem_cells_measured;
      }
    }
    if (g.points_ground == 0) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("LAS {}: no point is classified ground (class 2), so there is no DEM to make", file));
    }
    g.dem_cells_filled = fill_holes(g.dem, g.width, g.height, static_cast<int>(std::floor(o.dem_radius_m / o.cell_m)), &g.dem_cells_nodata);
  }
  if (g.dsm_cells_measured == 0) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("LAS {}: no point passes the class and return filters", file));
  }
  return g;
}

namespace {
struct DatasetCloser {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};
}  // namespace

Status write_geotiff(const SurfaceGrid& g, const std::vector<float>& band, const std::filesystem::path& file,
                     const std::string& description) {
  register_gdal();
  if (band.size() != static_cast<std::size_t>(g.width) * static_cast<std::size_t>(g.height)) {
    return make_error(ErrorCode::kInternal, "write_geotiff: band size does not match the grid");
  }
  CPLErrorReset();
  const std::filesystem::path partial = file.string() + ".partial";
  auto fail = [&](const std::string& what) {
    std::error_code ec;
    std::filesystem::remove(partial, ec);
    return make_error(ErrorCode::kIo, fmt::format("GeoTIFF {}: {}: {}", file.string(), what, CPLGetLastErrorMsg()));
  };
  GDALDriver* drv = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!drv) return make_error(ErrorCode::kInternal, "GDAL has no GTiff driver");
  const char* opts[] = {"COMPRESS=DEFLATE", "PREDICTOR=3", "TILED=YES", nullptr};
  {
    std::unique_ptr<GDALDataset, DatasetCloser> ds(drv->Create(partial.c_str(), g.width, g.height, 1, GDT_Float32, const_cast<char**>(opts)));
    if (!ds) return fail("cannot be created");
    double gt[6] = {g.x0, g.cell, 0, g.y_top, 0, -g.cell};
    ds->SetGeoTransform(gt);
    OGRSpatialReference srs;
    if (srs.importFromWkt(g.wkt.c_str()) != OGRERR_NONE) return fail("the grid's CRS cannot be read back");
    ds->SetSpatialRef(&srs);
    ds->SetMetadataItem("LIVEMAP_SURFACE", description.c_str());
    ds->SetMetadataItem("LIVEMAP_UNITS", "x, y and z in metres");
    GDALRasterBand* rb = ds->GetRasterBand(1);
    constexpr float kNodata = -9999.f;
    rb->SetNoDataValue(kNodata);
    rb->SetUnitType("metre");
    rb->SetDescription(description.c_str());
    std::vector<float> out(band);
    for (float& v : out) {
      if (std::isnan(v)) v = kNodata;
    }
    if (rb->RasterIO(GF_Write, 0, 0, g.width, g.height, out.data(), g.width, g.height, GDT_Float32, 0, 0) != CE_None) {
      return fail("writing the band failed");
    }
    ds->FlushCache();
    if (CPLGetLastErrorType() == CE_Failure) return fail("flushing failed");
  }
  std::error_code ec;
  std::filesystem::rename(partial, file, ec);
  if (ec) {
    std::filesystem::remove(partial, ec);
    return make_error(ErrorCode::kIo, fmt::format("GeoTIFF {}: cannot be moved into place: {}", file.string(), ec.message()));
  }
  return ok();
}

bool is_las_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  char sig[4] = {};
  return in.read(sig, 4) && std::memcmp(sig, "LASF", 4) == 0;
}

Result<SurfacePoints> load_surface_points(const std::filesystem::path& file, const std::string& srs_override) {
  register_gdal();
  if (!std::filesystem::exists(file)) return make_error(ErrorCode::kNotFound, fmt::format("{} does not exist", file.string()));
  SurfacePoints out;
  if (is_las_file(file) || file.extension() == ".laz" || file.extension() == ".las") {
    auto r = LasReader::open(file);
    if (!r) return r.error();
    auto t = PointTransform::create(*r, srs_override);
    if (!t) return t.error();
    out.kind = "LAS";
    out.wkt = t->output_wkt();
    out.crs_name = t->output_name();
    out.points.reserve(static_cast<std::size_t>(r->header().point_count));
    std::vector<LasPoint> chunk(65536);
    for (;;) {
      auto n = r->read(chunk);
      if (!n) return n.error();
      if (*n == 0) break;
      std::span<LasPoint> pts(chunk.data(), *n);
      if (auto st = t->apply(pts); !st) return st.error();
      for (const auto& p : pts) {
        if (p.withheld || p.classification == 7 || p.classification == 18) continue;
        out.points.emplace_back(p.x, p.y, p.z);
      }
    }
    return out;
  }
  std::unique_ptr<GDALDataset, DatasetCloser> ds(static_cast<GDALDataset*>(GDALOpen(file.c_str(), GA_ReadOnly)));
  if (!ds || ds->GetRasterCount() < 1) {
    return make_error(ErrorCode::kCorrupt, fmt::format("{} is neither a LAS file nor a raster GDAL reads: {}", file.string(), CPLGetLastErrorMsg()));
  }
  double gt[6];
  if (ds->GetGeoTransform(gt) != CE_None || gt[2] != 0 || gt[4] != 0) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("DSM {} has no north-up geotransform", file.string()));
  }
  OGRSpatialReference srs;
  if (!srs_override.empty()) {
    if (srs.SetFromUserInput(srs_override.c_str()) != OGRERR_NONE) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("--srs \"{}\" is not a CRS GDAL can read", srs_override));
    }
  } else if (const OGRSpatialReference* s = ds->GetSpatialRef()) {
    srs = *s;
  } else {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("DSM {} has no CRS; give it with --srs", file.string()));
  }
  if (srs.IsCompound()) srs.StripVertical();
  if (!srs.IsProjected() || std::fabs(srs.GetLinearUnits() - 1.0) > 1e-12) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("DSM {} is not in a projected CRS in metres ({})", file.string(), srs_name(srs)));
  }
  out.kind = "DSM raster";
  out.wkt = srs_wkt(srs);
  out.crs_name = srs_name(srs);
  out.spacing_m = std::min(std::fabs(gt[1]), std::fabs(gt[5]));
  const int w = ds->GetRasterXSize(), h = ds->GetRasterYSize();
  GDALRasterBand* band = ds->GetRasterBand(1);
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  std::vector<float> row(static_cast<std::size_t>(w));
  for (int j = 0; j < h; ++j) {
    if (band->RasterIO(GF_Read, 0, j, w, 1, row.data(), w, 1, GDT_Float32, 0, 0) != CE_None) {
      return make_error(ErrorCode::kCorrupt, fmt::format("DSM {}: reading row {} failed: {}", file.string(), j, CPLGetLastErrorMsg()));
    }
    for (int i = 0; i < w; ++i) {
      const float v = row[static_cast<std::size_t>(i)];
      if (!std::isfinite(v) || (has_nodata && static_cast<double>(v) == nodata)) continue;
      out.points.emplace_back(gt[0] + (i + 0.5) * gt[1], gt[3] + (j + 0.5) * gt[5], v);
    }
  }
  return out;
}

bool same_crs(const std::string& wkt_a, const std::string& wkt_b) {
  register_gdal();
  OGRSpatialReference a, b;
  if (a.importFromWkt(wkt_a.c_str()) != OGRERR_NONE || b.importFromWkt(wkt_b.c_str()) != OGRERR_NONE) return false;
  const char* opts[] = {"IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES", "CRITERION=EQUIVALENT_EXCEPT_AXIS_ORDER_GEOGCRS", nullptr};
  return a.IsSame(&b, opts);
}

}  // namespace livemap::pointcloud
