// livemap-provision as a person provisioning a unit uses it: a bundle for a camera over the
// real Athens DSM (tile and cached table inside), checked against its manifest, written to
// the FAT boot partition of a disk image and read back, installed into a root directory
// (the outbox continuing after any earlier unit of the camera), and its bad inputs refused.
#include <cstdlib>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/core/time.hpp"
#include "common/sqlite/sqlite.hpp"
#include "tests/support/athens_camera.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

class ProvisionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dsm = test::shared_data("dsm/athens/DSM.tif");
    if (!fs::exists(dsm)) GTEST_SKIP() << "no Athens DSM in ../shared";
    test::write_file(dir / "athens-1.yaml", test::athens_camera_yaml("board: rpi4\ngeoref: {max_range_m: 150}\n"));
    // The site CA and this camera's DDS Security identity, as the provisioning machine has.
    ASSERT_EQ(provision({"ca", "init", "--dir", (dir / "ca").string(), "--site", "athens"}).rc, 0);
    const auto id = provision({"identity", "--ca", (dir / "ca").string(), "--camera", "athens-1", "-o", (dir / "id-athens-1").string()});
    ASSERT_EQ(id.rc, 0) << id.out;
    ASSERT_EQ(provision({"identity", "--ca", (dir / "ca").string(), "--camera", "athens-2", "-o", (dir / "id-athens-2").string()}).rc, 0);
  }
  std::vector<std::string> bundle_args(const std::string& out) const {
    return {"bundle", "--board", (test::source_dir() / "boards/rpi4/profile.yaml").string(), "--camera", (dir / "athens-1.yaml").string(),
            "--dsm", dsm.string(), "--hub", "hub.example.org", "--dds-identity", "athens-centre", "--identity",
            (dir / "id-athens-1").string(), "-o", (dir / out).string(), "--json"};
  }
  test::CliRun provision(const std::vector<std::string>& args) const { return test::run_cli("livemap-provision", args, dir); }
  static json last_json(const std::string& out) {
    const auto nl = out.find_last_of('{');
    return json::parse(out.substr(nl));
  }

  test::TempDir dir;
  fs::path dsm;
};

TEST_F(ProvisionTest, BundleHoldsTheTileTheTableAndTheUnitsConfig) {
  auto r = provision(bundle_args("b"));
  ASSERT_EQ(r.rc, 0) << r.out;
  const json j = last_json(r.out);
  EXPECT_EQ(j["camera_id"], "athens-1");
  EXPECT_EQ(j["board"], "rpi4");
  EXPECT_GT(j["dsm_tile"][0].get<int>(), 10);
  EXPECT_GT(j["lut_valid"].get<double>(), 0.5) << "most pixels of a camera looking down meet the DSM";
  const fs::path b = dir / "b";
  for (const char* f : {"etc/livemap/cameras/athens-1.yaml", "etc/livemap/board.yaml", "etc/livemap/dds/athens-1.xml",
                        "etc/systemd/system/livemap-edge@athens-1.service.d/board.conf", "var/lib/livemap/dsm/athens-1.tif",
                        "bundle.json", "MANIFEST.sha256"}) {
    EXPECT_TRUE(fs::exists(b / f)) << f;
  }
  int luts = 0;
  for (const auto& e : fs::directory_iterator(b / "var/lib/livemap/cache")) luts += e.path().filename().string().rfind("lut-athens-1-", 0) == 0;
  EXPECT_EQ(luts, 1);
  const std::string cam = test::read_file(b / "etc/livemap/cameras/athens-1.yaml");
  EXPECT_NE(cam.find("dsm: /var/lib/livemap/dsm/athens-1.tif"), std::string::npos) << cam;
  EXPECT_NE(cam.find("config: /etc/livemap/dds/athens-1.xml"), std::string::npos);
  EXPECT_NE(cam.find("board_profile: /etc/livemap/board.yaml"), std::string::npos);
  EXPECT_NE(cam.find("security_dir: /etc/livemap/security/athens-1"), std::string::npos) << cam;
  for (const char* f : {"cert.pem", "key.pem", "identity_ca.pem", "permissions_ca.pem", "governance.p7s", "permissions.p7s"}) {
    EXPECT_TRUE(fs::exists(b / "etc/livemap/security/athens-1" / f)) << f;
  }
  EXPECT_FALSE(fs::exists(b / "etc/livemap/security/athens-1/identity_ca.key")) << "no CA key leaves the provisioning machine";
  EXPECT_NE(cam.find("working_width: 384"), std::string::npos) << "the board's default";
  EXPECT_NE(test::read_file(b / "etc/livemap/dds/athens-1.xml").find(R"(<Peer address="hub.example.org"/>)"), std::string::npos);
  EXPECT_NE(test::read_file(b / "etc/livemap/dds/athens-1.xml").find("<Tag>athens-centre</Tag>"), std::string::npos);
  const std::string dropin = test::read_file(b / "etc/systemd/system/livemap-edge@athens-1.service.d/board.conf");
  EXPECT_NE(dropin.find("CPUQuota=300%"), std::string::npos) << dropin;
  EXPECT_NE(dropin.find("MemoryMax=1024M"), std::string::npos);
  // The manifest is sha256sum(1)'s: the system tool agrees with it.
  const auto check = test::run_cli("livemap-provision", {"verify", b.string()}, dir);
  EXPECT_EQ(check.rc, 0) << check.out;
  EXPECT_EQ(std::system(("cd " + b.string() + " && sha256sum --quiet -c MANIFEST.sha256").c_str()), 0);

  // One changed byte, one extra file: named.
  {
    std::FILE* f = std::fopen((b / "etc/livemap/board.yaml").c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fputc('X', f);  // the profile starts with '#'
    std::fclose(f);
  }
  test::write_file(b / "etc/livemap/extra.txt", "x");
  const auto bad = test::run_cli("livemap-provision", {"verify", b.string()}, dir);
  EXPECT_NE(bad.rc, 0);
  EXPECT_NE(bad.out.find("etc/livemap/board.yaml: checksum differs"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("etc/livemap/extra.txt: not in the manifest"), std::string::npos) << bad.out;
}

TEST_F(ProvisionTest, WrittenToTheBootPartitionOfAnImageAndReadBack) {
  for (const char* tool : {"sfdisk", "mkfs.vfat", "mcopy"}) {
    if (std::system((std::string("command -v ") + tool + " >/dev/null 2>&1").c_str()) != 0) GTEST_SKIP() << "no " << tool;
  }
  // A 48 MiB disk image laid out like a Raspberry Pi OS one: FAT boot partition, then root.
  const fs::path img = dir / "unit.img";
  const std::string make = "truncate -s 48M " + img.string() + " && printf 'label: dos\\nstart=2048, size=65536, type=c\\nstart=67584, type=83\\n' | sfdisk -q " +
                           img.string() + " && mkfs.vfat -F 16 --offset 2048 -n BOOTFS " + img.string() + " 32768 >/dev/null 2>&1";
  ASSERT_EQ(std::system(make.c_str()), 0);
  auto args = bundle_args("b");
  args.push_back("--target");
  args.push_back(img.string());
  auto r = provision(args);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("files written and verified"), std::string::npos) << r.out;
  // Independently of the tool: the manifest on the image is the bundle's.
  const fs::path back = dir / "back";
  fs::create_directories(back);
  ASSERT_EQ(std::system(("MTOOLS_SKIP_CHECK=1 mcopy -i " + img.string() + "@@1048576 ::/livemap-bundle/MANIFEST.sha256 " + back.string() + "/").c_str()), 0);
  EXPECT_EQ(test::read_file(back / "MANIFEST.sha256"), test::read_file(dir / "b/MANIFEST.sha256"));
  // Writing again replaces the bundle; an image without a FAT partition is refused.
  EXPECT_EQ(provision({"write", (dir / "b").string(), "--target", img.string()}).rc, 0);
  test::write_file(dir / "blank.img", std::string(4096, '\0'));
  const auto blank = provision({"write", (dir / "b").string(), "--target", (dir / "blank.img").string()});
  EXPECT_NE(blank.rc, 0);
  EXPECT_NE(blank.out.find("no partition table"), std::string::npos) << blank.out;
}

TEST_F(ProvisionTest, FirstBootInstallsOnceAndTheOutboxContinuesAfterThePredecessor) {
  ASSERT_EQ(provision(bundle_args("boot/livemap-bundle")).rc, 0);
  const fs::path root = dir / "root";
  fs::create_directories(root);
  const int64_t before_ms = SystemClock().utc_now().ms();
  auto r = provision({"install", "--from", (dir / "boot/livemap-bundle").string(), "--root", root.string(), "--no-enable"});
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(fs::exists(root / "etc/livemap/cameras/athens-1.yaml"));
  EXPECT_TRUE(fs::exists(root / "var/lib/livemap/dsm/athens-1.tif"));
  EXPECT_TRUE(fs::exists(root / "etc/systemd/system/livemap-edge@athens-1.service.d/board.conf"));
  EXPECT_EQ(fs::status(root / "etc/livemap/security/athens-1/key.pem").permissions() & fs::perms::all, fs::perms(0600))
      << "the identity's key is readable by its owner (the livemap user) alone";
  EXPECT_EQ(fs::status(root / "etc/livemap/security/athens-1/cert.pem").permissions() & fs::perms::all, fs::perms(0644));
  EXPECT_FALSE(fs::exists(dir / "boot/livemap-bundle")) << "renamed so the next boot does not install it again";
  EXPECT_TRUE(fs::exists(dir / "boot/livemap-bundle.installed/MANIFEST.sha256"));
  const json p = json::parse(test::read_file(root / "var/lib/livemap/provisioned.json"));
  EXPECT_EQ(p["camera_id"], "athens-1");
  auto db = sql::Database::open(root / "var/lib/livemap/outbox/athens-1.sqlite3", true);
  ASSERT_TRUE(db);
  auto last = db->query_int("SELECT value FROM outbox_meta WHERE key = 'last_seq'");
  ASSERT_TRUE(last);
  EXPECT_GE(*last, before_ms * 1000) << "seqs of a replacement start past any its predecessor used";
  // A corrupted bundle installs nothing.
  ASSERT_EQ(provision(bundle_args("boot2/livemap-bundle")).rc, 0);
  test::write_file(dir / "boot2/livemap-bundle/etc/livemap/board.yaml", "name: tampered\n");
  const fs::path root2 = dir / "root2";
  fs::create_directories(root2);
  auto bad = provision({"install", "--from", (dir / "boot2/livemap-bundle").string(), "--root", root2.string(), "--no-enable"});
  EXPECT_NE(bad.rc, 0);
  EXPECT_NE(bad.out.find("nothing installed"), std::string::npos) << bad.out;
  EXPECT_TRUE(fs::is_empty(root2));
}

TEST_F(ProvisionTest, BadInputsAreRefusedNamingWhatIsWrongAndLeaveNoBundle) {
  struct Case {
    std::vector<std::pair<std::string, std::string>> replace;  // option → value
    std::string expect;
  };
  const std::vector<Case> cases = {
      {{{"--board", (test::source_dir() / "boards/rpi5/profile.yaml").string()}}, "board: is 'rpi4', but the board profile"},
      {{{"--hub", "hub example;rm"}}, "--hub 'hub example;rm': not a host name"},
      {{{"--dds-identity", "bad identity"}}, "--dds-identity 'bad identity'"},
      {{{"--dsm", (dir / "missing.tif").string()}}, "no such file"},
      {{{"--identity", (dir / "id-athens-2").string()}}, "is camera \"athens-2\"'s, not \"athens-1\"'s"},
      {{{"--identity", (dir / "ca").string()}}, "has no cert.pem"},
  };
  for (const auto& c : cases) {
    auto args = bundle_args("bad");
    for (const auto& [opt, value] : c.replace) {
      auto it = std::find(args.begin(), args.end(), opt);
      ASSERT_NE(it, args.end());
      *(it + 1) = value;
    }
    auto r = provision(args);
    EXPECT_NE(r.rc, 0) << c.expect;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(dir / "bad")) << c.expect;
  }
  // Security is the default: without an identity a bundle needs --insecure.
  {
    auto args = bundle_args("bad");
    const auto it = std::find(args.begin(), args.end(), "--identity");
    args.erase(it, it + 2);
    auto r = provision(args);
    EXPECT_NE(r.rc, 0);
    EXPECT_NE(r.out.find("no --identity"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(dir / "bad"));
    args.push_back("--insecure");
    EXPECT_EQ(provision(args).rc, 0) << "an unsecured unit, asked for";
    fs::remove_all(dir / "bad");
  }
  // A corrupt DSM: the tile cannot be made, and the half-written bundle is removed.
  test::write_file(dir / "corrupt.tif", "II*\0not a tiff");
  auto args = bundle_args("bad");
  *(std::find(args.begin(), args.end(), "--dsm") + 1) = (dir / "corrupt.tif").string();
  auto r = provision(args);
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("DSM tile from"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "bad"));
  // An existing output directory is never overwritten.
  fs::create_directories(dir / "exists");
  auto e = provision(bundle_args("exists"));
  EXPECT_NE(e.out.find("exists; choose a new bundle directory"), std::string::npos) << e.out;
}


// A LiDAR point cloud as the unit's DSM: the Autzen LAS (international feet) is rasterised into
// the site's CRS in metres and cropped to what the camera sees, and the table is cast on it.
TEST_F(ProvisionTest, HubIdentitiesCarryTheirFederationRole) {
  const std::string ca = (dir / "ca").string();
  ASSERT_EQ(provision({"identity", "--ca", ca, "--hub", "hub-d1", "--district", "d1", "-o", (dir / "id-hub-d1").string()}).rc, 0);
  ASSERT_EQ(provision({"identity", "--ca", ca, "--hub", "hub-city", "--city", "-o", (dir / "id-hub-city").string()}).rc, 0);
  ASSERT_EQ(provision({"identity", "--ca", ca, "--hub", "hub-1", "-o", (dir / "id-hub-1").string()}).rc, 0);
  const std::string d1 = test::read_file(dir / "id-hub-d1/permissions.xml");
  const std::string city = test::read_file(dir / "id-hub-city/permissions.xml");
  const std::string plain = test::read_file(dir / "id-hub-1/permissions.xml");
  // A district writes its records in its own partition only; the city hub in its own.
  EXPECT_NE(d1.find("<topic>livemap_WindowSums</topic>"), std::string::npos) << d1;
  EXPECT_NE(d1.find("<partition>city/d/d1</partition>"), std::string::npos) << d1;
  EXPECT_EQ(d1.find("<partition>city/d/*</partition></partitions></publish>"), std::string::npos) << d1;
  EXPECT_NE(city.find("<partition>city/hub</partition></partitions></publish>"), std::string::npos) << city;
  EXPECT_EQ(city.find("city/d/d1"), std::string::npos) << city;
  EXPECT_EQ(plain.find("city/"), std::string::npos) << "a hub issued without a role is granted no federation partition\n" << plain;
  for (const auto& [args, why] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"--camera", "cam-x", "--district", "d1"}, "--district"},
           {{"--hub", "hub-x", "--district", "d1", "--city"}, "--city"},
           {{"--hub", "hub-x", "--district", "d*"}, "district \"d*\""}}) {
    std::vector<std::string> full{"identity", "--ca", ca};
    full.insert(full.end(), args.begin(), args.end());
    full.insert(full.end(), {"-o", (dir / "id-refused").string()});
    const auto r = provision(full);
    EXPECT_NE(r.rc, 0) << r.out;
    EXPECT_NE(r.out.find(why), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(dir / "id-refused"));
  }
}

TEST_F(ProvisionTest, ALasBecomesTheCamerasDsmTile) {
  const fs::path las = test::shared_data("dsm/autzen/autzen_trim.las");
  if (!fs::exists(las)) GTEST_SKIP() << "no Autzen LAS in ../shared";
  // 35 m above the stadium's ground (about 125 m), 60 m south of the site origin, looking north 30° down.
  test::write_file(dir / "autzen-1.yaml",
                   test::north_looking_camera_yaml("autzen-1", "{name: autzen, crs_epsg: 2993, origin: [194033, 258841, 0]}",
                                                   "[0, 108.5641, 131.9615]", "board: rpi4\ngeoref: {max_range_m: 200}\n"));
  auto args = [&](const fs::path& points, const std::string& out) {
    return std::vector<std::string>{"bundle", "--board", (test::source_dir() / "boards/rpi4/profile.yaml").string(), "--camera",
                                    (dir / "autzen-1.yaml").string(), "--dsm", points.string(), "--hub", "hub.example.org",
                                    "--dds-identity", "autzen", "--insecure", "-o", (dir / out).string(), "--json"};
  };
  auto r = provision(args(las, "b"));
  ASSERT_EQ(r.rc, 0) << r.out;
  const json j = last_json(r.out);
  EXPECT_EQ(j["dsm_points"], 110000);
  EXPECT_GT(j["dsm_tile"][0].get<int>(), 50);
  EXPECT_GT(j["lut_valid"].get<double>(), 0.5) << "the camera looks down onto the LiDAR surface";
  EXPECT_TRUE(fs::exists(dir / "b/var/lib/livemap/dsm/autzen-1.tif"));
  EXPECT_FALSE(fs::exists(dir / "b/.staging")) << "the rasterised intermediate is not shipped";
  EXPECT_EQ(test::run_cli("livemap-provision", {"verify", (dir / "b").string()}, dir).rc, 0);
  // A LAS without a CRS needs --dsm-srs, and the refusal leaves no bundle behind.
  auto none = provision(args(test::shared_data("dsm/autzen/warsaw_small.las"), "c"));
  EXPECT_NE(none.rc, 0);
  EXPECT_NE(none.out.find("--dsm-srs"), std::string::npos) << none.out;
  EXPECT_FALSE(fs::exists(dir / "c"));
}

}  // namespace
}  // namespace livemap
