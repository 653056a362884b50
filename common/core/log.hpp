// One logging sink for the whole process, with a level and a component name per logger
// (STYLE.md rule 11). Libraries ask for a component logger and never print; the binary
// decides where lines go (console, journal, a test's capture) by installing sinks.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include <spdlog/logger.h>
#include <spdlog/sinks/sink.h>

namespace livemap::log {

using Logger = std::shared_ptr<spdlog::logger>;

// The logger for a component, e.g. "hub.store". Created on first use with the current sink.
Logger component(const std::string& name);

// Replaces the process sink (default: colourless stderr). Existing loggers switch too.
void set_sink(spdlog::sink_ptr sink);

// Level for all components: trace, debug, info, warn, error, critical, off.
bool set_level(std::string_view level);

}  // namespace livemap::log
