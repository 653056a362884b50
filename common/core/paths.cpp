#include "common/core/paths.hpp"

#include <system_error>

namespace livemap {

std::filesystem::path installed_share_dir() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec || exe.empty()) return {};
  return exe.parent_path().parent_path() / "share" / "livemap";
}

}  // namespace livemap
