#include "edge/appliance/board.hpp"

#include <system_error>

#include "common/core/paths.hpp"

namespace livemap::edge {

Result<LoadedBoard> load_board_of(const config::CameraConfig& camera) {
  std::filesystem::path file = camera.appliance.board_profile;
  if (file.empty()) {
    std::error_code ec;
    const std::filesystem::path installed = installed_share_dir() / "boards";
    for (const std::filesystem::path& dir : {installed, std::filesystem::path(LIVEMAP_SOURCE_BOARDS_DIR)}) {
      const auto candidate = dir / camera.board / "profile.yaml";
      if (std::filesystem::exists(candidate, ec)) {
        file = candidate;
        break;
      }
    }
    if (file.empty()) {
      return make_error(ErrorCode::kNotFound, "board '" + camera.board + "': no profile.yaml under " + installed.string() +
                                                  " or " + LIVEMAP_SOURCE_BOARDS_DIR + " (set appliance.board_profile)");
    }
  }
  auto profile = config::load_board(file);
  if (!profile) return std::move(profile).error();
  if (profile->name != camera.board) {
    return make_error(ErrorCode::kInvalidArgument,
                      file.string() + ": name: is '" + profile->name + "', but the camera's board is '" + camera.board + "'");
  }
  return LoadedBoard{std::move(*profile), file};
}

}  // namespace livemap::edge
