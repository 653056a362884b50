// Provisioning an edge unit: everything one camera's unit needs, validated on the
// provisioning machine and written as a bundle that the unit's first boot installs.
//
// A bundle is a directory tree rooted like the unit's file system, plus its manifest:
//
//   livemap-bundle/
//     bundle.json                          camera, board, hub, versions, creation time
//     MANIFEST.sha256                      sha256sum(1) lines of every other file
//     etc/livemap/cameras/<id>.yaml        the camera config, paths rewritten for the unit
//     etc/livemap/board.yaml               the board profile
//     etc/livemap/dds/<id>.xml             Cyclone DDS: the unit's interface, the hub as peer
//     etc/livemap/security/<id>/           DDS Security: its identity (key.pem 0600, the livemap user's), CAs, documents
//     etc/systemd/system/livemap-edge@<id>.service.d/board.conf   CPUQuota=, MemoryMax=
//     var/lib/livemap/dsm/<id>.tif         the DSM tile the camera sees
//     var/lib/livemap/cache/lut-<id>-*.bin the georeferencing table, built against that tile
//     var/lib/livemap/models/<id>/...      detector models, masks and classifiers it names
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/core/log.hpp"
#include "common/core/result.hpp"
#include "common/core/time.hpp"

namespace livemap::provision {

inline constexpr const char* kBundleDirName = "livemap-bundle";

struct BundleRequest {
  std::filesystem::path board_profile;
  std::filesystem::path camera;           // camera YAML, with its calibration
  std::filesystem::path dsm;              // city DSM (GeoTIFF) or LiDAR (LAS); empty: the ground plane
  std::string dsm_srs;                    // CRS of a LAS that declares none (or a wrong one)
  double dsm_cell_m = 1.0;                // cell of the DSM rasterised from a LAS
  std::string hub_address;                // host name or IP literal of the hub
  std::string dds_identity;               // Cyclone discovery tag shared by the site's units and hub
  int dds_domain = -1;                    // -1: the camera config's
  std::string network_interface = "auto"; // the unit's interface for DDS
  std::filesystem::path identity;         // DDS Security identity of this camera (livemap-provision identity)
  bool insecure = false;                  // no identity: the unit's link is unsecured (must be asked for)
  std::vector<std::string> overrides;     // key=value applied to the camera config first
  std::filesystem::path out;              // the bundle directory to create (must not exist)
};

struct BundleFile {
  std::string path;    // relative to the bundle root
  std::string sha256;  // hex
  uint64_t bytes = 0;
};

struct BundleReport {
  std::string camera_id, board;
  std::vector<BundleFile> files;
  int dsm_width = 0, dsm_height = 0;
  uint64_t dsm_points = 0;                // points rasterised when the DSM came from a LAS
  double lut_ms = 0;
  double lut_valid_fraction = 0;
};

Result<BundleReport> make_bundle(const BundleRequest& request, const log::Logger& log);

// Checks every file of a bundle against its manifest; the error lists every mismatch, missing
// or unlisted file.
Result<std::vector<BundleFile>> verify_bundle(const std::filesystem::path& bundle);

// Copies a bundle to a target and verifies the copy by reading it back: a directory (a
// mounted boot partition) receives <dir>/livemap-bundle; an image file (.img) gets it on the
// FAT file system of its first FAT partition (MBR), written and read back with mtools.
Status write_to_target(const std::filesystem::path& bundle, const std::filesystem::path& target, const log::Logger& log);

struct InstallOptions {
  std::filesystem::path root = "/";   // install into this file system root
  bool enable = true;                 // systemctl enable --now livemap-edge@<id> (root "/" only)
  UtcTime now;                        // the clock now, for the outbox's sequence start
};

// First boot: verifies the bundle, copies it into <root>/etc and <root>/var/lib/livemap
// (state owned by the livemap user), starts the camera's outbox after every sequence number
// a predecessor unit can have used, records what was installed, renames the bundle to
// livemap-bundle.installed and enables the camera's service. Nothing is changed when the
// bundle does not verify.
Result<std::string> install_bundle(const std::filesystem::path& bundle, const InstallOptions& options, const log::Logger& log);

// SHA-256 of a file, hex.
Result<std::string> sha256_file(const std::filesystem::path& file);

}  // namespace livemap::provision
