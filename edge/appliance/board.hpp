// Finding and loading the board profile a camera config names.
#pragma once

#include <filesystem>
#include <string>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"

namespace livemap::edge {

struct LoadedBoard {
  config::BoardProfile profile;
  std::filesystem::path file;
};

// `appliance.board_profile` when set; otherwise boards/<board>/profile.yaml under the
// installed share directory, then under this build's source tree.
Result<LoadedBoard> load_board_of(const config::CameraConfig& camera);

}  // namespace livemap::edge
