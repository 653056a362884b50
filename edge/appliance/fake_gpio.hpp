// A GPIO provider for tests: lines exist when the test declares them; outputs record every
// value set; inputs deliver edges the test injects.
#pragma once

#include <map>
#include <mutex>
#include <utility>

#include "edge/appliance/gpio.hpp"

namespace livemap::edge {

class FakeGpio final : public GpioProvider {
 public:
  struct Line {
    std::vector<bool> values;      // outputs: every value set, the initial one first
    std::vector<GpioEdge> queued;  // inputs: edges not yet read
    bool level = false;
    bool requested = false;
    bool pull_up = false;
  };

  // Declares chip/line; requests for anything undeclared fail as a missing line would.
  void add_line(const std::string& chip, const std::string& line) {
    std::lock_guard lock(mu_);
    lines_[{chip, line}];
  }
  void inject_edge(const std::string& chip, const std::string& line, GpioEdge e) {
    std::lock_guard lock(mu_);
    auto& l = lines_.at({chip, line});
    l.queued.push_back(e);
  }
  Line line(const std::string& chip, const std::string& name) const {
    std::lock_guard lock(mu_);
    return lines_.at({chip, name});
  }

  Result<std::unique_ptr<GpioOutput>> output(const config::GpioLineConfig& cfg, bool initial) override {
    std::lock_guard lock(mu_);
    auto* l = find(cfg);
    if (!l) return missing(cfg);
    l->requested = true;
    l->values.push_back(initial);
    return std::unique_ptr<GpioOutput>(std::make_unique<Output>(*this, cfg));
  }
  Result<std::unique_ptr<GpioInput>> input(const config::GpioLineConfig& cfg, bool pull_up) override {
    std::lock_guard lock(mu_);
    auto* l = find(cfg);
    if (!l) return missing(cfg);
    l->requested = true;
    l->pull_up = pull_up;
    return std::unique_ptr<GpioInput>(std::make_unique<Input>(*this, cfg));
  }
  std::string describe() const override { return "fake GPIO"; }

 private:
  Line* find(const config::GpioLineConfig& cfg) {
    auto it = lines_.find({cfg.chip, cfg.line});
    return it == lines_.end() ? nullptr : &it->second;
  }
  static Error missing(const config::GpioLineConfig& cfg) {
    return make_error(ErrorCode::kNotFound, "line '" + cfg.line + "': not on chip '" + cfg.chip + "'");
  }
  struct Output final : GpioOutput {
    Output(FakeGpio& g, config::GpioLineConfig c) : gpio(g), cfg(std::move(c)) {}
    Status set(bool on) override {
      std::lock_guard lock(gpio.mu_);
      gpio.lines_.at({cfg.chip, cfg.line}).values.push_back(on);
      return ok();
    }
    FakeGpio& gpio;
    config::GpioLineConfig cfg;
  };
  struct Input final : GpioInput {
    Input(FakeGpio& g, config::GpioLineConfig c) : gpio(g), cfg(std::move(c)) {}
    Result<bool> value() override {
      std::lock_guard lock(gpio.mu_);
      return gpio.lines_.at({cfg.chip, cfg.line}).level;
    }
    Result<std::vector<GpioEdge>> read_edges(Duration) override {
      std::lock_guard lock(gpio.mu_);
      auto& l = gpio.lines_.at({cfg.chip, cfg.line});
      std::vector<GpioEdge> out;
      out.swap(l.queued);
      if (!out.empty()) l.level = out.back().level;
      return out;
    }
    FakeGpio& gpio;
    config::GpioLineConfig cfg;
  };
  mutable std::mutex mu_;
  std::map<std::pair<std::string, std::string>, Line> lines_;
};

}  // namespace livemap::edge
