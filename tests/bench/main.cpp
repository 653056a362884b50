// livemap-bench: performance figures of livemap's parts, as JSON.
#include <algorithm>
#include <filesystem>

#include <CLI/CLI.hpp>

#include "common/config/livemap_config.hpp"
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

  livemap::bench::IngestOptions in;
  auto* ingest = app.add_subcommand("ingest", "Records from simulated edges over DDS into the hub's SQLite, with acks");
  ingest->add_option("--seconds", in.seconds, "How long to publish")->check(CLI::Range(0.5, 3600.0));
  ingest->add_option("--rate", in.rate, "Records per second, all cameras")->check(CLI::Range(1.0, 10'000'000.0));
  ingest->add_option("--cameras", in.cameras, "Simulated edges")->check(CLI::Range(1, 1000));
  ingest->add_option("--segments", in.segments, "Distinct segment ids")->check(CLI::Range(1, 1'000'000));
  ingest->add_option("--domain", in.domain, "DDS domain (default: from the process id)")->check(CLI::Range(0, 230));
  ingest->add_flag("--json", in.json, "One JSON line");
  ingest->add_flag("--no-write-batch{false}", in.write_batch, "Send every record in its own packet");
  ingest->add_flag("--security", in.security, "DDS Security on the hub and every edge (a site CA is made for the run)");
  ingest->add_flag("--compare-security", in.compare_security, "Run without and with DDS Security; report both and the ratio");

  livemap::bench::EdgeSimOptions es;
  auto* sim = app.add_subcommand("edge-sim", "A simulated edge: real outbox and DDS link, synthetic measurements");
  sim->add_option("--camera", es.camera, "Camera id")->required();
  sim->add_option("--domain", es.domain, "DDS domain")->check(CLI::Range(0, 230));
  sim->add_option("--outbox-dir", es.outbox_dir, "Outbox directory")->required();
  sim->add_option("--rate", es.rate, "SegmentObservations per second")->check(CLI::Range(0.0, 1'000'000.0));
  sim->add_option("--segments", es.segments, "Segment ids seg-0 .. seg-(n-1)")->check(CLI::Range(1, 100'000));
  sim->add_option("--objects", es.objects, "Live objects circling the site origin")->check(CLI::Range(0, 100'000));
  sim->add_option("--seconds", es.seconds, "Stop after this long (0: at SIGTERM)")->check(CLI::Range(0.0, 1e6));
  sim->add_option("--resend-after", es.resend_after_s, "Replay from the last ack after this long without progress (s)");
  sim->add_option("--max-records", es.max_records, "Outbox bound");
  sim->add_option("--link-camera", es.link_camera, "Open the DDS link as this camera while records name --camera (impersonation tests)");
  sim->add_option("--security-dir", es.security_dir, "DDS Security identity directory (livemap-provision identity)")->check(CLI::ExistingDirectory);
  sim->add_option("--drain", es.drain_s, "After measuring stops, keep sending until acknowledged, at most this long (s)");

  livemap::bench::ApiOptions ap;
  auto* api = app.add_subcommand("api", "GET /api/v1/segments under wrk, and the live stream's fan-out");
  api->add_option("--segments", ap.segments, "Observed road segments")->check(CLI::Range(1, 100'000));
  api->add_option("--connections", ap.connections, "wrk connections")->check(CLI::Range(1, 10'000));
  api->add_option("--seconds", ap.seconds, "wrk duration per endpoint")->check(CLI::Range(1.0, 600.0));
  api->add_option("--stream-clients", ap.stream_clients, "Live-stream clients")->check(CLI::Range(1, 20'000));
  api->add_option("--stream-updates", ap.stream_updates, "Probe updates, one per 150 ms")->check(CLI::Range(1, 100'000));
  api->add_flag("--tls", ap.tls, "HTTPS (a throw-away certificate): wrk over TLS and the TLS handshake's latency; the stream is not measured");
  api->add_option("--handshakes", ap.handshakes, "With --tls: fresh handshakes timed")->check(CLI::Range(1, 100'000));
  api->add_flag("--json", ap.json, "One JSON line");
  livemap::bench::SkyOptions sk;
  auto* sky = app.add_subcommand("sky", "Sky-image analysis: images/s of the forest and the fixed threshold, F1 with annotations");
  sky->add_option("--images", sk.images, "Directory of sky images")->required()->check(CLI::ExistingDirectory);
  sky->add_option("--annotations", sk.annotations, "Same-named annotations (trains a forest for the run unless --model)")->check(CLI::ExistingDirectory);
  sky->add_option("--valid-mask", sk.valid_mask, "Valid-area mask")->check(CLI::ExistingFile);
  sky->add_option("--model", sk.model, "Trained cloud model")->check(CLI::ExistingFile);
  sky->add_option("--repeats", sk.repeats, "Timed passes over the images")->check(CLI::Range(1, 100));
  sky->add_flag("--json", sk.json, "One JSON line");
  livemap::bench::CloudFieldOptions cf;
  auto* clouds = app.add_subcommand("clouds", "Cloud field update: thin-plate fit and grid fill");
  clouds->add_option("--cameras", cf.cameras, "Sky cameras of 17 samples")->check(CLI::Range(1, 240));
  clouds->add_option("--grid", cf.grid, "Cells per side")->check(CLI::Range(10, 2000));
  clouds->add_flag("--json", cf.json, "One JSON line");
  livemap::bench::InferOptions inf;
  auto* infer = app.add_subcommand("infer", "Traffic inference update on a synthetic city graph: exact solve vs belief propagation");
  infer->add_option("--segments", inf.segments, "Graph sizes (segments), one run each")->check(CLI::Range(8, 2'000'000));
  infer->add_option("--observed", inf.observed_share, "Share of segments observed")->check(CLI::Range(0.001, 1.0));
  infer->add_option("--repeats", inf.repeats, "Timed updates per size (the median is reported)")->check(CLI::Range(1, 100));
  infer->add_option("--districts", inf.districts, "Also split each update across this many districts (exact, Schur complements)")->check(CLI::Range(0, 64));
  infer->add_flag("--json", inf.json, "One JSON line");
  livemap::bench::EdgeOptions eo;
  auto* edge = app.add_subcommand("edge", "Street pipeline end to end on a video file, one core: fps and median stage times");
  edge->add_option("--config", eo.config, "Camera config")->required()->check(CLI::ExistingFile);
  edge->add_option("--video", eo.video, "Video file")->required()->check(CLI::ExistingFile);
  edge->add_option("--set", eo.overrides, "Override a config field: key.path=value")->take_all();
  edge->add_option("--detector", eo.detector, "motion, hog or dnn")->check(CLI::IsMember({"motion", "hog", "dnn"}));
  edge->add_option("--frames", eo.frames, "Stop after N frames");
  edge->add_flag("--json", eo.json, "One JSON line");
  livemap::bench::MotOptions mo;
  auto* mot = app.add_subcommand("mot", "CLEAR MOT and IDF1 of a MOTChallenge track file against a reference");
  mot->add_option("--reference", mo.reference, "Reference tracks (MOTChallenge)")->required();
  mot->add_option("--tracks", mo.tracks, "Tracks to score (MOTChallenge)")->required();
  mot->add_option("--iou", mo.iou, "Match threshold")->check(CLI::Range(0.05, 0.95));
  mot->add_option("--first-frame", mo.first_frame, "First frame scored");
  mot->add_option("--last-frame", mo.last_frame, "Last frame scored");
  mot->add_flag("--json", mo.json, "One JSON line");
  livemap::bench::FusionOptions fu;
  fu.reassociate_gap_s = livemap::config::HubFusionConfig{}.reassociate_gap_s;
  fu.current_intervals = livemap::config::HubFusionConfig{}.current_intervals;
  fu.confirm_overlap_s = livemap::config::HubFusionConfig{}.confirm_overlap_s;
  fu.confirm_beside_s = livemap::config::HubFusionConfig{}.confirm_beside_s;
  fu.data = std::filesystem::path(LIVEMAP_SOURCE_DIR) / "../shared/data";
  auto* fusion = app.add_subcommand("fusion", "Multi-camera fusion on Wildtrack's cameras and real walkers: MOTA/IDF1 at 1 m vs single cameras, checks");
  fusion->add_option("--data", fu.data, "The shared data directory")->check(CLI::ExistingDirectory);
  fusion->add_option("--seconds", fu.seconds, "Scene time of the clean scene (s)")->check(CLI::Range(5.0, 3600.0));
  fusion->add_option("--check-seconds", fu.check_seconds, "Scene time with a clock offset and a bias injected (s)")->check(CLI::Range(5.0, 3600.0));
  fusion->add_option("--count-seconds", fu.count_seconds, "Scene time of the counting street (s)")->check(CLI::Range(60.0, 36000.0));
  fusion->add_option("--start", fu.start_s, "Start this far into the trajectories (s)")->check(CLI::Range(0.0, 3600.0));
  fusion->add_option("--seed", fu.seed, "Random seed of the detections");
  fusion->add_option("--link", fu.link, "dds: each camera an edge process over loopback DDS to a real hub, in real time; in-process: as fast as it runs")
      ->check(CLI::IsMember({"dds", "in-process"}));
  fusion->add_option("--reassociate-gap", fu.reassociate_gap_s,
                     "The hub's fusion.reassociate_gap_s: a track its edge found again after this long undetected is associated afresh (0: never)")
      ->check(CLI::Range(0.0, 3600.0));
  fusion->add_option("--current-intervals", fu.current_intervals,
                     "The hub's fusion.current_intervals: a track later than this many of its camera's sample intervals is behind no estimate (0: 0.45 s for all)")
      ->check(CLI::Range(0.0, 100.0));
  fusion->add_option("--confirm-overlap", fu.confirm_overlap_s,
                     "The hub's fusion.confirm_overlap_s: an object only one camera sees inside another's coverage is shown once it has lasted this long (s)")
      ->check(CLI::Range(0.0, 10.0));
  fusion->add_option("--confirm-beside", fu.confirm_beside_s,
                     "The hub's fusion.confirm_beside_s: a young object several cameras see beside an older one is shown once it has lasted this long (s; 0: at once)")
      ->check(CLI::Range(0.0, 10.0));
  fusion->add_flag("--json", fu.json, "One JSON line");
  livemap::bench::FusionCameraOptions fc;
  auto* fusion_camera = app.add_subcommand("fusion-camera", "One camera of the fusion scene as an edge process (started by fusion --link dds)");
  fusion_camera->group("");  // internal
  fusion_camera->add_option("--data", fc.data)->required();
  fusion_camera->add_option("--camera", fc.camera)->required();
  fusion_camera->add_option("--domain", fc.domain)->required();
  fusion_camera->add_option("--t0-ms", fc.t0_ms)->required();
  fusion_camera->add_option("--start", fc.start_s);
  fusion_camera->add_option("--seconds", fc.seconds);
  fusion_camera->add_option("--seed", fc.seed);
  fusion_camera->add_option("--offset-s", fc.offset_s);
  fusion_camera->add_option("--bias-x", fc.bias_x);
  fusion_camera->add_option("--bias-y", fc.bias_y);
  fusion_camera->add_option("--out", fc.out)->required();
  livemap::bench::FusionLoadOptions fl;
  auto* fusion_load = app.add_subcommand("fusion-load", "The hub's fusion at load: cameras in overlapping pairs over DDS, capture to /api/v1/objects latency");
  fusion_load->add_option("--cameras", fl.cameras, "Simulated cameras (even: they come in overlapping pairs)")->check(CLI::Range(2, 2000));
  fusion_load->add_option("--objects", fl.objects, "Objects per camera")->check(CLI::Range(1, 1000));
  fusion_load->add_option("--hz", fl.hz, "ObjectState rate per object")->check(CLI::Range(0.5, 30.0));
  fusion_load->add_option("--seconds", fl.seconds, "Measured time (s)")->check(CLI::Range(2.0, 3600.0));
  fusion_load->add_option("--warmup", fl.warmup_s, "Time before measuring (s)")->check(CLI::Range(1.0, 600.0));
  fusion_load->add_option("--poll-ms", fl.poll_ms, "/api/v1/objects polling period (ms)")->check(CLI::Range(5.0, 1000.0));
  fusion_load->add_option("--domain", fl.domain, "DDS domain (default: from the process id)")->check(CLI::Range(0, 230));
  fusion_load->add_flag("--json", fl.json, "One JSON line");
  livemap::bench::CapacityOptions ca;
  auto* capacity = app.add_subcommand("capacity", "Cameras one hub holds: simulated cameras over DDS raised step by step until ack latency, live objects or the stream fall behind");
  capacity->add_option("--start", ca.start, "Cameras of the first step")->check(CLI::Range(1, 100000));
  capacity->add_option("--step", ca.step, "Cameras added per step")->check(CLI::Range(1, 100000));
  capacity->add_option("--max-cameras", ca.max_cameras, "Stop after the step with this many")->check(CLI::Range(1, 100000));
  capacity->add_option("--per-loader", ca.per_loader, "Cameras per loader process")->check(CLI::Range(1, 100000));
  capacity->add_option("--objects", ca.objects, "Live objects per camera")->check(CLI::Range(0, 1000));
  capacity->add_option("--hz", ca.hz, "Their update rate")->check(CLI::Range(0.5, 30.0));
  capacity->add_option("--segments-per-camera", ca.segments_per_camera, "Segment windows per camera and period")->check(CLI::Range(1, 100));
  capacity->add_option("--segment-period", ca.segment_period_s, "A camera's segment window (s)")->check(CLI::Range(0.5, 3600.0));
  capacity->add_option("--hold", ca.hold_s, "Each step is held this long (s)")->check(CLI::Range(1.0, 3600.0));
  capacity->add_option("--warmup", ca.warmup_s, "Before each step's hold (s)")->check(CLI::Range(0.0, 600.0));
  capacity->add_option("--update-period", ca.update_period_s, "The hub's traffic update period (s)")->check(CLI::Range(1.0, 3600.0));
  capacity->add_option("--stream-clients", ca.stream_clients, "Live-stream clients reading every update")->check(CLI::Range(0, 10000));
  capacity->add_option("--domain", ca.domain, "DDS domain (default: from the process id)")->check(CLI::Range(0, 230));
  capacity->add_flag("--json", ca.json, "One JSON line");
  livemap::bench::CapacityLoaderOptions cl;
  livemap::bench::FederationOptions fo;
  auto* federation = app.add_subcommand("federation", "District hubs and a city hub against one hub over every camera; a district killed and restarted");
  federation->add_option("--segments", fo.segments, "Road segments of the city grid")->check(CLI::Range(20, 1'000'000));
  federation->add_option("--districts", fo.districts, "District hubs (bands of grid columns)")->check(CLI::Range(2, 20));
  federation->add_option("--cameras-per-district", fo.cameras_per_district, "Simulated cameras per district")->check(CLI::Range(1, 100));
  federation->add_option("--observed-per-camera", fo.observed_per_camera, "Segments each camera measures")->check(CLI::Range(1, 1000));
  federation->add_option("--border-segments", fo.border_segments, "Per district, segments a border camera measures across the border (0: none)")->check(CLI::Range(0, 1000));
  federation->add_option("--history-days", fo.history_days, "Days of 15-minute history in every hub's store before start (0: none)")->check(CLI::Range(0.0, 30.0));
  federation->add_option("--windows", fo.windows, "Windows before the comparison")->check(CLI::Range(1, 1000));
  federation->add_option("--outage-windows", fo.outage_windows, "Windows while a district is down")->check(CLI::Range(2, 1000));
  federation->add_option("--period", fo.period_s, "Every hub's traffic update period (s)")->check(CLI::Range(1.0, 3600.0));
  federation->add_option("--domain", fo.domain, "First of the run's DDS domains (default: from the process id)")->check(CLI::Range(0, 200));
  federation->add_flag("--json", fo.json, "One JSON line");

  auto* capacity_loader = app.add_subcommand("capacity-loader", "One loader process of capacity");
  capacity_loader->group("");  // internal
  capacity_loader->add_option("--domain", cl.domain)->required();
  capacity_loader->add_option("--first", cl.first)->required();
  capacity_loader->add_option("--count", cl.count)->required();
  capacity_loader->add_option("--objects", cl.objects);
  capacity_loader->add_option("--hz", cl.hz);
  capacity_loader->add_option("--segments-per-camera", cl.segments_per_camera);
  capacity_loader->add_option("--segment-period", cl.segment_period_s);
  capacity_loader->add_option("--seconds", cl.seconds);
  capacity_loader->add_option("--out", cl.out)->required();
  livemap::bench::SurfacesOptions su;
  auto* surfaces = app.add_subcommand("surfaces", "LAS rasterising points/s, known motions registered back, ICP on 1M points");
  surfaces->add_option("--las", su.las, "LAS cloud (tiled to --raster-points; moved in the trials)")->required()->check(CLI::ExistingFile);
  surfaces->add_option("--dsm", su.dsm, "DSM sampled to --icp-points for the ICP timing")->check(CLI::ExistingFile);
  surfaces->add_option("--raster-points", su.raster_points, "Points rasterised")->check(CLI::Range(1000, 1'000'000'000));
  surfaces->add_option("--repeats", su.repeats, "Timing repeats (the best is reported)")->check(CLI::Range(1, 100));
  surfaces->add_option("--trials", su.trials, "Known-motion trials")->check(CLI::Range(0, 1000));
  surfaces->add_option("--max-deg", su.max_deg, "Largest rotation of a trial (degrees)");
  surfaces->add_option("--max-m", su.max_m, "Largest translation of a trial (m)");
  surfaces->add_option("--noise", su.noise_m, "Gaussian noise on every coordinate (m)");
  surfaces->add_option("--icp-points", su.icp_points, "Points of the ICP timing")->check(CLI::Range(0, 100'000'000));
  surfaces->add_option("--seed", su.seed, "Random seed");
  surfaces->add_flag("--json", su.json, "One JSON line");

  livemap::bench::SceneBenchOptions sc;
  auto* scene = app.add_subcommand("scene", "Terrain tiles and shaded relief from a DSM: build time, tile GETs (cached) vs a trivial route");
  scene->add_option("--dsm", sc.dsm, "GeoTIFF DSM")->required()->check(CLI::ExistingFile);
  scene->add_option("--epsg", sc.crs_epsg, "The DSM's (and site's) EPSG code")->check(CLI::Range(1024, 999999));
  scene->add_option("--origin", sc.origin, "Site origin in the CRS: east north up")->expected(3);
  scene->add_option("--tile-samples", sc.tile_samples, "Samples along a terrain tile's side")->check(CLI::Range(9, 257));
  scene->add_option("--repeats", sc.repeats, "Builds timed (the median is reported)")->check(CLI::Range(1, 100));
  scene->add_option("--passes", sc.passes, "Timed passes over every tile")->check(CLI::Range(1, 1000));
  scene->add_option("--zoom", sc.zoom, "Web Mercator zoom of the relief tiles")->check(CLI::Range(10, 21));
  scene->add_flag("--json", sc.json, "One JSON line");

  livemap::bench::CityOptions ci;
  auto* city = app.add_subcommand("city", "The Athens city demo: a hub and a simulated camera per edge process; inferred segments vs the simulation's truth");
  city->add_option("--scenario", ci.scenario, "Scenario file")->check(CLI::ExistingFile);
  city->add_option("--hub-config", ci.hub_config, "Hub config")->check(CLI::ExistingFile);
  city->add_option("--camera", ci.cameras, "Camera config (repeatable; default: config/cameras/athens-*.yaml)")->check(CLI::ExistingFile);
  city->add_option("--camera-set", ci.camera_overrides, "Override a value in every camera's config: key.path=value (repeatable)");
  city->add_option("--seconds", ci.seconds, "How long to run (s)")->check(CLI::Range(10.0, 86400.0));
  city->add_option("--settle", ci.settle_s, "Scoring starts after this long (s)")->check(CLI::Range(0.0, 86400.0));
  city->add_option("--truth-window", ci.truth_window_s, "Truth over the last this many seconds at each update (s)")->check(CLI::Range(10.0, 900.0));
  city->add_option("--update-period", ci.update_period_s, "The hub's traffic update period (s)")->check(CLI::Range(1.0, 3600.0));
  city->add_option("--cache-dir", ci.cache_dir, "Georeferencing table cache (kept between runs)");
  city->add_option("--truth-out", ci.truth_out, "Also keep the truth file the hub serves here");
  city->add_option("--port", ci.port, "The hub's HTTP port (0: a free one)")->check(CLI::Range(0, 65535));
  city->add_option("--domain", ci.domain, "DDS domain (default: from the process id)")->check(CLI::Range(0, 230));
  city->add_flag("--json", ci.json, "One JSON line");

  CLI11_PARSE(app, argc, argv);
  if (city->parsed()) {
    const std::filesystem::path src = LIVEMAP_SOURCE_DIR;
    if (ci.scenario.empty()) ci.scenario = src / "config/sites/athens-scenario.yaml";
    if (ci.hub_config.empty()) ci.hub_config = src / "config/hub-athens.yaml";
    if (ci.cameras.empty()) {
      for (const auto& e : std::filesystem::directory_iterator(src / "config/cameras")) {
        const auto name = e.path().filename().string();
        if (name.rfind("athens-", 0) == 0 && e.path().extension() == ".yaml") ci.cameras.push_back(e.path());
      }
      std::sort(ci.cameras.begin(), ci.cameras.end());
    }
    return livemap::bench::run_city(ci);
  }
  if (capacity->parsed()) return livemap::bench::run_capacity(ca);
  if (federation->parsed()) return livemap::bench::run_federation(fo);
  if (capacity_loader->parsed()) return livemap::bench::run_capacity_loader(cl);
  if (scene->parsed()) return livemap::bench::run_scene(sc);
  if (surfaces->parsed()) return livemap::bench::run_surfaces(su);
  if (fusion->parsed()) return livemap::bench::run_fusion(fu);
  if (fusion_camera->parsed()) return livemap::bench::run_fusion_camera(fc);
  if (fusion_load->parsed()) return livemap::bench::run_fusion_load(fl);
  if (edge->parsed()) return livemap::bench::run_edge(eo);
  if (mot->parsed()) return livemap::bench::run_mot(mo);
  if (infer->parsed()) return livemap::bench::run_infer(inf);
  if (sky->parsed()) return livemap::bench::run_sky(sk);
  if (clouds->parsed()) return livemap::bench::run_cloud_field(cf);
  if (api->parsed()) return livemap::bench::run_api(ap);
  if (georef->parsed()) return livemap::bench::run_georef(g);
  if (ingest->parsed()) return livemap::bench::run_ingest(in);
  if (sim->parsed()) return livemap::bench::run_edge_sim(es);
  return 2;
}
