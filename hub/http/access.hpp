// Who may read what on the hub's HTTP API: scoped bearer tokens kept in a token file the hub
// reloads, the scope granted to callers without a token, and a per-client rate limit.
//
// Scopes are ordered; each includes the ones below it:
//   open     the map page and /healthz: no data
//   public   aggregates: segments, traffic, clouds, NGSI-LD, cameras, metrics
//   objects  individual live positions and movable-object events (REST and the live stream)
//   admin    the admin routes, and segment windows below the privacy floor at their exact value
//
// A token file (YAML) lists each client by name with one scope and the SHA-256 of its token, so
// the file on disk gives no token away (`livemap-hub token new` writes an entry):
//
//   tokens:
//     - name: city-dashboard
//       scope: public
//       sha256: 9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "common/core/result.hpp"

namespace livemap::hub::http {

struct Request;

enum class Scope : uint8_t { kOpen = 0, kPublic = 1, kObjects = 2, kAdmin = 3 };
std::string_view scope_name(Scope s);
std::optional<Scope> parse_scope(std::string_view name);

// Hex SHA-256 of `text`.
std::string sha256_hex(std::string_view text);
// A new random token: 32 bytes from the system's CSPRNG, base64url without padding.
Result<std::string> new_token();

struct TokenEntry {
  std::string name;
  Scope scope = Scope::kPublic;
  std::string sha256;  // hex, lower case
};

// The tokens a hub accepts, found by the SHA-256 of what a client presents.
class TokenSet {
 public:
  static Result<TokenSet> load(const std::filesystem::path& file);
  static Result<TokenSet> parse(const std::string& yaml_text, const std::string& source);
  // Adds an entry; errors on a duplicate name or hash.
  Status add(TokenEntry entry);
  // Adds a token given in clear (the admin token file of older configs).
  Status add_plain(std::string name, Scope scope, std::string_view token);
  const TokenEntry* find(std::string_view token) const;
  const std::vector<TokenEntry>& entries() const { return entries_; }
  // The YAML text of the set, as `load` reads it.
  std::string to_yaml() const;

 private:
  std::vector<TokenEntry> entries_;
  std::unordered_map<std::string, std::size_t> by_hash_;
};

// The caller of one request, as the hub sees it.
struct Caller {
  enum class Kind : uint8_t { kAnonymous, kToken, kBadToken };
  Kind kind = Kind::kAnonymous;
  Scope scope = Scope::kOpen;  // what it may read
  std::string name;            // the token's name; "anonymous"
};

// The scope granted without a token and the current token set; shared by the router and the
// server, replaced while they run (thread-safe).
class Access {
 public:
  explicit Access(Scope anonymous = Scope::kPublic, TokenSet tokens = {});
  void set_tokens(TokenSet tokens);
  Scope anonymous() const { return anonymous_; }
  std::size_t token_count() const;
  // From "Authorization: Bearer <token>", or the `access_token` query parameter (RFC 6750
  // §2.3) for clients that cannot set headers: a browser's EventSource and WebSocket.
  Caller identify(const Request& request) const;

 private:
  Scope anonymous_;
  mutable std::mutex mu_;
  std::shared_ptr<const TokenSet> tokens_;
};

// A token bucket per client: `rate_per_s` requests a second on average, bursts of `burst`.
// Clients are keyed by address; the table is bounded, and a full one forgets the clients whose
// buckets have refilled. rate_per_s 0: no limit.
class RateLimiter {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;
  RateLimiter(double rate_per_s, double burst, std::size_t max_clients = 100'000);
  // 0 when the request may go ahead; otherwise the seconds until one would (for Retry-After).
  double admit(const std::string& client, TimePoint now);
  bool enabled() const { return rate_ > 0; }
  uint64_t limited() const;

 private:
  struct Bucket {
    double tokens;
    TimePoint last;
  };
  double rate_, burst_;
  std::size_t max_clients_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Bucket> buckets_;
  uint64_t limited_ = 0;
};

}  // namespace livemap::hub::http
