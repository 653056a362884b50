// What the fuzz harnesses share: the input as a file, for the loaders that read files.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace livemap::fuzz {

// Writes the input to a per-process file in /dev/shm (memory, not disk) and returns its path.
inline std::filesystem::path as_file(const uint8_t* data, std::size_t size, const char* suffix) {
  const std::filesystem::path p = "/dev/shm/livemap-fuzz-" + std::to_string(::getpid()) + suffix;
  if (std::FILE* f = std::fopen(p.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return p;
}

}  // namespace livemap::fuzz
