// Where an installed binary finds its data: <prefix>/share/livemap, with <prefix> taken from
// the running executable (<prefix>/bin/livemap-*), so a package installed under /usr and a
// build installed under any prefix (cmake --install) both find their files.
#pragma once

#include <filesystem>

namespace livemap {

// <directory of the executable>/../share/livemap; empty when /proc/self/exe is unreadable.
std::filesystem::path installed_share_dir();

}  // namespace livemap
