// Helpers shared by livemap's tests: temporary directories, child processes, a blocking
// HTTP client, and the paths the build passes in through the environment.
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <sys/types.h>

namespace livemap::test {

// Paths set by CTest: the source tree, ../shared beside it, and build/bin.
std::filesystem::path source_dir();
std::filesystem::path shared_dir();
std::filesystem::path bin_dir();
// ../shared/data/<rel>; tests that need it skip when it is absent.
std::filesystem::path shared_data(const std::string& rel);

class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

void write_file(const std::filesystem::path& p, const std::string& text);
std::string read_file(const std::filesystem::path& p);

// A child process with stdout and stderr sent to a log file.
class Process {
 public:
  Process(const std::filesystem::path& exe, const std::vector<std::string>& args, const std::filesystem::path& log);
  ~Process();  // SIGKILLs a process still running
  pid_t pid() const { return pid_; }
  bool running();
  void signal(int signo);
  // Waits for exit; returns the exit status (128 + signal when killed), or nullopt on timeout.
  std::optional<int> wait(std::chrono::milliseconds timeout);

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
};

// Runs one of livemap's binaries to completion (at most `timeout`) with its output in
// `dir`/out.txt: the exit code (−1 on timeout) and everything it printed.
struct CliRun {
  int rc = -1;
  std::string out;
};
CliRun run_cli(const std::string& binary, const std::vector<std::string>& args, const TempDir& dir,
               std::chrono::milliseconds timeout = std::chrono::seconds(120));

struct HttpResult {
  int status = 0;
  std::string body;
};
// GET http://127.0.0.1:port/target; status 0 when the connection failed.
HttpResult http_get(uint16_t port, const std::string& target);
// One sample of a hub's /metrics: `series` is a name with its labels as Prometheus prints them
// (`livemap_store_fault`, `livemap_ingest_rejected_total{reason="impersonation"}`); -1 when absent.
double metric(uint16_t port, const std::string& series);
// Sends raw bytes and returns the raw reply (until the peer closes or 2 s pass).
std::string raw_exchange(uint16_t port, const std::string& bytes);

// A process's CPU time so far (user + system, /proc/<pid>/stat), in seconds; 0 when unreadable.
double cpu_seconds(pid_t pid);

// A TCP port that was free a moment ago.
uint16_t free_port();
// `count` consecutive DDS domain ids, returning the first, held by this process until it exits
// (an advisory lock file per id): no concurrently running test or bench gets the same ids.
int claim_domains(int count);
// One claimed DDS domain id.
int unique_domain_id();

// Polls `condition` until it holds or `timeout` passes.
bool eventually(const std::function<bool()>& condition, std::chrono::milliseconds timeout,
                std::chrono::milliseconds every = std::chrono::milliseconds(100));

}  // namespace livemap::test
