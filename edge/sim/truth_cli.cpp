#include "edge/sim/truth_cli.hpp"

#include <cstdio>

#include "common/core/signals.hpp"
#include "common/core/time.hpp"
#include "edge/sim/scenario.hpp"

namespace livemap::edge::sim {

void add_truth_command(CLI::App& app, TruthCommand& c) {
  c.command = app.add_subcommand("truth", "A simulated city's truth per segment, written for the hub's truth layer (scene.truth_file)");
  c.command->add_option("--scenario", c.options.scenario, "Scenario file (the cameras' source.scenario)")->required()->check(CLI::ExistingFile);
  c.command->add_option("--epoch-unix-s", c.options.epoch_unix_s, "The scenario's time zero, as the cameras' source.epoch_unix_s (0: the start of this UTC hour)");
  c.command->add_option("-o,--out", c.options.out, "JSON file to write (replaced atomically)")->required();
  c.command->add_option("--window", c.options.window_s, "Truth over the last this many seconds")->check(CLI::Range(1.0, 900.0));
  c.command->add_option("--every", c.options.every_s, "Write every this many seconds")->check(CLI::Range(0.5, 3600.0));
  c.command->add_option("--seconds", c.options.seconds, "Stop after this long (0: at SIGTERM)")->check(CLI::Range(0.0, 1e7));
}

int run_truth_command(const TruthCommand& c) {
  if (!c.command || !c.command->parsed()) return -1;
  const auto& o = c.options;
  TerminationSignals signals;
  auto scenario = livemap::sim::Scenario::load(o.scenario);
  if (!scenario) {
    std::fprintf(stderr, "livemap-edge truth: %s\n", scenario.error().message.c_str());
    return 2;
  }
  SystemClock clock;
  const UtcTime start = clock.utc_now();
  const UtcTime epoch = livemap::sim::scenario_epoch(o.epoch_unix_s, start);
  for (;;) {
    const UtcTime now = clock.utc_now();
    if ((*scenario)->advance_to(now, epoch)) {
      if (auto st = livemap::sim::write_truth(o.out, *(*scenario)->network, now, o.window_s); !st) {
        std::fprintf(stderr, "livemap-edge truth: %s\n", st.error().message.c_str());
        return 1;
      }
    }
    if (o.seconds > 0 && now - start >= from_seconds(o.seconds)) return 0;
    if (signals.wait_for(from_seconds(o.every_s))) return 0;
  }
}

}  // namespace livemap::edge::sim
