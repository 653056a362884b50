// livemap-bench: performance figures of livemap's parts, as JSON.
#include <CLI/CLI.hpp>

#include "tests/bench/bench.hpp"

int main(int argc, char** argv) {
  CLI::App app{"livemap-bench: timings and accuracy of livemap's parts (JSON)"};
  app.require_subcommand(1);
  livemap::bench::GeorefOptions g;
  auto* georef = app.add_subcommand("georef", "Lookup table, exact ray cast vs the seed's march, on a DSM");
  georef->add_option("--dsm", g.dsm, "GeoTIFF DSM")->required()->check(CLI::ExistingFile);
  georef->add_option("--width", g.width, "Image width (px)")->check(CLI::Range(16, 8192));
  georef->add_option("--height", g.height, "Image height (px)")->check(CLI::Range(16, 8192));
  georef->add_option("--rays", g.rays, "Rays timed per cast method")->check(CLI::Range(100, 10'000'000));
  georef->add_option("--reference-rays", g.reference_rays, "Rays compared with the dense reference")->check(CLI::Range(1, 1'000'000));
  georef->add_option("--repeats", g.repeats, "Timing repeats (the median is reported)")->check(CLI::Range(1, 100));
  georef->add_option("--camera-height", g.camera_height_m, "Camera height above the surface at the DSM's centre (m)")->check(CLI::Range(1.0, 2000.0));
  georef->add_option("--look-ahead", g.look_ahead_m, "Distance to the surface point at the image centre (m)")->check(CLI::Range(5.0, 5000.0));
  georef->add_flag("--json", g.json, "One JSON line");
  CLI11_PARSE(app, argc, argv);
  if (georef->parsed()) return livemap::bench::run_georef(g);
  return 2;
}
