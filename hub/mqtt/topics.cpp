#include "hub/mqtt/topics.hpp"

#include <cctype>
#include <map>

#include <nlohmann/json.hpp>

namespace livemap::hub::mqtt {

using nlohmann::json;

std::string site_slug(const std::string& name) {
  std::string out;
  for (const unsigned char c : name) {
    if (std::isalnum(c) && c < 0x80) {
      out += static_cast<char>(std::tolower(c));
    } else if (!out.empty() && out.back() != '-') {
      out += '-';
    }
  }
  while (!out.empty() && out.back() == '-') out.pop_back();
  return out;
}

std::string topic_prefix(const config::HubConfig& config) {
  if (!config.mqtt.topic_prefix.empty()) return config.mqtt.topic_prefix;
  std::string site = site_slug(config.site.name);
  return "livemap/" + (site.empty() ? topic_level(config.id) : site);
}

std::string client_id(const config::HubConfig& config) {
  return config.mqtt.client_id.empty() ? "livemap-" + config.id : config.mqtt.client_id;
}

std::vector<Message> state_messages(const ApiContext& ctx) {
  std::vector<Message> out;
  const UtcTime now = ctx.clock.utc_now();
  // MQTT subscribers read what public callers read: the aggregation floor applies.
  const int floor_k = ctx.min_count;

  const auto traffic = ctx.traffic ? ctx.traffic->latest() : nullptr;
  for (auto& f : segment_features(ctx.graph, segment_states(ctx.live), traffic.get(), now, floor_k)) {
    json& props = f["properties"];
    props.erase("age_s");  // changes every second; the window and `updated` say how fresh it is
    out.push_back({"segments/" + topic_level(f["id"].get<std::string>()), props.dump()});
  }

  if (traffic) {
    out.push_back({"traffic", json{{"t", traffic->t.iso8601()},
                                   {"period_s", std::chrono::duration<double>(traffic->period).count()},
                                   {"segments", traffic->ids.size()},
                                   {"observed", traffic->observed},
                                   {"solver", traffic->solver}}
                                  .dump()});
  }

  if (ctx.clouds) {
    if (const auto field = ctx.clouds->latest()) {
      for (const auto& d : ctx.clouds->districts()) {
        json j = district_cover_json(*field, d);
        j["id"] = d.id;
        out.push_back({"clouds/districts/" + topic_level(d.id), j.dump()});
      }
    }
  }

  for (const CameraView& v : ctx.cameras.snapshot(ctx.clock.mono_now())) {
    const json full = camera_json(v);
    json j{{"id", full["id"]}, {"name", full["name"]}, {"role", full["role"]}, {"online", full["online"]}, {"state", full["state"]}};
    if (v.health) {
      j["tamper"] = v.health->tamper;
      j["illuminator_on"] = v.health->illuminator_on;
    }
    out.push_back({"cameras/" + topic_level(v.camera.id), j.dump()});
  }
  return out;
}

}  // namespace livemap::hub::mqtt
