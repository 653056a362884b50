#include <cmath>
#include <cstring>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "common/pointcloud/las.hpp"
#include "common/pointcloud/surface.hpp"
#include "tests/support/support.hpp"

namespace livemap::pointcloud {
namespace {

namespace fs = std::filesystem;

// The Oregon Lambert projection in international feet, as the Autzen files declare it.
const char* kOregonFeetWkt =
    R"(PROJCS["NAD_1983_HARN_Lambert_Conformal_Conic",GEOGCS["GCS_North_American_1983_HARN",DATUM["NAD83_High_Accuracy_Regional_Network",SPHEROID["GRS_1980",6378137,298.257222101,AUTHORITY["EPSG","7019"]],AUTHORITY["EPSG","6152"]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Lambert_Conformal_Conic_2SP"],PARAMETER["standard_parallel_1",43],PARAMETER["standard_parallel_2",45.5],PARAMETER["latitude_of_origin",41.75],PARAMETER["central_meridian",-120.5],PARAMETER["false_easting",1312335.958005249],PARAMETER["false_northing",0],UNIT["foot",0.3048,AUTHORITY["EPSG","9002"]]])";

std::string epsg_wkt(int code) {
  // A WKT1 of an EPSG CRS, the way LAS 1.4 writers store it.
  if (code == 2180) {
    return R"(PROJCS["ETRF2000-PL / CS92",GEOGCS["ETRF2000-PL",DATUM["ETRF2000_Poland",SPHEROID["GRS 1980",6378137,298.257222101]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",19],PARAMETER["scale_factor",0.9993],PARAMETER["false_easting",500000],PARAMETER["false_northing",-5300000],UNIT["metre",1],AUTHORITY["EPSG","2180"]])";
  }
  return {};
}

std::vector<LasPoint> sample_points(std::size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> x(1000, 1100), y(2000, 2050), z(10, 40);
  std::vector<LasPoint> pts(n);
  for (std::size_t i = 0; i < n; ++i) {
    auto& p = pts[i];
    p.x = std::round(x(rng) * 100) / 100;
    p.y = std::round(y(rng) * 100) / 100;
    p.z = std::round(z(rng) * 100) / 100;
    p.intensity = static_cast<uint16_t>(i * 7);
    p.number_of_returns = static_cast<uint8_t>(1 + i % 3);
    p.return_number = static_cast<uint8_t>(1 + i % p.number_of_returns);
    p.classification = static_cast<uint8_t>(i % 7 == 0 ? 2 : i % 7 == 1 ? 6 : 1);
    p.withheld = i % 97 == 0;
    p.synthetic = i % 89 == 0;
  }
  return pts;
}

std::vector<LasPoint> read_all(LasReader& r, std::size_t chunk) {
  std::vector<LasPoint> all;
  auto st = r.for_each_chunk([&](std::span<const LasPoint> c) {
    all.insert(all.end(), c.begin(), c.end());
    return ok();
  }, chunk);
  EXPECT_TRUE(st) << st.error().message;
  return all;
}

TEST(Las, EveryPointFormatRoundTripsThroughTheWriterAndTheStreamingReader) {
  test::TempDir dir;
  const auto pts = sample_points(5000, 1);
  for (int f = 0; f <= 10; ++f) {
    LasWriteOptions o;
    o.point_format = f;
    o.version_minor = f <= 5 ? 2 : 4;
    o.wkt = epsg_wkt(2180);
    const fs::path file = dir.path() / ("f" + std::to_string(f) + ".las");
    ASSERT_TRUE(write_las(file, pts, o));
    auto r = LasReader::open(file);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_EQ(r->header().point_format, f);
    EXPECT_EQ(r->header().point_count, pts.size());
    EXPECT_EQ(r->header().record_length, LasHeader::format_size(f));
    EXPECT_EQ(r->header().version_minor, o.version_minor);
    EXPECT_NEAR(r->header().min[0], 1000, 0.02);
    EXPECT_NEAR(r->header().max[1], 2050, 0.02);
    EXPECT_FALSE(r->crs().wkt.empty());
    // Chunks that do not divide the count: the stream must still give every point once.
    const auto back = read_all(*r, 777);
    ASSERT_EQ(back.size(), pts.size());
    for (std::size_t i = 0; i < pts.size(); i += 13) {
      EXPECT_NEAR(back[i].x, pts[i].x, 1e-6) << "format " << f << " point " << i;
      EXPECT_NEAR(back[i].y, pts[i].y, 1e-6);
      EXPECT_NEAR(back[i].z, pts[i].z, 1e-6);
      EXPECT_EQ(back[i].intensity, pts[i].intensity);
      EXPECT_EQ(back[i].return_number, pts[i].return_number);
      EXPECT_EQ(back[i].number_of_returns, pts[i].number_of_returns);
      EXPECT_EQ(back[i].classification, pts[i].classification);
      EXPECT_EQ(back[i].withheld, pts[i].withheld);
      EXPECT_EQ(back[i].synthetic, pts[i].synthetic);
    }
  }
}

TEST(Las, ReadsTheAutzenHeaderItsCrsAndItsPoints) {
  auto r = LasReader::open(test::shared_data("dsm/autzen/autzen_trim.las"));
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->header().version_minor, 2);
  EXPECT_EQ(r->header().point_format, 3);
  EXPECT_EQ(r->header().point_count, 110000u);
  const LasCrs crs = r->crs();
  EXPECT_NE(crs.wkt.find("foot"), std::string::npos);
  EXPECT_TRUE(crs.has_geokeys);
  EXPECT_EQ(crs.geokey_projected, 32767);  // user-defined: the WKT is what names it
  EXPECT_EQ(crs.geokey_linear_units, 9002);
  const auto pts = read_all(*r, 65536);
  ASSERT_EQ(pts.size(), 110000u);
  std::size_t inside = 0, ground = 0, first = 0;
  for (const auto& p : pts) {
    inside += p.x >= r->header().min[0] - 0.01 && p.x <= r->header().max[0] + 0.01 && p.z >= r->header().min[2] - 0.01 &&
              p.z <= r->header().max[2] + 0.01;
    ground += p.classification == 2;
    first += p.return_number == 1;
  }
  EXPECT_EQ(inside, pts.size());
  EXPECT_GT(ground, 10000u);
  EXPECT_GT(first, 80000u);
}

TEST(Las, TheAutzenFeetBecomeMetresInItsEpsgCodedMetreProjection) {
  auto r = LasReader::open(test::shared_data("dsm/autzen/autzen_trim.las"));
  ASSERT_TRUE(r);
  auto t = PointTransform::create(*r);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_DOUBLE_EQ(t->horizontal_factor(), 0.3048);
  EXPECT_DOUBLE_EQ(t->vertical_factor(), 0.3048);
  // NAD83(HARN) / Oregon LCC (m) is the same projection in metres.
  EXPECT_EQ(t->output_epsg(), 2993);
  EXPECT_NE(t->units_note().find("foot"), std::string::npos);
  std::vector<LasPoint> p(1);
  p[0].x = 637000, p[0].y = 849000, p[0].z = 400;
  ASSERT_TRUE(t->apply(p));
  EXPECT_NEAR(p[0].x, 637000 * 0.3048, 1e-9);
  EXPECT_NEAR(p[0].z, 400 * 0.3048, 1e-9);
  // Asked for the EPSG code directly, through PROJ: the same place to the millimetre.
  auto t2 = PointTransform::create(*r, {}, "EPSG:2993");
  ASSERT_TRUE(t2) << t2.error().message;
  std::vector<LasPoint> q(1);
  q[0].x = 637000, q[0].y = 849000, q[0].z = 400;
  ASSERT_TRUE(t2->apply(q));
  EXPECT_NEAR(q[0].x, p[0].x, 1e-3);
  EXPECT_NEAR(q[0].y, p[0].y, 1e-3);
}

void write_bytes(const fs::path& f, const std::vector<char>& b) { std::ofstream(f, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size())); }
std::vector<char> read_bytes(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

TEST(Las, BadFilesAreRefusedNamingTheFileAndTheField) {
  test::TempDir dir;
  const auto pts = sample_points(1000, 2);
  const fs::path good = dir.path() / "good.las";
  ASSERT_TRUE(write_las(good, pts, {}));
  const auto bytes = read_bytes(good);
  auto open_error = [&](const std::string& name, std::vector<char> b) {
    const fs::path f = dir.path() / name;
    write_bytes(f, b);
    auto r = LasReader::open(f);
    EXPECT_FALSE(r) << name;
    if (r) return std::string();
    EXPECT_NE(r.error().message.find(name), std::string::npos) << r.error().message;
    return r.error().message;
  };
  // Truncated inside the point records.
  std::vector<char> cut(bytes.begin(), bytes.end() - 100);
  EXPECT_NE(open_error("truncated.las", cut).find("point count 1000"), std::string::npos);
  // Truncated inside the header.
  EXPECT_NE(open_error("header-cut.las", std::vector<char>(bytes.begin(), bytes.begin() + 100)).find("227-byte public header"), std::string::npos);
  // A header whose count disagrees with the file's size.
  auto more = bytes;
  const uint32_t n = 1001;
  std::memcpy(more.data() + 107, &n, 4);
  EXPECT_NE(open_error("count.las", more).find("whole records"), std::string::npos);
  // An unknown point format.
  auto fmt = bytes;
  fmt[104] = 12;
  EXPECT_NE(open_error("format.las", fmt).find("point data format 12"), std::string::npos);
  // A 1.2 file claiming a 1.4-only format.
  fmt[104] = 7;
  EXPECT_NE(open_error("format7.las", fmt).find("unknown to LAS 1.2"), std::string::npos);
  // A record shorter than its format.
  auto shortrec = bytes;
  const uint16_t len = 20;
  std::memcpy(shortrec.data() + 105, &len, 2);
  EXPECT_NE(open_error("record.las", shortrec).find("record length 20"), std::string::npos);
  // Not a LAS at all.
  auto sig = bytes;
  sig[0] = 'X';
  EXPECT_NE(open_error("notlas.las", sig).find("LASF"), std::string::npos);
  // A zero scale factor.
  auto scale = bytes;
  const double zero = 0;
  std::memcpy(scale.data() + 131 + 16, &zero, 8);
  EXPECT_NE(open_error("scale.las", scale).find("z scale factor"), std::string::npos);
}

TEST(Las, LazIsRefusedWithTheCommandThatDecompressesIt) {
  auto r = LasReader::open(test::shared_data("dsm/autzen/autzen_trim.laz"));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("LASzip"), std::string::npos);
  EXPECT_NE(r.error().message.find("laszip -i"), std::string::npos);
  EXPECT_NE(r.error().message.find("pdal translate"), std::string::npos);
}

TEST(Las, ACrsThatCannotBeReadOrIsMissingIsAClearError) {
  test::TempDir dir;
  const auto pts = sample_points(200, 3);
  LasWriteOptions o;
  o.wkt = "PROJCS[\"broken\",GEOGCS[";
  ASSERT_TRUE(write_las(dir.path() / "badcrs.las", pts, o));
  auto r = LasReader::open(dir.path() / "badcrs.las");
  ASSERT_TRUE(r);
  auto t = PointTransform::create(*r);
  ASSERT_FALSE(t);
  EXPECT_NE(t.error().message.find("badcrs.las"), std::string::npos);
  EXPECT_NE(t.error().message.find("record 2112"), std::string::npos);
  // The same file with --srs is fine.
  EXPECT_TRUE(PointTransform::create(*r, "EPSG:2180"));
  // warsaw_small.las stores an empty WKT: no CRS, and the message says how to give one.
  auto w = LasReader::open(test::shared_data("dsm/autzen/warsaw_small.las"));
  ASSERT_TRUE(w) << w.error().message;
  auto tw = PointTransform::create(*w);
  ASSERT_FALSE(tw);
  EXPECT_NE(tw.error().message.find("--srs"), std::string::npos);
  auto tw2 = PointTransform::create(*w, "EPSG:2180");
  ASSERT_TRUE(tw2);
  EXPECT_EQ(tw2->output_epsg(), 2180);
  EXPECT_FALSE(PointTransform::create(*w, "EPSG:4326"));  // geographic: no metres
  EXPECT_FALSE(PointTransform::create(*w, "not a crs"));
}

// A 40 x 30 m site with 0.25 m point spacing: ground at z = 100 + 0.02·x, a 10 x 8 m box
// building 12 m tall with its roof as first returns and ground seen beside it.
std::vector<LasPoint> building_site() {
  std::vector<LasPoint> pts;
  for (double y = 0.125; y < 30; y += 0.25) {
    for (double x = 0.125; x < 40; x += 0.25) {
      LasPoint p;
      p.x = 5000 + x, p.y = 7000 + y;
      const bool roof = x >= 15 && x < 25 && y >= 10 && y < 18;
      p.z = 100 + 0.02 * x + (roof ? 12 : 0);
      p.classification = roof ? 6 : 2;
      p.return_number = 1, p.number_of_returns = 1;
      pts.push_back(p);
    }
  }
  // A noise point far above, and a withheld one: neither may reach the DSM.
  LasPoint noise = pts[100];
  noise.z = 400, noise.classification = 7;
  pts.push_back(noise);
  LasPoint held = pts[200];
  held.z = 300, held.withheld = true;
  pts.push_back(held);
  return pts;
}

TEST(Rasterize, DsmIsTheHighestFirstReturnAndDemTheGroundUnderTheBuilding) {
  test::TempDir dir;
  LasWriteOptions o;
  o.wkt = epsg_wkt(2180);
  o.offset[0] = 5000, o.offset[1] = 7000;
  ASSERT_TRUE(write_las(dir.path() / "site.las", building_site(), o));
  auto r = LasReader::open(dir.path() / "site.las");
  ASSERT_TRUE(r);
  auto t = PointTransform::create(*r);
  ASSERT_TRUE(t) << t.error().message;
  RasterOptions ro;
  ro.cell_m = 1.0;
  ro.want_dem = true;
  auto g = rasterize(*r, *t, ro);
  ASSERT_TRUE(g) << g.error().message;
  EXPECT_EQ(g->epsg, 2180);
  EXPECT_EQ(g->points_withheld, 1u);
  EXPECT_EQ(g->dsm_cells_nodata, 0u);
  auto at = [&](const std::vector<float>& band, double x, double y) {
    const int i = static_cast<int>((x - g->x0) / g->cell), j = static_cast<int>((g->y_top - y) / g->cell);
    return band[static_cast<std::size_t>(j * g->width + i)];
  };
  float max_dsm = -1e9f;
  for (float v : g->dsm) max_dsm = std::max(max_dsm, v);
  EXPECT_LT(max_dsm, 113);  // no noise, nothing withheld
  // Roof and ground: the highest point per cell (the cell's east edge for the slope).
  EXPECT_NEAR(at(g->dsm, 5020.5, 7014.5), 100 + 0.02 * 20.875 + 12, 6e-3);  // z stored to 0.01
  EXPECT_NEAR(at(g->dsm, 5005.5, 7005.5), 100 + 0.02 * 5.875, 6e-3);
  // The DEM under the roof comes from the ground around it: within the slope's span.
  const float under = at(g->dem, 5020.5, 7014.5);
  EXPECT_GT(under, 100 + 0.02 * 15 - 0.05);
  EXPECT_LT(under, 100 + 0.02 * 25 + 0.05);
  EXPECT_GT(g->dem_cells_filled, 70u);
  EXPECT_EQ(g->dem_cells_nodata, 0u);
  // With only the building class, the DSM is the roof and nodata beyond the fill radius.
  ro.dsm_classes = {6};
  ro.want_dem = false;
  auto roof = rasterize(*r, *t, ro);
  ASSERT_TRUE(roof);
  EXPECT_TRUE(std::isnan(at(roof->dsm, 5005.5, 7005.5)));
  EXPECT_NEAR(at(roof->dsm, 5020.5, 7014.5), 100 + 0.02 * 20.875 + 12, 6e-3);  // z stored to 0.01
  EXPECT_GT(roof->dsm_cells_filled, 0u);  // the 3 m rim around the roof
}

TEST(Rasterize, TheGeoTiffCarriesTheCrsMetresAndNodataAndAFailedWriteLeavesNothing) {
  test::TempDir dir;
  LasWriteOptions o;
  o.wkt = kOregonFeetWkt;
  auto pts = building_site();
  for (auto& p : pts) p.x += 632000, p.y += 842000;  // in feet, near Autzen
  o.offset[0] = 637000, o.offset[1] = 849000;
  ASSERT_TRUE(write_las(dir.path() / "feet.las", pts, o));
  auto r = LasReader::open(dir.path() / "feet.las");
  ASSERT_TRUE(r);
  auto t = PointTransform::create(*r);
  ASSERT_TRUE(t) << t.error().message;
  auto g = rasterize(*r, *t, {});
  ASSERT_TRUE(g);
  // 40 x 30 feet is 12.2 x 9.1 m.
  EXPECT_LE(g->width, 14);
  EXPECT_LE(g->height, 11);
  float top = -1e9f;
  for (float v : g->dsm) top = std::max(top, v);
  EXPECT_NEAR(top, (112 + 0.02 * 24.875) * 0.3048, 1e-3);
  const fs::path tif = dir.path() / "dsm.tif";
  ASSERT_TRUE(write_geotiff(*g, g->dsm, tif, "test DSM"));
  auto back = load_surface_points(tif);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->kind, "DSM raster");
  EXPECT_TRUE(same_crs(back->wkt, t->output_wkt()));
  EXPECT_EQ(back->points.size(), static_cast<std::size_t>(g->width) * static_cast<std::size_t>(g->height) - g->dsm_cells_nodata);
  // Into a directory that does not exist: an error, and no partial file anywhere.
  EXPECT_FALSE(write_geotiff(*g, g->dsm, dir.path() / "missing" / "dsm.tif", "x"));
  EXPECT_FALSE(fs::exists(dir.path() / "missing"));
  EXPECT_FALSE(same_crs(back->wkt, epsg_wkt(2180)));
}

TEST(Rasterize, PointsOutsideTheHeaderBoundsMeanAWrongHeader) {
  test::TempDir dir;
  LasWriteOptions o;
  o.wkt = epsg_wkt(2180);
  ASSERT_TRUE(write_las(dir.path() / "b.las", building_site(), o));
  auto bytes = read_bytes(dir.path() / "b.las");
  const double max_x = 5010;  // the real maximum is 5039.875
  std::memcpy(bytes.data() + 179, &max_x, 8);
  write_bytes(dir.path() / "b.las", bytes);
  auto r = LasReader::open(dir.path() / "b.las");
  ASSERT_TRUE(r);
  auto t = PointTransform::create(*r);
  ASSERT_TRUE(t);
  auto g = rasterize(*r, *t, {});
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().message.find("header's bounds"), std::string::npos);
}


// The Autzen file with its WKT records renamed away: its GeoTIFF keys alone (a user-defined
// Lambert projection in feet, ProjectedCSTypeGeoKey 32767) are read through GDAL and give the
// same CRS as the WKT did.
TEST(Las, UserDefinedGeoTiffKeysAloneGiveTheCrs) {
  test::TempDir dir;
  auto bytes = read_bytes(test::shared_data("dsm/autzen/autzen_trim.las"));
  ASSERT_GT(bytes.size(), 2038u);
  uint16_t header_size = 0;
  uint32_t n_vlr = 0;
  std::memcpy(&header_size, bytes.data() + 94, 2);
  std::memcpy(&n_vlr, bytes.data() + 100, 4);
  std::size_t at = header_size;
  int renamed = 0;
  for (uint32_t v = 0; v < n_vlr; ++v) {
    uint16_t id = 0, len = 0;
    std::memcpy(&id, bytes.data() + at + 18, 2);
    std::memcpy(&len, bytes.data() + at + 20, 2);
    if (id == 2112) {
      const uint16_t other = 9999;
      std::memcpy(bytes.data() + at + 18, &other, 2);
      ++renamed;
    }
    at += 54 + len;
  }
  ASSERT_EQ(renamed, 2);
  write_bytes(dir / "keys-only.las", bytes);
  auto r = LasReader::open(dir / "keys-only.las");
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->crs().wkt.empty());
  auto t = PointTransform::create(*r);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->output_epsg(), 2993);
  EXPECT_DOUBLE_EQ(t->horizontal_factor(), 0.3048);
  EXPECT_NE(t->units_note().find("user-defined"), std::string::npos) << t->units_note();
  // A key directory cut short is refused by name.
  auto broken = bytes;
  const uint16_t one = 1;
  std::memcpy(broken.data() + header_size + 20, &one, 2);  // the directory's length: 1 byte
  write_bytes(dir / "broken-keys.las", broken);
  auto b = LasReader::open(dir / "broken-keys.las");
  if (b) {
    auto tb = PointTransform::create(*b);
    EXPECT_FALSE(tb);
  }
}

}  // namespace
}  // namespace livemap::pointcloud
