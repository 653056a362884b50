// The hub's storage behind one interface (ARCHITECTURE.md, Store). Writes are queued and
// committed in batches by one writer thread; reads run on their own connection.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::hub {

struct CameraStatusRow {
  EdgeHealth health;
  UtcTime t_received;
};

struct StoreStats {
  uint64_t queued = 0;       // writes accepted into the queue, ever
  uint64_t committed = 0;    // writes committed, ever
  uint64_t failed = 0;       // writes that could not be stored (logged with the reason)
  uint64_t batches = 0;
  std::size_t queue_depth = 0;
  int64_t db_bytes = 0;
};

class Store {
 public:
  virtual ~Store() = default;
  virtual Status start() = 0;
  // Commits what is queued and stops the writer.
  virtual void stop() = 0;
  // Queues a heartbeat: the history row and the camera's latest status.
  virtual Status put(const EdgeHealth& health, UtcTime t_received) = 0;
  // Waits until everything queued before the call is committed (or failed).
  virtual Status flush() = 0;
  virtual Result<std::vector<CameraStatusRow>> camera_status() = 0;
  virtual Result<std::vector<CameraStatusRow>> health_history(const std::string& camera_id, UtcTime from,
                                                              UtcTime to, std::size_t limit) = 0;
  virtual StoreStats stats() const = 0;
};

struct SqliteStoreOptions {
  std::filesystem::path path;
  std::size_t max_queue = 1'000'000;  // put() refuses beyond this (back-pressure, not loss)
  std::size_t max_batch = 10'000;     // writes per transaction
};

// Opens the database, runs migrations. Threads start in start().
Result<std::unique_ptr<Store>> open_sqlite_store(const SqliteStoreOptions& options, const Clock& clock);

}  // namespace livemap::hub
