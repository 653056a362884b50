// Writing calibration results into camera configs.
#pragma once

#include <filesystem>
#include <string>

#include <yaml-cpp/yaml.h>

#include "common/core/result.hpp"
#include "common/geometry/camera.hpp"

namespace livemap::calib {

enum CameraParts : unsigned { kImage = 1, kIntrinsics = 2, kDistortion = 4, kPose = 8, kAll = 15 };

// The camera config keys for the given parts of a model (image, intrinsics, distortion, cam_from_site).
YAML::Node camera_yaml(const geo::CameraModel& camera, unsigned parts = kAll);

// Replaces those keys in an existing camera config, keeps the rest, validates the result with
// the camera schema, and only then writes the file (the old one is kept as FILE.bak).
Status update_camera_file(const std::filesystem::path& file, const YAML::Node& parts);

}  // namespace livemap::calib
