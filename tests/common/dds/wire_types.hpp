// Every record type on the wire, by name, for the tests that check them all.
#pragma once

#include <dds/dds.h>

#include "common/dds/livemap_records.h"

namespace livemap::test {

struct WireType {
  const char* name;
  const dds_topic_descriptor_t* desc;
};
inline constexpr WireType kWireTypes[] = {{"ObjectState", &livemap_wire_ObjectState_desc},
                                          {"SegmentObservation", &livemap_wire_SegmentObservation_desc},
                                          {"SkyObservation", &livemap_wire_SkyObservation_desc},
                                          {"MovableObjectEvent", &livemap_wire_MovableObjectEvent_desc},
                                          {"EdgeHealth", &livemap_wire_EdgeHealth_desc},
                                          {"CameraInfo", &livemap_wire_CameraInfo_desc},
                                          {"HubAck", &livemap_wire_HubAck_desc}};

}  // namespace livemap::test
