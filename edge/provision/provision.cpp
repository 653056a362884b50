#include "edge/provision/provision.hpp"
#include "edge/provision/site_ca.hpp"

#include <grp.h>
#include <pwd.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <openssl/evp.h>
#include <yaml-cpp/yaml.h>

#include "common/config/livemap_config.hpp"
#include "common/core/version.hpp"
#include "common/geometry/camera.hpp"
#include "edge/app/georeferencing.hpp"
#include "common/pointcloud/surface.hpp"
#include "edge/calib/calib.hpp"
#include "edge/calib/surfaces.hpp"
#include "edge/outbox/outbox.hpp"

extern char** environ;

namespace livemap::provision {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

Error fail(ErrorCode code, std::string msg) { return make_error(code, std::move(msg)); }

// Runs a program (searched on PATH) to completion; its output goes to `output`.
Result<int> run(const std::vector<std::string>& argv, std::string* output = nullptr) {
  int pipefd[2];
  if (::pipe(pipefd) != 0) return fail(ErrorCode::kIo, "pipe: " + std::string(std::strerror(errno)));
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], 1);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], 2);
  posix_spawn_file_actions_addclose(&fa, pipefd[0]);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(pipefd[1]);
  if (rc != 0) {
    ::close(pipefd[0]);
    return fail(ErrorCode::kNotFound, fmt::format("cannot run {}: {}", argv[0], std::strerror(rc)));
  }
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = ::read(pipefd[0], buf, sizeof buf)) > 0;) out.append(buf, static_cast<std::size_t>(n));
  ::close(pipefd[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

Status run_ok(const std::vector<std::string>& argv) {
  std::string out;
  auto rc = run(argv, &out);
  if (!rc) return std::move(rc).error();
  if (*rc != 0) {
    std::string cmd;
    for (const auto& a : argv) cmd += (cmd.empty() ? "" : " ") + a;
    return fail(ErrorCode::kIo, fmt::format("`{}` failed ({}): {}", cmd, *rc, out));
  }
  return ok();
}

bool valid_host(const std::string& h) {
  if (h.empty() || h.size() > 253) return false;
  return std::all_of(h.begin(), h.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == ':'; });
}

bool valid_token(const std::string& s, std::size_t max) {
  if (s.empty() || s.size() > max) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_'; });
}

// Object-valued camera keys that may be given as the path of a YAML file.
const std::set<std::string> kObjectKeys = {"site", "source", "image", "intrinsics", "distortion", "cam_from_site", "georef",
                                           "background", "detector", "tracking", "measure", "sky", "health", "outbox", "dds", "appliance"};

// Files a camera config names that the unit needs a copy of: (object, key).
const std::vector<std::pair<std::string, std::string>> kFileKeys = {
    {"detector", "model"}, {"detector", "model_config"}, {"detector", "class_names"}, {"detector", "roi_mask"},
    {"sky", "valid_mask"}, {"sky", "model"}};

fs::path resolve(const fs::path& base, const std::string& p) {
  const fs::path path(p);
  return path.is_absolute() ? path : base / path;
}

// key.sub=value into the node, the value read as YAML.
Status apply_override(YAML::Node& root, const std::string& kv) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos || eq == 0) return fail(ErrorCode::kInvalidArgument, "--set " + kv + ": expected key=value");
  std::vector<std::string> keys;
  std::stringstream ks(kv.substr(0, eq));
  for (std::string k; std::getline(ks, k, '.');) keys.push_back(k);
  YAML::Node value;
  try {
    value = YAML::Load(kv.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kInvalidArgument, "--set " + kv + ": " + e.what());
  }
  std::vector<YAML::Node> path{root};
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    YAML::Node next = path.back()[keys[i]];
    if (!next.IsDefined() || next.IsNull()) next = YAML::Node(YAML::NodeType::Map);
    path.back()[keys[i]] = next;
    path.push_back(next);
  }
  path.back()[keys.back()] = value;
  return ok();
}

Status write_text(const fs::path& p, const std::string& text) {
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) return fail(ErrorCode::kIo, "cannot write " + p.string());
  return ok();
}

std::string emit(const YAML::Node& n) {
  YAML::Emitter e;
  e << n;
  return std::string("# Written by livemap-provision ") + kVersion + "; edit the source config and provision again.\n" + e.c_str() + "\n";
}

std::string dds_xml(const std::string& interface, const std::string& hub, const std::string& tag) {
  const std::string iface = interface == "auto" ? R"(<NetworkInterface autodetermine="true"/>)"
                                                : fmt::format(R"(<NetworkInterface name="{}"/>)", interface);
  const std::string tag_xml = tag.empty() ? "" : fmt::format("\n      <Tag>{}</Tag>", tag);
  return fmt::format(R"(<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by livemap-provision: the unit talks to its hub by unicast (street networks rarely
     carry multicast); the tag keeps it from discovering participants of another site. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces>
        {}
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>{}
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="{}"/>
      </Peers>
    </Discovery>
    <Tracing>
      <Verbosity>warning</Verbosity>
      <OutputFile>stderr</OutputFile>
    </Tracing>
  </Domain>
</CycloneDDS>
)",
                     iface, tag_xml, hub);
}

// Every regular file under `root`, relative, sorted.
std::vector<std::string> list_files(const fs::path& root) {
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), root).generic_string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

Result<std::vector<BundleFile>> read_manifest(const fs::path& bundle) {
  std::ifstream in(bundle / "MANIFEST.sha256");
  if (!in) return fail(ErrorCode::kNotFound, (bundle / "MANIFEST.sha256").string() + ": no manifest (not a provisioning bundle?)");
  std::vector<BundleFile> files;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    // sha256sum(1) text: 64 hex digits, two spaces, the path.
    if (line.size() < 67 || line.compare(64, 2, "  ") != 0) {
      return fail(ErrorCode::kCorrupt, fmt::format("MANIFEST.sha256 line {}: not \"<sha256>  <path>\"", n));
    }
    files.push_back({line.substr(66), line.substr(0, 64), 0});
  }
  return files;
}

}  // namespace

Result<std::string> sha256_file(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return fail(ErrorCode::kNotFound, file.string() + ": cannot open");
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) return fail(ErrorCode::kInternal, "SHA-256 unavailable");
  std::array<char, 1 << 16> buf{};
  while (in) {
    in.read(buf.data(), buf.size());
    if (in.gcount() > 0) EVP_DigestUpdate(ctx.get(), buf.data(), static_cast<std::size_t>(in.gcount()));
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx.get(), md, &len);
  std::string hex;
  for (unsigned int i = 0; i < len; ++i) hex += fmt::format("{:02x}", md[i]);
  return hex;
}

Result<BundleReport> make_bundle(const BundleRequest& req, const log::Logger& log) {
  // --- validate what was given, before anything is written
  auto board = config::load_board(req.board_profile);
  if (!board) return std::move(board).error().with_context("board profile");
  if (!valid_host(req.hub_address)) {
    return fail(ErrorCode::kInvalidArgument, "--hub '" + req.hub_address + "': not a host name or IP address");
  }
  if (!req.dds_identity.empty() && !valid_token(req.dds_identity, 64)) {
    return fail(ErrorCode::kInvalidArgument, "--dds-identity '" + req.dds_identity + "': 1 to 64 of [A-Za-z0-9._-]");
  }
  if (req.network_interface != "auto" && !valid_token(req.network_interface, 15)) {
    return fail(ErrorCode::kInvalidArgument, "--interface '" + req.network_interface + "': not an interface name");
  }
  if (!req.dsm.empty() && !fs::is_regular_file(req.dsm)) return fail(ErrorCode::kNotFound, "--dsm " + req.dsm.string() + ": no such file");
  std::error_code ec;
  if (fs::exists(req.out, ec)) return fail(ErrorCode::kInvalidArgument, "-o " + req.out.string() + ": exists; choose a new bundle directory");
  // The camera config as given: it must load as it is.
  auto given = config::load_camera(req.camera, req.overrides);
  if (!given) return std::move(given).error().with_context("camera config");
  if (given->board != board->name) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("camera config {}: board: is '{}', but the board profile {} is '{}'",
                                                         req.camera.string(), given->board, req.board_profile.string(), board->name));
  }
  const std::string id = given->id;
  if (given->source.kind == config::SourceKind::kFile || given->source.kind == config::SourceKind::kImages) {
    log->warn("camera {} reads {} '{}': the unit will need that file (set source.kind and source.uri for its camera)", id,
              given->source.kind == config::SourceKind::kFile ? "the video file" : "the image directory", given->source.uri);
  }

  YAML::Node node;
  try {
    node = YAML::LoadFile(req.camera.string());
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kInvalidArgument, req.camera.string() + ": " + e.what());
  }
  const fs::path base = fs::absolute(req.camera).parent_path();
  for (const auto& ov : req.overrides) {
    if (auto st = apply_override(node, ov); !st) return std::move(st).error();
  }
  // Objects given as files are inlined: the unit gets one self-contained camera file.
  for (const auto& key : kObjectKeys) {
    if (node[key] && node[key].IsScalar()) {
      const fs::path f = resolve(base, node[key].as<std::string>());
      try {
        node[key] = YAML::LoadFile(f.string());
      } catch (const YAML::Exception& e) {
        return fail(ErrorCode::kInvalidArgument, fmt::format("{}: {}: {}", key, f.string(), e.what()));
      }
    }
  }

  const fs::path out = fs::absolute(req.out);
  fs::create_directories(out, ec);
  if (ec) return fail(ErrorCode::kIo, "cannot create " + out.string() + ": " + ec.message());
  auto cleanup = [&](Error e) {
    std::error_code ignore;
    fs::remove_all(out, ignore);
    return e;
  };
  const fs::path unit_state = "/var/lib/livemap";
  const fs::path unit_etc = "/etc/livemap";
  // The same config twice: `staged` points into the bundle (to validate it and build the
  // table here), `unit` at the paths the files will have on the unit.
  YAML::Node staged = YAML::Clone(node);
  YAML::Node unit = YAML::Clone(node);
  auto set_path = [&](const std::string& obj, const std::string& key, const fs::path& rel) {
    staged[obj][key] = (out / rel).string();
    unit[obj][key] = ("/" / rel).string();
  };
  // Files it names: copied under var/lib/livemap/models/<id>/.
  for (const auto& [obj, key] : kFileKeys) {
    if (!node[obj] || !node[obj][key] || node[obj][key].as<std::string>().empty()) continue;
    const fs::path src = resolve(base, node[obj][key].as<std::string>());
    const fs::path rel = fs::path("var/lib/livemap/models") / id / src.filename();
    fs::create_directories((out / rel).parent_path(), ec);
    fs::copy_file(src, out / rel, fs::copy_options::overwrite_existing, ec);
    if (ec) return cleanup(fail(ErrorCode::kNotFound, fmt::format("{}.{}: cannot copy {}: {}", obj, key, src.string(), ec.message())));
    set_path(obj, key, rel);
  }
  set_path("georef", "cache_dir", "var/lib/livemap/cache");
  set_path("outbox", "dir", "var/lib/livemap/outbox");
  set_path("dds", "config", fs::path("etc/livemap/dds") / (id + ".xml"));
  // DDS Security: the unit's own identity, checked to be this camera's.
  if (!req.identity.empty()) {
    auto who = identity_camera(req.identity, SystemClock().utc_now());
    if (!who) return cleanup(std::move(who).error());
    if (*who != id) {
      return cleanup(fail(ErrorCode::kInvalidArgument,
                          fmt::format("--identity {} is camera \"{}\"'s, not \"{}\"'s", req.identity.string(), *who, id)));
    }
    const fs::path rel = fs::path("etc/livemap/security") / id;
    fs::create_directories(out / rel, ec);
    for (const char* f : kIdentityFiles) {
      fs::copy_file(req.identity / f, out / rel / f, fs::copy_options::overwrite_existing, ec);
      if (ec) return cleanup(fail(ErrorCode::kIo, fmt::format("copying the identity's {}: {}", f, ec.message())));
    }
    set_path("dds", "security_dir", rel);
  } else if (!req.insecure) {
    return cleanup(fail(ErrorCode::kInvalidArgument,
                        "no --identity: give the camera's DDS Security identity (livemap-provision identity --ca CA --camera " + id +
                            " -o DIR), or --insecure for an unsecured link"));
  }
  set_path("appliance", "board_profile", "etc/livemap/board.yaml");
  if (req.dds_domain >= 0) staged["dds"]["domain_id"] = unit["dds"]["domain_id"] = req.dds_domain;
  // The board's defaults where the camera does not choose.
  if (!node["background"] || !node["background"]["working_width"]) staged["background"]["working_width"] = unit["background"]["working_width"] = board->working_width;

  // --- the DSM tile the camera sees
  fs::path dsm_in = req.dsm;
  if (dsm_in.empty() && node["dsm"] && !node["dsm"].as<std::string>().empty()) dsm_in = resolve(base, node["dsm"].as<std::string>());
  staged.remove("dsm");
  unit.remove("dsm");
  BundleReport report;
  report.camera_id = id;
  report.board = board->name;
  const fs::path staged_file = out / ".staging" / (id + ".yaml");
  auto load_staged = [&]() -> Result<config::CameraConfig> {
    if (auto st = write_text(staged_file, emit(staged)); !st) return std::move(st).error();
    auto c = config::load_camera(staged_file);
    if (!c) return std::move(c).error().with_context("camera config as the unit would read it");
    return c;
  };
  // Files must exist before the staged config validates: the DDS file and the board first.
  if (auto st = write_text(out / "etc/livemap/dds" / (id + ".xml"), dds_xml(req.network_interface, req.hub_address, req.dds_identity)); !st) {
    return cleanup(std::move(st).error());
  }
  fs::copy_file(req.board_profile, out / "etc/livemap/board.yaml", fs::copy_options::overwrite_existing, ec);
  if (ec) return cleanup(fail(ErrorCode::kIo, "copying the board profile: " + ec.message()));
  if (!dsm_in.empty()) {
    auto ground = load_staged();
    if (!ground) return cleanup(std::move(ground).error());
    auto cam = geo::CameraModel::from_config(*ground);
    if (!cam) return cleanup(std::move(cam).error().with_context("a DSM tile needs the camera's pose"));
    const fs::path rel = fs::path("var/lib/livemap/dsm") / (id + ".tif");
    fs::create_directories((out / rel).parent_path(), ec);
    const Eigen::Vector3d origin(ground->site.origin_in_crs[0], ground->site.origin_in_crs[1], ground->site.origin_in_crs[2]);
    // A LAS is rasterised first, straight into the site's CRS, and then cropped like a DSM.
    fs::path raster_in = dsm_in;
    if (pointcloud::is_las_file(dsm_in) || dsm_in.extension() == ".las" || dsm_in.extension() == ".laz") {
      calib::DsmFromPointsOptions dp;
      dp.points = dsm_in;
      dp.dsm_out = out / ".staging" / (id + "-points-dsm.tif");
      dp.srs = req.dsm_srs;
      dp.t_srs = "EPSG:" + std::to_string(ground->site.crs_epsg);
      dp.raster.cell_m = req.dsm_cell_m;
      auto rasterised = calib::dsm_from_points(dp);
      if (!rasterised) {
        Error e = std::move(rasterised).error();
        if (e.message.find("--srs") != std::string::npos) e.message += " (here: livemap-provision bundle --dsm-srs)";
        return cleanup(std::move(e).with_context("DSM from the point cloud " + dsm_in.string()));
      }
      report.dsm_points = rasterised->grid.points_read;
      log->info("{} rasterised: {} points to {}x{} cells of {} m ({})", dsm_in.string(), rasterised->grid.points_read,
               rasterised->grid.width, rasterised->grid.height, req.dsm_cell_m, rasterised->crs_note);
      raster_in = dp.dsm_out;
    }
    auto tile = calib::make_dsm_tile(raster_in, *cam, ground->site.crs_epsg, origin, out / rel, {.max_range_m = ground->georef.max_range_m});
    if (!tile) return cleanup(std::move(tile).error().with_context("DSM tile from " + dsm_in.string()));
    report.dsm_width = tile->width;
    report.dsm_height = tile->height;
    staged["dsm"] = (out / rel).string();
    unit["dsm"] = ("/" / rel).string();
  }
  auto final_cfg = load_staged();
  if (!final_cfg) return cleanup(std::move(final_cfg).error());

  // --- the georeferencing table, cached under the key the unit will look for
  auto georef = edge::prepare_georeferencing(*final_cfg, log);
  if (!georef) return cleanup(std::move(georef).error().with_context("georeferencing table"));
  report.lut_ms = (*georef)->build_ms;
  report.lut_valid_fraction =
      static_cast<double>((*georef)->lut.valid_count()) / std::max(1.0, static_cast<double>((*georef)->lut.width()) * (*georef)->lut.height());

  // --- the rest of the unit's files
  if (auto st = write_text(out / "etc/livemap/cameras" / (id + ".yaml"), emit(unit)); !st) return cleanup(std::move(st).error());
  const std::string dropin = fmt::format(
      "# Written by livemap-provision from the board profile {} ({}).\n[Service]\nCPUQuota={:.0f}%\nMemoryMax={}M\n", board->name,
      req.board_profile.filename().string(), board->cpu_quota_percent, board->memory_max_mb);
  if (auto st = write_text(out / "etc/systemd/system" / ("livemap-edge@" + id + ".service.d") / "board.conf", dropin); !st) {
    return cleanup(std::move(st).error());
  }
  fs::remove_all(out / ".staging", ec);
  const json meta = {{"camera_id", id},
                     {"board", board->name},
                     {"hub", req.hub_address},
                     {"dds_identity", req.dds_identity},
                     {"network_interface", req.network_interface},
                     {"livemap_version", kVersion},
                     {"created", SystemClock().utc_now().iso8601()},
                     {"created_ms", SystemClock().utc_now().ms()}};
  if (auto st = write_text(out / "bundle.json", meta.dump(2) + "\n"); !st) return cleanup(std::move(st).error());
  std::string manifest;
  for (const auto& rel : list_files(out)) {
    auto sum = sha256_file(out / rel);
    if (!sum) return cleanup(std::move(sum).error());
    report.files.push_back({rel, *sum, static_cast<uint64_t>(fs::file_size(out / rel))});
    manifest += *sum + "  " + rel + "\n";
  }
  if (auto st = write_text(out / "MANIFEST.sha256", manifest); !st) return cleanup(std::move(st).error());
  return report;
}

Result<std::vector<BundleFile>> verify_bundle(const fs::path& bundle) {
  auto listed = read_manifest(bundle);
  if (!listed) return std::move(listed).error();
  std::vector<std::string> problems;
  std::set<std::string> names;
  for (auto& f : *listed) {
    names.insert(f.path);
    const fs::path p = bundle / f.path;
    auto sum = sha256_file(p);
    if (!sum) {
      problems.push_back(f.path + ": missing");
      continue;
    }
    if (*sum != f.sha256) problems.push_back(f.path + ": checksum differs");
    std::error_code ec;
    f.bytes = fs::file_size(p, ec);
  }
  for (const auto& rel : list_files(bundle)) {
    if (rel != "MANIFEST.sha256" && !names.count(rel)) problems.push_back(rel + ": not in the manifest");
  }
  if (!names.count("bundle.json")) problems.push_back("bundle.json: not in the manifest");
  if (!problems.empty()) {
    std::string msg = bundle.string() + " does not verify:";
    for (const auto& p : problems) msg += "\n  " + p;
    return fail(ErrorCode::kCorrupt, msg);
  }
  return listed;
}

namespace {

// Byte offset of the first FAT partition of an MBR disk image.
Result<uint64_t> fat_partition_offset(const fs::path& image) {
  std::ifstream in(image, std::ios::binary);
  std::array<unsigned char, 512> mbr{};
  if (!in.read(reinterpret_cast<char*>(mbr.data()), mbr.size())) return fail(ErrorCode::kInvalidArgument, image.string() + ": shorter than one sector");
  if (mbr[510] != 0x55 || mbr[511] != 0xAA) return fail(ErrorCode::kInvalidArgument, image.string() + ": no partition table (MBR signature missing)");
  for (int i = 0; i < 4; ++i) {
    const unsigned char* e = mbr.data() + 446 + 16 * i;
    const unsigned type = e[4];
    if (type == 0xEE) {
      return fail(ErrorCode::kInvalidArgument, image.string() + ": a GPT disk; mount its boot partition and give that directory as --target");
    }
    const uint32_t lba = static_cast<uint32_t>(e[8]) | static_cast<uint32_t>(e[9]) << 8 | static_cast<uint32_t>(e[10]) << 16 |
                         static_cast<uint32_t>(e[11]) << 24;
    if ((type == 0x01 || type == 0x04 || type == 0x06 || type == 0x0B || type == 0x0C || type == 0x0E) && lba > 0) {
      return static_cast<uint64_t>(lba) * 512;
    }
  }
  return fail(ErrorCode::kInvalidArgument, image.string() + ": no FAT partition (a Raspberry Pi OS or Debian image has its boot partition first)");
}

}  // namespace

Status write_to_target(const fs::path& bundle, const fs::path& target, const log::Logger& log) {
  auto source = verify_bundle(bundle);
  if (!source) return std::move(source).error().with_context("before writing");
  std::error_code ec;
  if (fs::is_directory(target)) {
    const fs::path dest = target / kBundleDirName;
    fs::remove_all(dest, ec);
    fs::copy(bundle, dest, fs::copy_options::recursive, ec);
    if (ec) return fail(ErrorCode::kIo, "copying to " + dest.string() + ": " + ec.message());
    ::sync();
    auto back = verify_bundle(dest);
    if (!back) return std::move(back).error().with_context("reading back");
    log->info("{}: {} files written and verified", dest.string(), back->size());
    return ok();
  }
  if (!fs::is_regular_file(target)) return fail(ErrorCode::kNotFound, "--target " + target.string() + ": neither a directory nor an image file");
  auto offset = fat_partition_offset(target);
  if (!offset) return std::move(offset).error();
  const std::string img = target.string() + "@@" + std::to_string(*offset);
  ::setenv("MTOOLS_SKIP_CHECK", "1", 1);
  (void)run({"mdeltree", "-i", img, std::string("::/") + kBundleDirName});  // a previous bundle, if any
  // mcopy copies the directory by its own name: stage it as livemap-bundle.
  const fs::path staging = fs::temp_directory_path() / fmt::format("livemap-provision-{}", ::getpid());
  fs::remove_all(staging, ec);
  fs::create_directories(staging, ec);
  fs::copy(bundle, staging / kBundleDirName, fs::copy_options::recursive, ec);
  if (ec) return fail(ErrorCode::kIo, "staging the bundle: " + ec.message());
  auto st = run_ok({"mcopy", "-i", img, "-s", "-Q", (staging / kBundleDirName).string(), "::/"});
  fs::remove_all(staging, ec);
  if (!st) return std::move(st).error().with_context("writing the boot partition of " + target.string());
  // Read back from the image itself, into a fresh directory, and verify.
  fs::create_directories(staging, ec);
  st = run_ok({"mcopy", "-i", img, "-s", "-Q", std::string("::/") + kBundleDirName, staging.string() + "/"});
  if (!st) {
    fs::remove_all(staging, ec);
    return std::move(st).error().with_context("reading back " + target.string());
  }
  auto back = verify_bundle(staging / kBundleDirName);
  fs::remove_all(staging, ec);
  if (!back) return std::move(back).error().with_context("reading back " + target.string());
  log->info("{} (FAT partition at byte {}): {} files written and verified", target.string(), *offset, back->size());
  return ok();
}

Result<std::string> install_bundle(const fs::path& bundle, const InstallOptions& opt, const log::Logger& log) {
  auto files = verify_bundle(bundle);
  if (!files) return std::move(files).error().with_context("nothing installed");
  json meta;
  try {
    std::ifstream in(bundle / "bundle.json");
    meta = json::parse(in);
  } catch (const std::exception& e) {
    return fail(ErrorCode::kCorrupt, "bundle.json: " + std::string(e.what()) + "; nothing installed");
  }
  const std::string id = meta.value("camera_id", "");
  if (!valid_token(id, 31)) return fail(ErrorCode::kCorrupt, "bundle.json: camera_id '" + id + "' is not a camera id; nothing installed");
  for (const auto& f : *files) {
    if (f.path != "bundle.json" && f.path.rfind("etc/", 0) != 0 && f.path.rfind("var/lib/livemap/", 0) != 0) {
      return fail(ErrorCode::kCorrupt, f.path + ": outside etc/ and var/lib/livemap/; nothing installed");
    }
    if (f.path.find("..") != std::string::npos) return fail(ErrorCode::kCorrupt, f.path + ": a path with ..; nothing installed");
  }
  // State belongs to the service's user when it exists (it does once livemap-common is installed).
  uid_t uid = static_cast<uid_t>(-1);
  gid_t gid = static_cast<gid_t>(-1);
  if (const passwd* pw = ::getpwnam("livemap"); pw && ::geteuid() == 0) {
    uid = pw->pw_uid;
    gid = pw->pw_gid;
  }
  std::error_code ec;
  auto own = [&](const fs::path& p) {
    if (uid != static_cast<uid_t>(-1) && ::chown(p.c_str(), uid, gid) != 0) log->warn("chown {}: {}", p.string(), std::strerror(errno));
  };
  for (const auto& f : *files) {
    if (f.path == "bundle.json") continue;
    const fs::path dest = opt.root / f.path;
    fs::create_directories(dest.parent_path(), ec);
    fs::copy_file(bundle / f.path, dest, fs::copy_options::overwrite_existing, ec);
    if (ec) return fail(ErrorCode::kIo, "installing " + dest.string() + ": " + ec.message());
    const bool state = f.path.rfind("var/lib/livemap/", 0) == 0;
    // The identity's private key: readable by the service's user alone.
    const bool secret = f.path.rfind("etc/livemap/security/", 0) == 0 && dest.filename() == "key.pem";
    fs::permissions(dest, secret ? fs::perms(0600) : state ? fs::perms(0640) : fs::perms(0644), ec);
    if (state || secret) {
      own(dest);
      for (fs::path d = dest.parent_path(); d != opt.root / (state ? "var/lib" : "etc/livemap/security"); d = d.parent_path()) own(d);
    }
    if (secret) fs::permissions(dest.parent_path(), fs::perms(0750), ec);
  }
  // The outbox starts after any sequence number a unit this camera had before can have used.
  const int64_t created = meta.value("created_ms", int64_t{0});
  const int64_t start_ms = std::max(opt.now.ms(), created);
  const fs::path outbox = opt.root / "var/lib/livemap/outbox" / (id + ".sqlite3");
  fs::create_directories(outbox.parent_path(), ec);
  {
    SystemClock clock;
    auto o = edge::Outbox::open(outbox, id, {}, clock);
    if (!o) return std::move(o).error().with_context("outbox");
    if (auto st = (*o)->continue_after(static_cast<uint64_t>(start_ms) * 1000); !st) return std::move(st).error().with_context("outbox");
  }
  own(outbox.parent_path());
  own(outbox);
  own(outbox.string() + ".lock");  // the edge takes the outbox's lock as its own user
  json record = meta;
  record["installed"] = opt.now.iso8601();
  record["outbox_first_seq"] = static_cast<uint64_t>(start_ms) * 1000 + 1;
  if (auto st = write_text(opt.root / "var/lib/livemap/provisioned.json", record.dump(2) + "\n"); !st) return std::move(st).error();
  // Done with the bundle: keep it, renamed, so a reboot does not install it again.
  const fs::path done = bundle.parent_path() / (bundle.filename().string() + ".installed");
  fs::remove_all(done, ec);
  fs::rename(bundle, done, ec);
  if (ec) log->warn("could not rename {} to {}: {}", bundle.string(), done.string(), ec.message());
  log->info("camera {} installed into {} ({} files)", id, opt.root.string(), files->size());
  if (opt.enable && fs::equivalent(opt.root, "/", ec)) {
    if (auto st = run_ok({"systemctl", "daemon-reload"}); !st) return std::move(st).error();
    if (auto st = run_ok({"systemctl", "enable", "--now", "livemap-edge@" + id + ".service"}); !st) return std::move(st).error();
    log->info("livemap-edge@{}.service enabled and started", id);
  }
  return id;
}

}  // namespace livemap::provision
