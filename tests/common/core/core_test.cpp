#include <gtest/gtest.h>

#include <spdlog/sinks/ringbuffer_sink.h>

#include "common/core/log.hpp"
#include "common/core/result.hpp"
#include "common/core/time.hpp"

namespace livemap {
namespace {

Result<int> parse_positive(int v) {
  if (v <= 0) return make_error(ErrorCode::kOutOfRange, "not positive");
  return v;
}

TEST(Result, HoldsValueOrError) {
  auto good = parse_positive(3);
  ASSERT_TRUE(good);
  EXPECT_EQ(*good, 3);
  auto bad = parse_positive(-1);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kOutOfRange);
  EXPECT_EQ(bad.error().message, "not positive");
}

TEST(Result, ContextIsPrefixed) {
  Error e = make_error(ErrorCode::kIo, "disk full").with_context("writing x");
  EXPECT_EQ(e.message, "writing x: disk full");
  Status st = ok();
  EXPECT_TRUE(st);
  Status failed = make_error(ErrorCode::kIo, "x");
  EXPECT_FALSE(failed);
}

TEST(UtcTime, MillisecondsRoundTowardMinusInfinity) {
  EXPECT_EQ(UtcTime::from_ns(1'999'999).ms(), 1);
  EXPECT_EQ(UtcTime::from_ns(-1).ms(), -1);
  EXPECT_EQ(UtcTime::from_ns(-1'000'000).ms(), -1);
  EXPECT_EQ(UtcTime::from_ns(-1'000'001).ms(), -2);
}

TEST(UtcTime, Iso8601) {
  EXPECT_EQ(UtcTime::from_ms(0).iso8601(), "1970-01-01T00:00:00.000Z");
  // 2009-02-13T23:31:30Z is Unix time 1234567890.
  EXPECT_EQ(UtcTime::from_ms(1'234'567'890'123).iso8601(), "2009-02-13T23:31:30.123Z");
  EXPECT_EQ(UtcTime::from_ms(-1).iso8601(), "1969-12-31T23:59:59.999Z");
}

TEST(FakeClock, BothFacesAdvanceTogether) {
  FakeClock clock(UtcTime::from_ms(1000));
  const MonoTime m0 = clock.mono_now();
  clock.advance(std::chrono::milliseconds(250));
  EXPECT_EQ(clock.utc_now().ms(), 1250);
  EXPECT_EQ(clock.mono_now() - m0, std::chrono::milliseconds(250));
}

TEST(Log, ComponentLinesGoToTheInstalledSink) {
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
  log::set_sink(sink);
  ASSERT_TRUE(log::set_level("info"));
  log::component("test.core")->info("hello {}", 42);
  log::component("test.core")->debug("not shown");
  const auto lines = sink->last_formatted();
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("[test.core] hello 42"), std::string::npos);
  EXPECT_FALSE(log::set_level("loud"));
}

}  // namespace
}  // namespace livemap
