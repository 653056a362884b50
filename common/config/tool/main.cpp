// livemap-config: the configuration reference and offline checks of config files.
#include <cstdio>

#include <CLI/CLI.hpp>

#include "common/config/livemap_config.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  CLI::App app{"livemap-config: configuration reference and checks"};
  app.require_subcommand(1);
  auto* ref = app.add_subcommand("reference", "Print the Markdown reference of every config field");
  std::string camera, hub, board;
  auto* check = app.add_subcommand("check", "Validate config files");
  check->add_option("--camera", camera, "A camera config");
  check->add_option("--hub", hub, "A hub config");
  check->add_option("--board", board, "A board profile (boards/<board>/profile.yaml)");
  CLI11_PARSE(app, argc, argv);
  if (ref->parsed()) {
    std::fputs(config::reference().c_str(), stdout);
    return 0;
  }
  int rc = 0;
  if (!camera.empty()) {
    auto c = config::load_camera(camera);
    std::printf("%s\n", c ? (camera + ": ok").c_str() : c.error().message.c_str());
    rc |= c ? 0 : 2;
  }
  if (!hub.empty()) {
    auto h = config::load_hub(hub);
    std::printf("%s\n", h ? (hub + ": ok").c_str() : h.error().message.c_str());
    rc |= h ? 0 : 2;
  }
  if (!board.empty()) {
    auto b = config::load_board(board);
    std::printf("%s\n", b ? (board + ": ok").c_str() : b.error().message.c_str());
    rc |= b ? 0 : 2;
  }
  return rc;
}
