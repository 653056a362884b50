#include "common/core/log.hpp"

#include <mutex>
#include <unordered_map>

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

namespace livemap::log {
namespace {

struct Registry {
  std::mutex mu;
  spdlog::sink_ptr sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  spdlog::level::level_enum level = spdlog::level::info;
  std::unordered_map<std::string, Logger> loggers;
};

Registry& registry() {
  static Registry r;
  return r;
}

constexpr const char* kPattern = "%Y-%m-%dT%H:%M:%S.%eZ %-5l [%n] %v";

}  // namespace

Logger component(const std::string& name) {
  Registry& r = registry();
  std::lock_guard lock(r.mu);
  auto it = r.loggers.find(name);
  if (it != r.loggers.end()) return it->second;
  auto logger = std::make_shared<spdlog::logger>(name, r.sink);
  logger->set_level(r.level);
  logger->set_pattern(kPattern, spdlog::pattern_time_type::utc);
  r.loggers.emplace(name, logger);
  return logger;
}

void set_sink(spdlog::sink_ptr sink) {
  Registry& r = registry();
  std::lock_guard lock(r.mu);
  r.sink = std::move(sink);
  for (auto& [name, logger] : r.loggers) {
    logger->sinks().clear();
    logger->sinks().push_back(r.sink);
    logger->set_pattern(kPattern, spdlog::pattern_time_type::utc);
  }
}

bool set_level(std::string_view level) {
  const auto parsed = spdlog::level::from_str(std::string(level));
  if (parsed == spdlog::level::off && level != "off") return false;
  Registry& r = registry();
  std::lock_guard lock(r.mu);
  r.level = parsed;
  for (auto& [name, logger] : r.loggers) logger->set_level(parsed);
  return true;
}

}  // namespace livemap::log
