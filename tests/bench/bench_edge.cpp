// livemap-bench edge: the street pipeline end to end on a video file, one core; and
// livemap-bench mot: MOTChallenge scoring of one track file against another.
#include <chrono>
#include <cstdio>

#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/videoio.hpp>

#include "edge/app/replay.hpp"
#include "edge/tracking/mot_metrics.hpp"
#include "tests/bench/bench.hpp"

namespace livemap::bench {

int run_edge(const EdgeOptions& o) {
  cv::setNumThreads(1);  // one core, as on a small board's per-camera budget
  // Baseline in the same run: decoding alone.
  cv::VideoCapture cap(o.video.string(), cv::CAP_FFMPEG);
  if (!cap.isOpened()) {
    std::fprintf(stderr, "livemap-bench edge: cannot open %s\n", o.video.c_str());
    return 2;
  }
  cv::Mat frame;
  int64_t decoded = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while ((o.frames <= 0 || decoded < o.frames) && cap.read(frame)) ++decoded;
  const double decode_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  edge::ReplayOptions r;
  r.config = o.config;
  r.overrides = o.overrides;
  r.video = o.video;
  r.frames = o.frames;
  r.detector = o.detector;
  auto report = edge::replay(r);
  if (!report) {
    std::fprintf(stderr, "livemap-bench edge: %s\n", report.error().message.c_str());
    return 2;
  }
  const double decode_fps = decode_s > 0 ? static_cast<double>(decoded) / decode_s : 0;
  nlohmann::json j = {{"fps", report->fps},
                      {"frames", report->frames},
                      {"decode_only_fps", decode_fps},
                      {"pipeline_vs_decode_only", decode_fps > 0 ? report->fps / decode_fps : 0},
                      {"stage_median_ms",
                       {{"decode", report->decode_ms}, {"background", report->background_ms}, {"detect", report->detect_ms},
                        {"track", report->track_ms}, {"georeference", report->georeference_ms}, {"measure", report->measure_ms}}},
                      {"tracks_confirmed", report->tracks_confirmed},
                      {"threads", 1},
                      {"pipeline", report->pipeline}};
  std::printf("%s\n", o.json ? j.dump().c_str() : j.dump(2).c_str());
  return 0;
}

int run_mot(const MotOptions& o) {
  auto ref = edge::read_mot(o.reference);
  if (!ref) {
    std::fprintf(stderr, "livemap-bench mot: --reference: %s\n", ref.error().message.c_str());
    return 2;
  }
  auto trk = edge::read_mot(o.tracks);
  if (!trk) {
    std::fprintf(stderr, "livemap-bench mot: --tracks: %s\n", trk.error().message.c_str());
    return 2;
  }
  const auto s = edge::score_mot(*ref, *trk, o.iou, o.first_frame, o.last_frame);
  nlohmann::json j = {{"mota", s.mota},         {"motp_iou", s.motp},       {"idf1", s.idf1},
                      {"idp", s.idp},           {"idr", s.idr},             {"id_switches", s.id_switches},
                      {"misses", s.misses},     {"false_positives", s.false_positives},
                      {"matches", s.matches},   {"reference_boxes", s.reference_boxes},
                      {"track_boxes", s.track_boxes}, {"reference_ids", s.reference_ids}, {"track_ids", s.track_ids}};
  std::printf("%s\n", o.json ? j.dump().c_str() : j.dump(2).c_str());
  return 0;
}

}  // namespace livemap::bench
