#include "hub/app/token_cli.hpp"

#include <sys/stat.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "hub/http/access.hpp"

namespace livemap::hub {

namespace fs = std::filesystem;

CLI::App* add_token_command(CLI::App& app, TokenCliOptions& o) {
  auto* c = app.add_subcommand("token", "Add, list or revoke the scoped bearer tokens of http.token_file");
  c->add_option("action", o.action, "new | list | revoke")->required()->check(CLI::IsMember({"new", "list", "revoke"}));
  c->add_option("--file", o.file, "The token file (created by `new` if missing)")->required();
  c->add_option("--name", o.name, "The client's name (new, revoke)");
  c->add_option("--scope", o.scope, "new: public | objects | admin")->check(CLI::IsMember({"public", "objects", "admin"}));
  return c;
}

namespace {

Status write_replacing(const fs::path& file, const std::string& text) {
  const fs::path tmp = file.string() + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) return make_error(ErrorCode::kUnavailable, "cannot write " + tmp.string());
  }
  ::chmod(tmp.c_str(), 0640);
  std::error_code ec;
  fs::rename(tmp, file, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot rename " + tmp.string() + ": " + ec.message());
  return ok();
}

}  // namespace

int run_token_command(const TokenCliOptions& o) {
  if (o.action != "list" && o.name.empty()) {
    std::fprintf(stderr, "livemap-hub token %s: --name is required\n", o.action.c_str());
    return 2;
  }
  http::TokenSet set;
  if (fs::exists(o.file)) {
    auto loaded = http::TokenSet::load(o.file);
    if (!loaded) {
      std::fprintf(stderr, "livemap-hub token: %s\n", loaded.error().message.c_str());
      return 1;
    }
    set = std::move(*loaded);
  } else if (o.action != "new") {
    std::fprintf(stderr, "livemap-hub token: %s does not exist\n", o.file.c_str());
    return 1;
  }
  if (o.action == "list") {
    for (const auto& e : set.entries()) std::printf("%s\t%s\n", e.name.c_str(), std::string(http::scope_name(e.scope)).c_str());
    return 0;
  }
  if (o.action == "revoke") {
    http::TokenSet kept;
    bool found = false;
    for (const auto& e : set.entries()) {
      if (e.name == o.name) {
        found = true;
      } else {
        (void)kept.add(e);
      }
    }
    if (!found) {
      std::fprintf(stderr, "livemap-hub token revoke: no token named \"%s\" in %s\n", o.name.c_str(), o.file.c_str());
      return 1;
    }
    if (auto st = write_replacing(o.file, kept.to_yaml()); !st) {
      std::fprintf(stderr, "livemap-hub token: %s\n", st.error().message.c_str());
      return 1;
    }
    std::fprintf(stderr, "revoked \"%s\"; the hub drops it within 2 s\n", o.name.c_str());
    return 0;
  }
  auto token = http::new_token();
  if (!token) {
    std::fprintf(stderr, "livemap-hub token: %s\n", token.error().message.c_str());
    return 1;
  }
  if (auto st = set.add({o.name, *http::parse_scope(o.scope), http::sha256_hex(*token)}); !st) {
    std::fprintf(stderr, "livemap-hub token new: %s\n", st.error().message.c_str());
    return 2;
  }
  if (auto st = write_replacing(o.file, set.to_yaml()); !st) {
    std::fprintf(stderr, "livemap-hub token: %s\n", st.error().message.c_str());
    return 1;
  }
  std::printf("%s\n", token->c_str());
  std::fprintf(stderr, "token \"%s\" (scope %s) added to %s; it is shown only now\n", o.name.c_str(), o.scope.c_str(), o.file.c_str());
  return 0;
}

}  // namespace livemap::hub
