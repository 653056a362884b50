// Publishes what the outbox holds, in seq order, and replays the unacknowledged part on start,
// whenever the hub (re)appears, and when acks stall: hub restarts can lose what was queued in
// its memory, and a replay is cheap because the hub treats (camera, seq) idempotently.
#pragma once

#include <condition_variable>
#include <mutex>
#include <thread>

#include "common/core/log.hpp"
#include "common/records/ports.hpp"
#include "edge/outbox/outbox.hpp"

namespace livemap::edge {

struct SenderOptions {
  std::size_t batch = 1000;                        // rows read from the outbox per round
  Duration resend_after = std::chrono::seconds(5);  // no ack progress this long: replay from the ack
  Duration idle_poll = std::chrono::milliseconds(200);
  std::string hub_id;  // acks from other hub ids are refused; empty: any
};

class OutboxSender {
 public:
  OutboxSender(Outbox& outbox, RecordPublisher& publisher, const Clock& clock, SenderOptions options = {});
  ~OutboxSender();
  void start();
  void stop();

  // Appends to the outbox and wakes the sender.
  Status submit(std::vector<ReliableRecord>& records);
  Status submit(ReliableRecord& record);
  // From the link's ack callback. Refuses, counts and logs (once per kind) what no real hub
  // sends: an ack from a hub id other than the configured one, and an ack past every seq
  // this process has published (and past the outbox floor), which would delete records the
  // hub cannot have. A real hub's ack of seqs sent by an earlier process of this camera is
  // refused too and comes back when the replay reaches it: the hub re-acknowledges duplicates.
  void on_ack(const HubAck& ack);

  uint64_t replays() const;
  uint64_t sent() const;
  uint64_t acks_refused() const;

 private:
  void loop();

  Outbox& outbox_;
  RecordPublisher& publisher_;
  const Clock& clock_;
  SenderOptions options_;
  log::Logger log_;
  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool pending_ = false;
  uint64_t replays_ = 0;
  uint64_t sent_ = 0;
  uint64_t highest_sent_ = 0;
  uint64_t acks_refused_ = 0;
  bool logged_foreign_ = false, logged_ahead_ = false;
  std::thread thread_;
};

}  // namespace livemap::edge
