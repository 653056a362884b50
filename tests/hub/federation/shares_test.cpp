// hub/federation shares: the city's fitted model parameters travel to a district by segment id
// and land on the district's own topology (its share's indices), the rest of the city left out.
#include <gtest/gtest.h>

#include "hub/federation/shares.hpp"
#include "tests/support/grid.hpp"

namespace livemap::hub::federation {
namespace {

TEST(Shares, ACityFitLandsOnADistrictsTopologyByIdAndOnlyForItsShare) {
  auto city = RoadGraph::parse_geojson(test::grid_geojson(300, 2), "grid");
  ASSERT_TRUE(city) << city.error().message;
  auto share = city->district_graph("d1");
  ASSERT_TRUE(share) << share.error().message;
  const auto city_topo = infer::RoadTopology::from_graph(*city);
  const auto share_topo = infer::RoadTopology::from_graph(*share);
  ASSERT_LT(share_topo.size(), city_topo.size());

  // A fit with a profile and a split on every segment of the city, each telling its id apart.
  infer::RoadModelParams fit;
  fit.flow_rw_sd_vph_per_sqrt_h = 123.5;
  fit.speed_sd_mps_per_sqrt_km = 0.75;
  for (int s = 0; s < city_topo.size(); ++s) {
    infer::Profile p;
    for (int b = 0; b < infer::kProfileBins; ++b) {
      p.mean[static_cast<std::size_t>(b)] = 1000.0 * s + b;
      p.sd[static_cast<std::size_t>(b)] = 0.5 * s + 1;
      p.n[static_cast<std::size_t>(b)] = b % 3;
    }
    fit.flow_profile[s] = p;
    fit.split[s] = 1.0 / (s + 2);
  }
  const auto record = params_record("d1", UtcTime::from_ms(1'700'000'000'000), fit, city_topo,
                                    [&](const std::string& id) { return share->find(id) != nullptr; });
  EXPECT_EQ(record.district_id, "d1");
  EXPECT_EQ(record.flow_profile.size(), static_cast<std::size_t>(share_topo.size()));
  EXPECT_TRUE(record.speed_profile.empty());

  const infer::RoadModelParams back = params_of(record, share_topo);
  EXPECT_DOUBLE_EQ(back.flow_rw_sd_vph_per_sqrt_h, 123.5);
  EXPECT_DOUBLE_EQ(back.speed_sd_mps_per_sqrt_km, 0.75);
  ASSERT_EQ(back.flow_profile.size(), static_cast<std::size_t>(share_topo.size()));
  for (int s = 0; s < share_topo.size(); ++s) {
    const int c = city_topo.find(share_topo.ids[static_cast<std::size_t>(s)]);
    ASSERT_GE(c, 0);
    const infer::Profile& p = back.flow_profile.at(s);
    EXPECT_DOUBLE_EQ(p.mean[7], 1000.0 * c + 7) << share_topo.ids[static_cast<std::size_t>(s)];
    EXPECT_DOUBLE_EQ(p.sd[7], 0.5 * c + 1);
    EXPECT_EQ(p.n[7], 1);
    EXPECT_DOUBLE_EQ(back.split.at(s), 1.0 / (c + 2));
  }
}

}  // namespace
}  // namespace livemap::hub::federation
