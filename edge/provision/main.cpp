// livemap-provision: prepares an edge unit's provisioning bundle, writes it to a boot
// partition or an image file, and installs it on the unit's first boot.
#include <cstdio>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/core/version.hpp"
#include "edge/provision/provision.hpp"
#include "edge/provision/site_ca.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  namespace fs = std::filesystem;
  CLI::App app{"livemap-provision: bundles, writes and installs what one camera's edge unit needs"};
  app.set_version_flag("--version", std::string("livemap-provision ") + kVersion);
  app.require_subcommand(1);

  provision::BundleRequest req;
  fs::path target;
  bool json_out = false;
  auto* bundle = app.add_subcommand("bundle", "Validate a board, camera, DSM and hub address and write a bundle");
  bundle->add_option("--board", req.board_profile, "Board profile (boards/<board>/profile.yaml)")->required()->check(CLI::ExistingFile);
  bundle->add_option("--camera", req.camera, "Camera config with its calibration")->required()->check(CLI::ExistingFile);
  bundle->add_option("--dsm", req.dsm, "City DSM (GeoTIFF) or LiDAR (LAS, rasterised); cropped to what the camera sees. Default: the camera's dsm, else none");
  bundle->add_option("--dsm-srs", req.dsm_srs, "CRS of a LAS --dsm that declares none (EPSG:N)");
  bundle->add_option("--dsm-cell", req.dsm_cell_m, "Cell of the DSM rasterised from a LAS (m)")->check(CLI::Range(0.05, 100.0));
  bundle->add_option("--hub", req.hub_address, "Hub host name or IP address (the unit's DDS peer)")->required();
  bundle->add_option("--dds-identity", req.dds_identity, "Discovery tag of the site: the unit only meets participants with the same tag");
  bundle->add_option("--dds-domain", req.dds_domain, "DDS domain id (default: the camera config's)");
  bundle->add_option("--interface", req.network_interface, "The unit's network interface for DDS (default: auto)");
  bundle->add_option("--identity", req.identity, "The camera's DDS Security identity (livemap-provision identity -o DIR)")
      ->check(CLI::ExistingDirectory);
  bundle->add_flag("--insecure", req.insecure, "No identity: the unit's DDS link is unsecured");
  bundle->add_option("--set", req.overrides, "key=value applied to the camera config (e.g. source.kind=v4l2)");
  bundle->add_option("-o,--out", req.out, "Bundle directory to create")->required();
  bundle->add_option("--target", target, "Then write it to a mounted boot partition (directory) or an image file");
  bundle->add_flag("--json", json_out, "One JSON line with the result");

  fs::path verify_dir;
  auto* verify = app.add_subcommand("verify", "Check a bundle against its manifest");
  verify->add_option("bundle", verify_dir, "Bundle directory")->required();

  fs::path write_dir, write_target;
  auto* write = app.add_subcommand("write", "Write a bundle to a boot partition or image file and read it back");
  write->add_option("bundle", write_dir, "Bundle directory")->required();
  write->add_option("--target", write_target, "Mounted boot partition (directory) or image file")->required();

  fs::path from;
  provision::InstallOptions install_opts;
  bool no_enable = false;
  auto* install = app.add_subcommand("install", "Install a bundle (the unit's first boot runs this)");
  install->add_option("--from", from, "Bundle directory; default: the first of /boot/firmware/livemap-bundle, /boot/livemap-bundle");
  install->add_option("--root", install_opts.root, "File system root to install into (default /)");
  install->add_flag("--no-enable", no_enable, "Do not enable and start the camera's service");

  // The site CA for DDS Security (edge/provision/site_ca.hpp).
  provision::CaInit ca_init;
  auto* ca = app.add_subcommand("ca", "The site's certificate authority for DDS Security (kept off the units)");
  ca->require_subcommand(1);
  auto* ca_init_cmd = ca->add_subcommand("init", "Create the identity and permissions CAs, the signed governance and an empty revocation list");
  ca_init_cmd->add_option("--dir", ca_init.dir, "CA directory to create")->required();
  ca_init_cmd->add_option("--site", ca_init.site, "Site name, in every subject's O=")->required();
  ca_init_cmd->add_option("--days", ca_init.days, "Validity of the CAs in days (default 3650)")->check(CLI::Range(1, 36500));
  std::string update_key_dir;
  int update_key_days = 3650;
  auto* update_key_cmd = ca->add_subcommand("update-key", "Add the update CA and code-signing key (RAUC bundles) to a CA made without them");
  update_key_cmd->add_option("--dir", update_key_dir, "CA directory")->required();
  update_key_cmd->add_option("--days", update_key_days, "Validity in days (default 3650)")->check(CLI::Range(1, 36500));

  provision::IdentityRequest ident;
  auto* identity = app.add_subcommand("identity", "Issue a unit's (or the hub's) identity, permissions and the site documents");
  identity->add_option("--ca", ident.ca, "CA directory")->required()->check(CLI::ExistingDirectory);
  auto* cam_opt = identity->add_option("--camera", ident.camera_id, "The camera the unit may speak as");
  auto* hub_opt = identity->add_option("--hub", ident.hub_id, "Issue the hub's identity under this hub id");
  cam_opt->excludes(hub_opt);
  auto* district_opt = identity->add_option("--district", ident.district, "With --hub: the district the hub may speak for in a federation");
  auto* city_opt = identity->add_flag("--city", ident.city, "With --hub: the federation's city hub");
  district_opt->needs(hub_opt)->excludes(city_opt);
  city_opt->needs(hub_opt);
  identity->add_option("-o,--out", ident.out, "Directory to create (the unit's or hub's dds.security_dir)")->required();
  identity->add_option("--days", ident.days, "Validity in days (default 825)")->check(CLI::Range(1, 36500));

  fs::path revoke_ca;
  std::string revoke_camera;
  uint64_t revoke_serial = 0;
  auto* revoke = app.add_subcommand("revoke", "Revoke a camera's identities (or one serial) and re-sign the CA's crl.pem");
  revoke->add_option("--ca", revoke_ca, "CA directory")->required()->check(CLI::ExistingDirectory);
  auto* rc_opt = revoke->add_option("--camera", revoke_camera, "Revoke every identity issued for this camera");
  auto* rs_opt = revoke->add_option("--serial", revoke_serial, "Revoke the identity with this serial");
  rc_opt->excludes(rs_opt);

  CLI11_PARSE(app, argc, argv);
  auto log = log::component("provision");
  auto fail = [](const Error& e) {
    std::fprintf(stderr, "livemap-provision: %s\n", e.message.c_str());
    return 1;
  };

  if (bundle->parsed()) {
    auto r = provision::make_bundle(req, log);
    if (!r) return fail(r.error());
    if (!target.empty()) {
      if (auto st = provision::write_to_target(req.out, target, log); !st) return fail(st.error());
    }
    uint64_t bytes = 0;
    for (const auto& f : r->files) bytes += f.bytes;
    if (json_out) {
      nlohmann::json j = {{"camera_id", r->camera_id}, {"board", r->board},     {"bundle", fs::absolute(req.out).string()},
                          {"files", r->files.size()},  {"bytes", bytes},        {"dsm_tile", {r->dsm_width, r->dsm_height}}, {"dsm_points", r->dsm_points},
                          {"lut_ms", r->lut_ms},       {"lut_valid", r->lut_valid_fraction}, {"target", target.string()}};
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("bundle %s for camera %s on %s: %zu files, %llu bytes", req.out.c_str(), r->camera_id.c_str(), r->board.c_str(),
                  r->files.size(), static_cast<unsigned long long>(bytes));
      if (r->dsm_width > 0) std::printf(", DSM tile %dx%d", r->dsm_width, r->dsm_height);
      std::printf(", table %.0f%% valid\n", 100 * r->lut_valid_fraction);
      if (!target.empty()) std::printf("written to %s and verified\n", target.c_str());
    }
    return 0;
  }
  if (ca_init_cmd->parsed()) {
    ca_init.now = SystemClock().utc_now();
    if (auto st = provision::init_ca(ca_init); !st) return fail(st.error());
    std::printf("CA for site \"%s\" in %s: keep it off the units; issue identities with livemap-provision identity --ca %s\n",
                ca_init.site.c_str(), ca_init.dir.c_str(), ca_init.dir.c_str());
    return 0;
  }
  if (update_key_cmd->parsed()) {
    if (auto st = provision::init_update_key(update_key_dir, SystemClock().utc_now(), update_key_days); !st) return fail(st.error());
    std::printf("update keys in %s: update_ca.pem goes into the units' images as RAUC's keyring; update.pem/update.key sign bundles\n",
                update_key_dir.c_str());
    return 0;
  }
  if (identity->parsed()) {
    if (ident.camera_id.empty() && ident.hub_id.empty()) return fail(make_error(ErrorCode::kInvalidArgument, "give --camera ID or --hub ID"));
    ident.now = SystemClock().utc_now();
    auto r = provision::issue_identity(ident);
    if (!r) return fail(r.error());
    std::printf("identity %s (serial %llu, valid %s .. %s) in %s\n", r->subject.c_str(), static_cast<unsigned long long>(r->serial),
                r->not_before.iso8601().c_str(), r->not_after.iso8601().c_str(), ident.out.c_str());
    return 0;
  }
  if (revoke->parsed()) {
    if (revoke_camera.empty() && revoke_serial == 0) return fail(make_error(ErrorCode::kInvalidArgument, "give --camera ID or --serial N"));
    auto r = provision::revoke_identity(revoke_ca, revoke_camera,
                                        revoke_serial ? std::optional<uint64_t>(revoke_serial) : std::nullopt, SystemClock().utc_now());
    if (!r) return fail(r.error());
    std::printf("%zu identities revoked; copy %s to the hub's dds.security_dir (it reloads it)\n", r->size(),
                (revoke_ca / "crl.pem").c_str());
    return 0;
  }
  if (verify->parsed()) {
    auto r = provision::verify_bundle(verify_dir);
    if (!r) return fail(r.error());
    std::printf("%s: %zu files match the manifest\n", verify_dir.c_str(), r->size());
    return 0;
  }
  if (write->parsed()) {
    if (auto st = provision::write_to_target(write_dir, write_target, log); !st) return fail(st.error());
    std::printf("%s written to %s and verified\n", write_dir.c_str(), write_target.c_str());
    return 0;
  }
  if (install->parsed()) {
    if (from.empty()) {
      for (const char* p : {"/boot/firmware/livemap-bundle", "/boot/livemap-bundle"}) {
        if (fs::exists(fs::path(p) / "MANIFEST.sha256")) {
          from = p;
          break;
        }
      }
      if (from.empty()) return fail(make_error(ErrorCode::kNotFound, "no bundle in /boot/firmware or /boot (give --from)"));
    }
    install_opts.enable = !no_enable;
    install_opts.now = SystemClock().utc_now();
    auto id = provision::install_bundle(from, install_opts, log);
    if (!id) return fail(id.error());
    std::printf("camera %s installed into %s\n", id->c_str(), install_opts.root.c_str());
    return 0;
  }
  return 2;
}
