// livemap-bench subcommands. Each prints its figures as JSON (one line with --json), with
// baselines measured in the same run so that ratios survive a noisy machine.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tests/support/grid.hpp"

namespace livemap::bench {

// The directory of this binary (livemap-hub is built beside it).
std::filesystem::path self_dir();
// Points Cyclone DDS at the source tree's loopback config unless CYCLONEDDS_URI is set.
void ensure_loopback_dds();

struct GeorefOptions {
  std::filesystem::path dsm;
  int width = 1920, height = 1080;
  int rays = 20'000;
  int reference_rays = 2'000;
  int repeats = 3;
  double max_range_m = 500;
  double camera_height_m = 25;  // above the surface at the DSM's centre
  double look_ahead_m = 70;     // the image centre looks at the surface this far ahead
  bool json = false;
};
int run_georef(const GeorefOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

struct IngestOptions {
  double seconds = 10;
  double rate = 100'000;  // records per second, all cameras together
  int cameras = 8;
  int segments = 1000;
  int domain = -1;        // -1: chosen from the process id
  bool write_batch = true;  // the edges' DDS write batching, flushed every 2 ms tick
  bool json = false;
  bool security = false;          // DDS Security on the hub and every edge (a CA made for the run)
  bool compare_security = false;  // run without, then with, and report both and their ratio
};
// Starts livemap-hub on a temporary database, publishes SegmentObservations from N simulated
// edges over DDS, waits for the acks and checks the database.
int run_ingest(const IngestOptions& o);

struct EdgeSimOptions {
  std::string camera = "sim-0";
  int domain = 0;
  std::filesystem::path outbox_dir;
  double rate = 10;        // SegmentObservations per second
  int segments = 4;        // segment ids seg-0 .. seg-{n-1}
  int objects = 0;         // live objects moving around the site origin
  double seconds = 0;      // 0: until SIGTERM
  double health_period_s = 0.5;
  double resend_after_s = 2;
  std::size_t max_records = 500'000;
  double drain_s = 0;      // after measuring stops, keep sending until acknowledged, at most this long
  std::filesystem::path security_dir;  // DDS Security identity (livemap-provision identity); empty: none
  std::string link_camera;             // the camera the DDS link speaks as; empty: `camera` (tests)
};
// A simulated edge unit: the real outbox, sender and DDS link with synthetic measurements.
// On exit prints {"camera", "last_seq", "acked_seq", "depth", "dropped"} as one JSON line.
int run_edge_sim(const EdgeSimOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

struct ApiOptions {
  int segments = 1000;
  int connections = 64;
  double seconds = 10;
  int stream_clients = 1000;
  int stream_updates = 100;  // probe updates published, 10 per second
  bool tls = false;          // HTTPS: wrk over TLS and the handshake's latency; no stream clients
  int handshakes = 500;      // fresh TLS handshakes timed one after another (with tls)
  bool json = false;
};
// GET /api/v1/segments under wrk (with /healthz as the same-run baseline) on a hub whose road
// graph has N observed segments, then N live-stream clients receiving every update.
int run_api(const ApiOptions& o);
using test::write_grid;  // tests/support/grid.hpp

// livemap-bench capacity: simulated cameras over loopback DDS in a few loader processes, their
// number raised by `step` until the hub falls behind; the largest number held for `hold_s`.
struct CapacityOptions {
  int start = 50, step = 50, max_cameras = 2000;
  int per_loader = 250;        // cameras per loader process
  int objects = 20;            // live objects per camera
  double hz = 5;               // their update rate
  int segments_per_camera = 4; // segment windows per camera per period
  double segment_period_s = 60;
  double hold_s = 60, warmup_s = 10;
  double update_period_s = 60;  // the hub's traffic inference
  int stream_clients = 10;
  int domain = -1;
  bool json = false;
};
int run_capacity(const CapacityOptions& o);
struct CapacityLoaderOptions {
  int domain = 0, first = 0, count = 1, objects = 20, segments_per_camera = 4;
  double hz = 5, segment_period_s = 60, seconds = 0;
  std::filesystem::path out;
};
int run_capacity_loader(const CapacityLoaderOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

struct SkyOptions {
  std::filesystem::path images;       // directory of sky images
  std::filesystem::path annotations;  // same-named annotations: trains a forest for the run
  std::filesystem::path valid_mask;
  std::filesystem::path model;        // or a trained model
  int repeats = 3;                    // passes over the images (the median pass is reported)
  bool json = false;
};
// Sky analysis throughput (images/s, single process) of the forest and of the fixed
// threshold on the same images, with the forest's pixel F1 and fraction error when
// annotations are given (in-sample if the forest was trained on them).
int run_sky(const SkyOptions& o);

// The cloud field: fit and grid fill for N cameras of 17 samples.
struct CloudFieldOptions {
  int cameras = 20;
  int grid = 200;  // cells per side
  bool json = false;
};
int run_cloud_field(const CloudFieldOptions& o);

// livemap-bench infer: one traffic-inference update (flow and speed) on a synthetic city
// grid of two-way streets, by the exact solve with marginal variances and by belief propagation.
struct InferOptions {
  std::vector<int> segments{1000, 10000, 100000};
  double observed_share = 0.1;
  int repeats = 3;
  int districts = 0;  // > 1: also the update split across this many districts (hub/infer/district.hpp)
  bool json = false;
};
int run_infer(const InferOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

// livemap-bench edge: end-to-end frames per second of the street pipeline on one core, the
// median time of each stage, and decoding alone as the same-run baseline.
struct EdgeOptions {
  std::filesystem::path config, video;
  std::vector<std::string> overrides;
  std::string detector;
  int64_t frames = 0;
  bool json = false;
};
int run_edge(const EdgeOptions& o);

// livemap-bench mot: CLEAR MOT and IDF1 of --tracks against --reference (MOTChallenge files).
struct MotOptions {
  std::filesystem::path reference, tracks;
  double iou = 0.5;
  int64_t first_frame = 0, last_frame = 0;
  bool json = false;
};
int run_mot(const MotOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

struct SurfacesOptions {
  std::filesystem::path las;   // the cloud for rasterising and the known-motion trials
  std::filesystem::path dsm;   // a DSM sampled to icp_points for the ICP timing (empty: skipped)
  uint64_t raster_points = 10'000'000;
  int repeats = 3;
  int trials = 20;
  double max_deg = 5, max_m = 5, noise_m = 0.02;
  std::size_t icp_points = 1'000'000;
  uint64_t seed = 7;
  bool json = false;
};
// Rasterising points/s (against decoding alone), known rigid motions registered back (worst
// case), and ICP on a million points of a real DSM.
int run_surfaces(const SurfacesOptions& o);

}  // namespace livemap::bench

namespace livemap::bench {

// livemap-bench fusion: Wildtrack's seven calibrations, ETH and Hotel walkers, the real edge
// tracker per camera and hub/fusion; ground-plane MOTA/IDF1 at 1 m, duplicates, position
// error in the overlaps, and the clock and bias checks.
struct FusionOptions {
  std::filesystem::path data;  // ../shared/data
  double seconds = 300;        // the clean scene
  double check_seconds = 120;  // the scene with a clock offset and a bias injected
  double count_seconds = 600;  // the street scene the counts are scored on
  double start_s = 0;          // into the trajectories
  uint64_t seed = 1;
  // "dds": every camera an edge process over loopback DDS to a real livemap-hub, in real
  // time; "in-process": the same pipeline in this process, as fast as it runs.
  std::string link = "dds";
  double reassociate_gap_s = 0;     // the hub's fusion.reassociate_gap_s (0: never); main.cpp sets the hub's default
  double current_intervals = 0;     // the hub's fusion.current_intervals (0: stale_after alone); main.cpp sets the hub's default
  double confirm_overlap_s = 0;     // the hub's fusion.confirm_overlap_s; main.cpp sets the hub's default
  double confirm_beside_s = 0;      // the hub's fusion.confirm_beside_s; main.cpp sets the hub's default
  bool json = false;
};
int run_fusion(const FusionOptions& o);

// One camera of that scene as an edge process (started by `fusion --link dds`).
struct FusionCameraOptions {
  std::filesystem::path data;
  int camera = 0;              // index into the Wildtrack cameras
  int domain = 0;
  int64_t t0_ms = 0;           // wall-clock time (ms since the epoch) of scene time start_s
  double start_s = 0, seconds = 60;
  uint64_t seed = 1;
  double offset_s = 0, bias_x = 0, bias_y = 0;  // injected faults
  std::filesystem::path out;   // its own tracks' score, JSON
};
int run_fusion_camera(const FusionCameraOptions& o);

// livemap-bench fusion-load: the hub's fusion at city load. Simulated cameras in pairs that
// share a square (each pair sees the same walkers, each camera with its own noise and track
// ids) publish ObjectState over loopback DDS at `hz` to a real livemap-hub; probe objects
// that step 1 m once a second time an object's way from capture to /api/v1/objects.
struct FusionLoadOptions {
  int cameras = 100;           // even: pairs
  int objects = 50;            // per camera (each pair's walkers)
  double hz = 5;
  double seconds = 20;         // measured
  double warmup_s = 5;         // before measuring: discovery, the first associations
  double poll_ms = 50;         // /api/v1/objects polling period (the latency's resolution)
  int domain = -1;             // -1: from the process id
  bool json = false;
};
int run_fusion_load(const FusionLoadOptions& o);

struct SceneBenchOptions {
  std::filesystem::path dsm;
  int crs_epsg = 2100;                        // the DSM's CRS (the site's)
  std::vector<double> origin = {477000, 4206050, 100};
  int tile_samples = 65;
  int repeats = 3;   // pyramid and relief builds (the median is reported)
  int passes = 3;    // timed passes over every tile
  int zoom = 18;     // relief tiles at this Web Mercator zoom
  bool json = false;
};
// Terrain pyramid and shaded relief from a DSM: build time, and tile GETs through the hub's
// routes on a real HTTP server against a trivial route of the same run.
int run_scene(const SceneBenchOptions& o);

struct CityOptions {
  std::filesystem::path scenario;            // default: config/sites/athens-scenario.yaml
  std::filesystem::path hub_config;          // default: config/hub-athens.yaml
  std::vector<std::filesystem::path> cameras;  // default: config/cameras/athens-*.yaml
  std::vector<std::string> camera_overrides;   // key=value for every camera's config
  double seconds = 900;
  double settle_s = 240;       // scoring starts after this long: discovery, first windows, the filter's start
  double truth_window_s = 300;
  double update_period_s = 30; // the hub's traffic.update_period_s
  std::filesystem::path cache_dir;  // georeferencing tables; empty: a temporary one
  std::filesystem::path truth_out;  // where the truth for the hub is written; empty: the temporary directory
  int port = 0;                // 0: a free one
  int domain = -1;             // -1: from the process id
  bool json = false;
};
// The city demo (a hub, one edge process per simulated camera) scored on the segments no
// camera sees against the simulation's truth and the network-mean baseline.
int run_city(const CityOptions& o);

// Federation: district hubs and a city hub on a grid split in districts, against one hub
// over every camera (the same windows over both), then a district killed and restarted.
struct FederationOptions {
  int segments = 30'000;
  int districts = 3;
  int cameras_per_district = 2;
  int observed_per_camera = 40;   // segments each camera measures (its district's own)
  int border_segments = 8;        // per district, a border camera's segments owned by a neighbour (0: none)
  double history_days = 2;        // of 15-minute windows in every hub's store before start (0: none)
  int windows = 4;                // compared windows
  int outage_windows = 4;         // windows while one district is down
  double period_s = 10;           // traffic.update_period_s of every hub
  int domain = -1;                // first of six DDS domains (default: from the process id)
  bool json = false;
};
int run_federation(const FederationOptions& o);

}  // namespace livemap::bench
