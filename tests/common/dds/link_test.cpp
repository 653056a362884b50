// EdgeLink and HubLink over real Cyclone DDS on loopback, in one process.
#include <mutex>

#include <gtest/gtest.h>

#include "common/dds/link.hpp"
#include "tests/support/support.hpp"

namespace livemap::dds {
namespace {

class RecordingSink final : public RecordSink {
 public:
  void on_record(const EdgeHealth& r) override { std::lock_guard l(mu); health.push_back(r); }
  void on_record(const ObjectState& r) override { std::lock_guard l(mu); objects.push_back(r); }
  void on_record(const SegmentObservation& r) override { std::lock_guard l(mu); segments.push_back(r); }
  void on_record(const SkyObservation& r) override { std::lock_guard l(mu); sky.push_back(r); }
  void on_record(const MovableObjectEvent& r) override { std::lock_guard l(mu); movable.push_back(r); }
  void on_record(const CameraInfo& r) override { std::lock_guard l(mu); info.push_back(r); }
  void on_malformed(std::string_view, const SampleOrigin&, const Error&) override { std::lock_guard l(mu); ++malformed; }
  void on_impersonation(std::string_view, const SampleOrigin& o, std::string_view partition) override {
    std::lock_guard l(mu);
    impersonations.emplace_back(o.camera_id, std::string(partition));
  }
  template <class F>
  auto with(F f) { std::lock_guard l(mu); return f(*this); }

  std::mutex mu;
  std::vector<EdgeHealth> health;
  std::vector<ObjectState> objects;
  std::vector<SegmentObservation> segments;
  std::vector<SkyObservation> sky;
  std::vector<MovableObjectEvent> movable;
  std::vector<CameraInfo> info;
  int malformed = 0;
  std::vector<std::pair<std::string, std::string>> impersonations;  // claimed camera, sender's partition
};

LinkOptions options() {
  return {test::unique_domain_id(), test::source_dir() / "config/dds/loopback.xml"};
}

TEST(Link, AnEdgeSpeaksOnlyAsItsOwnCamera) {
  // An edge's writers are in its camera's partition; a record it sends for another camera
  // reaches the hub as an impersonation, not as that camera's record.
  const LinkOptions opts = options();
  RecordingSink sink;
  auto hub = HubLink::open(opts, sink);
  ASSERT_TRUE(hub) << hub.error().message;
  ASSERT_TRUE((*hub)->start());
  auto edge = EdgeLink::open(opts, "cam-a", [](const HubAck&) {});
  ASSERT_TRUE(edge) << edge.error().message;
  ASSERT_TRUE((*edge)->start());
  ASSERT_TRUE(test::eventually([&] { return (*edge)->hub_connected(); }, std::chrono::seconds(10)));
  const auto t = UtcTime::from_ms(1'700'000'000'000);
  ASSERT_TRUE((*edge)->publish(SegmentObservation{.camera_id = "cam-b", .segment_id = "s1", .window_start = t, .seq = 1,
                                                  .window = std::chrono::seconds(1), .count = 3}));
  ASSERT_TRUE((*edge)->publish(SegmentObservation{.camera_id = "cam-a", .segment_id = "s1", .window_start = t, .seq = 2,
                                                  .window = std::chrono::seconds(1), .count = 3}));
  ASSERT_TRUE(test::eventually([&] { return sink.with([](auto& s) { return s.segments.size() == 1 && s.impersonations.size() == 1; }); },
                               std::chrono::seconds(10)));
  sink.with([](auto& s) {
    EXPECT_EQ(s.segments[0].camera_id, "cam-a");
    EXPECT_EQ(s.impersonations[0].first, "cam-b");
    EXPECT_EQ(s.impersonations[0].second, "cam/cam-a");
    return 0;
  });
}

TEST(Link, EveryEdgeTopicReachesTheHubAndAcksComeBack) {
  const LinkOptions opts = options();
  RecordingSink sink;
  auto hub = HubLink::open(opts, sink);
  ASSERT_TRUE(hub) << hub.error().message;
  ASSERT_TRUE((*hub)->start());

  std::mutex ack_mu;
  std::vector<HubAck> acks;
  auto edge = EdgeLink::open(opts, "cam-a", [&](const HubAck& a) { std::lock_guard l(ack_mu); acks.push_back(a); });
  ASSERT_TRUE(edge) << edge.error().message;
  ASSERT_TRUE((*edge)->start());
  ASSERT_TRUE(test::eventually([&] { return (*edge)->hub_connected(); }, std::chrono::seconds(10)))
      << "the hub's readers were never matched";

  const auto t = UtcTime::from_ms(1'700'000'000'000);
  ASSERT_TRUE((*edge)->publish(EdgeHealth{.camera_id = "cam-a", .t_sent = t, .state = EdgeState::kRunning, .fps = 7}));
  for (uint64_t seq = 1; seq <= 100; ++seq) {
    ASSERT_TRUE((*edge)->publish(SegmentObservation{.camera_id = "cam-a", .segment_id = "s1",
                                                    .window_start = t + std::chrono::seconds(static_cast<int64_t>(seq)),
                                                    .seq = seq, .window = std::chrono::seconds(1), .count = 3}));
  }
  ASSERT_TRUE((*edge)->publish(SkyObservation{.camera_id = "cam-a", .window_start = t, .seq = 101,
                                              .samples = {{{1, 2}, 0.5}}}));
  ASSERT_TRUE((*edge)->publish(MovableObjectEvent{.camera_id = "cam-a", .object_id = 9, .seq = 102}));

  ASSERT_TRUE(test::eventually([&] { return sink.with([](auto& s) { return s.segments.size() == 100 && s.health.size() == 1 &&
                                                                    s.sky.size() == 1 && s.movable.size() == 1; }); },
                               std::chrono::seconds(10)));
  sink.with([](auto& s) {
    for (std::size_t i = 0; i < s.segments.size(); ++i) EXPECT_EQ(s.segments[i].seq, i + 1) << "reliable, in order";
    EXPECT_DOUBLE_EQ(s.health[0].fps, 7.0);
    EXPECT_EQ(s.malformed, 0);
    return 0;
  });

  // Acks for another camera are not delivered to this edge.
  ASSERT_TRUE((*hub)->publish_ack(HubAck{.camera_id = "cam-b", .acked_seq = 5, .t_ack = t, .hub_id = "h"}));
  ASSERT_TRUE((*hub)->publish_ack(HubAck{.camera_id = "cam-a", .acked_seq = 102, .t_ack = t, .hub_id = "h"}));
  ASSERT_TRUE(test::eventually([&] { std::lock_guard l(ack_mu); return !acks.empty(); }, std::chrono::seconds(10)));
  std::lock_guard l(ack_mu);
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].acked_seq, 102u);
  EXPECT_EQ(acks[0].hub_id, "h");
}

TEST(Link, LateHubStillGetsTheLastHeartbeat) {
  // EdgeHealth is transient-local: a hub that starts after the edge sees its latest state.
  const LinkOptions opts = options();
  auto edge = EdgeLink::open(opts, "cam-late", [](const HubAck&) {});
  ASSERT_TRUE(edge);
  ASSERT_TRUE((*edge)->start());
  ASSERT_TRUE((*edge)->publish(EdgeHealth{.camera_id = "cam-late", .t_sent = UtcTime::from_ms(1), .fps = 1}));
  ASSERT_TRUE((*edge)->publish(EdgeHealth{.camera_id = "cam-late", .t_sent = UtcTime::from_ms(2), .fps = 2}));
  RecordingSink sink;
  auto hub = HubLink::open(opts, sink);
  ASSERT_TRUE(hub);
  ASSERT_TRUE((*hub)->start());
  ASSERT_TRUE(test::eventually([&] { return sink.with([](auto& s) { return !s.health.empty(); }); }, std::chrono::seconds(10)));
  sink.with([](auto& s) {
    EXPECT_EQ(s.health.size(), 1u) << "keep-last 1";
    EXPECT_DOUBLE_EQ(s.health.back().fps, 2.0);
    return 0;
  });
}

TEST(Link, ALateHubGetsTheCamerasLatestGeometry) {
  // CameraInfo is sent once at start and when it changes: transient-local, so a hub that
  // starts later still learns where every camera looks.
  const LinkOptions opts = options();
  auto edge = EdgeLink::open(opts, "cam-geo", [](const HubAck&) {});
  ASSERT_TRUE(edge) << edge.error().message;
  ASSERT_TRUE((*edge)->start());
  CameraInfo info{.camera_id = "cam-geo", .t_sent = UtcTime::from_ms(1), .pose = CameraPose{.yaw_deg = 90, .pitch_deg = -20},
                  .hfov_deg = 60, .vfov_deg = 40, .width_px = 640, .height_px = 480, .fps = 5, .geometry_hash = 1,
                  .coverage_in_site_m = {{0, 0}, {10, 0}, {10, 10}}};
  ASSERT_TRUE((*edge)->publish(info));
  info.fps = 7.5;  // the source turned out to run faster
  info.t_sent = UtcTime::from_ms(2);
  ASSERT_TRUE((*edge)->publish(info));
  RecordingSink sink;
  auto hub = HubLink::open(opts, sink);
  ASSERT_TRUE(hub);
  ASSERT_TRUE((*hub)->start());
  ASSERT_TRUE(test::eventually([&] { return sink.with([](auto& s) { return !s.info.empty(); }); }, std::chrono::seconds(10)));
  sink.with([](auto& s) {
    EXPECT_EQ(s.info.size(), 1u) << "keep-last 1";
    EXPECT_DOUBLE_EQ(s.info.back().fps, 7.5);
    EXPECT_EQ(s.info.back().coverage_in_site_m.size(), 3u);
    EXPECT_DOUBLE_EQ(s.info.back().pose->yaw_deg, 90);
    return 0;
  });
}

TEST(Link, ABadConfigFileIsAClearError) {
  auto edge = EdgeLink::open({test::unique_domain_id(), "/nonexistent/dds.xml"}, "c", [](const HubAck&) {});
  ASSERT_FALSE(edge);
  EXPECT_NE(edge.error().message.find("/nonexistent/dds.xml"), std::string::npos);
  test::TempDir dir;
  test::write_file(dir / "bad.xml", "<CycloneDDS><Domain><General><NoSuchSetting>1</NoSuchSetting></General></Domain></CycloneDDS>");
  auto edge2 = EdgeLink::open({test::unique_domain_id(), dir / "bad.xml"}, "c", [](const HubAck&) {});
  ASSERT_FALSE(edge2);
  EXPECT_NE(edge2.error().message.find("creating DDS domain"), std::string::npos) << edge2.error().message;
}

}  // namespace
}  // namespace livemap::dds
