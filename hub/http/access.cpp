#include "hub/http/access.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <openssl/evp.h>
#include <openssl/rand.h>
#include <openssl/sha.h>
#include <yaml-cpp/yaml.h>

#include "hub/http/http.hpp"

namespace livemap::hub::http {

std::string_view scope_name(Scope s) {
  switch (s) {
    case Scope::kOpen: return "open";
    case Scope::kPublic: return "public";
    case Scope::kObjects: return "objects";
    case Scope::kAdmin: return "admin";
  }
  return "?";
}

std::optional<Scope> parse_scope(std::string_view name) {
  for (Scope s : {Scope::kOpen, Scope::kPublic, Scope::kObjects, Scope::kAdmin}) {
    if (scope_name(s) == name) return s;
  }
  return std::nullopt;
}

std::string sha256_hex(std::string_view text) {
  std::array<unsigned char, SHA256_DIGEST_LENGTH> digest{};
  SHA256(reinterpret_cast<const unsigned char*>(text.data()), text.size(), digest.data());
  std::string out;
  out.reserve(2 * digest.size());
  for (unsigned char b : digest) out += fmt::format("{:02x}", b);
  return out;
}

Result<std::string> new_token() {
  std::array<unsigned char, 32> raw{};
  if (RAND_bytes(raw.data(), static_cast<int>(raw.size())) != 1) {
    return make_error(ErrorCode::kUnavailable, "the system's random generator failed");
  }
  std::array<unsigned char, 4 * ((raw.size() + 2) / 3) + 1> b64{};
  const int n = EVP_EncodeBlock(b64.data(), raw.data(), static_cast<int>(raw.size()));
  std::string token(reinterpret_cast<const char*>(b64.data()), static_cast<std::size_t>(n));
  for (char& c : token) c = c == '+' ? '-' : c == '/' ? '_' : c;
  while (!token.empty() && token.back() == '=') token.pop_back();
  return token;
}

namespace {

bool is_sha256_hex(std::string_view s) {
  return s.size() == 64 && std::all_of(s.begin(), s.end(), [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

}  // namespace

Status TokenSet::add(TokenEntry entry) {
  if (entry.name.empty() || entry.name.size() > 64) return make_error(ErrorCode::kInvalidArgument, "a token's name must be 1–64 characters");
  if (!is_sha256_hex(entry.sha256)) {
    return make_error(ErrorCode::kInvalidArgument, "token \"" + entry.name + "\": sha256 must be 64 lower-case hex digits");
  }
  if (entry.scope == Scope::kOpen) return make_error(ErrorCode::kInvalidArgument, "token \"" + entry.name + "\": scope open needs no token");
  for (const auto& e : entries_) {
    if (e.name == entry.name) return make_error(ErrorCode::kInvalidArgument, "token name \"" + entry.name + "\" appears twice");
  }
  if (by_hash_.count(entry.sha256)) {
    return make_error(ErrorCode::kInvalidArgument, "token \"" + entry.name + "\" has the same token as \"" +
                                                       entries_[by_hash_.at(entry.sha256)].name + "\"");
  }
  by_hash_.emplace(entry.sha256, entries_.size());
  entries_.push_back(std::move(entry));
  return ok();
}

Status TokenSet::add_plain(std::string name, Scope scope, std::string_view token) {
  return add(TokenEntry{std::move(name), scope, sha256_hex(token)});
}

const TokenEntry* TokenSet::find(std::string_view token) const {
  if (token.empty()) return nullptr;
  // The lookup is by hash: how long it takes says nothing about the token.
  auto it = by_hash_.find(sha256_hex(token));
  return it == by_hash_.end() ? nullptr : &entries_[it->second];
}

Result<TokenSet> TokenSet::parse(const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("{}:{}: not YAML: {}", source, e.mark.line + 1, e.msg));
  }
  TokenSet set;
  if (!root || root.IsNull()) return set;
  if (!root.IsMap() || !root["tokens"]) return make_error(ErrorCode::kInvalidArgument, source + ": expected a map with a `tokens` list");
  const YAML::Node list = root["tokens"];
  if (list.IsNull()) return set;
  if (!list.IsSequence()) return make_error(ErrorCode::kInvalidArgument, source + ": `tokens` must be a list");
  for (std::size_t i = 0; i < list.size(); ++i) {
    const YAML::Node e = list[i];
    const std::string where = fmt::format("{}: tokens[{}]", source, i);
    if (!e.IsMap()) return make_error(ErrorCode::kInvalidArgument, where + ": expected name, scope and sha256");
    for (const auto& kv : e) {
      const auto key = kv.first.as<std::string>("");
      if (key != "name" && key != "scope" && key != "sha256") {
        return make_error(ErrorCode::kInvalidArgument, where + ": unknown key \"" + key + "\" (name, scope, sha256)");
      }
    }
    if (!e["name"] || !e["scope"] || !e["sha256"] || !e["name"].IsScalar() || !e["scope"].IsScalar() || !e["sha256"].IsScalar()) {
      return make_error(ErrorCode::kInvalidArgument, where + ": needs name, scope and sha256");
    }
    const auto scope = parse_scope(e["scope"].Scalar());
    if (!scope) {
      return make_error(ErrorCode::kInvalidArgument, where + ".scope: \"" + e["scope"].Scalar() + "\" is not public, objects or admin");
    }
    if (auto st = set.add(TokenEntry{e["name"].Scalar(), *scope, e["sha256"].Scalar()}); !st) {
      return std::move(st).error().with_context(where);
    }
  }
  return set;
}

Result<TokenSet> TokenSet::load(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return make_error(ErrorCode::kNotFound, "token file " + file.string() + " cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  if (ss.str().size() > 4 * 1024 * 1024) return make_error(ErrorCode::kInvalidArgument, "token file " + file.string() + " is over 4 MiB");
  return parse(ss.str(), file.string());
}

std::string TokenSet::to_yaml() const {
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << "tokens" << YAML::Value << YAML::BeginSeq;
  for (const auto& e : entries_) {
    out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << e.name << YAML::Key << "scope" << YAML::Value
        << std::string(scope_name(e.scope)) << YAML::Key << "sha256" << YAML::Value << e.sha256 << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

Access::Access(Scope anonymous, TokenSet tokens)
    : anonymous_(anonymous), tokens_(std::make_shared<const TokenSet>(std::move(tokens))) {}

void Access::set_tokens(TokenSet tokens) {
  auto next = std::make_shared<const TokenSet>(std::move(tokens));
  std::lock_guard lock(mu_);
  tokens_ = std::move(next);
}

std::size_t Access::token_count() const {
  std::lock_guard lock(mu_);
  return tokens_->entries().size();
}

Caller Access::identify(const Request& request) const {
  std::optional<std::string> token;
  if (auto auth = request.header("authorization")) {
    // RFC 6750 §2.1: the scheme is case-insensitive.
    if (auth->size() > 7 && std::equal(auth->begin(), auth->begin() + 7, "bearer ", [](char a, char b) {
          return std::tolower(static_cast<unsigned char>(a)) == b;
        })) {
      token = auth->substr(7);
    } else {
      return Caller{Caller::Kind::kBadToken, anonymous_, "anonymous"};
    }
  } else if (auto it = request.query.find("access_token"); it != request.query.end()) {
    token = it->second;
  }
  if (!token) return Caller{Caller::Kind::kAnonymous, anonymous_, "anonymous"};
  std::shared_ptr<const TokenSet> tokens;
  {
    std::lock_guard lock(mu_);
    tokens = tokens_;
  }
  if (const TokenEntry* e = tokens->find(*token)) return Caller{Caller::Kind::kToken, std::max(e->scope, anonymous_), e->name};
  return Caller{Caller::Kind::kBadToken, anonymous_, "anonymous"};
}

RateLimiter::RateLimiter(double rate_per_s, double burst, std::size_t max_clients)
    : rate_(rate_per_s), burst_(std::max(burst, 1.0)), max_clients_(std::max<std::size_t>(max_clients, 1)) {}

double RateLimiter::admit(const std::string& client, TimePoint now) {
  if (rate_ <= 0) return 0;
  std::lock_guard lock(mu_);
  auto it = buckets_.find(client);
  if (it == buckets_.end()) {
    if (buckets_.size() >= max_clients_) {
      // Forget the clients that would be back at a full bucket anyway; if none is, everyone
      // is busy and the table starts over rather than growing.
      std::erase_if(buckets_, [&](const auto& kv) {
        return kv.second.tokens + std::chrono::duration<double>(now - kv.second.last).count() * rate_ >= burst_;
      });
      if (buckets_.size() >= max_clients_) buckets_.clear();
    }
    it = buckets_.emplace(client, Bucket{burst_, now}).first;
  }
  Bucket& b = it->second;
  const double elapsed = std::max(0.0, std::chrono::duration<double>(now - b.last).count());
  b.tokens = std::min(burst_, b.tokens + elapsed * rate_);
  b.last = now;
  if (b.tokens >= 1.0) {
    b.tokens -= 1.0;
    return 0;
  }
  ++limited_;
  return (1.0 - b.tokens) / rate_;
}

uint64_t RateLimiter::limited() const {
  std::lock_guard lock(mu_);
  return limited_;
}

}  // namespace livemap::hub::http
