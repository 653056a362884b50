// `livemap-edge segments`: which segments of the hub's road graph a camera sees, as the
// `segments:` block of its config. Each segment's lanes (on the right of its centre line, 3 m
// each) are sampled every metre; a sample is seen when the camera's georeferencing maps it to
// a pixel whose ray meets the surface there (not hidden by a building of the DSM) and a
// standing person would be at least `--min-person-px` tall. The longest run of seen samples
// along the segment, at least `--min-length` long, becomes its polygon: the run's stretch of
// the lanes, 0 to lanes × 3 m right of the centre line; a road (or cycleway) carries vehicles,
// a footway people, a mixed segment both (its `carries`).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace livemap::edge {

struct SegmentsOptions {
  std::filesystem::path config;
  std::vector<std::string> overrides;
  std::filesystem::path road_graph;
  double min_length_m = 15;
  double min_person_px = 24;
  bool json = false;
};

struct SegmentsCommand {
  CLI::App* command = nullptr;
  SegmentsOptions options;
};
void add_segments_command(CLI::App& app, SegmentsCommand& c);
// -1 when the command was not given; else the exit code.
int run_segments_command(const SegmentsCommand& c);

}  // namespace livemap::edge
