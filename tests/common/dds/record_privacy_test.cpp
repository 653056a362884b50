// What the wire can carry, read from the compiled record types: the complete XTypes type
// objects Cyclone DDS holds for each topic (member names, types and bounds, exactly what goes
// on the wire), not the IDL's text. A record type fails when any member could carry imagery
// (a byte sequence, a large array), an appearance descriptor (a long run of numbers) or free
// text (a string that is not one of the named identifiers, or a long one). PRIVACY.md states
// the same rules.
#include <algorithm>
#include <cctype>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_xt_typeinfo.h>
#include <gtest/gtest.h>

#include "common/dds/livemap_records.h"
#include "leaky_records.h"
#include "tests/common/dds/wire_types.hpp"
#include "tests/support/support.hpp"

// From Cyclone's ddsi_typelib.h and ddsi_xt_impl.h, whose other declarations need its build's
// internal headers: a type id wraps the XTypes TypeIdentifier, a type object the TypeObject.
struct ddsi_typeid {
  struct DDS_XTypes_TypeIdentifier x;
};
struct ddsi_typeobj {
  struct DDS_XTypes_TypeObject x;
};
extern "C" const struct ddsi_typeid* ddsi_typeinfo_complete_typeid(const struct ddsi_typeinfo* typeinfo);

namespace livemap {
namespace {

// The only strings a record may hold: ids from closed sets the hub validates (camera and hub
// ids from the registry, segment ids from the road graph, software and board names).
const std::set<std::string> kIdentifierStrings = {"camera_id", "segment_id", "hub_id", "software_version", "board"};
constexpr uint32_t kMaxStringBound = 31;
constexpr uint32_t kMaxScalarArray = 16;   // counts_by_class has 7
constexpr uint32_t kMaxSequence = 64;      // footprint points, cloud samples
// Words (between underscores, plural or not) that name what must never be in a record.
const std::regex kForbiddenName("(^|_)(image|pixel|frame|jpe?g|png|thumb|thumbnail|crop|patch|descriptor|appearance|embedding|feature|"
                                "hist|histogram|colou?r|text|note|comment|descr|description|plate|face|name|label|message|payload|"
                                "blob|raw)(e?s)?(_|$)");

struct Finding {
  std::string where, why;
};

class TypeWalker {
 public:
  explicit TypeWalker(dds_entity_t participant) : participant_(participant) {}
  std::vector<Finding> findings;
  std::vector<std::string> members;  // every member seen, "Type.member: kind"

  void walk_struct(const DDS_XTypes_TypeIdentifier& id, const std::string& where, int depth) {
    const DDS_XTypes_CompleteTypeObject* t = resolve(id, where);
    if (!t) return;
    if (t->_d != DDS_XTypes_TK_STRUCTURE) return finding(where, "is not a struct");
    const auto& seq = t->_u.struct_type.member_seq;
    for (uint32_t i = 0; i < seq._length; ++i) {
      const auto& m = seq._buffer[i];
      const std::string name = m.detail.name;
      member(m.common.member_type_id, where + "." + name, name, depth);
    }
  }

 private:
  void finding(const std::string& where, const std::string& why) { findings.push_back({where, why}); }

  const DDS_XTypes_CompleteTypeObject* resolve(const DDS_XTypes_TypeIdentifier& id, const std::string& where) {
    dds_typeobj_t* obj = nullptr;
    const dds_return_t rc = dds_get_typeobj(participant_, reinterpret_cast<const dds_typeid_t*>(&id), 0, &obj);
    if (rc != DDS_RETCODE_OK || !obj) {
      finding(where, "type object not found: " + std::string(dds_strretcode(rc)));
      return nullptr;
    }
    held_.push_back(obj);
    if (obj->x._d != DDS_XTypes_EK_COMPLETE) {
      finding(where, "not a complete type object");
      return nullptr;
    }
    return &obj->x._u.complete;
  }

  static bool scalar(uint8_t d) {
    return (d >= DDS_XTypes_TK_BOOLEAN && d <= DDS_XTypes_TK_FLOAT128) || d == DDS_XTypes_TK_CHAR8 || d == 0x0c || d == 0x0d;
  }

  // A member's type; `elements` > 1 inside arrays and sequences.
  void member(const DDS_XTypes_TypeIdentifier& id, const std::string& where, const std::string& name, int depth) {
    // One number cannot hold an image or a text: names are judged on everything else
    // (frames_total is a counter).
    if (scalar(id._d)) return members.push_back(where + ": scalar");
    if (std::regex_search(name, kForbiddenName)) finding(where, "its name says it holds what a record must not");
    switch (id._d) {
      case DDS_XTypes_TI_STRING8_SMALL: {
        const uint32_t bound = id._u.string_sdefn.bound;
        members.push_back(where + ": string<" + std::to_string(bound) + ">");
        if (bound == 0) return finding(where, "an unbounded string could carry free text");
        if (bound > kMaxStringBound) finding(where, "a string of " + std::to_string(bound) + " characters could carry free text");
        if (!kIdentifierStrings.count(name)) finding(where, "a string that is not one of the identifiers " + list(kIdentifierStrings));
        return;
      }
      case DDS_XTypes_TI_STRING8_LARGE:
      case DDS_XTypes_TI_STRING16_SMALL:
      case DDS_XTypes_TI_STRING16_LARGE:
        return finding(where, "a long or wide string could carry free text");
      case DDS_XTypes_TI_PLAIN_ARRAY_SMALL: {
        uint32_t n = 1;
        for (uint32_t k = 0; k < id._u.array_sdefn.array_bound_seq._length; ++k) n *= id._u.array_sdefn.array_bound_seq._buffer[k];
        members.push_back(where + ": array[" + std::to_string(n) + "]");
        const auto& e = *id._u.array_sdefn.element_identifier;
        if (!scalar(e._d)) return finding(where, "an array of something other than numbers");
        if (e._d == DDS_XTypes_TK_BYTE || e._d == 0x0c || e._d == 0x0d || e._d == DDS_XTypes_TK_CHAR8) {
          return finding(where, "an array of bytes could carry imagery");
        }
        if (n > kMaxScalarArray) finding(where, std::to_string(n) + " numbers could carry an appearance descriptor or a thumbnail");
        return;
      }
      case DDS_XTypes_TI_PLAIN_SEQUENCE_SMALL: {
        const uint32_t bound = id._u.seq_sdefn.bound;
        members.push_back(where + ": sequence<" + std::to_string(bound) + ">");
        if (bound == 0) return finding(where, "an unbounded sequence could carry anything");
        if (bound > kMaxSequence) finding(where, "a sequence of " + std::to_string(bound));
        const auto& e = *id._u.seq_sdefn.element_identifier;
        if (scalar(e._d)) return finding(where, "a sequence of numbers or bytes could carry imagery or a descriptor");
        if (depth > 0) return finding(where, "a sequence inside a sequence");
        // Elements must be small structs of numbers (points, samples).
        const DDS_XTypes_CompleteTypeObject* t = resolve(e, where);
        if (!t) return;
        if (t->_d != DDS_XTypes_TK_STRUCTURE) return finding(where, "a sequence of something other than a struct of numbers");
        const auto& ms = t->_u.struct_type.member_seq;
        if (ms._length > 4) finding(where, "elements of " + std::to_string(ms._length) + " members");
        for (uint32_t i = 0; i < ms._length; ++i) {
          const std::string n = ms._buffer[i].detail.name;
          if (!scalar(ms._buffer[i].common.member_type_id._d)) finding(where + "[]." + n, "an element member that is not a number");
          if (std::regex_search(n, kForbiddenName)) finding(where + "[]." + n, "its name says it holds what a record must not");
          members.push_back(where + "[]." + n + ": scalar");
        }
        return;
      }
      case DDS_XTypes_EK_COMPLETE: {
        const DDS_XTypes_CompleteTypeObject* t = resolve(id, where);
        if (!t) return;
        if (t->_d == DDS_XTypes_TK_ENUM) return members.push_back(where + ": enum");
        if (t->_d == DDS_XTypes_TK_ALIAS) return member(t->_u.alias_type.body.common.related_type, where, name, depth);
        if (t->_d == DDS_XTypes_TK_STRUCTURE && depth < 2) return walk_struct(id, where, depth + 1);
        return finding(where, "a nested type of kind " + std::to_string(t->_d));
      }
      default:
        return finding(where, "a type kind (" + std::to_string(id._d) + ") this check does not know: review it and extend the check");
    }
  }

  static std::string list(const std::set<std::string>& s) {
    std::string out;
    for (const auto& x : s) out += (out.empty() ? "" : ", ") + x;
    return out;
  }

  dds_entity_t participant_;
  std::vector<dds_typeobj_t*> held_;

 public:
  ~TypeWalker() {
    for (auto* o : held_) dds_free_typeobj(o);
  }
};

// The topic types the IDL declares (structs with a @key member): each must be checked here.
std::set<std::string> idl_topic_types() {
  std::ifstream in(test::source_dir() / "common/dds/livemap_records.idl");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string idl = ss.str();
  std::set<std::string> out;
  const std::regex decl(R"(struct\s+(\w+)\s*\{([^}]*)\})");
  for (auto it = std::sregex_iterator(idl.begin(), idl.end(), decl); it != std::sregex_iterator(); ++it) {
    if ((*it)[2].str().find("@key") != std::string::npos) out.insert((*it)[1].str());
  }
  return out;
}

TEST(RecordPrivacy, NoRecordTypeCanCarryImageryAppearanceOrFreeText) {
  std::set<std::string> checked;
  for (const auto& t : test::kWireTypes) checked.insert(t.name);
  EXPECT_EQ(idl_topic_types(), checked) << "every topic type of livemap_records.idl is checked here";

  const dds_entity_t participant = dds_create_participant(static_cast<dds_domainid_t>(test::unique_domain_id()), nullptr, nullptr);
  ASSERT_GT(participant, 0);
  TypeWalker walker(participant);
  for (const auto& t : test::kWireTypes) {
    const dds_entity_t topic = dds_create_topic(participant, t.desc, (std::string("privacy_check_") + t.name).c_str(), nullptr, nullptr);
    ASSERT_GT(topic, 0) << t.name;
    dds_typeinfo_t* info = nullptr;
    ASSERT_EQ(dds_get_typeinfo(topic, &info), DDS_RETCODE_OK) << t.name;
    const ddsi_typeid* complete = ddsi_typeinfo_complete_typeid(info);
    ASSERT_NE(complete, nullptr);
    walker.walk_struct(complete->x, t.name, 0);
    dds_free_typeinfo(info);
  }
  for (const auto& f : walker.findings) ADD_FAILURE() << f.where << ": " << f.why;
  // The walk saw the members it should: a check that reads nothing would pass anything.
  const auto has = [&](const std::string& m) { return std::find(walker.members.begin(), walker.members.end(), m) != walker.members.end(); };
  EXPECT_TRUE(has("ObjectState.camera_id: string<31>"));
  EXPECT_TRUE(has("ObjectState.x_mm: scalar"));
  EXPECT_TRUE(has("SegmentObservation.counts_by_class: array[7]"));
  EXPECT_TRUE(has("MovableObjectEvent.footprint: sequence<16>"));
  EXPECT_TRUE(has("SkyObservation.samples[].density_permille: scalar"));
  EXPECT_TRUE(has("ObjectState.object_class: enum"));
  EXPECT_GE(walker.members.size(), 70u);
  dds_delete(participant);
}

// The check itself fails on what it should: a record with a JPEG, a descriptor, notes, a plate
// and image patches (tests/common/dds/leaky_records.idl).
TEST(RecordPrivacy, TheCheckRefusesATypeThatCouldCarryThem) {
  const dds_entity_t participant = dds_create_participant(static_cast<dds_domainid_t>(test::unique_domain_id()), nullptr, nullptr);
  ASSERT_GT(participant, 0);
  TypeWalker walker(participant);
  const dds_entity_t topic = dds_create_topic(participant, &leaky_LeakyObject_desc, "privacy_check_leaky", nullptr, nullptr);
  ASSERT_GT(topic, 0);
  dds_typeinfo_t* info = nullptr;
  ASSERT_EQ(dds_get_typeinfo(topic, &info), DDS_RETCODE_OK);
  walker.walk_struct(ddsi_typeinfo_complete_typeid(info)->x, "LeakyObject", 0);
  dds_free_typeinfo(info);
  std::set<std::string> flagged;
  for (const auto& f : walker.findings) flagged.insert(f.where);
  EXPECT_EQ(flagged, (std::set<std::string>{"LeakyObject.jpeg", "LeakyObject.descriptor", "LeakyObject.note", "LeakyObject.plate",
                                             "LeakyObject.patches", "LeakyObject.patches[].pixels"}))
      << "camera_id is the one member that passes";
  dds_delete(participant);
}

}  // namespace
}  // namespace livemap
