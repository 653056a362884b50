// The MQTT topic tree of a hub (documented in the README, MQTT): what each retained topic
// carries, built from the same state and JSON as the HTTP API so both say the same numbers.
#pragma once

#include <string>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "hub/api/api.hpp"
#include "hub/mqtt/mqtt_publisher.hpp"

namespace livemap::hub::mqtt {

// A site's name as one topic level: lower case ASCII letters and digits, every run of other
// characters one hyphen ("PETS 2009 S2 (Reading)" → "pets-2009-s2-reading").
std::string site_slug(const std::string& name);
// mqtt.topic_prefix, or livemap/<site_slug(site.name)> (the hub id when the slug is empty).
std::string topic_prefix(const config::HubConfig& config);
// mqtt.client_id, or livemap-<hub id>.
std::string client_id(const config::HubConfig& config);

// Every topic with its current payload, relative to the prefix:
//   segments/<id>             a segment's state: the properties of its /api/v1/segments feature
//                             (the aggregation floor applied) without age_s
//   traffic                   the latest traffic update: time, solver, observed segments
//   clouds/districts/<id>     a district's cloud cover, okta and sd
//   cameras/<id>              a registered camera: role, online, state, tamper
std::vector<Message> state_messages(const ApiContext& ctx);

}  // namespace livemap::hub::mqtt
