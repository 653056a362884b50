#include "edge/app/replay.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/core/log.hpp"
#include "common/records/records_json.hpp"
#include "edge/app/mot_writer.hpp"
#include "edge/app/street_pipeline.hpp"
#include "edge/capture/video_file_source.hpp"
#include "edge/perception/size_prior.hpp"

namespace livemap::edge {
namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1))];
}

}  // namespace

Result<ReplayReport> replay(const ReplayOptions& o) {
  auto overrides = o.overrides;
  if (!o.detector.empty()) overrides.push_back("detector.kind=" + o.detector);
  auto cfg = config::load_camera(o.config, overrides);
  if (!cfg) return std::move(cfg).error();
  if (cfg->role != config::CameraRole::kStreet) return make_error(ErrorCode::kInvalidArgument, o.config.string() + ": camera role is not street");
  cfg->georef.cache_dir.clear();
  auto logger = log::component("edge.replay");
  auto georef = prepare_georeferencing(*cfg, logger);
  if (!georef) return std::move(georef).error();

  config::SourceConfig source;
  source.kind = config::SourceKind::kFile;
  source.uri = o.video.string();
  source.fps_override = o.fps > 0 ? o.fps : cfg->source.fps_override;
  source.loop = o.loop;
  source.real_time = false;
  SystemClock clock;
  VideoFileSource video(source, clock);
  if (auto st = video.open(); !st) return std::move(st).error().with_context("--video");

  auto pipeline = StreetPipeline::create(*cfg, **georef, video.fps());
  if (!pipeline) return std::move(pipeline).error();
  StreetPipeline& p = **pipeline;

  std::ofstream mot, records, crossings;
  if (!o.mot_out.empty()) {
    mot.open(o.mot_out);
    if (!mot) return make_error(ErrorCode::kUnavailable, "--mot-out: cannot write " + o.mot_out.string());
  }
  if (!o.records_out.empty()) {
    records.open(o.records_out);
    if (!records) return make_error(ErrorCode::kUnavailable, "--records-out: cannot write " + o.records_out.string());
  }

  // Crossings as frames: an object's crossing is logged under the frame of its first crossing.
  std::map<int64_t, int64_t> frame_of_utc;  // t_capture ns → 1-based frame
  std::map<uint64_t, int> object_number;    // track roots as 1, 2, … in order of their first decided crossing
  if (!o.crossings_out.empty()) {
    crossings.open(o.crossings_out);
    if (!crossings) return make_error(ErrorCode::kUnavailable, "--crossings-out: cannot write " + o.crossings_out.string());
    crossings << "line,frame,direction,class,object\n";
    p.meter().keep_crossing_log(true);
  }
  auto write_crossings = [&]() {
    if (!crossings.is_open()) return;
    const auto& lines = p.meter().count_line_totals();
    for (const auto& c : p.meter().take_crossing_log()) {
      auto it = frame_of_utc.upper_bound(c.first.ns());
      const int64_t frame = it == frame_of_utc.begin() ? 0 : std::prev(it)->second;
      crossings << lines[c.line].id << ',' << frame << ',' << (c.direction > 0 ? "positive" : "negative") << ','
                << to_string(c.object_class) << ',' << object_number.try_emplace(c.root, static_cast<int>(object_number.size()) + 1).first->second
                << '\n';
    }
  };

  ReplayReport report;
  report.pipeline = p.describe();
  std::vector<double> decode, background, detect, georeference, track, measure, speeds;
  const double fill_s = o.mot_fill_gaps_s >= 0 ? o.mot_fill_gaps_s : cfg->tracking.max_coast_s;
  MotWriter mot_writer(mot.is_open() ? &mot : nullptr, static_cast<int64_t>(std::floor(fill_s * video.fps() + 1e-9)));
  auto write_records = [&](const FrameOutput& out) {
    for (const auto& r : out.reliable) {
      std::visit([&](const auto& rec) {
        using T = std::decay_t<decltype(rec)>;
        if constexpr (std::is_same_v<T, SegmentObservation>) ++report.segment_observations;
        if constexpr (std::is_same_v<T, MovableObjectEvent>) ++report.movable_events;
        if (records.is_open()) records << to_json(rec).dump() << '\n';
      }, r);
    }
    for (const auto& s : out.objects) {
      ++report.object_states;
      speeds.push_back(std::hypot(s.velocity_in_site_mps.x, s.velocity_in_site_mps.y));
      if (records.is_open()) records << to_json(s).dump() << '\n';
    }
  };

  const auto t_start = std::chrono::steady_clock::now();
  UtcTime last_utc{};
  for (;;) {
    if (o.frames > 0 && report.frames >= o.frames) break;
    const auto t0 = std::chrono::steady_clock::now();
    auto frame = video.read();
    if (!frame) break;  // the end of the file
    decode.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (frame->image.cols != cfg->image.width || frame->image.rows != cfg->image.height) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("--video {} is {}x{}, the camera is calibrated at {}x{}", o.video.string(),
                                                                 frame->image.cols, frame->image.rows, cfg->image.width, cfg->image.height));
    }
    if (crossings.is_open()) frame_of_utc.emplace(frame->t_capture.ns(), static_cast<int64_t>(frame->index) + 1);
    auto out = p.process(*frame);
    write_crossings();
    last_utc = frame->t_capture;
    ++report.frames;
    const auto& times = p.times();
    background.push_back(times.background);
    detect.push_back(times.detect);
    georeference.push_back(times.georeference);
    track.push_back(times.track);
    measure.push_back(times.measure);
    write_records(out);
    mot_writer.write(static_cast<int64_t>(frame->index) + 1, p.tracker().tracks(), [&](const Track& t) {
      return o.mot_class.empty() || t.object_class() == ObjectClass::kUnknown || o.mot_class == to_string(t.object_class());
    });
    if (!o.frames_out.empty() && frame->index % static_cast<uint64_t>(o.frames_out_every) == 0) {
      cv::Mat shown = frame->image.clone();
      // Count lines as the camera sees them (sampled: a straight ground line need not be straight in a distorted image).
      for (const auto& l : cfg->count_lines) {
        const Eigen::Vector2d a(l.line_in_site[0][0], l.line_in_site[0][1]), b(l.line_in_site[1][0], l.line_in_site[1][1]);
        std::optional<Eigen::Vector2d> prev;
        for (int k = 0; k <= 16; ++k) {
          auto px = (**georef).pixel_of(a + (b - a) * (k / 16.0));
          if (px && prev) cv::line(shown, cv::Point2d(prev->x(), prev->y()), cv::Point2d(px->x(), px->y()), cv::Scalar(255, 0, 255), 1);
          prev = px;
        }
      }
      for (const auto& d : p.detections()) {
        cv::rectangle(shown, cv::Rect2d(d.box.left, d.box.top, d.box.width, d.box.height), cv::Scalar(160, 160, 160), 1);
      }
      for (const auto& t : p.tracker().tracks()) {
        if (t.status == TrackStatus::kTentative) continue;
        const cv::Scalar colour = t.matched_this_frame ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 140, 255);
        cv::rectangle(shown, cv::Rect2d(t.box.left, t.box.top, t.box.width, t.box.height), colour, 2);
        cv::putText(shown, fmt::format("{} {:.1f}m/s", mot_writer.id_of(t), t.speed_mps()),
                    cv::Point(static_cast<int>(t.box.left), static_cast<int>(t.box.top) - 3), cv::FONT_HERSHEY_SIMPLEX, 0.4, colour, 1);
      }
      cv::imwrite((o.frames_out / fmt::format("frame-{:06d}.png", frame->index + 1)).string(), shown);
      cv::imwrite((o.frames_out / fmt::format("foreground-{:06d}.png", frame->index + 1)).string(), p.background().foreground());
    }
  }
  write_records(p.finish(last_utc));
  write_crossings();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  report.fps = report.seconds > 0 ? static_cast<double>(report.frames) / report.seconds : 0;
  report.decode_ms = median(decode);
  report.background_ms = median(background);
  report.detect_ms = median(detect);
  report.georeference_ms = median(georeference);
  report.track_ms = median(track);
  report.measure_ms = median(measure);
  report.tracks_started = p.tracker().tracks_started();
  report.tracks_confirmed = mot_writer.tracks_written();
  report.tracks_stitched = p.tracker().tracks_stitched();
  report.dropped_by_size = p.dropped_by_size();
  report.count_lines = p.meter().count_line_totals();
  report.mot_rows = mot_writer.rows();
  report.mot_filled_rows = mot_writer.filled_rows();
  report.speed_p05 = quantile(speeds, 0.05);
  report.speed_median = quantile(speeds, 0.5);
  report.speed_p95 = quantile(speeds, 0.95);
  if (report.frames == 0) return make_error(ErrorCode::kInvalidArgument, "--video " + o.video.string() + ": no frame could be decoded");
  return report;
}

void add_replay_command(CLI::App& app, ReplayCommand& c) {
  c.command = app.add_subcommand("replay", "Run the street pipeline on a video file as fast as possible (evaluation)");
  auto& o = c.options;
  c.command->add_option("--config", o.config, "Camera config")->required();
  c.command->add_option("--set", o.overrides, "Override a config field: key.path=value")->take_all();
  c.command->add_option("--video", o.video, "Video file")->required();
  c.command->add_option("--fps", o.fps, "Frame rate of the file (overrides its header)")->check(CLI::Range(0.1, 1000.0));
  c.command->add_option("--frames", o.frames, "Stop after N frames")->check(CLI::Range(int64_t{1}, int64_t{100'000'000}));
  c.command->add_flag("--loop", o.loop, "Start the video again at its end (give --frames)");
  c.command->add_option("--detector", o.detector, "Detector (overrides detector.kind)")->check(CLI::IsMember({"motion", "hog", "dnn"}));
  c.command->add_option("--mot-out", o.mot_out, "Tracks in MOTChallenge form: frame,id,left,top,width,height,conf,-1,-1,-1");
  c.command->add_option("--mot-class", o.mot_class, "Only tracks of this class in --mot-out (as for a pedestrian benchmark)")
      ->check(CLI::IsMember({"person", "bicycle", "car", "motorcycle", "bus", "truck"}));
  c.command->add_option("--mot-fill-gaps", o.mot_fill_gaps_s,
                        "Fill a track's missed frames in --mot-out by interpolation when it is found again within this many seconds (default: tracking.max_coast_s; 0: off)")
      ->check(CLI::Range(0.0, 60.0));
  c.command->add_option("--records-out", o.records_out, "Records it would publish, one JSON object per line");
  c.command->add_option("--crossings-out", o.crossings_out,
                        "Every count-line crossing as it is decided, CSV: line,frame (of its first crossing),direction,class,object (a number per object)");
  c.command->add_option("--frames-out", o.frames_out, "Write every n-th frame with its tracks drawn into this directory")->check(CLI::ExistingDirectory);
  c.command->add_option("--frames-out-every", o.frames_out_every, "n for --frames-out")->check(CLI::Range(1, 100000));
  c.command->add_flag("--json", o.json, "Print the summary as one JSON line");
}

int run_replay_command(const ReplayCommand& c) {
  if (!c.command || !c.command->parsed()) return -1;
  if (c.options.mot_out.empty() && c.options.records_out.empty() && c.options.crossings_out.empty() && !c.options.json) {
    std::fprintf(stderr, "livemap-edge replay: give --mot-out, --records-out, --crossings-out or --json\n");
    return 2;
  }
  auto r = replay(c.options);
  if (!r) {
    std::fprintf(stderr, "livemap-edge replay: %s\n", r.error().message.c_str());
    return 2;
  }
  nlohmann::json j = {{"frames", r->frames},
                      {"seconds", r->seconds},
                      {"fps", r->fps},
                      {"stage_median_ms",
                       {{"decode", r->decode_ms}, {"background", r->background_ms}, {"detect", r->detect_ms},
                        {"georeference", r->georeference_ms}, {"track", r->track_ms}, {"measure", r->measure_ms}}},
                      {"tracks_started", r->tracks_started},
                      {"tracks_confirmed", r->tracks_confirmed},
                      {"object_states", r->object_states},
                      {"segment_observations", r->segment_observations},
                      {"movable_events", r->movable_events},
                      {"mot_rows", r->mot_rows},
                      {"mot_filled_rows", r->mot_filled_rows},
                      {"speed_mps", {{"p05", r->speed_p05}, {"median", r->speed_median}, {"p95", r->speed_p95}}},
                      {"pipeline", r->pipeline}};
  j["tracks_stitched"] = r->tracks_stitched;
  nlohmann::json dropped = nlohmann::json::object();
  for (std::size_t v = 1; v < r->dropped_by_size.size(); ++v) dropped[std::string(to_string(static_cast<SizeVerdict>(v)))] = r->dropped_by_size[v];
  j["dropped_by_size"] = dropped;
  // Positive: the line's stated direction (from its left to its right).
  nlohmann::json lines = nlohmann::json::array();
  for (const auto& l : r->count_lines) {
    nlohmann::json by_class = nlohmann::json::object();
    for (std::size_t k = 0; k < kObjectClassCount; ++k) {
      if (l.positive_by_class[k] + l.negative_by_class[k] == 0) continue;
      by_class[std::string(to_string(static_cast<ObjectClass>(k)))] = {{"positive", l.positive_by_class[k]}, {"negative", l.negative_by_class[k]}};
    }
    lines.push_back({{"id", l.id}, {"positive", l.positive}, {"negative", l.negative}, {"by_class", by_class}});
  }
  j["count_lines"] = lines;
  if (c.options.json) {
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%s\n", j.dump(2).c_str());
  }
  return 0;
}

}  // namespace livemap::edge
