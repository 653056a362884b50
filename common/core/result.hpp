// Expected failures as values (STYLE.md rule 9).
//
// Result<T> holds a T or an Error; Status is Result<void>. std::expected is C++23 and the
// project builds as C++20 with GCC 12, so this small type stands in; its surface follows
// std::expected (has_value, value, error, operator bool) so the switch later is mechanical.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace livemap {

enum class ErrorCode {
  kInvalidArgument,  // the caller passed something malformed (config, record, request)
  kNotFound,         // a named thing does not exist (file, camera, segment)
  kUnavailable,      // a resource is temporarily not there (camera, hub, busy database)
  kIo,               // the OS or a C library failed
  kNoSpace,          // the disk (or filesystem) is full
  kCorrupt,          // stored data failed its own checks
  kOutOfRange,       // a value is outside its allowed range
  kInternal,         // a broken invariant inside livemap
};

const char* to_string(ErrorCode code) noexcept;

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;

  // Prefixes the message with context, innermost last: "loading x: parsing y: bad z".
  Error&& with_context(const std::string& context) && {
    message = context + ": " + message;
    return std::move(*this);
  }
};

inline Error make_error(ErrorCode code, std::string message) {
  return Error{code, std::move(message)};
}

template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}            // NOLINT: implicit by design
  Result(Error error) : v_(std::move(error)) {}        // NOLINT: implicit by design

  bool has_value() const noexcept { return v_.index() == 0; }
  explicit operator bool() const noexcept { return has_value(); }

  T& value() & { assert(has_value()); return std::get<0>(v_); }
  const T& value() const& { assert(has_value()); return std::get<0>(v_); }
  T&& value() && { assert(has_value()); return std::get<0>(std::move(v_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

  const Error& error() const& { assert(!has_value()); return std::get<1>(v_); }
  Error&& error() && { assert(!has_value()); return std::get<1>(std::move(v_)); }

 private:
  std::variant<T, Error> v_;
};

template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : error_(std::move(error)) {}    // NOLINT: implicit by design

  bool has_value() const noexcept { return !error_.has_value(); }
  explicit operator bool() const noexcept { return has_value(); }
  const Error& error() const& { assert(!has_value()); return *error_; }
  Error&& error() && { assert(!has_value()); return std::move(*error_); }

 private:
  std::optional<Error> error_;
};

using Status = Result<void>;

inline Status ok() { return {}; }

}  // namespace livemap
