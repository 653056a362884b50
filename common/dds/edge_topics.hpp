// The edge topics' traits (detail.hpp): their wire types, names and QoS kinds. Inside
// common/dds only (link.cpp; federation.cpp forwards sky observations between hubs).
#pragma once

#include "common/dds/detail.hpp"
#include "common/dds/livemap_records.h"

namespace livemap::dds::detail {
LIVEMAP_TOPIC(livemap_wire_ObjectState, kTopicObjectState, TopicQos::kLive)
LIVEMAP_TOPIC(livemap_wire_SegmentObservation, kTopicSegmentObservation, TopicQos::kEvent)
LIVEMAP_TOPIC(livemap_wire_SkyObservation, kTopicSkyObservation, TopicQos::kEvent)
LIVEMAP_TOPIC(livemap_wire_MovableObjectEvent, kTopicMovableObjectEvent, TopicQos::kEvent)
LIVEMAP_TOPIC(livemap_wire_EdgeHealth, kTopicEdgeHealth, TopicQos::kState)
LIVEMAP_TOPIC(livemap_wire_CameraInfo, kTopicCameraInfo, TopicQos::kState)
LIVEMAP_TOPIC(livemap_wire_HubAck, kTopicHubAck, TopicQos::kState)
}  // namespace livemap::dds::detail
