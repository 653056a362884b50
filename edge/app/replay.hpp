// `livemap-edge replay`: the street pipeline on a video file as fast as it decodes, writing
// tracks in MOTChallenge form and the records it would publish. `livemap-bench edge` runs
// the same loop for timings.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "edge/measure/segment_meter.hpp"
#include "edge/perception/size_prior.hpp"

namespace livemap::edge {

struct ReplayOptions {
  std::filesystem::path config;
  std::vector<std::string> overrides;
  std::filesystem::path video;
  double fps = 0;          // 0: the config's source.fps_override, else the file's header
  int64_t frames = 0;      // 0: all
  std::string detector;    // empty: the config's
  std::filesystem::path mot_out, records_out;
  std::filesystem::path crossings_out;  // every decided count-line crossing, CSV
  std::filesystem::path frames_out;  // annotated frames (tracks drawn), for a person checking the set-up
  int frames_out_every = 25;
  bool loop = false;            // start the file again at its end (with frames: a long replay)
  double mot_fill_gaps_s = -1;  // fill gaps up to this long in --mot-out; < 0: tracking.max_coast_s
  std::string mot_class;  // only tracks of this class (and of none yet) in --mot-out; empty: all
  bool json = false;
};

// Median milliseconds per stage and the end-to-end rate of a replay.
struct ReplayReport {
  int64_t frames = 0;
  double seconds = 0;  // wall time of the whole loop, decode included
  double fps = 0;
  double decode_ms = 0, background_ms = 0, detect_ms = 0, georeference_ms = 0, track_ms = 0, measure_ms = 0;
  uint64_t tracks_started = 0, tracks_confirmed = 0;
  uint64_t object_states = 0, segment_observations = 0, movable_events = 0, mot_rows = 0, mot_filled_rows = 0;
  double speed_p05 = 0, speed_median = 0, speed_p95 = 0;  // of confirmed tracks' ObjectStates (m/s)
  std::string pipeline;
  uint64_t tracks_stitched = 0;                    // tracks that continued a predecessor
  SizeVerdictCounts dropped_by_size{};             // by SizeVerdict
  std::vector<CountLineTotals> count_lines;        // after the last frame, every count decided
};

// Loads the config (with overrides and --fps/--detector applied), prepares georeferencing
// without a cache directory, and replays. Used by the CLI and the benchmark.
Result<ReplayReport> replay(const ReplayOptions& o);

struct ReplayCommand {
  CLI::App* command = nullptr;
  ReplayOptions options;
};
void add_replay_command(CLI::App& app, ReplayCommand& c);
// Exit code when the command was given, -1 otherwise.
int run_replay_command(const ReplayCommand& c);

}  // namespace livemap::edge
