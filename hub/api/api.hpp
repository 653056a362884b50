// The hub's HTTP API routes (documented in the README, HTTP API). Handlers read live state
// and the store; they take `now` from the clock they are given.
#pragma once

#include <nlohmann/json.hpp>

#include "common/core/time.hpp"
#include "hub/http/http.hpp"
#include "hub/ingest/ingest.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

struct ApiContext {
  CameraRegistry& cameras;
  Store& store;
  const Ingest& ingest;
  const Clock& clock;
};

nlohmann::json camera_json(const CameraView& v);

void add_api_routes(http::Router& router, const ApiContext& ctx);

}  // namespace livemap::hub
