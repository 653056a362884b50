#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "edge/app/track_id_rotation.hpp"

namespace livemap::edge {
namespace {

TEST(TrackIdRotation, AnIdLivesAtMostMaxAgeAndNoTwoLiveTracksShareOne) {
  uint64_t next = 100;
  TrackIdRotation ids(60, [&] { return next++; });
  const uint64_t a0 = ids.wire_id(1, 0.0);
  const uint64_t b0 = ids.wire_id(2, 10.0);
  EXPECT_NE(a0, b0);
  EXPECT_NE(a0, 1u) << "the tracker's id never goes on the wire";
  EXPECT_EQ(ids.wire_id(1, 59.9), a0);
  const uint64_t a1 = ids.wire_id(1, 60.0);
  EXPECT_NE(a1, a0) << "60 s old: a new id";
  EXPECT_EQ(ids.wire_id(1, 119.9), a1);
  EXPECT_EQ(ids.wire_id(2, 69.9), b0);
  EXPECT_NE(ids.wire_id(2, 70.0), b0);
  EXPECT_EQ(ids.rotations(), 2u);
  ids.retain({2});
  EXPECT_EQ(ids.size(), 1u) << "ended tracks are forgotten";
  EXPECT_NE(ids.wire_id(1, 120.0), a1) << "a track id the tracker reuses gets a new wire id";
}

TEST(TrackIdRotation, ACollidingOrZeroRandomIdIsDrawnAgain) {
  std::vector<uint64_t> draws = {0, 7, 7, 9};
  std::size_t k = 0;
  TrackIdRotation ids(60, [&] { return draws[k++]; });
  EXPECT_EQ(ids.wire_id(1, 0), 7u);
  EXPECT_EQ(ids.wire_id(2, 0), 9u) << "7 is in use";
  EXPECT_EQ(k, 4u);
}

TEST(TrackIdRotation, KernelIdsDiffer) {
  TrackIdRotation ids(60);
  std::set<uint64_t> seen;
  for (uint64_t t = 0; t < 1000; ++t) seen.insert(ids.wire_id(t, 0));
  EXPECT_EQ(seen.size(), 1000u);
}

}  // namespace
}  // namespace livemap::edge
