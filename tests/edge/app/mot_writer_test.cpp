// The replay's MOTChallenge writer: ids in order of confirmation, a tentative track's rows
// written once it is confirmed (never if it is not), short gaps filled by interpolation and
// long ones left empty.
#include <sstream>

#include <gtest/gtest.h>

#include "edge/app/mot_writer.hpp"
#include "edge/tracking/mot_metrics.hpp"

namespace livemap::edge {
namespace {

Track track(uint64_t id, TrackStatus status, double left, bool matched = true) {
  Track t;
  t.id = id;
  t.status = status;
  t.box = {left, 100, 20, 50};
  t.confidence = 0.8;
  t.matched_this_frame = matched;
  return t;
}

std::vector<std::vector<double>> rows(const std::string& text) {
  std::vector<std::vector<double>> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    std::vector<double> v;
    std::istringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) v.push_back(std::stod(cell));
    out.push_back(v);
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(MotWriter, TentativeRowsWaitAndShortGapsAreInterpolated) {
  std::ostringstream out;
  MotWriter w(&out, 3);
  const uint64_t a = 0xabc, b = 0xdef;
  w.write(1, {track(a, TrackStatus::kTentative, 10), track(b, TrackStatus::kTentative, 500)});
  w.write(2, {track(a, TrackStatus::kTentative, 12)});  // b died tentative
  EXPECT_EQ(w.rows(), 0u) << "nothing before confirmation";
  w.write(3, {track(a, TrackStatus::kConfirmed, 14)});
  EXPECT_EQ(w.id_of(track(a, TrackStatus::kConfirmed, 0)), 1);
  EXPECT_EQ(w.id_of(track(b, TrackStatus::kConfirmed, 0)), 0);
  w.write(4, {track(a, TrackStatus::kLost, 0, false)});
  w.write(5, {track(a, TrackStatus::kLost, 0, false)});
  w.write(6, {track(a, TrackStatus::kConfirmed, 26)});  // 2 frames missed: filled
  for (int f = 7; f <= 10; ++f) w.write(f, {track(a, TrackStatus::kLost, 0, false)});
  w.write(11, {track(a, TrackStatus::kConfirmed, 40)});  // 4 frames missed: left empty
  const auto r = rows(out.str());
  ASSERT_EQ(r.size(), 7u);
  const std::vector<double> frames = {1, 2, 3, 4, 5, 6, 11};
  for (std::size_t i = 0; i < r.size(); ++i) {
    EXPECT_EQ(r[i][0], frames[i]);
    EXPECT_EQ(r[i][1], 1) << "one small id";
  }
  EXPECT_NEAR(r[3][2], 18, 1e-9) << "a third of the way from 14 to 26";
  EXPECT_NEAR(r[4][2], 22, 1e-9);
  EXPECT_EQ(w.filled_rows(), 2u);
  EXPECT_EQ(w.rows(), 7u);
  EXPECT_EQ(w.tracks_written(), 1u);
}

TEST(MotWriter, TheClassFilterAndNoFilling) {
  std::ostringstream out;
  MotWriter w(&out, 0);
  auto keep_left = [](const Track& t) { return t.box.left < 100; };
  w.write(1, {track(1, TrackStatus::kConfirmed, 10), track(2, TrackStatus::kConfirmed, 300)}, keep_left);
  w.write(2, {track(1, TrackStatus::kLost, 0, false)}, keep_left);
  w.write(3, {track(1, TrackStatus::kConfirmed, 30)}, keep_left);
  const auto r = rows(out.str());
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0][0], 1);
  EXPECT_EQ(r[1][0], 3) << "max gap 0: no filling";
  EXPECT_EQ(w.id_of(track(2, TrackStatus::kConfirmed, 0)), 0) << "filtered out: never given an id";
}

}  // namespace
}  // namespace livemap::edge
