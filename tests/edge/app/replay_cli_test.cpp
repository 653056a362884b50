// `livemap-edge replay` on the real PETS 2009 video: MOTChallenge rows, the records it would
// publish, walking speeds, and the refusals of bad input.
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;

test::CliRun edge(const std::vector<std::string>& args, const test::TempDir& dir) { return test::run_cli("livemap-edge", args, dir); }

// Set from the figures of the shipped config at the time (MOTA 0.864, IDF1 0.847).
constexpr double kDevMotaFloor = 0.83;
constexpr double kDevIdf1Floor = 0.81;

std::string config() { return (test::source_dir() / "config/cameras/pets-view001.yaml").string(); }
std::string video() { return test::shared_data("video/pets2009-s2l1/vtest.avi").string(); }

json last_json_line(const std::string& out) {
  std::istringstream in(out);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '{') last = line;
  }
  return json::parse(last);
}

TEST(ReplayCli, PetsVideoGivesMotTracksRecordsAndWalkingSpeeds) {
  test::TempDir dir;
  const auto mot = dir.path() / "tracks.txt", records = dir.path() / "records.jsonl";
  auto r = edge({"replay", "--config", config(), "--video", video(), "--set", "measure.window_s=20", "--mot-out", mot.string(),
                 "--records-out", records.string(), "--json"},
                dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const json summary = last_json_line(r.out);
  EXPECT_EQ(summary["frames"], 795);
  EXPECT_GT(summary["fps"].get<double>(), 0);
  EXPECT_GE(summary["tracks_confirmed"].get<int>(), 15) << "S2L1 has about twenty walkers";

  std::ifstream in(mot);
  std::map<int, std::set<int>> ids_per_frame;
  std::set<int> ids;
  int rows = 0, first_frame = 1'000'000, last_frame = 0;
  for (std::string line; std::getline(in, line);) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    int frame = 0, id = 0, a = 0, b = 0, c = 0;
    double left = 0, top = 0, w = 0, h = 0, conf = 0;
    ASSERT_TRUE(s >> frame >> id >> left >> top >> w >> h >> conf >> a >> b >> c) << line;
    EXPECT_EQ(a, -1);
    EXPECT_GE(frame, 1);
    EXPECT_LE(frame, 795);
    EXPECT_GE(left, -1);
    EXPECT_GE(top, -1);
    EXPECT_LE(left + w, 769);
    EXPECT_LE(top + h, 577);
    EXPECT_TRUE(ids_per_frame[frame].insert(id).second) << "id " << id << " twice in frame " << frame;
    ids.insert(id);
    first_frame = std::min(first_frame, frame);
    last_frame = std::max(last_frame, frame);
    ++rows;
  }
  EXPECT_EQ(rows, summary["mot_rows"].get<int>());
  EXPECT_LE(first_frame, 5) << "walkers are in view from the first frame";
  EXPECT_GE(last_frame, 790);
  EXPECT_EQ(*ids.begin(), 1);
  // Most frames show several people (S2L1 has 3-8 in view at a time).
  int busy = 0;
  for (const auto& [f, s] : ids_per_frame) busy += s.size() >= 3;
  EXPECT_GT(busy, 600);

  std::ifstream rec(records);
  int windows = 0, states = 0;
  std::vector<double> speeds;
  for (std::string line; std::getline(rec, line);) {
    const json j = json::parse(line);
    if (j["type"] == "SegmentObservation") {
      ++windows;
      EXPECT_TRUE(j["segment_id"] == "campus-road-west" || j["segment_id"] == "campus-road-east") << line;
      EXPECT_GE(j["occupancy"].get<double>(), 0);
      EXPECT_LE(j["occupancy"].get<double>(), 1);
      if (j["count"].get<int>() > 0) {
        EXPECT_GT(j["speed_mean_mps"].get<double>(), 0.5) << line;
        EXPECT_LT(j["speed_mean_mps"].get<double>(), 2.0) << line;
        EXPECT_LT(j["speed_sd_mps"].get<double>(), 1.0) << line;
      }
    } else if (j["type"] == "ObjectState") {
      ++states;
      const auto& v = j["velocity_in_site_mps"];
      speeds.push_back(std::hypot(v[0].get<double>(), v[1].get<double>()));
      EXPECT_EQ(j["camera_id"], "pets-view001");
    }
  }
  EXPECT_GE(windows, 6) << "two segments, 20 s windows, 113 s of video";
  ASSERT_GT(states, 500);
  std::sort(speeds.begin(), speeds.end());
  const double median = speeds[speeds.size() / 2], p99 = speeds[speeds.size() * 99 / 100];
  EXPECT_GT(median, 0.5);
  EXPECT_LT(median, 2.0);
  EXPECT_LT(p99, 3.5) << "no speed spikes from box jitter";
}

// The quality guard: the shipped PETS config, scored with CLEAR MOT and IDF1 at IoU 0.5 on
// the dev frames whose reference tracks are published (video frames 0-299). The floors sit a
// little under the figures measured when they were set (edge/tracking/README.md); a change
// that loses identities or boxes fails here.
TEST(ReplayCli, ThePetsDefaultKeepsItsScoreOnTheDevFrames) {
  test::TempDir dir;
  const auto mot = dir.path() / "tracks.txt";
  auto r = edge({"replay", "--config", config(), "--video", video(), "--frames", "300", "--mot-out", mot.string(), "--json"}, dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto s = test::run_cli("livemap-bench", {"mot", "--reference", test::shared_data("video/pets2009-s2l1/gt-dev-frames-0-299.txt").string(),
                                           "--tracks", mot.string(), "--first-frame", "1", "--last-frame", "300", "--iou", "0.5", "--json"},
                         dir);
  ASSERT_EQ(s.rc, 0) << s.out;
  const json score = last_json_line(s.out);
  EXPECT_EQ(score["reference_ids"], 10);
  EXPECT_GE(score["mota"].get<double>(), kDevMotaFloor) << s.out;
  EXPECT_GE(score["idf1"].get<double>(), kDevIdf1Floor) << s.out;
  EXPECT_LE(score["id_switches"].get<int>(), 15) << s.out;
  // The same tracks at a looser match score higher, never lower: the scorer is consistent.
  auto loose = test::run_cli("livemap-bench", {"mot", "--reference", test::shared_data("video/pets2009-s2l1/gt-dev-frames-0-299.txt").string(),
                                               "--tracks", mot.string(), "--first-frame", "1", "--last-frame", "300", "--iou", "0.3", "--json"},
                             dir);
  ASSERT_EQ(loose.rc, 0) << loose.out;
  EXPECT_GE(last_json_line(loose.out)["mota"].get<double>(), score["mota"].get<double>());
}

// Vehicles on the divided highway of bgslibrary's video02: each carriageway's count line, in
// its traffic's direction, against the counts made by hand from the frames (23 motor vehicles
// cross image row 120 on the right carriageway, and a cyclist on its hard shoulder; 13 on the
// left, 5 of them in the near lane as they leave through the image's left side; see
// edge/tracking/README.md). --crossings-out logs each decided crossing.
TEST(ReplayCli, HighwayCountLinesCountEachCarriagewayInItsDirection) {
  test::TempDir dir;
  const auto log = dir.path() / "crossings.csv";
  auto r = edge({"replay", "--config", (test::source_dir() / "config/cameras/bgs-video02.yaml").string(), "--video",
                 test::shared_data("video/traffic-bgslibrary/video02.avi").string(), "--json", "--crossings-out", log.string()},
                dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const json summary = last_json_line(r.out);
  ASSERT_EQ(summary["count_lines"].size(), 2u) << summary.dump();
  std::map<std::string, json> lines;
  for (const auto& l : summary["count_lines"]) lines[l["id"].get<std::string>()] = l;
  const json right = lines.at("right-carriageway"), left = lines.at("left-carriageway");
  EXPECT_GE(right["positive"].get<int>(), 22) << right.dump();
  EXPECT_LE(right["positive"].get<int>(), 25) << right.dump();
  EXPECT_LE(right["negative"].get<int>(), 1) << "nothing drives against the traffic: " << right.dump();
  EXPECT_GE(left["positive"].get<int>(), 12) << left.dump();
  EXPECT_LE(left["positive"].get<int>(), 14) << left.dump();
  EXPECT_LE(left["negative"].get<int>(), 1) << left.dump();
  // The log: a header, then one row per counted object and line, adding up to the totals.
  std::ifstream in(log);
  std::string row;
  ASSERT_TRUE(std::getline(in, row));
  EXPECT_EQ(row, "line,frame,direction,class,object");
  std::map<std::string, int> logged;
  int rows = 0;
  while (std::getline(in, row)) {
    ++rows;
    std::vector<std::string> f;
    std::stringstream ss(row);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 5u) << row;
    const int frame = std::stoi(f[1]);
    EXPECT_GE(frame, 1) << row;
    EXPECT_LE(frame, summary["frames"].get<int>()) << row;
    ++logged[f[0] + "/" + f[2]];
  }
  EXPECT_EQ(logged["right-carriageway/positive"], right["positive"].get<int>());
  EXPECT_EQ(logged["left-carriageway/positive"], left["positive"].get<int>());
  EXPECT_EQ(rows, right["positive"].get<int>() + right["negative"].get<int>() + left["positive"].get<int>() + left["negative"].get<int>());
  // By class: vehicles only, and the classes add up to the line's totals.
  int by_class = 0;
  for (const auto& [cls, n] : right["by_class"].items()) {
    EXPECT_TRUE(cls == "car" || cls == "truck" || cls == "bus" || cls == "motorcycle") << cls;
    by_class += n["positive"].get<int>();
  }
  EXPECT_EQ(by_class, right["positive"].get<int>());
  // Motorway speeds (the calibration's scale): the median between 15 and 40 m/s.
  EXPECT_GT(summary["speed_mps"]["median"].get<double>(), 15);
  EXPECT_LT(summary["speed_mps"]["median"].get<double>(), 40);
}

// detector.inference_interval skips the detector on the frames between (the tracker only
// predicts there) and measure.object_state_hz sets the live-view rate per track.
TEST(ReplayCli, InferenceIntervalAndObjectStateRateAreHonoured) {
  test::TempDir dir;
  auto run = [&](const std::vector<std::string>& sets) {
    std::vector<std::string> args = {"replay", "--config", config(), "--video", video(), "--frames", "300", "--json"};
    for (const auto& s : sets) args.insert(args.end(), {"--set", s});
    auto r = edge(args, dir);
    EXPECT_EQ(r.rc, 0) << r.out;
    return last_json_line(r.out);
  };
  const json every = run({});
  const json third = run({"detector.inference_interval=3"});
  EXPECT_GT(every["stage_median_ms"]["detect"].get<double>(), 0);
  EXPECT_EQ(third["stage_median_ms"]["detect"].get<double>(), 0) << "two frames in three skip the detector";
  EXPECT_GE(third["tracks_confirmed"].get<int>(), every["tracks_confirmed"].get<int>() / 3) << "tracks still form";
  const json slow = run({"measure.object_state_hz=1"});
  const double ratio = slow["object_states"].get<double>() / every["object_states"].get<double>();
  EXPECT_GT(ratio, 0.15);
  EXPECT_LT(ratio, 0.45) << "1 Hz against 5 Hz on a 7 fps video (every 7th frame against every 2nd)";
}

TEST(ReplayCli, BadInputIsRefusedWithTheReason) {
  test::TempDir dir;
  const std::string mot = (dir.path() / "t.txt").string();
  auto r = edge({"replay", "--config", config(), "--video", (dir.path() / "missing.avi").string(), "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("missing.avi"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", test::shared_data("video/traffic-bgslibrary/video02.avi").string(), "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("320x240"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("768x576"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", video(), "--set", "detector.model=", "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("detector.model"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", video(), "--set", "detector.roi_polygon=[[0,0],[10,10]]", "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("detector.roi_polygon"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", video(), "--set", "detector.roi_polygon=[[900,900],[1000,900],[1000,1000]]", "--mot-out",
            mot},
           dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("covers no pixel"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", video(), "--set", "tracking.low_score=0.7", "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("tracking.low_score"), std::string::npos) << r.out;

  // A class list that does not fit the network, either way round.
  r = edge({"replay", "--config", config(), "--video", video(), "--set",
            "detector.class_names=" + test::shared_data("models/fastestdet/coco.names").string(), "--mot-out", mot},
           dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("detector.class_names: 80 names for a network of 1 classes"), std::string::npos) << r.out;

  // A count line the calibration puts off the ground the camera sees (behind it).
  r = edge({"replay", "--config", config(), "--video", video(), "--set", "count_lines=[{id: behind, line: [[-40, -30], [-35, -30]]}]",
            "--mot-out", mot},
           dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("count_lines[0].line (behind)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("crosses no ground this camera sees"), std::string::npos) << r.out;

  r = edge({"replay", "--config", (test::source_dir() / "config/cameras/wsiseg-sky.yaml").string(), "--video", video(), "--mot-out", mot}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("not street"), std::string::npos) << r.out;

  r = edge({"replay", "--config", config(), "--video", video()}, dir);
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.out.find("--mot-out"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace livemap
