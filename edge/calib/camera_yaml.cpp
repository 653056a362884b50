#include "edge/calib/camera_yaml.hpp"

#include <fstream>

#include "common/config/livemap_config.hpp"

namespace livemap::calib {

YAML::Node camera_yaml(const geo::CameraModel& cam, unsigned parts) {
  YAML::Node n;
  const auto& k = cam.intrinsics();
  const auto& d = cam.distortion();
  if (parts & kImage) {
    n["image"]["width"] = cam.width();
    n["image"]["height"] = cam.height();
  }
  if (parts & kIntrinsics) {
    n["intrinsics"]["fx"] = k.fx;
    n["intrinsics"]["fy"] = k.fy;
    n["intrinsics"]["cx"] = k.cx;
    n["intrinsics"]["cy"] = k.cy;
    n["intrinsics"]["skew"] = k.skew;
  }
  if (parts & kDistortion) {
    n["distortion"]["k1"] = d.k1;
    n["distortion"]["k2"] = d.k2;
    n["distortion"]["k3"] = d.k3;
    n["distortion"]["p1"] = d.p1;
    n["distortion"]["p2"] = d.p2;
  }
  if (parts & kPose) {
    YAML::Node rot(YAML::NodeType::Sequence), t(YAML::NodeType::Sequence);
    rot.SetStyle(YAML::EmitterStyle::Flow);
    t.SetStyle(YAML::EmitterStyle::Flow);
    for (int i = 0; i < 9; ++i) rot.push_back(cam.cam_from_site().rotation(i / 3, i % 3));
    for (int i = 0; i < 3; ++i) t.push_back(cam.cam_from_site().translation(i));
    n["cam_from_site"]["rotation"] = rot;
    n["cam_from_site"]["translation_m"] = t;
  }
  return n;
}

Status update_camera_file(const std::filesystem::path& file, const YAML::Node& parts) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    return make_error(ErrorCode::kInvalidArgument, "cannot read " + file.string() + ": " + e.msg);
  }
  for (const auto& kv : parts) root[kv.first.as<std::string>()] = kv.second;
  const auto candidate = file.string() + ".new";
  {
    std::ofstream out(candidate);
    YAML::Emitter em;
    em.SetDoublePrecision(12);
    em << root;
    out << em.c_str() << "\n";
  }
  if (auto cfg = config::load_camera(candidate); !cfg) {
    std::filesystem::remove(candidate);
    return make_error(ErrorCode::kInvalidArgument, "the updated config would be invalid, nothing written:\n" + cfg.error().message);
  }
  std::error_code ec;
  std::filesystem::copy_file(file, file.string() + ".bak", std::filesystem::copy_options::overwrite_existing, ec);
  std::filesystem::rename(candidate, file, ec);
  if (ec) return make_error(ErrorCode::kIo, "writing " + file.string() + ": " + ec.message());
  return ok();
}

}  // namespace livemap::calib
