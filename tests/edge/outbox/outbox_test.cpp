#include <unistd.h>

#include <atomic>
#include <mutex>

#include <gtest/gtest.h>

#include "edge/outbox/outbox.hpp"
#include "edge/outbox/sender.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

SegmentObservation obs(const std::string& segment, double flow) {
  SegmentObservation o;
  o.segment_id = segment;
  o.window_start = UtcTime::from_ms(1'700'000'000'000);
  o.window = std::chrono::seconds(60);
  o.count = 12;
  o.counts_by_class[static_cast<int>(ObjectClass::kCar)] = 10;
  o.counts_by_class[static_cast<int>(ObjectClass::kBus)] = 2;
  o.flow_vph = flow;
  o.speed_mean_mps = 11.5;
  o.speed_sd_mps = 2.25;
  o.density_vpkm = 31.0;
  o.occupancy = 0.2;
  o.samples = 9;
  return o;
}

// Most tests read seqs from 1; the clock start has its own tests.
const OutboxLimits kFromOne{.start_from_clock = false};

std::vector<ReliableRecord> batch(int n) {
  std::vector<ReliableRecord> v;
  for (int i = 0; i < n; ++i) v.emplace_back(obs("seg-" + std::to_string(i), 100.0 + i));
  return v;
}

TEST(Outbox, SequenceNumbersAreConsecutiveDurableAndNeverReused) {
  test::TempDir dir;
  FakeClock clock;
  {
    auto o = Outbox::open(dir / "out/cam.sqlite3", "cam-a", kFromOne, clock);
    ASSERT_TRUE(o) << o.error().message;
    auto b = batch(3);
    ASSERT_TRUE((*o)->append(b));
    EXPECT_EQ(seq_of(b[0]), 1u);
    EXPECT_EQ(seq_of(b[2]), 3u);
    EXPECT_EQ(std::get<SegmentObservation>(b[1]).camera_id, "cam-a");
    ASSERT_TRUE((*o)->ack(3));
    EXPECT_EQ((*o)->stats().depth, 0u);
    EXPECT_EQ((*o)->stats().floor_seq, 4u);
  }
  auto o = Outbox::open(dir / "out/cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  EXPECT_EQ((*o)->stats().last_seq, 3u);
  EXPECT_EQ((*o)->stats().acked_seq, 3u);
  ReliableRecord r = obs("x", 1);
  ASSERT_TRUE((*o)->append(r));
  EXPECT_EQ(seq_of(r), 4u) << "a seq is never reused after everything was acknowledged";
}

TEST(Outbox, AReplacementUnitContinuesAfterItsPredecessorsSequence) {
  test::TempDir dir;
  FakeClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  ASSERT_TRUE((*o)->continue_after(1'797'000'000'000'000));
  EXPECT_EQ((*o)->stats().floor_seq, 1'797'000'000'000'001u);
  ReliableRecord r = obs("x", 1);
  ASSERT_TRUE((*o)->append(r));
  EXPECT_EQ(seq_of(r), 1'797'000'000'000'001u);
  ASSERT_TRUE((*o)->continue_after(5));
  ReliableRecord r2 = obs("y", 1);
  ASSERT_TRUE((*o)->append(r2));
  EXPECT_EQ(seq_of(r2), 1'797'000'000'000'002u) << "never back";
  o->reset();
  auto again = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(again);
  EXPECT_EQ((*again)->stats().last_seq, 1'797'000'000'000'002u) << "durable";
}

TEST(Outbox, RowsRoundTripAndSurviveReopenUntilAcked) {
  test::TempDir dir;
  FakeClock clock;
  {
    auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
    ASSERT_TRUE(o);
    std::vector<ReliableRecord> v = batch(2);
    SkyObservation sky;
    sky.window_start = UtcTime::from_ms(1'700'000'100'000);
    sky.window = std::chrono::seconds(30);
    sky.cloud_fraction = 0.625;
    sky.cloud_velocity_mps = {3.5, -1.25};
    sky.samples = {{{10, 20}, 0.5}, {{-5, 7}, 0.75}};
    v.emplace_back(sky);
    MovableObjectEvent ev;
    ev.object_id = 0xfeedfacecafebeefULL;
    ev.kind = MovableEventKind::kRemoved;
    ev.object_class = ObjectClass::kCar;
    ev.footprint_in_site_m = {{1, 2}, {3, 4}, {5, 6}};
    v.emplace_back(ev);
    ASSERT_TRUE((*o)->append(v));
    ASSERT_TRUE((*o)->ack(1));
  }
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  auto rows = (*o)->read_after(0, 100);
  ASSERT_TRUE(rows) << rows.error().message;
  ASSERT_EQ(rows->size(), 3u);
  const auto& s = std::get<SegmentObservation>((*rows)[0]);
  EXPECT_EQ(s.seq, 2u);
  EXPECT_EQ(s.segment_id, "seg-1");
  EXPECT_EQ(s.counts_by_class[static_cast<int>(ObjectClass::kBus)], 2u);
  EXPECT_DOUBLE_EQ(s.flow_vph, 101.0);
  EXPECT_EQ(s.window, std::chrono::seconds(60));
  const auto& k = std::get<SkyObservation>((*rows)[1]);
  EXPECT_DOUBLE_EQ(k.cloud_fraction, 0.625);
  ASSERT_EQ(k.samples.size(), 2u);
  EXPECT_DOUBLE_EQ(k.samples[1].density, 0.75);
  const auto& e = std::get<MovableObjectEvent>((*rows)[2]);
  EXPECT_EQ(e.object_id, 0xfeedfacecafebeefULL);
  EXPECT_EQ(e.kind, MovableEventKind::kRemoved);
  ASSERT_EQ(e.footprint_in_site_m.size(), 3u);
  EXPECT_DOUBLE_EQ(e.footprint_in_site_m[2].y, 6);
  auto after3 = (*o)->read_after(3, 100);
  ASSERT_TRUE(after3);
  EXPECT_EQ(after3->size(), 1u);
}

TEST(Outbox, AWipedOutboxStartsPastEverySeqItsPredecessorUsed) {
  test::TempDir dir;
  FakeClock clock;
  uint64_t last_before = 0;
  {
    auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock);
    ASSERT_TRUE(o) << o.error().message;
    auto b = batch(500);
    ASSERT_TRUE((*o)->append(b));
    EXPECT_EQ(seq_of(b[0]), static_cast<uint64_t>(clock.utc_now().ms()) * 1000 + 1) << "the clock start";
    EXPECT_EQ((*o)->stats().first_seq, seq_of(b[0]));
    last_before = seq_of(b.back());
  }
  // The operator wipes the outbox directory; the same camera starts again a second later.
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(dir.path() / (std::string("cam.sqlite3") + suffix));
  clock.advance(std::chrono::seconds(1));
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock);
  ASSERT_TRUE(o) << o.error().message;
  ReliableRecord r = obs("x", 1);
  ASSERT_TRUE((*o)->append(r));
  EXPECT_GT(seq_of(r), last_before) << "no seq of the wiped outbox is handed out again";
}

TEST(Outbox, ANewOutboxRefusesAClockThatCannotBeRight) {
  test::TempDir dir;
  FakeClock clock(UtcTime::from_ms(86'400'000));  // 1970-01-02: no RTC, not yet synchronised
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock);
  ASSERT_FALSE(o);
  EXPECT_NE(o.error().message.find("until the clock is synchronised"), std::string::npos) << o.error().message;
  // An existing outbox continues its own sequence whatever the clock says.
  FakeClock good;
  ASSERT_TRUE(Outbox::open(dir / "old.sqlite3", "cam-a", {}, good));
  EXPECT_TRUE(Outbox::open(dir / "old.sqlite3", "cam-a", {}, clock));
}

TEST(Outbox, IsLockedByTheProcessThatHoldsIt) {
  test::TempDir dir;
  FakeClock clock;
  auto first = Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock);
  ASSERT_TRUE(first) << first.error().message;
  auto second = Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock);
  ASSERT_FALSE(second) << "two writers would hand out the same seqs";
  EXPECT_NE(second.error().message.find("is in use by another process (pid " + std::to_string(::getpid()) + ")"), std::string::npos)
      << second.error().message;
  first->reset();
  EXPECT_TRUE(Outbox::open(dir / "cam.sqlite3", "cam-a", {}, clock)) << "released when the outbox closes";
}

TEST(Outbox, RefusesAnotherCamerasFile) {
  test::TempDir dir;
  FakeClock clock;
  ASSERT_TRUE(Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock));
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-b", kFromOne, clock);
  ASSERT_FALSE(o);
  EXPECT_NE(o.error().message.find("belongs to camera \"cam-a\""), std::string::npos) << o.error().message;
}

TEST(Outbox, AcksOnlyMoveForward) {
  test::TempDir dir;
  FakeClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  auto b = batch(10);
  ASSERT_TRUE((*o)->append(b));
  ASSERT_TRUE((*o)->ack(6));
  ASSERT_TRUE((*o)->ack(2));  // a stale ack (an older hub sample) changes nothing
  EXPECT_EQ((*o)->stats().acked_seq, 6u);
  EXPECT_EQ((*o)->stats().depth, 4u);
  ASSERT_TRUE((*o)->ack(1000));  // never past what exists
  EXPECT_EQ((*o)->stats().acked_seq, 10u);
  EXPECT_EQ((*o)->stats().depth, 0u);
}

TEST(Outbox, FullOutboxDropsTheOldestAndMovesTheFloor) {
  test::TempDir dir;
  FakeClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", {.max_records = 100, .start_from_clock = false}, clock);
  ASSERT_TRUE(o);
  auto b = batch(250);
  ASSERT_TRUE((*o)->append(b));
  const OutboxStats s = (*o)->stats();
  EXPECT_EQ(s.depth, 100u);
  EXPECT_EQ(s.dropped, 150u);
  EXPECT_EQ(s.floor_seq, 151u);
  auto rows = (*o)->read_after(0, 1000);
  ASSERT_TRUE(rows);
  ASSERT_EQ(rows->size(), 100u);
  EXPECT_EQ(seq_of(rows->front()), 151u);
  EXPECT_EQ(seq_of(rows->back()), 250u);
}

TEST(Outbox, OldRowsAreDroppedByAge) {
  test::TempDir dir;
  FakeClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", {.max_age = std::chrono::hours(1), .start_from_clock = false}, clock);
  ASSERT_TRUE(o);
  auto old = batch(5);
  ASSERT_TRUE((*o)->append(old));
  clock.advance(std::chrono::minutes(61));
  auto fresh = batch(2);
  ASSERT_TRUE((*o)->append(fresh));
  EXPECT_EQ((*o)->stats().depth, 2u);
  EXPECT_EQ((*o)->stats().dropped, 5u);
  EXPECT_EQ((*o)->stats().floor_seq, 6u);
}

// A publisher standing in for the DDS link: records what it is given, can be disconnected.
class FakeLink final : public RecordPublisher {
 public:
  Status publish(const EdgeHealth&) override { return ok(); }
  Status publish(const ObjectState&) override { return ok(); }
  Status publish(const SegmentObservation& r) override { return record(r.seq); }
  Status publish(const SkyObservation& r) override { return record(r.seq); }
  Status publish(const MovableObjectEvent& r) override { return record(r.seq); }
  Status publish(const CameraInfo&) override { return ok(); }
  bool hub_connected() const override { return connected; }
  Status record(uint64_t seq) {
    if (!connected) return make_error(ErrorCode::kUnavailable, "no hub");
    std::lock_guard l(mu);
    seqs.push_back(seq);
    return ok();
  }
  std::vector<uint64_t> taken() {
    std::lock_guard l(mu);
    auto out = seqs;
    seqs.clear();
    return out;
  }
  std::atomic<bool> connected{false};
  std::mutex mu;
  std::vector<uint64_t> seqs;
};

std::vector<uint64_t> range(uint64_t a, uint64_t b) {
  std::vector<uint64_t> v;
  for (uint64_t i = a; i <= b; ++i) v.push_back(i);
  return v;
}

TEST(OutboxSender, SendsInOrderOnlyToAHubAndReplaysUnackedOnReconnect) {
  test::TempDir dir;
  SystemClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  FakeLink link;
  OutboxSender sender(**o, link, clock, {.batch = 7, .resend_after = std::chrono::hours(1), .idle_poll = std::chrono::milliseconds(10)});
  sender.start();
  auto b = batch(20);
  ASSERT_TRUE(sender.submit(b));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(link.taken().empty()) << "nothing is published while no hub listens";

  link.connected = true;
  std::vector<uint64_t> got;
  ASSERT_TRUE(test::eventually([&] { auto t = link.taken(); got.insert(got.end(), t.begin(), t.end()); return got.size() >= 20; },
                               std::chrono::seconds(5), std::chrono::milliseconds(5)));
  EXPECT_EQ(got, range(1, 20));

  sender.on_ack(HubAck{.camera_id = "cam-a", .acked_seq = 12});
  EXPECT_EQ((*o)->stats().depth, 8u);
  // The hub goes away and comes back: everything after the ack is sent again, in order.
  link.connected = false;
  std::this_thread::sleep_for(std::chrono::milliseconds(60));
  link.connected = true;
  got.clear();
  ASSERT_TRUE(test::eventually([&] { auto t = link.taken(); got.insert(got.end(), t.begin(), t.end()); return got.size() >= 8; },
                               std::chrono::seconds(5), std::chrono::milliseconds(5)));
  EXPECT_EQ(got, range(13, 20));
  EXPECT_GE(sender.replays(), 1u);
  sender.stop();
}

TEST(OutboxSender, ResendsWhenAcksStall) {
  test::TempDir dir;
  SystemClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  FakeLink link;
  link.connected = true;
  OutboxSender sender(**o, link, clock, {.resend_after = std::chrono::milliseconds(200), .idle_poll = std::chrono::milliseconds(10)});
  sender.start();
  auto b = batch(5);
  ASSERT_TRUE(sender.submit(b));
  std::vector<uint64_t> got;
  // Sent once, then (no ack) again after resend_after.
  ASSERT_TRUE(test::eventually([&] { auto t = link.taken(); got.insert(got.end(), t.begin(), t.end()); return got.size() >= 10; },
                               std::chrono::seconds(5), std::chrono::milliseconds(5)));
  EXPECT_EQ(std::vector<uint64_t>(got.begin(), got.begin() + 10),
            (std::vector<uint64_t>{1, 2, 3, 4, 5, 1, 2, 3, 4, 5}));
  sender.on_ack(HubAck{.camera_id = "cam-a", .acked_seq = 5});
  link.taken();
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_TRUE(link.taken().empty()) << "nothing is resent once acknowledged";
  sender.stop();
}

TEST(OutboxSender, RefusesAcksNoRealHubWouldSend) {
  test::TempDir dir;
  SystemClock clock;
  auto o = Outbox::open(dir / "cam.sqlite3", "cam-a", kFromOne, clock);
  ASSERT_TRUE(o);
  FakeLink link;
  OutboxSender sender(**o, link, clock, {.resend_after = std::chrono::hours(1), .idle_poll = std::chrono::milliseconds(10), .hub_id = "hub-1"});
  sender.start();
  auto b = batch(50);
  ASSERT_TRUE(sender.submit(b));
  // No hub listens yet: a forged ack covering the unsent records deletes nothing.
  sender.on_ack(HubAck{.camera_id = "cam-a", .acked_seq = 50, .hub_id = "hub-1"});
  EXPECT_EQ((*o)->stats().depth, 50u) << "an ack past everything sent is refused";
  link.connected = true;
  std::vector<uint64_t> got;
  ASSERT_TRUE(test::eventually([&] { auto t = link.taken(); got.insert(got.end(), t.begin(), t.end()); return got.size() >= 50; },
                               std::chrono::seconds(5), std::chrono::milliseconds(5)));
  // Another participant claiming to be a hub.
  sender.on_ack(HubAck{.camera_id = "cam-a", .acked_seq = 50, .hub_id = "impostor"});
  EXPECT_EQ((*o)->stats().depth, 50u) << "an ack from another hub id is refused";
  EXPECT_EQ(sender.acks_refused(), 2u);
  sender.on_ack(HubAck{.camera_id = "cam-a", .acked_seq = 50, .hub_id = "hub-1"});
  EXPECT_EQ((*o)->stats().depth, 0u) << "the real hub's ack of what was sent";
  sender.stop();
}

}  // namespace
}  // namespace livemap::edge
