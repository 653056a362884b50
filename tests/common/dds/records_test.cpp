// The wire records: that no type can carry imagery or appearance data, how large each one is
// on the wire, and that the adapters convert faithfully and refuse what does not fit.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <gtest/gtest.h>

#include "common/dds/adapters.hpp"
#include "common/dds/cyclone.hpp"
#include "common/dds/livemap_records.h"
#include "tests/common/dds/wire_types.hpp"
#include "tests/support/support.hpp"

namespace livemap::dds {
namespace {

// Upper bound of a type's XCDR2 serialized size, from its compiled instructions
// (dds_opcodes.h documents the layout). Unbounded strings and sequences make it unbounded;
// byte sequences and byte arrays are refused outright, whatever their bound: they are how an
// image, a thumbnail or an appearance embedding would travel.
struct SizeBound {
  bool ok = true;
  uint64_t bytes = 0;
  std::string why;
  int collections = 0;                   // bounded sequences and arrays, at any depth
  int numeric_sequences = 0;             // sequences of plain numbers
  std::vector<uint64_t> numeric_arrays;  // the lengths of arrays of plain numbers
};

// XCDR2 aligns to at most 4 bytes: padding before a member is below min(size, 4).
constexpr uint64_t pad_before(uint64_t size) { return (size < 4 ? size : 4) - 1; }
constexpr uint64_t kPad = 3;  // before 4-byte length words and headers

uint64_t primitive_size(uint32_t type) {
  switch (type) {
    case DDS_OP_VAL_1BY: return 1;
    case DDS_OP_VAL_BLN: return 1;
    case DDS_OP_VAL_2BY: return 2;
    case DDS_OP_VAL_4BY: return 4;
    case DDS_OP_VAL_ENU: return 4;
    case DDS_OP_VAL_8BY: return 8;
    case DDS_OP_VAL_BMK: return 8;
    default: return 0;
  }
}

bool is_primitive(uint32_t type) { return primitive_size(type) != 0; }

// Words an element-of-primitive instruction takes after [op][offset][count].
uint32_t extra_words(uint32_t subtype) {
  if (subtype == DDS_OP_VAL_ENU) return 1;
  if (subtype == DDS_OP_VAL_BMK) return 2;
  return 0;
}

void walk(const uint32_t* ops, SizeBound& b, int depth = 0) {
  if (depth > 8) {
    b.ok = false;
    b.why = "nesting deeper than 8";
    return;
  }
  for (uint32_t i = 0; b.ok;) {
    const uint32_t op = ops[i];
    switch (DDS_OP(op)) {
      case DDS_OP_RTS:
        return;
      case DDS_OP_DLC:
        b.bytes += 4;  // DHEADER
        i += 1;
        continue;
      case DDS_OP_ADR:
        break;
      default:
        b.ok = false;
        b.why = "unexpected instruction (mutable or union types are not used by livemap)";
        return;
    }
    const uint32_t type = DDS_OP_TYPE(op);
    const uint32_t sub = DDS_OP_SUBTYPE(op);
    if (is_primitive(type)) {
      b.bytes += primitive_size(type) + pad_before(primitive_size(type));
      i += 2 + extra_words(type);
    } else if (type == DDS_OP_VAL_STR) {
      b.ok = false;
      b.why = "unbounded string";
    } else if (type == DDS_OP_VAL_BST) {
      b.bytes += 4 + ops[i + 2] + kPad;  // length word + bound + 1
      i += 3;
    } else if (type == DDS_OP_VAL_SEQ) {
      b.ok = false;
      b.why = "unbounded sequence";
    } else if (type == DDS_OP_VAL_BSQ || type == DDS_OP_VAL_ARR) {
      const bool seq = type == DDS_OP_VAL_BSQ;
      const uint64_t n = ops[i + 2];
      ++b.collections;
      if (is_primitive(sub) && seq) ++b.numeric_sequences;
      if (is_primitive(sub) && !seq) b.numeric_arrays.push_back(n);
      if (sub == DDS_OP_VAL_1BY) {
        b.ok = false;
        b.why = std::string(seq ? "byte sequence" : "byte array") + " of " + std::to_string(n);
        return;
      }
      b.bytes += (seq ? 4 : 0) + kPad;
      if (is_primitive(sub)) {
        b.bytes += n * primitive_size(sub);
        i += 3 + extra_words(sub);
      } else if (sub == DDS_OP_VAL_BST) {
        const uint32_t max_size = seq ? ops[i + 3] : ops[i + 4];
        b.bytes += n * (4 + max_size + 3);
        i += seq ? 4 : 5;
      } else if (sub == DDS_OP_VAL_STR || sub == DDS_OP_VAL_SEQ) {
        b.ok = false;
        b.why = "elements without a bound";
      } else {
        // [offset][n]...[next-insn, elem-insn]: the jump word is at +4 for BSQ, +3 for ARR.
        const uint32_t jump = seq ? ops[i + 4] : ops[i + 3];
        SizeBound elem;
        walk(ops + i + DDS_OP_JUMP(jump), elem, depth + 1);
        if (!elem.ok) {
          b = elem;
          return;
        }
        b.bytes += 4 + n * elem.bytes;  // DHEADER of the collection + elements
        i += DDS_OP_ADR_JMP(jump);
      }
    } else if (type == DDS_OP_VAL_EXT || type == DDS_OP_VAL_STU) {
      const uint32_t jump = ops[i + 2];
      SizeBound elem;
      walk(ops + i + DDS_OP_JUMP(jump), elem, depth + 1);
      if (!elem.ok) {
        b = elem;
        return;
      }
      b.bytes += elem.bytes + kPad;  // a nested struct starts 4-aligned at most
      i += DDS_OP_ADR_JMP(jump);
    } else {
      b.ok = false;
      b.why = "unsupported member type " + std::to_string(type);
    }
  }
}

SizeBound bound_of(const dds_topic_descriptor_t& d) {
  SizeBound b;
  walk(d.m_ops, b);
  return b;
}

// Real serialized size of one sample: written and taken back as CDR through Cyclone.
template <class W>
uint32_t serialized_size(const dds_topic_descriptor_t& desc, const W& sample) {
  auto p = Participant::create(test::unique_domain_id(), {});
  EXPECT_TRUE(p);
  std::string name = std::string("size_") + desc.m_typename;
  for (char& ch : name) ch = ch == ':' ? '_' : ch;
  const dds_entity_t topic = dds_create_topic((*p)->get(), &desc, name.c_str(), nullptr, nullptr);
  EXPECT_GT(topic, 0);
  auto qos = make_qos(TopicQos::kEvent);
  const dds_entity_t reader = dds_create_reader((*p)->get(), topic, qos.get(), nullptr);
  const dds_entity_t writer = dds_create_writer((*p)->get(), topic, qos.get(), nullptr);
  EXPECT_GE(dds_write(writer, &sample), 0);
  struct ddsi_serdata* sd = nullptr;
  dds_sample_info_t info;
  uint32_t size = 0;
  for (int tries = 0; tries < 200 && size == 0; ++tries) {
    if (dds_takecdr(reader, &sd, 1, &info, DDS_ANY_STATE) == 1) {
      size = ddsi_serdata_size(sd);
      ddsi_serdata_unref(sd);
    } else {
      dds_sleepfor(DDS_MSECS(5));
    }
  }
  return size;
}

TEST(WireTypes, NoTypeCanCarryImageryOrAppearanceData) {
  for (const auto& t : test::kWireTypes) {
    const SizeBound b = bound_of(*t.desc);
    EXPECT_TRUE(b.ok) << t.name << ": " << b.why;
    // A 32x32 grey thumbnail alone is 1 KiB; the largest record (64 cloud samples) stays
    // below 1.5 KiB in the worst case and carries no bytes a picture could hide in.
    EXPECT_LE(b.bytes, 1536u) << t.name;
    std::printf("%-20s max serialized size (upper bound) %5llu bytes\n", t.name,
                static_cast<unsigned long long>(b.bytes));
  }
}

template <class E>
constexpr uint32_t u32(E e) { return static_cast<uint32_t>(e); }

TEST(WireTypes, TheCheckCatchesAnImageField) {
  // Instructions as idlc emits them for  @appendable struct Bad { sequence<octet> pixels; };
  const uint32_t unbounded_bytes[] = {u32(DDS_OP_DLC), u32(DDS_OP_ADR) | u32(DDS_OP_TYPE_SEQ) | u32(DDS_OP_SUBTYPE_1BY), 0u, u32(DDS_OP_RTS)};
  SizeBound b;
  walk(unbounded_bytes, b);
  EXPECT_FALSE(b.ok);
  // ... and for  sequence<octet, 4096> thumbnail;
  const uint32_t bounded_bytes[] = {u32(DDS_OP_DLC), u32(DDS_OP_ADR) | u32(DDS_OP_TYPE_BSQ) | u32(DDS_OP_SUBTYPE_1BY), 0u, 4096u, u32(DDS_OP_RTS)};
  SizeBound c;
  walk(bounded_bytes, c);
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.why, "byte sequence of 4096");
  // ... and for  string description;
  const uint32_t text[] = {u32(DDS_OP_DLC), u32(DDS_OP_ADR) | u32(DDS_OP_TYPE_STR), 0u, u32(DDS_OP_RTS)};
  SizeBound d;
  walk(text, d);
  EXPECT_FALSE(d.ok);
  EXPECT_EQ(d.why, "unbounded string");
}

// The appearance rule (README, privacy): a track's appearance descriptor (colour histograms
// of body parts) lives in the edge's RAM for that track alone. No record could carry one: the
// per-track record has no list or array at all; no record has a sequence of plain numbers (a
// histogram or an embedding is one); the only arrays of numbers are per-class counts (one
// entry per ObjectClass) of a segment's window, and the lists there are of footprint points
// and cloud samples, each a struct of named fields.
TEST(WireTypes, NoRecordCanCarryAnAppearanceDescriptor) {
  const SizeBound object = bound_of(livemap_wire_ObjectState_desc);
  ASSERT_TRUE(object.ok) << object.why;
  EXPECT_EQ(object.collections, 0) << "ObjectState, the one record per track, holds no sequence or array";
  for (const auto& t : test::kWireTypes) {
    const SizeBound b = bound_of(*t.desc);
    EXPECT_EQ(b.numeric_sequences, 0) << t.name << " has a sequence of numbers";
    for (const uint64_t n : b.numeric_arrays) {
      EXPECT_EQ(n, static_cast<uint64_t>(livemap_wire_OBJECT_CLASS_COUNT)) << t.name << " has an array of " << n << " numbers";
      EXPECT_STREQ(t.name, "SegmentObservation") << "per-class counts belong to a segment's window";
    }
  }
  // The check sees one: instructions as idlc emits them for  sequence<float, 64> appearance;
  const uint32_t histogram[] = {u32(DDS_OP_DLC), u32(DDS_OP_ADR) | u32(DDS_OP_TYPE_BSQ) | u32(DDS_OP_SUBTYPE_4BY) | u32(DDS_OP_FLAG_FP), 0u,
                                64u, u32(DDS_OP_RTS)};
  SizeBound h;
  walk(histogram, h);
  EXPECT_EQ(h.numeric_sequences, 1);
  // ... and for  float appearance[64];
  const uint32_t fixed[] = {u32(DDS_OP_DLC), u32(DDS_OP_ADR) | u32(DDS_OP_TYPE_ARR) | u32(DDS_OP_SUBTYPE_4BY) | u32(DDS_OP_FLAG_FP), 0u, 64u,
                            u32(DDS_OP_RTS)};
  SizeBound a;
  walk(fixed, a);
  ASSERT_EQ(a.numeric_arrays.size(), 1u);
  EXPECT_EQ(a.numeric_arrays[0], 64u);
}

TEST(WireTypes, TypicalSerializedSizes) {
  livemap_wire_EdgeHealth h{};
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "pets-view001", .t_sent = UtcTime::from_ms(1'700'000'000'000),
                                 .state = EdgeState::kRunning, .fps = 7, .frames_total = 1000,
                                 .software_version = "0.1.0", .board = "x86-generic"},
                      h));
  livemap_wire_ObjectState o{};
  ASSERT_TRUE(to_wire(ObjectState{.camera_id = "pets-view001", .track_id = 0x1234'5678'9abc'def0ULL,
                                  .t_capture = UtcTime::from_ms(1'700'000'000'000), .object_class = ObjectClass::kPerson,
                                  .position_in_site_m = {1.5, -2.25, 0}, .segment_id = "walkway-1"},
                      o));
  livemap_wire_SegmentObservation s{};
  ASSERT_TRUE(to_wire(SegmentObservation{.camera_id = "pets-view001", .segment_id = "walkway-1",
                                         .window_start = UtcTime::from_ms(1'700'000'000'000), .seq = 42,
                                         .window = std::chrono::seconds(60), .count = 12},
                      s));
  const uint32_t hs = serialized_size(livemap_wire_EdgeHealth_desc, h);
  const uint32_t os = serialized_size(livemap_wire_ObjectState_desc, o);
  const uint32_t ss = serialized_size(livemap_wire_SegmentObservation_desc, s);
  std::printf("serialized: EdgeHealth %u B, ObjectState %u B, SegmentObservation %u B\n", hs, os, ss);
  EXPECT_GT(hs, 0u);
  EXPECT_LT(hs, bound_of(livemap_wire_EdgeHealth_desc).bytes);
  EXPECT_GT(os, 0u);
  // 96 bytes before the position's uncertainty was appended (3 x 2 bytes and padding).
  EXPECT_LE(os, 104u) << "a live object state should stay under 104 bytes";
  EXPECT_GT(ss, 0u);
  EXPECT_LT(ss, bound_of(livemap_wire_SegmentObservation_desc).bytes);
}

TEST(Adapters, RoundTripEveryRecord) {
  SkyObservation sky{.camera_id = "sky-1", .window_start = UtcTime::from_ms(1'700'000'000'000), .seq = 9,
                     .window = std::chrono::seconds(30), .cloud_fraction = 0.625, .cloud_base_m = 1500,
                     .cloud_velocity_mps = {3.25, -1.5}, .samples = {{{10.1, -20.2}, 0.5}, {{-5.0, 7.5}, 1.0}}};
  livemap_wire_SkyObservation ws;
  WireStorage storage;
  ASSERT_TRUE(to_wire(sky, ws, storage));
  auto back = from_wire(ws);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->camera_id, "sky-1");
  EXPECT_EQ(back->seq, 9u);
  EXPECT_EQ(back->window, std::chrono::seconds(30));
  EXPECT_DOUBLE_EQ(back->cloud_fraction, 0.625);
  ASSERT_EQ(back->samples.size(), 2u);
  EXPECT_NEAR(back->samples[0].position_in_site_m.x, 10.1, 0.05);
  EXPECT_NEAR(back->samples[0].position_in_site_m.y, -20.2, 0.05);
  EXPECT_DOUBLE_EQ(back->samples[1].density, 1.0);

  MovableObjectEvent ev{.camera_id = "c", .object_id = 77, .seq = 3, .kind = MovableEventKind::kRemoved,
                        .object_class = ObjectClass::kCar, .t_event = UtcTime::from_ms(5), .t_first_seen = UtcTime::from_ms(1),
                        .t_last_seen = UtcTime::from_ms(4), .footprint_in_site_m = {{0, 0}, {4.5, 0}, {4.5, 1.8}}};
  livemap_wire_MovableObjectEvent we;
  ASSERT_TRUE(to_wire(ev, we, storage));
  auto evb = from_wire(we);
  ASSERT_TRUE(evb);
  EXPECT_EQ(evb->kind, MovableEventKind::kRemoved);
  EXPECT_EQ(evb->object_class, ObjectClass::kCar);
  ASSERT_EQ(evb->footprint_in_site_m.size(), 3u);
  EXPECT_DOUBLE_EQ(evb->footprint_in_site_m[2].y, 1.8);

  ObjectState os{.camera_id = "c", .track_id = 5, .t_capture = UtcTime::from_ms(10), .object_class = ObjectClass::kBicycle,
                 .position_in_site_m = {-1234.567, 89.012, 1.5}, .velocity_in_site_mps = {1.23, -4.56}, .heading_deg = 359.999,
                 .length_m = 1.8, .width_m = 0.6, .height_m = 1.7, .confidence = 0.87, .segment_id = "s"};
  livemap_wire_ObjectState wo;
  ASSERT_TRUE(to_wire(os, wo));
  auto ob = from_wire(wo);
  ASSERT_TRUE(ob);
  EXPECT_NEAR(ob->position_in_site_m.x, -1234.567, 1e-3);
  EXPECT_NEAR(ob->velocity_in_site_mps.y, -4.56, 0.005);
  EXPECT_DOUBLE_EQ(ob->heading_deg, 0.0) << "359.999° rounds to 0 cdeg, not 36000";
  EXPECT_DOUBLE_EQ(ob->confidence, 0.87);
  EXPECT_FALSE(ob->position_sd) << "no uncertainty given, none on the wire";
  EXPECT_EQ(wo.pos_sd_major_cm, 0);

  // The position's uncertainty: an ellipse 1.2 m along a bearing of 30°, 0.25 m across.
  os.position_sd = ErrorEllipse{1.2, 0.25, 30.0};
  ASSERT_TRUE(to_wire(os, wo));
  ob = from_wire(wo);
  ASSERT_TRUE(ob);
  ASSERT_TRUE(ob->position_sd);
  EXPECT_DOUBLE_EQ(ob->position_sd->sd_major_m, 1.2);
  EXPECT_DOUBLE_EQ(ob->position_sd->sd_minor_m, 0.25);
  EXPECT_DOUBLE_EQ(ob->position_sd->bearing_deg, 30.0);
  // A bearing of 210° is the same axis as 30°.
  os.position_sd->bearing_deg = 210.0;
  ASSERT_TRUE(to_wire(os, wo));
  EXPECT_EQ(wo.pos_sd_bearing_cdeg, 3000);
  // What an older edge sends (the appended fields all 0) reads as unknown; a half-filled
  // ellipse is refused.
  wo.pos_sd_major_cm = wo.pos_sd_minor_cm = wo.pos_sd_bearing_cdeg = 0;
  EXPECT_FALSE(from_wire(wo)->position_sd);
  wo.pos_sd_major_cm = 50;
  auto half = from_wire(wo);
  ASSERT_FALSE(half);
  EXPECT_NE(half.error().message.find("minor axis is 0"), std::string::npos) << half.error().message;
  os.position_sd = ErrorEllipse{0.2, 0.5, 0};
  EXPECT_FALSE(to_wire(os, wo)) << "a minor axis longer than the major";
  os.position_sd.reset();

  // A track its edge found again after a gap: in ms, at least 1 (0 is "detected throughout"),
  // at most 65.535 s; an older edge's 0 reads as no gap.
  EXPECT_DOUBLE_EQ(ob->fix_gap_s, 0.0);
  os.fix_gap_s = 0.4567;
  ASSERT_TRUE(to_wire(os, wo));
  EXPECT_EQ(wo.fix_gap_ms, 457);
  EXPECT_DOUBLE_EQ(from_wire(wo)->fix_gap_s, 0.457);
  os.fix_gap_s = 0.0001;
  ASSERT_TRUE(to_wire(os, wo));
  EXPECT_EQ(wo.fix_gap_ms, 1);
  os.fix_gap_s = 1e6;
  ASSERT_TRUE(to_wire(os, wo));
  EXPECT_EQ(wo.fix_gap_ms, 65535);
  os.fix_gap_s = -1;
  auto negative = to_wire(os, wo);
  ASSERT_FALSE(negative);
  EXPECT_NE(negative.error().message.find("fix_gap"), std::string::npos) << negative.error().message;
  os.fix_gap_s = 0;

  EdgeHealth h{.camera_id = "c", .t_sent = UtcTime::from_ms(99), .state = EdgeState::kNoSource, .fps = 6.998,
               .temperature_c = -12.3, .tamper = true, .outbox_depth = 17, .last_seq = 1234};
  livemap_wire_EdgeHealth wh;
  ASSERT_TRUE(to_wire(h, wh));
  auto hb = from_wire(wh);
  ASSERT_TRUE(hb);
  EXPECT_EQ(hb->state, EdgeState::kNoSource);
  EXPECT_DOUBLE_EQ(hb->fps, 6.998);
  ASSERT_TRUE(hb->temperature_c);
  EXPECT_DOUBLE_EQ(*hb->temperature_c, -12.3);
  EXPECT_TRUE(hb->tamper);
  EXPECT_FALSE(hb->tamper_changed) << "no change of the switch yet";
  EdgeHealth unknown_temp{.camera_id = "c"};
  ASSERT_TRUE(to_wire(unknown_temp, wh));
  EXPECT_FALSE(from_wire(wh)->temperature_c.has_value());
  // The unit on its pole: tamper time, illuminator, hub outages.
  EdgeHealth pole{.camera_id = "c", .tamper = true};
  pole.tamper_changed = UtcTime::from_ms(1'797'000'000'123);
  pole.tamper_events = 3;
  pole.illuminator_on = true;
  pole.hub_outages = 2;
  pole.last_outage_s = 4711;
  ASSERT_TRUE(to_wire(pole, wh));
  auto pb = from_wire(wh);
  ASSERT_TRUE(pb);
  ASSERT_TRUE(pb->tamper_changed);
  EXPECT_EQ(pb->tamper_changed->ms(), 1'797'000'000'123);
  EXPECT_EQ(pb->tamper_events, 3u);
  EXPECT_TRUE(pb->illuminator_on);
  EXPECT_EQ(pb->hub_outages, 2u);
  EXPECT_EQ(pb->last_outage_s, 4711u);
}

TEST(Adapters, SegmentObservationCarriesItsObjectSeconds) {
  SegmentObservation o{.camera_id = "c", .segment_id = "s", .window_start = UtcTime::from_ms(1'700'000'000'000), .seq = 5,
                       .window = std::chrono::seconds(60), .count = 4, .samples = 4, .time_spent_s = 123.45};
  livemap_wire_SegmentObservation w{};
  ASSERT_TRUE(to_wire(o, w));
  EXPECT_EQ(w.time_spent_ds, 1235u) << "deciseconds";
  auto back = from_wire(w);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_NEAR(back->time_spent_s, 123.5, 1e-9);
  o.time_spent_s = -1;
  EXPECT_FALSE(to_wire(o, w)) << "no negative time";
}

TEST(Adapters, CameraInfoRoundTripsItsPoseFieldOfViewAndCoverage) {
  CameraInfo in{.camera_id = "wt-c1", .t_sent = UtcTime::from_ms(1'700'000'000'123),
                .pose = CameraPose{.position_in_site_m = {-3.25, 12.5, 6.75}, .yaw_deg = 359.99, .pitch_deg = -31.5, .roll_deg = 1.25},
                .hfov_deg = 62.4, .vfov_deg = 36.9, .width_px = 1920, .height_px = 1080, .fps = 7.5,
                .geometry_hash = 0xfedc'ba98'7654'3210ULL, .coverage_area_m2 = 412,
                .coverage_in_site_m = {{0, 0}, {20.5, 0}, {20.5, 30.25}, {0, 30.25}}};
  livemap_wire_CameraInfo w;
  WireStorage storage;
  ASSERT_TRUE(to_wire(in, w, storage));
  auto back = from_wire(w);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->camera_id, "wt-c1");
  EXPECT_EQ(back->t_sent.ms(), 1'700'000'000'123);
  ASSERT_TRUE(back->pose);
  EXPECT_NEAR(back->pose->position_in_site_m.y, 12.5, 1e-9);
  EXPECT_NEAR(back->pose->yaw_deg, 359.99, 1e-9);
  EXPECT_NEAR(back->pose->pitch_deg, -31.5, 1e-9);
  EXPECT_NEAR(back->pose->roll_deg, 1.25, 1e-9);
  EXPECT_NEAR(back->hfov_deg, 62.4, 1e-9);
  EXPECT_EQ(back->width_px, 1920);
  EXPECT_NEAR(back->fps, 7.5, 1e-9);
  EXPECT_EQ(back->geometry_hash, 0xfedc'ba98'7654'3210ULL);
  ASSERT_EQ(back->coverage_in_site_m.size(), 4u);
  EXPECT_NEAR(back->coverage_in_site_m[2].y, 30.25, 1e-9);

  // A homography-only camera has no pose; a camera whose coverage is unknown sends none.
  CameraInfo bare{.camera_id = "bgs-2", .t_sent = UtcTime::from_ms(5), .width_px = 320, .height_px = 240};
  ASSERT_TRUE(to_wire(bare, w, storage));
  auto b = from_wire(w);
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_FALSE(b->pose);
  EXPECT_TRUE(b->coverage_in_site_m.empty());
}

TEST(Adapters, CameraInfoRefusesARingTheWireCannotHoldOrThatIsNoRing) {
  livemap_wire_CameraInfo w;
  WireStorage storage;
  CameraInfo two{.camera_id = "c", .t_sent = UtcTime::from_ms(5), .width_px = 1, .height_px = 1, .coverage_in_site_m = {{0, 0}, {1, 1}}};
  auto st = to_wire(two, w, storage);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("a ring needs at least 3"), std::string::npos) << st.error().message;
  CameraInfo many = two;
  many.coverage_in_site_m.assign(65, Vec2{1, 2});
  st = to_wire(many, w, storage);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("65 points, more than 64"), std::string::npos) << st.error().message;
  CameraInfo tilted{.camera_id = "c", .t_sent = UtcTime::from_ms(5), .pose = CameraPose{.pitch_deg = 91}, .width_px = 1, .height_px = 1};
  st = to_wire(tilted, w, storage);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("pose.pitch 91"), std::string::npos) << st.error().message;
  // From the wire: a hand-made sample with a pitch past the zenith, or a two-point ring.
  CameraInfo ok_info{.camera_id = "c", .t_sent = UtcTime::from_ms(5), .pose = CameraPose{}, .width_px = 1, .height_px = 1};
  ASSERT_TRUE(to_wire(ok_info, w, storage));
  w.pitch_cdeg = 9500;
  auto r = from_wire(w);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("pitch 9500 cdeg"), std::string::npos) << r.error().message;
  w.pitch_cdeg = 0;
  livemap_wire_FootprintPoint pts[2] = {{0, 0}, {1000, 1000}};
  w.coverage._buffer = pts;
  w.coverage._length = w.coverage._maximum = 2;
  r = from_wire(w);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("coverage has 2 points"), std::string::npos) << r.error().message;
}

TEST(Records, ErrorEllipseAndCovarianceAreOneAnother) {
  // Longer east-west than north-south: the major axis bears 90°.
  ErrorEllipse e = error_ellipse(4.0, 0.0, 1.0);
  EXPECT_DOUBLE_EQ(e.sd_major_m, 2.0);
  EXPECT_DOUBLE_EQ(e.sd_minor_m, 1.0);
  EXPECT_NEAR(e.bearing_deg, 90.0, 1e-9);
  EXPECT_NEAR(error_ellipse(1.0, 0.0, 4.0).bearing_deg, 0.0, 1e-9);
  // Elongated towards the north-east (x and y grow together): bearing 45°.
  EXPECT_NEAR(error_ellipse(2.0, 1.5, 2.0).bearing_deg, 45.0, 1e-9);
  EXPECT_NEAR(error_ellipse(2.0, -1.5, 2.0).bearing_deg, 135.0, 1e-9);
  for (const ErrorEllipse& in : {ErrorEllipse{3.0, 0.4, 17.0}, ErrorEllipse{0.5, 0.5, 0.0}, ErrorEllipse{2.0, 0.1, 179.0}}) {
    const auto c = covariance(in);
    const ErrorEllipse back = error_ellipse(c[0], c[1], c[2]);
    EXPECT_NEAR(back.sd_major_m, in.sd_major_m, 1e-9);
    EXPECT_NEAR(back.sd_minor_m, in.sd_minor_m, 1e-9);
    if (in.sd_major_m > in.sd_minor_m) {
      EXPECT_NEAR(back.bearing_deg, in.bearing_deg, 1e-6);
    }
  }
}

TEST(Adapters, ToWireRefusesWhatDoesNotFit) {
  livemap_wire_ObjectState w;
  ObjectState far{.camera_id = "c", .position_in_site_m = {3'000'000.0, 0, 0}};
  auto st = to_wire(far, w);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("position.x = 3000000 does not fit the wire range"), std::string::npos) << st.error().message;
  ObjectState nan{.camera_id = "c", .velocity_in_site_mps = {std::nan(""), 0}};
  EXPECT_FALSE(to_wire(nan, w));
  ObjectState long_id{.camera_id = std::string(40, 'x')};
  auto st2 = to_wire(long_id, w);
  ASSERT_FALSE(st2);
  EXPECT_NE(st2.error().message.find("longer than 31 characters"), std::string::npos);
}

TEST(Adapters, FromWireRefusesWhatAWellBehavedEdgeNeverSends) {
  livemap_wire_EdgeHealth w{};
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "c"}, w));
  const int32_t bad_state = 42;  // what a foreign writer could put on the wire
  std::memcpy(&w.state, &bad_state, sizeof bad_state);
  auto r = from_wire(w);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("state has the unknown value 42"), std::string::npos);
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "c"}, w));
  std::memset(w.camera_id, 'x', sizeof w.camera_id);  // no terminator
  EXPECT_FALSE(from_wire(w));
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "c"}, w));
  w.schema_version = 0;
  EXPECT_FALSE(from_wire(w));
}

TEST(Adapters, FromWireRefusesTimesAndSeqsTheHubCannotHoldButPassesRangesToValidation) {
  const SegmentObservation good{.camera_id = "c", .segment_id = "s", .window_start = UtcTime::from_ms(1'700'000'000'000), .seq = 5,
                                .window = std::chrono::seconds(30)};
  livemap_wire_SegmentObservation w{};
  ASSERT_TRUE(to_wire(good, w));
  w.window_start_ms = 18'446'744'073'709'551;  // the year 2554: nanoseconds would overflow
  auto r = from_wire(w);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("window_start_ms 18446744073709551 ms is outside 1970-2200"), std::string::npos) << r.error().message;
  ASSERT_TRUE(to_wire(good, w));
  w.seq = 1ULL << 63;  // would be stored negative
  r = from_wire(w);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("beyond 2^63"), std::string::npos) << r.error().message;
  // Fits the wire, out of its range: converted, for validation to refuse by name and settle.
  ASSERT_TRUE(to_wire(good, w));
  w.occupancy_permille = 5000;
  r = from_wire(w);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_DOUBLE_EQ(r->occupancy, 5.0);

  livemap_wire_EdgeHealth h{};
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "c", .t_sent = UtcTime::from_ms(1'700'000'000'000)}, h));
  h.outbox_floor_seq = ~0ULL;
  EXPECT_FALSE(from_wire(h));
  ASSERT_TRUE(to_wire(EdgeHealth{.camera_id = "c", .t_sent = UtcTime::from_ms(1'700'000'000'000),
                                 .clock_sync = ClockSync::kSynchronised, .clock_max_error_ms = 12}, h));
  auto back = from_wire(h);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->clock_sync, ClockSync::kSynchronised);
  EXPECT_EQ(back->clock_max_error_ms, 12u);
  h.clock_sync = 7;
  EXPECT_FALSE(from_wire(h));
}

}  // namespace
}  // namespace livemap::dds
