#include "hub/app/hub_runner.hpp"

#include <fstream>
#include <map>
#include <sstream>

#include <fmt/format.h>

#include "common/core/paths.hpp"
#include "hub/api/api.hpp"
#include "hub/mqtt/topics.hpp"
#include "hub/ngsi/ngsi_push.hpp"

namespace livemap::hub {

std::filesystem::path default_web_root() {
  for (const std::filesystem::path& dir : {installed_share_dir() / "web", std::filesystem::path(LIVEMAP_BUILD_WEB_DIR)}) {
    if (std::filesystem::exists(dir / "index.html")) return dir;
  }
  return {};
}

HubRunner::HubRunner(const config::HubConfig& config, const Clock& clock)
    : config_(config), clock_(clock), log_(log::component("hub.runner")) {}

HubRunner::~HubRunner() { stop(); }

namespace {

Duration days(double d) { return from_seconds(d * 86400); }

std::vector<std::string> split_words(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

std::optional<std::filesystem::file_time_type> mtime(const std::filesystem::path& file) {
  std::error_code ec;
  if (file.empty()) return std::nullopt;
  const auto t = std::filesystem::last_write_time(file, ec);
  if (ec) return std::nullopt;
  return t;
}

// The later of two files' times: a certificate and its key change together.
std::optional<std::filesystem::file_time_type> mtime(const std::filesystem::path& a, const std::filesystem::path& b) {
  const auto ta = mtime(a), tb = mtime(b);
  if (!ta || !tb) return ta ? ta : tb;
  return std::max(*ta, *tb);
}

Result<std::string> read_token(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "http.admin_token_file " + file.string() + " cannot be read");
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  if (token.size() < 16) {
    return make_error(ErrorCode::kInvalidArgument, "http.admin_token_file " + file.string() + " holds a token shorter than 16 characters");
  }
  return token;
}

// The token file's entries, and the admin token file's token as "admin".
Result<http::TokenSet> load_tokens(const config::HttpConfig& http) {
  http::TokenSet set;
  if (!http.token_file.empty()) {
    auto loaded = http::TokenSet::load(http.token_file);
    if (!loaded) return std::move(loaded).error().with_context("http.token_file");
    set = std::move(*loaded);
  }
  if (!http.admin_token_file.empty()) {
    auto token = read_token(http.admin_token_file);
    if (!token) return std::move(token).error();
    if (auto st = set.add_plain("admin", http::Scope::kAdmin, *token); !st) return std::move(st).error().with_context("http.admin_token_file");
  }
  return set;
}

std::vector<MetricSample> mqtt_metrics(const mqtt::Stats& s) {
  auto n = [](uint64_t v) { return static_cast<double>(v); };
  return {{"livemap_mqtt_connected", "1 while the hub is connected to its MQTT broker", false, s.connected ? 1.0 : 0.0},
          {"livemap_mqtt_connects_total", "Connections made to the MQTT broker", true, n(s.connects)},
          {"livemap_mqtt_disconnects_total", "MQTT connections lost or refused", true, n(s.disconnects)},
          {"livemap_mqtt_published_total", "MQTT messages published", true, n(s.published)},
          {"livemap_mqtt_acknowledged_total", "MQTT messages the broker confirmed", true, n(s.acknowledged)},
          {"livemap_mqtt_deferred_total", "MQTT updates held back while mqtt.max_queued messages were unconfirmed", true, n(s.deferred)},
          {"livemap_mqtt_full_publishes_total", "Times every MQTT topic was published (after each connect)", true, n(s.full_publishes)}};
}

std::vector<MetricSample> ngsi_metrics(const ngsi::PushStats& s) {
  auto n = [](uint64_t v) { return static_cast<double>(v); };
  return {{"livemap_ngsi_push_total", "Complete pushes of every entity to the NGSI-LD broker", true, n(s.pushes)},
          {"livemap_ngsi_push_batches_total", "Upsert requests the NGSI-LD broker accepted", true, n(s.batches)},
          {"livemap_ngsi_push_entities_total", "Entities upserted to the NGSI-LD broker", true, n(s.entities)},
          {"livemap_ngsi_push_failures_total", "Upsert requests that failed (connection, timeout, non-2xx)", true, n(s.failures)},
          {"livemap_ngsi_push_entity_errors_total", "Entities the broker reported as not upserted (207)", true, n(s.entity_errors)}};
}

bool loopback(const std::string& address) {
  return address.rfind("127.", 0) == 0 || address == "::1" || address == "localhost";
}

}  // namespace

Result<std::unique_ptr<HubRunner>> HubRunner::create(const config::HubConfig& config, const Clock& clock) {
  std::unique_ptr<HubRunner> h(new HubRunner(config, clock));
  const auto& r = config.database.retention;
  std::map<std::string, std::string> count_views;
  for (const auto& v : config.fusion.count_views) count_views[v.segment] = v.camera;
  auto store = open_sqlite_store({.path = config.database.path,
                                  .retention = {.raw = days(r.raw_days), .rollup_1m = days(r.rollup_1m_days),
                                                .rollup_15m = days(r.rollup_15m_days), .health = days(r.health_days)},
                                  .count_views = count_views},
                                 clock);
  if (!store) return std::move(store).error().with_context("database");
  h->store_ = std::move(*store);

  if (!config.road_graph.empty()) {
    OsmLoadReport report;
    auto graph = RoadGraph::load(config.road_graph, &report);
    if (!graph) return std::move(graph).error().with_context("road_graph");
    h->graph_ = std::move(*graph);
    if (report.ways) h->log_->info("road graph from OpenStreetMap: {}", report.summary());
    for (const auto& w : report.warnings) h->log_->warn("road graph: {}", w);
  }
  if (config.federation.role == config::FederationRole::kDistrict) {
    // A district hub holds its share of the city's graph: its segments and their halo.
    auto share = h->graph_.district_graph(config.federation.district);
    if (!share) return std::move(share).error().with_context("federation.district");
    const std::size_t city_segments = h->graph_.segments().size();
    h->graph_ = std::move(*share);
    h->log_->info("district {}: {} of the city's {} road segments, with their halo", config.federation.district,
                  h->graph_.segments().size(), city_segments);
  }
  for (std::size_t i = 0; i < config.fusion.count_views.size(); ++i) {
    const auto& v = config.fusion.count_views[i];
    if (!h->graph_.find(v.segment)) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("fusion.count_views[{}].segment: \"{}\" is not a segment of the road graph{}", i, v.segment,
                                    config.road_graph.empty() ? " (no road_graph is configured)" : " " + config.road_graph.string()));
    }
  }
  auto projection = geometry::SiteProjection::create(config.site);
  if (!projection) return std::move(projection).error().with_context("site");
  h->projection_.emplace(std::move(*projection));

  const auto offline_after = from_seconds(config.ingest.offline_after_s);
  h->registry_ = std::make_unique<CameraRegistry>(
      config.cameras, offline_after,
      std::chrono::duration_cast<Duration>(std::chrono::duration<double>(config.ingest.clock_correct_above_s)));
  auto rows = h->store_->camera_status();
  if (!rows) return std::move(rows).error().with_context("reading camera_status");
  for (const auto& row : *rows) h->registry_->restore(row.health, row.t_received);

  fusion::FusionConfig fusion;
  fusion.object_ttl = from_seconds(config.fusion.object_ttl_s);
  fusion.confirm_single = from_seconds(config.fusion.confirm_single_s);
  fusion.confirm_overlap = from_seconds(config.fusion.confirm_overlap_s);
  fusion.confirm_beside = from_seconds(config.fusion.confirm_beside_s);
  fusion.beside_m = config.fusion.beside_m;
  fusion.covariance_scale = config.fusion.covariance_scale;
  fusion.correct_clock_offsets = config.fusion.correct_clock_offsets;
  fusion.offset_flag_ms = config.fusion.offset_flag_ms;
  fusion.bias_flag_m = config.fusion.bias_flag_m;
  fusion.check_horizon = from_seconds(config.fusion.check_horizon_s);
  fusion.coverage_margin_m = config.fusion.coverage_margin_m;
  fusion.reassociate_gap = from_seconds(config.fusion.reassociate_gap_s);
  fusion.current_intervals = config.fusion.current_intervals;
  fusion.max_id_age = from_seconds(config.privacy.max_track_id_age_s);
  // One second over the edge's limit: its rotation happens on the frame after the limit.
  h->live_ = std::make_unique<LiveMap>(from_seconds(config.ingest.object_ttl_s), config.ingest.max_objects_per_camera,
                                       from_seconds(config.privacy.max_track_id_age_s + 1.0), fusion);
  h->live_->set_count_views(count_views);
  // The cameras' geometry as last stored: fusion checks coverage from the start, before the
  // edges' transient-local CameraInfo arrives again.
  auto infos = h->store_->camera_info();
  if (!infos) return std::move(infos).error().with_context("reading camera_info");
  for (const auto& row : *infos) {
    if (!h->registry_->is_registered(row.info.camera_id)) continue;
    h->registry_->restore(row.info, row.t_received);
    h->live_->set_camera_coverage(row.info.camera_id, row.info.coverage_in_site_m);
  }
  auto latest = h->store_->latest_segment_observations(clock.utc_now() - std::chrono::hours(1));
  if (!latest) return std::move(latest).error().with_context("reading segment_observation");
  for (const auto& o : *latest) h->live_->on_segment(o, o.window_start + o.window);
  (void)h->live_->take_changes(clock.mono_now());

  h->ingest_ = std::make_unique<Ingest>(config.ingest, *h->registry_, *h->store_, *h->live_, h->graph_, *h->projection_, clock);

  std::vector<clouds::District> districts;
  if (!config.clouds.districts.empty()) {
    auto d = clouds::load_districts(config.clouds.districts, *h->projection_);
    if (!d) return std::move(d).error().with_context("clouds.districts");
    districts = std::move(*d);
  }
  h->clouds_ = std::make_unique<clouds::CloudService>(config.clouds, *h->store_, std::move(districts), clock);
  if (auto st = h->clouds_->restore(); !st) return std::move(st).error().with_context("cloud field");
  h->ingest_->set_sky_listener([c = h->clouds_.get()](const SkyObservation& o) { c->on_sky(o); });

  const config::FederationConfig& fc = config.federation;
  const auto fed_timeout = from_seconds(fc.exchange_timeout_s);
  if (fc.role == config::FederationRole::kDistrict) {
    auto x = federation::DistrictExchange::open({.district = fc.district, .hub_id = config.id, .timeout = fed_timeout,
                                                 .health_period = from_seconds(fc.health_period_s), .link = h->federation_link_options(),
                                                 .on_border_window =
                                                     [raw = h.get()](const SegmentObservation& o) {
                                                       // Live state only: the window is its own district's to store
                                                       // (and the city's); here it joins this district's cameras'
                                                       // windows of the segment in fusion and inference.
                                                       const RoadSegment* s = raw->graph_.find(o.segment_id);
                                                       if (!s || s->district != raw->config_.federation.district) return false;
                                                       if (raw->registry_->is_registered(o.camera_id)) return false;
                                                       raw->live_->on_segment(o, raw->clock_.utc_now());
                                                       return true;
                                                     }},
                                                clock, [reg = h->registry_.get(), &clock] {
                                                  uint32_t n = 0;
                                                  for (const CameraView& v : reg->snapshot(clock.mono_now())) n += v.online;
                                                  return n;
                                                },
                                                h->store_.get());
    if (!x) return std::move(x).error();
    h->district_ = std::move(*x);
    // The city's cloud field is its districts' sky cameras.
    h->ingest_->set_sky_listener([c = h->clouds_.get(), d = h->district_.get()](const SkyObservation& o) {
      c->on_sky(o);
      d->forward(o);
    });
    // And its windows: the city stores them, so its rollups have what the district stored,
    // late windows (an edge's outbox emptying after an outage) included.
    h->ingest_->set_segment_listener([d = h->district_.get()](const SegmentObservation& o) { d->forward(o); });
    h->traffic_ = std::make_unique<TrafficService>(config.traffic, h->graph_, *h->store_, *h->live_, clock, fc.district, *h->district_);
  } else if (fc.role == config::FederationRole::kCity) {
    auto c = federation::CityTraffic::open({.city_id = config.id, .timeout = fed_timeout, .stale_after = from_seconds(fc.stale_after_s),
                                            .store_period = from_seconds(config.traffic.store_period_s),
                                            .history_days = config.traffic.history_days,
                                            .refit_period = from_seconds(config.traffic.refit_period_h * 3600.0), .link = h->federation_link_options(),
                                            .on_sky = [c = h->clouds_.get()](const SkyObservation& o) { c->on_sky(o); },
                                            .on_window =
                                                [raw = h.get()](const SegmentObservation& o) {
                                                  // Validated by its district already; duplicates (a replay) are
                                                  // settled by the store.
                                                  if (auto st = raw->store_->put(o, Receipt(raw->clock_.utc_now())); !st) {
                                                    raw->log_->warn("window {}/{} from a district not stored: {}", o.camera_id, o.seq, st.error().message);
                                                    return;
                                                  }
                                                  raw->live_->on_segment(o, raw->clock_.utc_now());
                                                },
                                            .on_object =
                                                [raw = h.get()](const ObjectState& o) {
                                                  // A district's fused object, one track of that district: the
                                                  // city's fusion merges the tracks two districts hold of one
                                                  // object at their border. Districts share the city's site frame.
                                                  const UtcTime now = raw->clock_.utc_now();
                                                  std::string why;
                                                  auto ll = raw->projection_->to_lonlat({o.position_in_site_m.x, o.position_in_site_m.y});
                                                  if (auto bad = validate(o, now, raw->config_.ingest)) {
                                                    why = bad->second;
                                                  } else if (!ll) {
                                                    why = ll.error().message;
                                                  } else if (raw->live_->on_object(o, ll->x(), ll->y(), now, raw->clock_.mono_now()) !=
                                                             LiveMap::Admission::kAccepted) {
                                                    why = "the district has ingest.max_objects_per_camera live objects already";
                                                  }
                                                  if (why.empty()) return;
                                                  // Counted; logged at the 1st, 2nd, 4th, 8th ... refusal.
                                                  const uint64_t n = ++raw->district_objects_refused_;
                                                  if ((n & (n - 1)) == 0) raw->log_->warn("live object of district {} refused ({} so far): {}", o.camera_id, n, why);
                                                }},
                                           h->graph_, *h->store_, clock);
    if (!c) return std::move(c).error();
    h->city_ = std::move(*c);
  } else {
    h->traffic_ = std::make_unique<TrafficService>(config.traffic, h->graph_, *h->store_, *h->live_, clock);
  }
  h->traffic_source_ = h->traffic_ ? static_cast<const TrafficSource*>(h->traffic_.get()) : h->city_.get();
  if (fc.role != config::FederationRole::kNone && config.dds.security_dir.empty()) {
    h->log_->warn("the federation link (DDS domain {}, partitions city/*) is UNSECURED: district and city hubs exchange traffic "
                  "aggregates, windows and live objects without authentication, and any process may claim a district "
                  "(set dds.security_dir to a hub identity issued with --district or --city)",
                  h->federation_link_options().domain_id);
  }

  // The map's surface: the DSM's, else a ground plane around the road graph and the cameras.
  Eigen::Vector4d ground(1e300, 1e300, -1e300, -1e300);
  auto grow = [&ground](const Eigen::Vector2d& p) {
    ground = {std::min(ground[0], p.x()), std::min(ground[1], p.y()), std::max(ground[2], p.x()), std::max(ground[3], p.y())};
  };
  for (const RoadSegment& seg : h->graph_.segments()) {
    for (const auto& ll : seg.geometry) {
      if (auto p = h->projection_->to_site({ll.lon, ll.lat})) grow(*p);
    }
  }
  for (const auto& c : config.cameras) {
    if (c.position_in_site.size() >= 2) grow({c.position_in_site[0], c.position_in_site[1]});
  }
  if (ground[0] > ground[2]) ground = {-100, -100, 100, 100};
  ground += Eigen::Vector4d(-50, -50, 50, 50);
  auto scene = Scene::create(config.scene, config.site, *h->projection_, ground);
  if (!scene) return std::move(scene).error();
  h->scene_ = std::move(*scene);
  if (h->scene_->has_dsm()) {
    h->log_->info("scene: DSM {} in {} terrain levels and shaded relief, built in {:.0f} ms", config.scene.dsm.string(),
                  h->scene_->pyramid()->levels(), h->scene_->build_ms());
  }

  h->crl_time_ = h->crl_time();
  auto link = dds::HubLink::open(h->link_options(), *h->ingest_);
  if (!link) return std::move(link).error().with_context("DDS");
  if (config.dds.security_dir.empty()) {
    h->log_->warn("DDS is UNSECURED (dds.security_dir is empty): any process on the network can join domain {}, publish as "
                  "any camera and read every record; provision identities with livemap-provision ca/identity",
                  config.dds.domain_id);
  } else {
    h->log_->info("DDS Security on: identities from {}, {}", config.dds.security_dir.string(),
                  std::filesystem::exists(config.dds.security_dir / "crl.pem") ? "revocation list crl.pem" : "no revocation list");
  }
  h->link_ = std::move(*link);
  HubRunner* raw = h.get();
  h->store_->set_ack_listener([raw](const std::string& camera, uint64_t seq) {
    std::lock_guard lock(raw->link_mu_);
    if (!raw->link_) return;  // reopening (a new revocation list): the edges' resends bring the ack back
    if (auto st = raw->link_->publish_ack(HubAck{.camera_id = camera, .acked_seq = seq, .t_ack = raw->clock_.utc_now(), .hub_id = raw->config_.id});
        !st) {
      raw->log_->warn("ack {} for camera {} not sent: {}", seq, camera, st.error().message);
    }
  });

  h->metrics_ = std::make_unique<HubMetrics>();
  h->stream_ = std::make_shared<http::Broadcaster>(static_cast<std::size_t>(config.http.max_stream_clients));
  http::Router router;
  auto tokens = load_tokens(config.http);
  if (!tokens) return std::move(tokens).error();
  const auto anonymous = http::parse_scope(config.http.anonymous_scope).value_or(http::Scope::kPublic);
  h->access_ = std::make_shared<http::Access>(anonymous, std::move(*tokens));
  h->token_time_ = mtime(config.http.token_file);
  router.set_access(h->access_);
  if (anonymous >= http::Scope::kObjects) {
    h->log_->warn("http.anonymous_scope is {}: anyone who reaches {}:{} reads every person's and vehicle's live position{}",
                  config.http.anonymous_scope, config.http.bind_address, config.http.port,
                  loopback(config.http.bind_address) ? " (loopback only)" : "; use it on loopback demos only");
  }
  if (config.http.tls_cert_file.empty() && !loopback(config.http.bind_address)) {
    h->log_->warn("HTTP without TLS on {}: tokens and data cross the network in clear (set http.tls_cert_file and tls_key_file)",
                  config.http.bind_address);
  }
  const auto web_root = config.http.web_root.empty() ? default_web_root() : config.http.web_root;
  if (web_root.empty()) h->log_->warn("no map page found (build hub/web or set http.web_root): / answers 404");
  h->api_.reset(new ApiContext{.hub_id = config.id, .cameras = *h->registry_, .store = *h->store_, .ingest = *h->ingest_,
                               .live = *h->live_, .graph = h->graph_, .projection = *h->projection_, .clock = clock,
                               .metrics = *h->metrics_, .web_root = web_root, .clouds = h->clouds_.get(), .site = config.site,
                               .traffic = h->traffic_source_, .dds_unmatched_writers = &h->unmatched_writers_,
                               .min_count = config.privacy.min_count, .scene = h->scene_.get()});
  if (!config.mqtt.host.empty()) {
    auto publisher = mqtt::Publisher::create(config.mqtt, mqtt::topic_prefix(config), mqtt::client_id(config),
                                             [ctx = h->api_.get()] { return mqtt::state_messages(*ctx); });
    if (!publisher) return std::move(publisher).error().with_context("mqtt");
    h->mqtt_ = std::move(*publisher);
  }
  if (!config.ngsi_ld.broker_url.empty()) {
    // Brokers are read by city systems: the aggregation floor applies, as on public routes.
    auto pusher = ngsi::Pusher::create(
        config.ngsi_ld,
        {.entities = [ctx = h->api_.get(), k = config.privacy.min_count] { return ngsi_entities(*ctx, k); },
         .traffic_version = [t = h->traffic_source_] {
           const auto snap = t->latest();
           return snap ? static_cast<uint64_t>(snap->t.ms()) : uint64_t{0};
         },
         .live_version = [l = h->live_.get()] { return l->version(); }});
    if (!pusher) return std::move(pusher).error().with_context("ngsi_ld");
    h->ngsi_ = std::move(*pusher);
  }
  h->api_->extra_metrics = [m = h->mqtt_.get(), n = h->ngsi_.get(), raw = h.get()] {
    std::vector<MetricSample> out = {
        {"livemap_fusion_updates_total", "Fusion updates run (one per http.stream_period_s)", true,
         static_cast<double>(raw->fusion_updates_.load(std::memory_order_relaxed))},
        {"livemap_fusion_update_seconds_total", "Time spent in fusion updates (with the updates' count: the mean)", true,
         static_cast<double>(raw->fusion_update_ns_total_.load(std::memory_order_relaxed)) / 1e9},
        {"livemap_fusion_update_last_seconds", "Duration of the last fusion update", false,
         static_cast<double>(raw->fusion_update_ns_last_.load(std::memory_order_relaxed)) / 1e9}};
    const fusion::FusionStats fs = raw->live_->fusion_stats();
    out.push_back({"livemap_fusion_objects_born_total", "Fused objects started (a track no object took)", true, static_cast<double>(fs.born)});
    out.push_back({"livemap_fusion_objects_merged_total", "Fused objects merged into another (two were one)", true, static_cast<double>(fs.merged)});
    out.push_back({"livemap_fusion_objects_died_total", "Fused objects ended (no camera saw them for fusion.object_ttl_s)", true,
                   static_cast<double>(fs.died)});
    out.push_back({"livemap_fusion_handovers_total", "Objects taken over by a camera from others that no longer saw them", true,
                   static_cast<double>(fs.handovers)});
    out.push_back({"livemap_fusion_tracks_moved_total", "Tracks moved out of other cameras' object (a camera's tracker swapped people)", true,
                   static_cast<double>(fs.released)});
    if (m) {
      const auto more = mqtt_metrics(m->stats());
      out.insert(out.end(), more.begin(), more.end());
    }
    if (n) {
      const auto more = ngsi_metrics(n->stats());
      out.insert(out.end(), more.begin(), more.end());
    }
    return out;
  };
  if (fc.role != config::FederationRole::kNone) h->api_->federation = [raw = h.get()] { return raw->federation_json(); };
  add_api_routes(router, *h->api_, h->stream_);
  HubMetrics* metrics = h->metrics_.get();
  auto server = http::Server::create({.bind_address = config.http.bind_address,
                                      .port = static_cast<uint16_t>(config.http.port),
                                      .threads = config.http.threads,
                                      .tls_cert_file = config.http.tls_cert_file,
                                      .tls_key_file = config.http.tls_key_file,
                                      .rate_limit_per_s = config.http.rate_limit_per_s,
                                      .rate_limit_burst = config.http.rate_limit_burst,
                                      .cors_allow_origins = split_words(config.http.cors_allow_origins),
                                      .observer = [metrics](const std::string& m, const std::string& route, int status, double s) {
                                        metrics->observe_request(m, route, status, s);
                                      }},
                                     std::move(router));
  if (!server) return std::move(server).error();
  h->server_ = std::move(*server);
  h->tls_time_ = mtime(config.http.tls_cert_file, config.http.tls_key_file);
  return h;
}

std::optional<std::filesystem::file_time_type> HubRunner::crl_time() const {
  namespace fs = std::filesystem;
  if (config_.dds.security_dir.empty()) return std::nullopt;
  std::error_code ec;
  const auto t = fs::last_write_time(config_.dds.security_dir / "crl.pem", ec);
  if (ec) return std::nullopt;
  return t;
}

void HubRunner::reload_revocations() {
  const auto t = crl_time();
  if (t == crl_time_) return;
  // Cyclone reads the revocation list when a participant is created, and holds one secured
  // participant's permissions per process: the link is closed, then opened again on the new
  // list. Authenticated peers hand-shake again; a revoked one is refused. Records in flight
  // stay in the edges' outboxes and are resent.
  log_->warn("DDS Security: {} changed; reopening the DDS link so that revoked identities are refused",
             (config_.dds.security_dir / "crl.pem").string());
  std::lock_guard lock(link_mu_);
  if (link_) link_->stop();
  link_.reset();
  // The federation's participant too: the same identity, the same list. A district replays its
  // windows once it meets the city again; the city sends the districts their parameters again.
  if (district_ || city_) {
    const Status fst = district_ ? district_->reopen(federation_link_options()) : city_->reopen(federation_link_options());
    if (!fst) {
      log_->error("federation link not reopened: {} (retrying in 2 s)", fst.error().message);
      return;  // crl_time_ unchanged: both are tried again at the next check
    }
  }
  auto link = dds::HubLink::open(link_options(), *ingest_);
  if (!link) {
    log_->error("DDS link not reopened: {} (retrying in 2 s)", link.error().message);
    return;  // crl_time_ unchanged: tried again at the next check
  }
  if (auto st = (*link)->start(); !st) {
    log_->error("DDS link not restarted: {} (retrying in 2 s)", st.error().message);
    return;
  }
  link_ = std::move(*link);
  crl_time_ = t;
  log_->info("DDS link{} reopened with the new revocation list", district_ || city_ ? "s (cameras' and federation's)" : "");
}

void HubRunner::reload_http_files() {
  if (const auto t = mtime(config_.http.token_file); t != token_time_) {
    token_time_ = t;
    auto tokens = load_tokens(config_.http);
    if (!tokens) {
      log_->error("tokens not reloaded, the previous ones stay: {}", tokens.error().message);
    } else {
      log_->info("tokens reloaded from {}: {} tokens", config_.http.token_file.string(), tokens->entries().size());
      access_->set_tokens(std::move(*tokens));
    }
  }
  if (!config_.http.tls_cert_file.empty()) {
    if (const auto t = mtime(config_.http.tls_cert_file, config_.http.tls_key_file); t != tls_time_) {
      tls_time_ = t;
      if (auto st = server_->reload_tls(); !st) {
        log_->error("TLS certificate not reloaded, the previous one stays: {}", st.error().message);
      } else {
        log_->info("TLS certificate reloaded from {}", config_.http.tls_cert_file.string());
      }
    }
  }
}

void HubRunner::check_unmatched_writers() {
  constexpr std::size_t kMaxLogged = 1024;
  std::set<std::string> now_seen;
  std::size_t confirmed = 0;
  std::vector<dds::UnmatchedWriter> writers;
  {
    std::lock_guard lock(link_mu_);
    if (link_) writers = link_->unmatched_writers();
  }
  for (const auto& w : writers) {
    now_seen.insert(w.writer_guid);
    if (!unmatched_seen_.count(w.writer_guid)) continue;  // may still be matching
    ++confirmed;
    if (unmatched_logged_.size() < kMaxLogged && unmatched_logged_.insert(w.writer_guid).second) {
      log_->warn("DDS writer {} (participant {}) on {} with type {} does not match this hub's reader: its type (an id "
                 "bound, a field) or QoS differs, so none of its samples are received",
                 w.writer_guid, w.participant_guid, w.topic, w.type_name);
    }
  }
  unmatched_seen_ = std::move(now_seen);
  unmatched_writers_.store(confirmed, std::memory_order_relaxed);
}

void HubRunner::stream_loop() {
  const auto period = from_seconds(config_.http.stream_period_s);
  MonoTime last_keepalive = clock_.mono_now();
  MonoTime last_discovery_check = clock_.mono_now();
  // A fixed rate: the next turn is due one period after the last was due, however long the
  // fusion update took (a turn that overran starts the next at once, without catching up).
  auto due = std::chrono::steady_clock::now();
  for (;;) {
    due += period;
    if (const auto t = std::chrono::steady_clock::now(); due < t) due = t;
    {
      std::unique_lock lock(mu_);
      if (wake_.wait_until(lock, due, [this] { return stopping_; })) return;
    }
    const MonoTime now = clock_.mono_now();
    stream_tick_ns_.store(now.time_since_epoch().count(), std::memory_order_relaxed);
    if (now - last_discovery_check >= std::chrono::seconds(2)) {
      last_discovery_check = now;
      reload_revocations();
      reload_http_files();
      check_unmatched_writers();
      log_fusion_refusals(now);
    }
    const auto fuse_start = std::chrono::steady_clock::now();
    live_->fuse(clock_.utc_now(), [this](double x, double y) -> std::optional<std::pair<double, double>> {
      auto ll = projection_->to_lonlat({x, y});
      if (!ll) return std::nullopt;
      return std::pair{ll->x(), ll->y()};
    });
    const int64_t fuse_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - fuse_start).count();
    fusion_update_ns_last_.store(fuse_ns, std::memory_order_relaxed);
    fusion_update_ns_total_.fetch_add(fuse_ns, std::memory_order_relaxed);
    fusion_updates_.fetch_add(1, std::memory_order_relaxed);
    LiveChanges changes = live_->take_changes(now);
    if (district_) district_->forward(changes.objects, changes.objects_gone);  // the city's live map
    const bool empty = changes.segments.empty() && changes.objects.empty() && changes.objects_gone.empty();
    if (empty && now - last_keepalive < std::chrono::seconds(15)) continue;
    last_keepalive = now;
    if (stream_->subscribers() == 0) continue;
    stream_->publish("update", stream_message(changes, clock_.utc_now()));
  }
}

void HubRunner::log_fusion_refusals(MonoTime now) {
  for (const auto& [camera, in] : live_->fusion_input_stats()) {
    const uint64_t total = in.backwards + in.duplicate_track_ids + in.outside_coverage;
    RefusalsSeen& seen = refusals_seen_[camera];
    if (total <= seen.total || (seen.logged != MonoTime{} && now - seen.logged < std::chrono::minutes(1))) continue;
    log_->warn("camera \"{}\": fusion refused {} of its live objects' samples since the last report ({} in all: {} older "
               "than their track's last, {} repeating a track id elsewhere, {} beyond fusion.coverage_margin_m outside its "
               "own coverage); see /api/v1/cameras",
               camera, total - seen.total, total, in.backwards, in.duplicate_track_ids, in.outside_coverage);
    seen.total = total;
    seen.logged = now;
  }
}

dds::LinkOptions HubRunner::link_options() const {
  return {config_.dds.domain_id, config_.dds.config, false, dds::SecurityFiles::in_dir(config_.dds.security_dir)};
}

dds::LinkOptions HubRunner::federation_link_options() const {
  const int domain = config_.federation.domain_id >= 0 ? config_.federation.domain_id : config_.dds.domain_id;
  // The hub's own identity, whose permissions also grant the federation's partition: both of
  // the hub's participants hold the same documents (Cyclone 0.10 holds one set per process).
  return {domain, config_.dds.config, false, dds::SecurityFiles::in_dir(config_.dds.security_dir)};
}

nlohmann::json HubRunner::federation_json() const {
  using nlohmann::json;
  if (district_) {
    const auto s = district_->stats();
    return json{{"role", "district"}, {"district", config_.federation.district}, {"segments", graph_.segments().size()},
                {"windows_with_city", s.windows_with_city}, {"windows_alone", s.windows_alone}, {"replays", s.replays},
                {"windows_replayed", s.windows_replayed}, {"border_windows", s.border_windows},
                {"objects_forwarded", s.objects_forwarded},
                {"city_params_fitted", [&] {
                   const auto t = district_->city_fit();
                   return t ? json(t->iso8601()) : json(nullptr);
                 }()},
                {"city_params_used", [&] {
                   const auto t = traffic_ ? traffic_->city_fit_used() : std::nullopt;
                   return t ? json(t->iso8601()) : json(nullptr);
                 }()}};
  }
  json ds = json::array();
  for (const federation::DistrictStatus& d : city_->districts()) {
    ds.push_back({{"id", d.id}, {"hub_id", d.hub_id}, {"live", d.live}, {"stand_in", d.stand_in}, {"segments", d.segments},
                  {"cameras_online", d.cameras_online}, {"solver", d.solver},
                  {"last_window", d.last_window_ms ? json(UtcTime::from_ms(d.last_window_ms).iso8601()) : json(nullptr)},
                  {"last_heartbeat", d.last_health ? json(d.last_health->iso8601()) : json(nullptr)}});
  }
  const auto s = city_->stats();
  return json{{"role", "city"}, {"districts", ds}, {"windows", s.windows}, {"stand_in_windows", s.stand_in_windows}, {"partial_priors", s.partial_priors}, {"impersonations", s.impersonations},
              {"malformed", s.malformed}, {"separator_size", s.separator_size}, {"last_solve_ms", s.last_solve_ms},
              {"objects_refused", district_objects_refused_.load()}};
}

bool HubRunner::alive(MonoTime now, Duration within) const {
  if (!running_) return false;
  const int64_t tick = stream_tick_ns_.load(std::memory_order_relaxed);
  return tick != 0 && now.time_since_epoch().count() - tick < within.count();
}

Status HubRunner::start() {
  if (auto st = store_->start(); !st) return st;
  {
    std::lock_guard lock(link_mu_);
    if (auto st = link_->start(); !st) return st;
  }
  if (auto st = server_->start(); !st) return st;
  {
    std::lock_guard lock(mu_);
    stopping_ = false;
  }
  stream_thread_ = std::thread([this] { stream_loop(); });
  clouds_->start();
  if (district_) {
    if (auto st = district_->start(); !st) return st;
  }
  if (city_) {
    if (auto st = city_->start(); !st) return st;
  }
  if (traffic_) traffic_->start();
  if (mqtt_) {
    if (auto st = mqtt_->start(); !st) return st;
  }
  if (ngsi_) ngsi_->start();
  running_ = true;
  log_->info("hub {} running: {} cameras registered, {} road segments, database {}", config_.id, config_.cameras.size(),
             graph_.segments().size(), config_.database.path.string());
  return ok();
}

void HubRunner::stop() {
  if (!running_) return;
  running_ = false;
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (stream_thread_.joinable()) stream_thread_.join();
  if (mqtt_) mqtt_->stop();
  if (ngsi_) ngsi_->stop();
  clouds_->stop();
  if (traffic_) traffic_->stop();
  if (district_) district_->stop();
  if (city_) city_->stop();
  server_->stop();
  {
    std::lock_guard lock(link_mu_);
    if (link_) link_->stop();
  }
  store_->stop();
  log_->info("stopped");
}

}  // namespace livemap::hub
