// FNV-1a, 64 bit: a stable content hash for cache keys (not for security).
#pragma once

#include <cstddef>
#include <cstdint>

namespace livemap {

class Fnv1a {
 public:
  Fnv1a& add(const void* data, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h_ ^= b[i];
      h_ *= 1099511628211ULL;
    }
    return *this;
  }
  template <class T>
  Fnv1a& add(const T& value) {
    return add(&value, sizeof value);
  }
  uint64_t value() const { return h_; }

 private:
  uint64_t h_ = 1469598103934665603ULL;
};

}  // namespace livemap
