#include "common/dds/federation.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <unordered_map>
#include <vector>

#include <fmt/format.h>

#include "common/dds/cyclone.hpp"
#include "common/dds/adapters.hpp"
#include "common/dds/detail.hpp"
#include "common/dds/edge_topics.hpp"
#include "common/dds/livemap_federation.h"

namespace livemap::dds {
namespace detail {
LIVEMAP_TOPIC(livemap_federation_DistrictHealth, kTopicDistrictHealth, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_DistrictTraffic, kTopicDistrictTraffic, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_WindowSums, kTopicWindowSums, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_WindowPrior, kTopicWindowPrior, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_SeparatorShare, kTopicSeparatorShare, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_SeparatorBelief, kTopicSeparatorBelief, TopicQos::kState)
LIVEMAP_TOPIC(livemap_federation_DistrictParams, kTopicDistrictParams, TopicQos::kState)
#undef LIVEMAP_TOPIC
}  // namespace detail

using namespace detail;
namespace fed = livemap::federation;

namespace {

constexpr uint16_t kSchema = 1;

Status put_id(const std::string& in, char (&out)[32], const char* field) {
  if (in.size() > 31) return make_error(ErrorCode::kOutOfRange, fmt::format("{} \"{}\" is longer than 31 characters", field, in));
  std::memcpy(out, in.data(), in.size());
  out[in.size()] = '\0';
  return ok();
}

Result<std::string> get_id(const char (&in)[32], const char* field) {
  const std::size_t len = strnlen(in, 32);
  if (len == 32) return make_error(ErrorCode::kInvalidArgument, fmt::format("{} is not terminated", field));
  return std::string(in, len);
}

// A wire sequence pointing at a vector's elements; dds_write only reads them.
template <class Seq, class T>
void point(Seq& seq, const std::vector<T>& v) {
  seq._maximum = seq._length = static_cast<uint32_t>(v.size());
  seq._buffer = const_cast<T*>(v.data());
  seq._release = false;
}

template <class Seq>
std::vector<double> doubles(const Seq& seq) {
  return std::vector<double>(seq._buffer, seq._buffer + seq._length);
}

Result<std::vector<std::string>> ids(const dds_sequence_livemap_federation_Id& seq, const char* field) {
  std::vector<std::string> out;
  out.reserve(seq._length);
  for (uint32_t i = 0; i < seq._length; ++i) {
    auto id = get_id(seq._buffer[i], field);
    if (!id) return std::move(id).error();
    out.push_back(std::move(*id));
  }
  return out;
}

// Ids for a sequence<Id>: the wire's element is char[32], which a std::vector cannot hold.
struct IdArray {
  std::vector<char> bytes;
  std::size_t size = 0;
  livemap_federation_Id* data() { return reinterpret_cast<livemap_federation_Id*>(bytes.data()); }
};

Status put_ids(const std::vector<std::string>& in, IdArray& out) {
  if (in.size() > fed::kMaxSeparator) return make_error(ErrorCode::kOutOfRange, fmt::format("{} separator keys, the wire holds {}", in.size(), fed::kMaxSeparator));
  out.bytes.assign(in.size() * sizeof(livemap_federation_Id), '\0');
  out.size = in.size();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (auto st = put_id(in[i], out.data()[i], "separator key"); !st) return st;
  }
  return ok();
}

void point(dds_sequence_livemap_federation_Id& seq, IdArray& ids) {
  seq._maximum = seq._length = static_cast<uint32_t>(ids.size);
  seq._buffer = ids.data();
  seq._release = false;
}

std::size_t triangle(std::size_t n) { return n * (n + 1) / 2; }

float to_float(double v) { return std::isfinite(v) ? static_cast<float>(v) : -1.0f; }

}  // namespace

std::string district_partition(const std::string& district_id) { return "city/d/" + district_id; }

// ---- district side ------------------------------------------------------------------------

struct DistrictLink::Impl {
  std::string district_id;
  DistrictHandlers handlers;
  std::unique_ptr<Participant> participant;
  Entity publisher, subscriber, districts_subscriber;
  Entity health, traffic, sums, shares, priors, beliefs, params, sky, windows, others_windows, objects;
  std::unique_ptr<ReaderLoop> loop;
};

DistrictLink::DistrictLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DistrictLink::~DistrictLink() { stop(); }

Result<std::unique_ptr<DistrictLink>> DistrictLink::open(const LinkOptions& options, std::string district_id, DistrictHandlers handlers) {
  auto impl = std::make_unique<Impl>();
  impl->district_id = std::move(district_id);
  impl->handlers = std::move(handlers);
  auto p = open_participant(options);
  if (!p) return std::move(p).error();
  impl->participant = std::move(*p);
  const dds_entity_t pp = impl->participant->get();
  if (auto st = first_failure({assign(impl->publisher, make_group(pp, true, district_partition(impl->district_id))),
                               assign(impl->subscriber, make_group(pp, false, kCityHubPartition))});
      !st) {
    return std::move(st).error();
  }
  const dds_entity_t pub = impl->publisher.get(), sub = impl->subscriber.get();
  if (auto st = first_failure({assign(impl->health, make_writer<livemap_federation_DistrictHealth>(pp, pub)),
                               assign(impl->traffic, make_writer<livemap_federation_DistrictTraffic>(pp, pub)),
                               assign(impl->sums, make_writer<livemap_federation_WindowSums>(pp, pub)),
                               assign(impl->shares, make_writer<livemap_federation_SeparatorShare>(pp, pub)),
                               assign(impl->sky, make_writer<livemap_wire_SkyObservation>(pp, pub)),
                               assign(impl->windows, make_writer<livemap_wire_SegmentObservation>(pp, pub)),
                               assign(impl->objects, make_writer<livemap_wire_ObjectState>(pp, pub)),
                               assign(impl->priors, make_reader<livemap_federation_WindowPrior>(pp, sub)),
                               assign(impl->beliefs, make_reader<livemap_federation_SeparatorBelief>(pp, sub)),
                               assign(impl->params, make_reader<livemap_federation_DistrictParams>(pp, sub))});
      !st) {
    return std::move(st).error();
  }
  impl->loop = std::make_unique<ReaderLoop>(pp);
  Impl* raw = impl.get();
  if (auto st = impl->loop->attach(impl->params.get(), [raw] {
        take_all<livemap_federation_DistrictParams>(raw->params.get(), [raw](const livemap_federation_DistrictParams& w) {
          auto district = get_id(w.district_id, "district_id");
          if (!district || *district != raw->district_id || !raw->handlers.on_params) return;
          fed::DistrictParams r{.district_id = *district, .t_fit = UtcTime::from_ms(w.t_fit_ms),
                                .flow_sd_vph_per_sqrt_km = w.flow_sd_vph_per_sqrt_km, .speed_sd_mps_per_sqrt_km = w.speed_sd_mps_per_sqrt_km,
                                .flow_rw_sd_vph_per_sqrt_h = w.flow_rw_sd_vph_per_sqrt_h, .speed_rw_sd_mps_per_sqrt_h = w.speed_rw_sd_mps_per_sqrt_h,
                                .prior_flow_vph = w.prior_flow_vph, .prior_flow_sd_vph = w.prior_flow_sd_vph, .prior_speed_mps = w.prior_speed_mps,
                                .prior_speed_sd_mps = w.prior_speed_sd_mps, .profile_sd_scale = w.profile_sd_scale};
          for (uint32_t i = 0; i < w.split._length; ++i) {
            auto id = get_id(w.split._buffer[i].segment_id, "split segment_id");
            if (!id) return;
            r.split.emplace_back(std::move(*id), w.split._buffer[i].share);
          }
          for (auto [seq, out] : {std::pair{&w.flow_profile, &r.flow_profile}, std::pair{&w.speed_profile, &r.speed_profile}}) {
            out->reserve(seq->_length);
            for (uint32_t i = 0; i < seq->_length; ++i) {
              const livemap_federation_SegmentProfile& in = seq->_buffer[i];
              auto id = get_id(in.segment_id, "profile segment_id");
              if (!id) return;
              fed::SegmentProfile pr{.segment_id = std::move(*id)};
              std::copy(std::begin(in.mean), std::end(in.mean), pr.mean.begin());
              std::copy(std::begin(in.sd), std::end(in.sd), pr.sd.begin());
              std::copy(std::begin(in.n), std::end(in.n), pr.n.begin());
              out->push_back(std::move(pr));
            }
          }
          raw->handlers.on_params(r);
        });
      });
      !st) {
    return std::move(st).error();
  }
  if (impl->handlers.on_window) {
    if (auto st = first_failure({assign(impl->districts_subscriber, make_group(pp, false, kDistrictPartitions)),
                                 assign(impl->others_windows, make_reader<livemap_wire_SegmentObservation>(pp, impl->districts_subscriber.get(),
                                                                                                            /*ignore_local=*/true))});
        !st) {
      return std::move(st).error();
    }
    if (auto st = impl->loop->attach(impl->others_windows.get(), [raw] {
          take_all<livemap_wire_SegmentObservation>(raw->others_windows.get(), [raw](const livemap_wire_SegmentObservation& w) {
            if (auto o = from_wire(w)) raw->handlers.on_window(*o);  // its district validated it; a malformed one is dropped
          });
        });
        !st) {
      return std::move(st).error();
    }
  }
  if (auto st = impl->loop->attach(impl->priors.get(), [raw] {
        take_all<livemap_federation_WindowPrior>(raw->priors.get(), [raw](const livemap_federation_WindowPrior& w) {
          auto city = get_id(w.city_id, "city_id");
          if (!city || w.t_ms <= 0 || !raw->handlers.on_prior) return;
          raw->handlers.on_prior({*city, UtcTime::from_ms(w.t_ms), w.flow_vph, w.flow_sd_vph, w.speed_mps, w.speed_sd_mps});
        });
      });
      !st) {
    return std::move(st).error();
  }
  if (auto st = impl->loop->attach(impl->beliefs.get(), [raw] {
        take_all<livemap_federation_SeparatorBelief>(raw->beliefs.get(), [raw](const livemap_federation_SeparatorBelief& w) {
          auto district = get_id(w.district_id, "district_id");
          if (!district || *district != raw->district_id || !raw->handlers.on_belief) return;
          auto keys = ids(w.keys, "keys");
          if (!keys) return;
          const std::size_t n = keys->size();
          if (w.flow_mean._length != n || w.speed_mean._length != n || w.flow_cov._length != triangle(n) || w.speed_cov._length != triangle(n)) return;
          raw->handlers.on_belief({*district, UtcTime::from_ms(w.t_ms), std::move(*keys), doubles(w.flow_mean), doubles(w.flow_cov),
                                   doubles(w.speed_mean), doubles(w.speed_cov)});
        });
      });
      !st) {
    return std::move(st).error();
  }
  return std::unique_ptr<DistrictLink>(new DistrictLink(std::move(impl)));
}

Status DistrictLink::start() { return impl_->loop->start(); }
void DistrictLink::stop() {
  if (impl_ && impl_->loop) impl_->loop->stop();
}

Status DistrictLink::publish(const fed::DistrictHealth& r) {
  livemap_federation_DistrictHealth w{};
  if (auto st = first_failure({put_id(r.district_id, w.district_id, "district_id"), put_id(r.hub_id, w.hub_id, "hub_id")}); !st) return st;
  w.schema_version = kSchema;
  w.t_sent_ms = r.t_sent.ms();
  w.segments = r.segments;
  w.cameras_online = r.cameras_online;
  w.last_window_ms = r.last_window_ms;
  return write(impl_->health.get(), w, kTopicDistrictHealth);
}

Status DistrictLink::publish(const fed::DistrictTraffic& r) {
  if (r.segments.size() > fed::kMaxDistrictSegments) {
    return make_error(ErrorCode::kOutOfRange, fmt::format("{} segments, the wire holds {}", r.segments.size(), fed::kMaxDistrictSegments));
  }
  livemap_federation_DistrictTraffic w{};
  if (auto st = put_id(r.district_id, w.district_id, "district_id"); !st) return st;
  if (r.solver.size() > 15) return make_error(ErrorCode::kOutOfRange, "solver \"" + r.solver + "\" is longer than 15 characters");
  std::memcpy(w.solver, r.solver.data(), r.solver.size());
  w.solver[r.solver.size()] = '\0';
  w.schema_version = kSchema;
  w.t_ms = r.t.ms();
  w.period_ms = static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::milliseconds>(r.period).count());
  std::vector<livemap_federation_SegmentEstimate> segs(r.segments.size());
  for (std::size_t i = 0; i < r.segments.size(); ++i) {
    const fed::SegmentEstimate& e = r.segments[i];
    auto& o = segs[i];
    if (auto st = put_id(e.segment_id, o.segment_id, "segment_id"); !st) return st;
    o.flow_vph = to_float(e.flow_vph);
    o.flow_sd_vph = to_float(e.flow_sd_vph);
    o.speed_mps = to_float(e.speed_mps);
    o.speed_sd_mps = to_float(e.speed_sd_mps);
    o.observed = e.observed;
    o.flow_evidence_vph = to_float(e.flow_evidence_vph);
    o.flow_evidence_sd_vph = to_float(e.flow_evidence_sd_vph);
    o.speed_evidence_mps = to_float(e.speed_evidence_mps);
    o.speed_evidence_sd_mps = to_float(e.speed_evidence_sd_mps);
  }
  point(w.segments, segs);
  return write(impl_->traffic.get(), w, kTopicDistrictTraffic);
}

Status DistrictLink::publish(const fed::WindowSums& r) {
  livemap_federation_WindowSums w{};
  if (auto st = put_id(r.district_id, w.district_id, "district_id"); !st) return st;
  w.schema_version = kSchema;
  w.t_ms = r.t.ms();
  w.flows = r.flows;
  w.flow_sum = r.flow_sum;
  w.flow_sq = r.flow_sq;
  w.speeds = r.speeds;
  w.speed_sum = r.speed_sum;
  w.speed_sq = r.speed_sq;
  return write(impl_->sums.get(), w, kTopicWindowSums);
}

Status DistrictLink::publish(const fed::SeparatorShare& r) {
  const std::size_t n = r.keys.size();
  if (r.flow_g.size() != n || r.speed_g.size() != n || r.flow_s.size() != triangle(n) || r.speed_s.size() != triangle(n)) {
    return make_error(ErrorCode::kInvalidArgument, "separator share: sizes disagree with its keys");
  }
  livemap_federation_SeparatorShare w{};
  if (auto st = put_id(r.district_id, w.district_id, "district_id"); !st) return st;
  IdArray keys;
  if (auto st = put_ids(r.keys, keys); !st) return st;
  w.schema_version = kSchema;
  w.t_ms = r.t.ms();
  point(w.keys, keys);
  point(w.flow_s, r.flow_s);
  point(w.flow_g, r.flow_g);
  point(w.speed_s, r.speed_s);
  point(w.speed_g, r.speed_g);
  return write(impl_->shares.get(), w, kTopicSeparatorShare);
}

Status DistrictLink::publish(const SkyObservation& r) {
  livemap_wire_SkyObservation w;
  WireStorage storage;
  if (auto st = to_wire(r, w, storage); !st) return st;
  return write(impl_->sky.get(), w, kTopicSkyObservation);
}

Status DistrictLink::publish(const SegmentObservation& r) {
  livemap_wire_SegmentObservation w;
  if (auto st = to_wire(r, w); !st) return st;
  return write(impl_->windows.get(), w, kTopicSegmentObservation);
}

Status DistrictLink::publish(const ObjectState& r) {
  livemap_wire_ObjectState w;
  if (auto st = to_wire(r, w); !st) return st;
  return write(impl_->objects.get(), w, kTopicObjectState);
}

void DistrictLink::retire_object(uint64_t track_id) {
  livemap_wire_ObjectState key{};
  std::memcpy(key.camera_id, impl_->district_id.data(), std::min(impl_->district_id.size(), sizeof key.camera_id - 1));
  key.track_id = track_id;
  key.schema_version = kRecordSchemaVersion;
  (void)dds_unregister_instance(impl_->objects.get(), &key);
}

uint32_t DistrictLink::city_matches() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(impl_->shares.get(), &st) < 0) return 0;
  return st.total_count;
}

bool DistrictLink::city_connected() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(impl_->shares.get(), &st) < 0) return false;
  return st.current_count > 0;
}

// ---- city side ----------------------------------------------------------------------------

struct CityLink::Impl {
  std::string city_id;
  CityHandlers handlers;
  std::unique_ptr<Participant> participant;
  Entity publisher, subscriber;
  Entity health, traffic, sums, shares, priors, beliefs, params, sky, windows, objects;
  std::unique_ptr<ReaderLoop> loop;
  // The reader loop's thread only.
  WriterPartitions partitions;
  std::unordered_map<std::string, std::string> camera_district;  // forwarded cameras: the partition that first forwarded each
  void malformed(const char* topic, const Error& e) const {
    if (handlers.on_malformed) handlers.on_malformed(topic, e);
  }
  // Whether a sample claiming `district` came from that district's partition; refused if not.
  bool from(const char* topic, const std::string& district, dds_entity_t reader, const dds_sample_info_t& info) {
    const std::string& partition = partitions.of(reader, info.publication_handle);
    if (partition == district_partition(district)) return true;
    if (handlers.on_impersonation) handlers.on_impersonation(topic, district, partition);
    return false;
  }
  // A forwarded edge record: its camera belongs to the district that first forwarded it.
  bool forwarded(const char* topic, const std::string& camera, dds_entity_t reader, const dds_sample_info_t& info) {
    const std::string& partition = partitions.of(reader, info.publication_handle);
    if (partition.rfind("city/d/", 0) != 0) {
      if (handlers.on_impersonation) handlers.on_impersonation(topic, camera, partition);
      return false;
    }
    if (camera_district.size() >= 1'000'000) camera_district.clear();  // bounded; re-learnt
    const auto [it, fresh] = camera_district.emplace(camera, partition);
    if (fresh || it->second == partition) return true;
    if (handlers.on_impersonation) handlers.on_impersonation(topic, camera, partition);
    return false;
  }
};

CityLink::CityLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CityLink::~CityLink() { stop(); }

Result<std::unique_ptr<CityLink>> CityLink::open(const LinkOptions& options, std::string city_id, CityHandlers handlers) {
  auto impl = std::make_unique<Impl>();
  impl->city_id = std::move(city_id);
  impl->handlers = std::move(handlers);
  auto p = open_participant(options);
  if (!p) return std::move(p).error();
  impl->participant = std::move(*p);
  const dds_entity_t pp = impl->participant->get();
  if (auto st = first_failure({assign(impl->publisher, make_group(pp, true, kCityHubPartition)),
                               assign(impl->subscriber, make_group(pp, false, kDistrictPartitions))});
      !st) {
    return std::move(st).error();
  }
  const dds_entity_t pub = impl->publisher.get(), sub = impl->subscriber.get();
  if (auto st = first_failure({assign(impl->priors, make_writer<livemap_federation_WindowPrior>(pp, pub)),
                               assign(impl->beliefs, make_writer<livemap_federation_SeparatorBelief>(pp, pub)),
                               assign(impl->params, make_writer<livemap_federation_DistrictParams>(pp, pub)),
                               assign(impl->health, make_reader<livemap_federation_DistrictHealth>(pp, sub)),
                               assign(impl->traffic, make_reader<livemap_federation_DistrictTraffic>(pp, sub)),
                               assign(impl->sums, make_reader<livemap_federation_WindowSums>(pp, sub)),
                               assign(impl->shares, make_reader<livemap_federation_SeparatorShare>(pp, sub)),
                               assign(impl->sky, make_reader<livemap_wire_SkyObservation>(pp, sub)),
                               assign(impl->windows, make_reader<livemap_wire_SegmentObservation>(pp, sub)),
                               assign(impl->objects, make_reader<livemap_wire_ObjectState>(pp, sub))});
      !st) {
    return std::move(st).error();
  }
  impl->loop = std::make_unique<ReaderLoop>(pp);
  Impl* raw = impl.get();
  auto on = [&](const Entity& reader, std::function<void()> f) { return impl->loop->attach(reader.get(), std::move(f)); };
  Status st = first_failure({
      on(impl->health,
         [raw] {
           take_all<livemap_federation_DistrictHealth>(raw->health.get(), [raw](const livemap_federation_DistrictHealth& w, const dds_sample_info_t& info) {
             auto d = get_id(w.district_id, "district_id");
             auto hub = get_id(w.hub_id, "hub_id");
             if (!d || !hub) return raw->malformed(kTopicDistrictHealth, (d ? hub : d).error());
             if (!raw->from(kTopicDistrictHealth, *d, raw->health.get(), info)) return;
             if (raw->handlers.on_health) {
               raw->handlers.on_health({*d, *hub, UtcTime::from_ms(w.t_sent_ms), w.segments, w.cameras_online, w.last_window_ms});
             }
           });
         }),
      on(impl->traffic,
         [raw] {
           take_all<livemap_federation_DistrictTraffic>(raw->traffic.get(), [raw](const livemap_federation_DistrictTraffic& w, const dds_sample_info_t& info) {
             auto d = get_id(w.district_id, "district_id");
             if (!d) return raw->malformed(kTopicDistrictTraffic, d.error());
             if (!raw->from(kTopicDistrictTraffic, *d, raw->traffic.get(), info)) return;
             fed::DistrictTraffic t;
             t.district_id = *d;
             t.t = UtcTime::from_ms(w.t_ms);
             t.period = std::chrono::milliseconds(w.period_ms);
             t.solver.assign(w.solver, strnlen(w.solver, sizeof w.solver));
             t.segments.reserve(w.segments._length);
             for (uint32_t i = 0; i < w.segments._length; ++i) {
               const auto& s = w.segments._buffer[i];
               auto id = get_id(s.segment_id, "segment_id");
               if (!id) return raw->malformed(kTopicDistrictTraffic, id.error());
               t.segments.push_back({*id, s.flow_vph, s.flow_sd_vph, s.speed_mps, s.speed_sd_mps, s.observed, s.flow_evidence_vph,
                                     s.flow_evidence_sd_vph, s.speed_evidence_mps, s.speed_evidence_sd_mps});
             }
             if (raw->handlers.on_traffic) raw->handlers.on_traffic(t);
           });
         }),
      on(impl->sums,
         [raw] {
           take_all<livemap_federation_WindowSums>(raw->sums.get(), [raw](const livemap_federation_WindowSums& w, const dds_sample_info_t& info) {
             auto d = get_id(w.district_id, "district_id");
             if (!d) return raw->malformed(kTopicWindowSums, d.error());
             if (!raw->from(kTopicWindowSums, *d, raw->sums.get(), info)) return;
             if (raw->handlers.on_sums) {
               raw->handlers.on_sums({*d, UtcTime::from_ms(w.t_ms), w.flows, w.speeds, w.flow_sum, w.flow_sq, w.speed_sum, w.speed_sq});
             }
           });
         }),
      on(impl->shares,
         [raw] {
           take_all<livemap_federation_SeparatorShare>(raw->shares.get(), [raw](const livemap_federation_SeparatorShare& w, const dds_sample_info_t& info) {
             auto d = get_id(w.district_id, "district_id");
             if (!d) return raw->malformed(kTopicSeparatorShare, d.error());
             if (!raw->from(kTopicSeparatorShare, *d, raw->shares.get(), info)) return;
             auto keys = ids(w.keys, "keys");
             if (!keys) return raw->malformed(kTopicSeparatorShare, keys.error());
             const std::size_t n = keys->size();
             if (w.flow_g._length != n || w.speed_g._length != n || w.flow_s._length != triangle(n) || w.speed_s._length != triangle(n)) {
               return raw->malformed(kTopicSeparatorShare,
                                     Error{ErrorCode::kInvalidArgument, fmt::format("district {}: share sizes disagree with its {} keys", *d, n)});
             }
             if (raw->handlers.on_share) {
               raw->handlers.on_share({*d, UtcTime::from_ms(w.t_ms), std::move(*keys), doubles(w.flow_s), doubles(w.flow_g),
                                       doubles(w.speed_s), doubles(w.speed_g)});
             }
           });
         }),
      on(impl->sky,
         [raw] {
           take_all<livemap_wire_SkyObservation>(raw->sky.get(), [raw](const livemap_wire_SkyObservation& w, const dds_sample_info_t& info) {
             auto o = from_wire(w);
             if (!o) return raw->malformed(kTopicSkyObservation, o.error());
             if (!raw->forwarded(kTopicSkyObservation, o->camera_id, raw->sky.get(), info)) return;
             if (raw->handlers.on_sky) raw->handlers.on_sky(*o);
           });
         }),
      on(impl->windows,
         [raw] {
           take_all<livemap_wire_SegmentObservation>(raw->windows.get(), [raw](const livemap_wire_SegmentObservation& w, const dds_sample_info_t& info) {
             auto o = from_wire(w);
             if (!o) return raw->malformed(kTopicSegmentObservation, o.error());
             if (!raw->forwarded(kTopicSegmentObservation, o->camera_id, raw->windows.get(), info)) return;
             if (raw->handlers.on_window) raw->handlers.on_window(*o);
           });
         }),
      on(impl->objects,
         [raw] {
           take_all<livemap_wire_ObjectState>(raw->objects.get(), [raw](const livemap_wire_ObjectState& w, const dds_sample_info_t& info) {
             auto o = from_wire(w);
             if (!o) return raw->malformed(kTopicObjectState, o.error());
             if (!raw->from(kTopicObjectState, o->camera_id, raw->objects.get(), info)) return;  // a district's object: its camera_id is the district
             if (raw->handlers.on_object) raw->handlers.on_object(*o);
           });
         }),
  });
  if (!st) return std::move(st).error();
  return std::unique_ptr<CityLink>(new CityLink(std::move(impl)));
}

Status CityLink::start() { return impl_->loop->start(); }
void CityLink::stop() {
  if (impl_ && impl_->loop) impl_->loop->stop();
}

Status CityLink::publish(const fed::WindowPrior& r) {
  livemap_federation_WindowPrior w{};
  if (auto st = put_id(r.city_id, w.city_id, "city_id"); !st) return st;
  w.schema_version = kSchema;
  w.t_ms = r.t.ms();
  w.flow_vph = r.flow_vph;
  w.flow_sd_vph = r.flow_sd_vph;
  w.speed_mps = r.speed_mps;
  w.speed_sd_mps = r.speed_sd_mps;
  return write(impl_->priors.get(), w, kTopicWindowPrior);
}

Status CityLink::publish(const fed::SeparatorBelief& r) {
  const std::size_t n = r.keys.size();
  if (r.flow_mean.size() != n || r.speed_mean.size() != n || r.flow_cov.size() != triangle(n) || r.speed_cov.size() != triangle(n)) {
    return make_error(ErrorCode::kInvalidArgument, "separator belief: sizes disagree with its keys");
  }
  livemap_federation_SeparatorBelief w{};
  if (auto st = put_id(r.district_id, w.district_id, "district_id"); !st) return st;
  IdArray keys;
  if (auto st = put_ids(r.keys, keys); !st) return st;
  w.schema_version = kSchema;
  w.t_ms = r.t.ms();
  point(w.keys, keys);
  point(w.flow_mean, r.flow_mean);
  point(w.flow_cov, r.flow_cov);
  point(w.speed_mean, r.speed_mean);
  point(w.speed_cov, r.speed_cov);
  return write(impl_->beliefs.get(), w, kTopicSeparatorBelief);
}

Status CityLink::publish(const fed::DistrictParams& r) {
  if (r.split.size() > fed::kMaxDistrictSegments || r.flow_profile.size() > 262'144 || r.speed_profile.size() > 262'144) {
    return make_error(ErrorCode::kOutOfRange, fmt::format("district {}: more parameters than the wire holds", r.district_id));
  }
  livemap_federation_DistrictParams w{};
  if (auto st = put_id(r.district_id, w.district_id, "district_id"); !st) return st;
  w.schema_version = kSchema;
  w.t_fit_ms = r.t_fit.ms();
  w.flow_sd_vph_per_sqrt_km = r.flow_sd_vph_per_sqrt_km;
  w.speed_sd_mps_per_sqrt_km = r.speed_sd_mps_per_sqrt_km;
  w.flow_rw_sd_vph_per_sqrt_h = r.flow_rw_sd_vph_per_sqrt_h;
  w.speed_rw_sd_mps_per_sqrt_h = r.speed_rw_sd_mps_per_sqrt_h;
  w.prior_flow_vph = r.prior_flow_vph;
  w.prior_flow_sd_vph = r.prior_flow_sd_vph;
  w.prior_speed_mps = r.prior_speed_mps;
  w.prior_speed_sd_mps = r.prior_speed_sd_mps;
  w.profile_sd_scale = r.profile_sd_scale;
  std::vector<livemap_federation_SegmentSplit> split(r.split.size());
  for (std::size_t i = 0; i < r.split.size(); ++i) {
    if (auto st = put_id(r.split[i].first, split[i].segment_id, "segment_id"); !st) return st;
    split[i].share = r.split[i].second;
  }
  std::vector<livemap_federation_SegmentProfile> profiles[2];
  const std::vector<fed::SegmentProfile>* from[2] = {&r.flow_profile, &r.speed_profile};
  for (int q = 0; q < 2; ++q) {
    profiles[q].resize(from[q]->size());
    for (std::size_t i = 0; i < from[q]->size(); ++i) {
      const fed::SegmentProfile& in = (*from[q])[i];
      livemap_federation_SegmentProfile& out = profiles[q][i];
      if (auto st = put_id(in.segment_id, out.segment_id, "segment_id"); !st) return st;
      std::copy(in.mean.begin(), in.mean.end(), out.mean);
      std::copy(in.sd.begin(), in.sd.end(), out.sd);
      std::copy(in.n.begin(), in.n.end(), out.n);
    }
  }
  point(w.split, split);
  point(w.flow_profile, profiles[0]);
  point(w.speed_profile, profiles[1]);
  return write(impl_->params.get(), w, kTopicDistrictParams);
}

}  // namespace livemap::dds
