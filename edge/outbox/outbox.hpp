// The edge's store-and-forward outbox (issue: edge–hub link). Every reliable record gets the
// camera's next sequence number and is committed to a local SQLite file (WAL) before it is
// published; it is deleted only when a HubAck covers it.
//
// Bounds and policy: at most `max_records` rows and rows younger than `max_age`. When either
// bound is hit the OLDEST rows are dropped (a live map values recent measurements over old
// ones), counted in `dropped`, and the floor (`floor_seq`) moves past them. The floor travels
// in EdgeHealth so the hub can acknowledge past records that will never come.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <variant>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"
#include "common/sqlite/sqlite.hpp"

namespace livemap::edge {

using ReliableRecord = std::variant<SegmentObservation, SkyObservation, MovableObjectEvent>;
uint64_t seq_of(const ReliableRecord& r);

struct OutboxLimits {
  std::size_t max_records = 500'000;
  Duration max_age = std::chrono::hours(24 * 7);
  // A fresh outbox (no file, or a wiped one) starts its sequence at the clock's milliseconds
  // x 1000, past anything an earlier outbox of the same camera can have used (it would have
  // had to write a million records a second since): the hub would otherwise take the new
  // records for duplicates of the old seqs and drop them. Off: start at 1 (tests, tools).
  bool start_from_clock = true;
};

// The earliest wall-clock time a fresh outbox accepts for its clock start: a unit whose clock
// reads earlier (no RTC, NTP not yet synchronised) cannot choose a safe start and is refused.
inline constexpr int64_t kOutboxClockFloorMs = 1'577'836'800'000;  // 2020-01-01T00:00:00Z

struct OutboxStats {
  uint64_t depth = 0;      // rows held (unacknowledged)
  uint64_t last_seq = 0;   // highest seq assigned, ever
  uint64_t acked_seq = 0;  // highest seq the hub acknowledged
  uint64_t floor_seq = 1;  // lowest seq still sendable; everything below is acked or dropped
  uint64_t dropped = 0;    // rows dropped by the bounds, ever
  uint64_t first_seq = 0;  // the first seq this outbox file assigned (0: none yet)
};

class Outbox {
 public:
  // Opens or creates the outbox of `camera_id`. Refuses a file that belongs to another camera,
  // and one another process holds: the outbox is locked (flock on `<path>.lock`) for as long
  // as this object lives, since two writers would hand out the same seqs.
  static Result<std::unique_ptr<Outbox>> open(const std::filesystem::path& path, const std::string& camera_id,
                                              OutboxLimits limits, const Clock& clock);

  // Assigns consecutive seqs (written into the records), commits them in one transaction and
  // applies the bounds. On error nothing was stored and no seq was used.
  Status append(std::vector<ReliableRecord>& records);
  Status append(ReliableRecord& record);
  // Deletes every row with seq <= acked_seq. Acks lower than a previous one are ignored.
  Status ack(uint64_t acked_seq);
  // Up to `limit` held rows with seq > after, in seq order.
  Result<std::vector<ReliableRecord>> read_after(uint64_t after, std::size_t limit);

  // Makes the next seq at least `seq` + 1. A replacement unit's fresh outbox starts after
  // every seq its predecessor can have used (provisioning seeds it from the clock), so the
  // hub does not take its records for duplicates. Never moves the sequence back.
  Status continue_after(uint64_t seq);

  OutboxStats stats() const;
  const std::filesystem::path& path() const { return db_.path(); }
  ~Outbox();
  Outbox(const Outbox&) = delete;
  Outbox& operator=(const Outbox&) = delete;

 private:
  Outbox(sql::Database db, int lock_fd, std::string camera_id, OutboxLimits limits, const Clock& clock);
  Status load_state();
  Status enforce_bounds_locked(int64_t now_ms);
  Status set_meta_locked(const char* key, int64_t value);

  sql::Database db_;
  int lock_fd_ = -1;
  std::string camera_id_;
  OutboxLimits limits_;
  const Clock& clock_;
  mutable std::mutex mu_;
  OutboxStats stats_;
  sql::Statement insert_, delete_upto_, select_after_, set_meta_;
};

}  // namespace livemap::edge
