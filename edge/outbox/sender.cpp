#include "edge/outbox/sender.hpp"

#include <algorithm>

namespace livemap::edge {

OutboxSender::OutboxSender(Outbox& outbox, RecordPublisher& publisher, const Clock& clock, SenderOptions options)
    : outbox_(outbox), publisher_(publisher), clock_(clock), options_(options), log_(log::component("edge.outbox")) {}

OutboxSender::~OutboxSender() { stop(); }

void OutboxSender::start() {
  std::lock_guard lock(mu_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void OutboxSender::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

Status OutboxSender::submit(std::vector<ReliableRecord>& records) {
  if (auto st = outbox_.append(records); !st) return st;
  {
    std::lock_guard lock(mu_);
    pending_ = true;
  }
  wake_.notify_one();
  return ok();
}

Status OutboxSender::submit(ReliableRecord& record) {
  if (auto st = outbox_.append(record); !st) return st;
  {
    std::lock_guard lock(mu_);
    pending_ = true;
  }
  wake_.notify_one();
  return ok();
}

void OutboxSender::on_ack(const HubAck& ack) {
  {
    std::lock_guard lock(mu_);
    const OutboxStats s = outbox_.stats();
    const bool foreign = !options_.hub_id.empty() && ack.hub_id != options_.hub_id;
    const bool ahead = ack.acked_seq > std::max(highest_sent_, s.floor_seq - 1);
    if (foreign || ahead) {
      ++acks_refused_;
      bool& logged = foreign ? logged_foreign_ : logged_ahead_;
      if (!logged) {
        logged = true;
        if (foreign) {
          log_->warn("refused an ack from hub \"{}\": this edge accepts acks from hub \"{}\" (outbox.hub_id); further refusals are only counted",
                     ack.hub_id, options_.hub_id);
        } else {
          log_->warn("refused an ack up to seq {} from hub \"{}\": this process has sent nothing past seq {}; further refusals are only counted",
                     ack.acked_seq, ack.hub_id, highest_sent_);
        }
      }
      return;
    }
  }
  if (auto st = outbox_.ack(ack.acked_seq); !st) {
    log_->warn("could not apply the hub's ack up to {}: {}", ack.acked_seq, st.error().message);
    return;
  }
  wake_.notify_one();
}

uint64_t OutboxSender::replays() const {
  std::lock_guard lock(mu_);
  return replays_;
}
uint64_t OutboxSender::sent() const {
  std::lock_guard lock(mu_);
  return sent_;
}
uint64_t OutboxSender::acks_refused() const {
  std::lock_guard lock(mu_);
  return acks_refused_;
}

void OutboxSender::loop() {
  // `cursor`: the highest seq published in this connection. It goes back to the ack when the
  // hub appears (start, reconnect) and when acks stop moving while records are outstanding.
  uint64_t cursor = 0;
  bool connected = false;
  uint64_t last_acked = outbox_.stats().acked_seq;
  MonoTime last_progress = clock_.mono_now();
  for (;;) {
    {
      std::unique_lock lock(mu_);
      wake_.wait_for(lock, options_.idle_poll, [this] { return stopping_ || pending_; });
      if (stopping_) return;
      pending_ = false;
    }
    const OutboxStats s = outbox_.stats();
    const MonoTime now = clock_.mono_now();
    const bool hub = publisher_.hub_connected();
    if (!hub) {
      connected = false;
      continue;
    }
    bool replay = false;
    if (!connected) {
      connected = true;
      replay = true;
    }
    if (s.acked_seq != last_acked) {
      last_acked = s.acked_seq;
      last_progress = now;
    } else if (cursor > s.acked_seq && now - last_progress > options_.resend_after) {
      replay = true;
      last_progress = now;
    }
    if (replay) {
      cursor = std::max(s.acked_seq, s.floor_seq - 1);
      if (s.depth > 0) {
        std::lock_guard lock(mu_);
        ++replays_;
        log_->info("sending from seq {} ({} unacknowledged)", cursor + 1, s.depth);
      }
    }
    cursor = std::max(cursor, s.floor_seq - 1);
    if (cursor >= s.last_seq) continue;
    auto rows = outbox_.read_after(cursor, options_.batch);
    if (!rows) {
      log_->error("reading the outbox: {}", rows.error().message);
      continue;
    }
    uint64_t n = 0;
    for (const auto& r : *rows) {
      {
        // Before the write: the hub's ack for it can arrive before publish() returns.
        std::lock_guard lock(mu_);
        highest_sent_ = std::max(highest_sent_, seq_of(r));
      }
      const Status st = std::visit([this](const auto& x) { return publisher_.publish(x); }, r);
      if (!st) {
        // The writer is full or the hub left: keep the cursor here and try again.
        log_->debug("publish stopped at seq {}: {}", seq_of(r), st.error().message);
        break;
      }
      cursor = seq_of(r);
      ++n;
    }
    publisher_.flush();
    {
      std::lock_guard lock(mu_);
      sent_ += n;
      if (n == rows->size() && cursor < s.last_seq) pending_ = true;  // more to send
    }
  }
}

}  // namespace livemap::edge
