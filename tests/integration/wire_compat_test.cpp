// The ObjectState of this version (with the position's uncertainty appended) against a peer
// of the previous version, both ways, as separate processes over loopback DDS: what an old
// edge sends reaches this hub's link without an uncertainty; what this edge sends reaches an
// old hub's reader, which ignores the appended fields.
#include <csignal>
#include <mutex>
#include <sstream>

#include <gtest/gtest.h>

#include "common/dds/link.hpp"
#include "tests/support/support.hpp"

namespace livemap::dds {
namespace {

using namespace std::chrono_literals;

class ObjectSink final : public RecordSink {
 public:
  void on_record(const EdgeHealth&) override {}
  void on_record(const ObjectState& r) override { std::lock_guard l(mu); objects.push_back(r); }
  void on_record(const SegmentObservation& r) override { std::lock_guard l(mu); segments.push_back(r); }
  void on_record(const SkyObservation&) override {}
  void on_record(const MovableObjectEvent&) override {}
  void on_record(const CameraInfo&) override {}
  void on_malformed(std::string_view, const SampleOrigin&, const Error& e) override { std::lock_guard l(mu); malformed.push_back(e.message); }
  void on_impersonation(std::string_view, const SampleOrigin&, std::string_view) override {}
  std::mutex mu;
  std::vector<ObjectState> objects;
  std::vector<SegmentObservation> segments;
  std::vector<std::string> malformed;
};

const std::filesystem::path kPeer = test::bin_dir() / "livemap-test-v1-peer";

// This version's hub link on a fresh domain, receiving from the old peer run as `mode`.
class OldEdge : public ::testing::Test {
 protected:
  void run_peer(const std::string& mode, const std::string& count) {
    hub_ = HubLink::open({domain_, test::source_dir() / "config/dds/loopback.xml"}, sink_);
    ASSERT_TRUE(hub_) << hub_.error().message;
    ASSERT_TRUE((*hub_)->start());
    peer_ = std::make_unique<test::Process>(kPeer, std::vector<std::string>{mode, std::to_string(domain_), "old-cam", count}, dir_ / "peer.log");
  }
  std::string peer_log() const { return test::read_file(dir_ / "peer.log"); }

  const int domain_ = test::unique_domain_id();
  ObjectSink sink_;
  Result<std::unique_ptr<HubLink>> hub_ = make_error(ErrorCode::kInternal, "not opened");
  test::TempDir dir_;
  std::unique_ptr<test::Process> peer_;
};

TEST_F(OldEdge, ItsObjectsReachThisHubWithoutUncertainty) {
  run_peer("write", "100");
  ObjectSink& sink = sink_;
  ASSERT_TRUE(test::eventually([&] { std::lock_guard l(sink.mu); return sink.objects.size() >= 5; }, 20s)) << peer_log();
  std::lock_guard l(sink.mu);
  EXPECT_TRUE(sink.malformed.empty()) << sink.malformed.front();
  for (const ObjectState& o : sink.objects) {
    EXPECT_EQ(o.camera_id, "old-cam");
    EXPECT_EQ(o.object_class, ObjectClass::kPerson);
    EXPECT_DOUBLE_EQ(o.position_in_site_m.y, 2.0);
    EXPECT_GE(o.position_in_site_m.x, 1.0);
    EXPECT_FALSE(o.position_sd) << "the old type has no uncertainty; it reads as unknown";
    EXPECT_DOUBLE_EQ(o.fix_gap_s, 0.0) << "nor gaps: its tracks read as detected throughout";
  }
}

TEST_F(OldEdge, ItsSegmentWindowsReachThisHubWithTheirTimeUnknown) {
  run_peer("segments", "20");
  ObjectSink& sink = sink_;
  ASSERT_TRUE(test::eventually([&] { std::lock_guard l(sink.mu); return sink.segments.size() >= 20; }, 20s)) << peer_log();
  std::lock_guard l(sink.mu);
  EXPECT_TRUE(sink.malformed.empty()) << sink.malformed.front();
  for (std::size_t i = 0; i < sink.segments.size(); ++i) {
    const SegmentObservation& o = sink.segments[i];
    EXPECT_EQ(o.seq, i + 1) << "reliable, in order";
    EXPECT_EQ(o.count, 4u);
    EXPECT_EQ(o.samples, 4u);
    EXPECT_DOUBLE_EQ(o.time_spent_s, 0) << "the old type has no object-seconds; it reads as unknown";
  }
}

TEST(WireCompat, ThisEdgesObjectsReachAnOldHub) {
  const int domain = test::unique_domain_id();
  test::TempDir dir;
  test::Process peer(kPeer, {"read", std::to_string(domain), "new-cam", "15"}, dir / "peer.log");
  auto edge = EdgeLink::open({domain, test::source_dir() / "config/dds/loopback.xml"}, "new-cam", [](const HubAck&) {});
  ASSERT_TRUE(edge) << edge.error().message;
  ASSERT_TRUE((*edge)->start());
  // Live objects are best effort: written until the old reader has taken some.
  ObjectState o{.camera_id = "new-cam", .track_id = 0xabcdef, .t_capture = SystemClock().utc_now(), .object_class = ObjectClass::kCar,
                .position_in_site_m = {12.345, -6.789, 0}, .length_m = 4.2, .width_m = 1.8, .height_m = 1.5, .confidence = 0.9,
                .position_sd = ErrorEllipse{1.5, 0.3, 45.0}, .fix_gap_s = 0.6};
  ASSERT_TRUE(test::eventually([&] {
    o.t_capture = SystemClock().utc_now();
    EXPECT_TRUE((*edge)->publish(o));
    return test::read_file(dir / "peer.log").find("object new-cam abcdef 12345 -6789") != std::string::npos;
  }, 15s)) << test::read_file(dir / "peer.log");
  (*edge)->stop();
  peer.signal(SIGTERM);
  EXPECT_EQ(peer.wait(10s).value_or(-1), 0);
}

}  // namespace
}  // namespace livemap::dds
