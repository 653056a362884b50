// livemap-hub token: the hub's scoped bearer tokens (hub/http/access.hpp).
//
//   livemap-hub token new --file tokens.yaml --name city-dashboard --scope public
//       adds an entry and prints the token, once: the file keeps only its SHA-256
//   livemap-hub token list --file tokens.yaml
//   livemap-hub token revoke --file tokens.yaml --name city-dashboard
//
// The file is rewritten beside itself and renamed into place (0640), so the running hub, which
// reloads it when it changes, never reads half of it.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

namespace livemap::hub {

struct TokenCliOptions {
  std::string action;  // new | list | revoke
  std::string file, name, scope = "public";
};

CLI::App* add_token_command(CLI::App& app, TokenCliOptions& o);
// Exit code: 0 done; 1 the file could not be read or written; 2 bad arguments.
int run_token_command(const TokenCliOptions& o);

}  // namespace livemap::hub
