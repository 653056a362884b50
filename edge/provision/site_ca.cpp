#include "edge/provision/site_ca.hpp"

#include <sys/stat.h>

#include <ctime>
#include <fstream>
#include <memory>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/rand.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>

#include "common/dds/federation.hpp"
#include "common/dds/link.hpp"

namespace livemap::provision {
namespace {

namespace fs = std::filesystem;

template <class T, void (*F)(T*)>
struct Deleter {
  void operator()(T* p) const { F(p); }
};
using KeyPtr = std::unique_ptr<EVP_PKEY, Deleter<EVP_PKEY, EVP_PKEY_free>>;
using CertPtr = std::unique_ptr<X509, Deleter<X509, X509_free>>;
using CrlPtr = std::unique_ptr<X509_CRL, Deleter<X509_CRL, X509_CRL_free>>;
using BioPtr = std::unique_ptr<BIO, Deleter<BIO, BIO_free_all>>;
using Pkcs7Ptr = std::unique_ptr<PKCS7, Deleter<PKCS7, PKCS7_free>>;

// The edge topics (what a unit publishes) and the ack topic, as on the wire.
const char* const kEdgeTopics[] = {dds::kTopicObjectState, dds::kTopicSegmentObservation, dds::kTopicSkyObservation,
                                   dds::kTopicMovableObjectEvent, dds::kTopicEdgeHealth, dds::kTopicCameraInfo};

Error ssl_error(const std::string& what) {
  std::string detail;
  for (unsigned long e = ERR_get_error(); e != 0; e = ERR_get_error()) {
    char buf[256];
    ERR_error_string_n(e, buf, sizeof buf);
    if (!detail.empty()) detail += "; ";
    detail += buf;
  }
  return Error{ErrorCode::kInternal, what + (detail.empty() ? "" : ": " + detail)};
}

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// xs:dateTime in UTC without a zone suffix, as the DDS Security permissions schema uses.
std::string xml_time(UtcTime t) {
  const std::time_t s = static_cast<std::time_t>(t.ms() / 1000);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  return buf;
}

Status write_text(const fs::path& p, const std::string& text, mode_t mode = 0644) {
  const fs::path tmp = p.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return make_error(ErrorCode::kUnavailable, "cannot write " + tmp.string());
    out << text;
    if (!out.flush()) return make_error(ErrorCode::kUnavailable, "cannot write " + tmp.string());
  }
  if (::chmod(tmp.c_str(), mode) != 0) return make_error(ErrorCode::kUnavailable, "cannot set the mode of " + tmp.string());
  std::error_code ec;
  fs::rename(tmp, p, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot rename " + tmp.string() + ": " + ec.message());
  return ok();
}

Result<std::string> read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read " + p.string());
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

template <class Write>
Result<std::string> pem(Write write) {
  BioPtr bio(BIO_new(BIO_s_mem()));
  if (!bio || write(bio.get()) != 1) return ssl_error("PEM encoding");
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio.get(), &data);
  return std::string(data, static_cast<std::size_t>(n));
}

// Reads one PEM object with `read` (PEM_read_bio_PrivateKey, PEM_read_bio_X509).
template <class Ptr, class Read>
Result<Ptr> read_pem(const fs::path& p, Read read, const char* what) {
  auto text = read_text(p);
  if (!text) return std::move(text).error();
  BioPtr bio(BIO_new_mem_buf(text->data(), static_cast<int>(text->size())));
  Ptr obj(read(bio.get(), nullptr, nullptr, nullptr));
  if (!obj) return ssl_error(std::string("reading the ") + what + " " + p.string());
  return obj;
}
Result<KeyPtr> read_key(const fs::path& p) { return read_pem<KeyPtr>(p, PEM_read_bio_PrivateKey, "key"); }
Result<CertPtr> read_cert(const fs::path& p) { return read_pem<CertPtr>(p, PEM_read_bio_X509, "certificate"); }

uint64_t random_serial() {
  uint64_t v = 0;
  RAND_bytes(reinterpret_cast<unsigned char*>(&v), sizeof v);
  return (v >> 1) | 1;  // positive, never 0
}

bool add_ext(X509* cert, X509* issuer, int nid, const char* value) {
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, issuer, cert, nullptr, nullptr, 0);
  X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value);
  if (!ext) return false;
  const bool added = X509_add_ext(cert, ext, -1) == 1;
  X509_EXTENSION_free(ext);
  return added;
}

// A certificate and its private key as PEM files (the key 0600).
Status write_cert_and_key(const fs::path& cert_path, const fs::path& key_path, X509* cert, EVP_PKEY* key) {
  auto cert_pem = pem([&](BIO* b) { return PEM_write_bio_X509(b, cert); });
  auto key_pem = pem([&](BIO* b) { return PEM_write_bio_PrivateKey(b, key, nullptr, nullptr, 0, nullptr, nullptr); });
  if (!cert_pem) return std::move(cert_pem).error();
  if (!key_pem) return std::move(key_pem).error();
  if (auto st = write_text(cert_path, *cert_pem); !st) return st;
  return write_text(key_path, *key_pem, 0600);
}

// A certificate for `key` with `subject`, signed by the issuer (itself when null).
Result<CertPtr> make_cert(EVP_PKEY* key, const std::vector<std::pair<std::string, std::string>>& subject, uint64_t serial,
                          UtcTime not_before, UtcTime not_after, X509* issuer, EVP_PKEY* issuer_key, bool ca,
                          const char* extended_usage = nullptr) {
  CertPtr cert(X509_new());
  if (!cert || X509_set_version(cert.get(), 2) != 1) return ssl_error("creating a certificate");
  ASN1_INTEGER_set_uint64(X509_get_serialNumber(cert.get()), serial);
  ASN1_TIME_set(X509_getm_notBefore(cert.get()), static_cast<std::time_t>(not_before.ms() / 1000));
  ASN1_TIME_set(X509_getm_notAfter(cert.get()), static_cast<std::time_t>(not_after.ms() / 1000));
  X509_NAME* name = X509_get_subject_name(cert.get());
  for (const auto& [k, v] : subject) {
    if (X509_NAME_add_entry_by_txt(name, k.c_str(), MBSTRING_UTF8, reinterpret_cast<const unsigned char*>(v.c_str()), -1, -1, 0) != 1) {
      return ssl_error("certificate subject " + k + "=" + v);
    }
  }
  X509_set_issuer_name(cert.get(), issuer ? X509_get_subject_name(issuer) : name);
  X509_set_pubkey(cert.get(), key);
  X509* signer = issuer ? issuer : cert.get();
  const bool exts = ca ? add_ext(cert.get(), signer, NID_basic_constraints, "critical,CA:TRUE") &&
                             add_ext(cert.get(), signer, NID_key_usage, "critical,keyCertSign,cRLSign,digitalSignature") &&
                             add_ext(cert.get(), signer, NID_subject_key_identifier, "hash")
                       : add_ext(cert.get(), signer, NID_basic_constraints, "critical,CA:FALSE") &&
                             add_ext(cert.get(), signer, NID_key_usage,
                                     extended_usage ? "critical,digitalSignature" : "critical,digitalSignature,keyAgreement") &&
                             (!extended_usage || add_ext(cert.get(), signer, NID_ext_key_usage, extended_usage));
  if (!exts) return ssl_error("certificate extensions");
  if (X509_sign(cert.get(), issuer_key ? issuer_key : key, EVP_sha256()) == 0) return ssl_error("signing the certificate");
  return cert;
}

// S/MIME (multipart/signed, detached, text) as `openssl smime -sign -text` writes it, which
// Cyclone's access-control plugin verifies against the permissions CA.
Result<std::string> smime_sign(const std::string& document, X509* signer, EVP_PKEY* key) {
  BioPtr in(BIO_new_mem_buf(document.data(), static_cast<int>(document.size())));
  const int flags = PKCS7_DETACHED | PKCS7_STREAM | PKCS7_TEXT;
  Pkcs7Ptr p7(PKCS7_sign(signer, key, nullptr, in.get(), flags));
  if (!p7) return ssl_error("signing a document");
  BioPtr out(BIO_new(BIO_s_mem()));
  if (SMIME_write_PKCS7(out.get(), p7.get(), in.get(), flags) != 1) return ssl_error("writing S/MIME");
  char* data = nullptr;
  const long n = BIO_get_mem_data(out.get(), &data);
  return std::string(data, static_cast<std::size_t>(n));
}

struct Ca {
  CertPtr identity_cert, permissions_cert;
  KeyPtr identity_key, permissions_key;
  nlohmann::json issued;
  std::string site;
};

Result<Ca> open_ca(const fs::path& dir) {
  if (!fs::is_directory(dir)) return make_error(ErrorCode::kNotFound, "CA directory " + dir.string() + " does not exist (livemap-provision ca init)");
  Ca ca;
  auto ic = read_cert(dir / "identity_ca.pem");
  if (!ic) return std::move(ic).error();
  auto ik = read_key(dir / "identity_ca.key");
  if (!ik) return std::move(ik).error();
  auto pc = read_cert(dir / "permissions_ca.pem");
  if (!pc) return std::move(pc).error();
  auto pk = read_key(dir / "permissions_ca.key");
  if (!pk) return std::move(pk).error();
  auto issued = read_text(dir / "issued.json");
  if (!issued) return std::move(issued).error();
  try {
    ca.issued = nlohmann::json::parse(*issued);
    ca.site = ca.issued.at("site").get<std::string>();
    (void)ca.issued.at("identities").size();
  } catch (const std::exception& e) {
    return make_error(ErrorCode::kCorrupt, (dir / "issued.json").string() + " is not a livemap CA index: " + e.what());
  }
  ca.identity_cert = std::move(*ic);
  ca.identity_key = std::move(*ik);
  ca.permissions_cert = std::move(*pc);
  ca.permissions_key = std::move(*pk);
  return ca;
}

// The CRL of every revoked serial, signed by the identity CA, valid until the CA expires.
Status write_crl(const fs::path& dir, const Ca& ca, UtcTime now) {
  CrlPtr crl(X509_CRL_new());
  if (!crl || X509_CRL_set_version(crl.get(), 1) != 1) return ssl_error("creating the revocation list");
  X509_CRL_set_issuer_name(crl.get(), X509_get_subject_name(ca.identity_cert.get()));
  ASN1_TIME* last = ASN1_TIME_set(nullptr, static_cast<std::time_t>(now.ms() / 1000));
  X509_CRL_set1_lastUpdate(crl.get(), last);
  ASN1_TIME_free(last);
  X509_CRL_set1_nextUpdate(crl.get(), X509_get0_notAfter(ca.identity_cert.get()));
  for (const auto& id : ca.issued["identities"]) {
    if (!id.value("revoked", false)) continue;
    X509_REVOKED* r = X509_REVOKED_new();
    ASN1_INTEGER* serial = ASN1_INTEGER_new();
    ASN1_INTEGER_set_uint64(serial, id.at("serial").get<uint64_t>());
    X509_REVOKED_set_serialNumber(r, serial);
    ASN1_INTEGER_free(serial);
    ASN1_TIME* when = ASN1_TIME_set(nullptr, static_cast<std::time_t>(id.value("revoked_ms", now.ms()) / 1000));
    X509_REVOKED_set_revocationDate(r, when);
    ASN1_TIME_free(when);
    X509_CRL_add0_revoked(crl.get(), r);
  }
  X509_CRL_sort(crl.get());
  if (X509_CRL_sign(crl.get(), ca.identity_key.get(), EVP_sha256()) == 0) return ssl_error("signing the revocation list");
  auto text = pem([&](BIO* b) { return PEM_write_bio_X509_CRL(b, crl.get()); });
  if (!text) return std::move(text).error();
  return write_text(dir / "crl.pem", *text);
}

Status copy_into(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot copy " + from.string() + " to " + to.string() + ": " + ec.message());
  return ok();
}

}  // namespace

std::string governance_xml() {
  // Domain ids 0..230 (the DDS Security schema's range): the site's rules do not depend on its domain id.
  //
  // Each livemap topic is protected at the submessage level (metadata_protection_kind ENCRYPT):
  // every DATA, HEARTBEAT, GAP and ACKNACK of its endpoints is AES-GCM encrypted and
  // authenticated with the writer's (or reader's) own keys, which go only to the matched
  // endpoints access control allowed. That covers the payload, the sequence numbers and the
  // inline QoS. Payload protection on top (data_protection_kind) would only add value through a
  // relay or persistence service that must not read the data, which a site does not have; it
  // costs a second key derivation and cipher pass per sample in Cyclone 0.10 (secured ingest
  // 0.47 of the plain rate with it, 0.56-0.58 without). RTPS-message protection would be
  // cheaper still, but its key is the participant's, shared with every participant that
  // authenticates (every unit), so a unit on the same network could read another's records.
  return R"(<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range><min>0</min><max>230</max></id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>livemap_*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
)";
}

std::string permissions_xml(const std::string& subject, bool hub, const std::string& camera_id, UtcTime not_before,
                            UtcTime not_after, const std::string& district, bool city) {
  auto topics = [](const auto& names) {
    std::string out = "<topics>";
    for (const char* n : names) out += fmt::format("<topic>{}</topic>", n);
    return out + "</topics>";
  };
  const std::string edge_topics = topics(kEdgeTopics);
  const std::string ack_topic = topics(std::initializer_list<const char*>{dds::kTopicHubAck});
  const std::string own = dds::camera_partition(camera_id);
  const std::string publish =
      hub ? fmt::format("<publish>{}<partitions><partition>{}</partition></partitions></publish>", ack_topic, dds::kAckPartition)
          : fmt::format("<publish>{}<partitions><partition>{}</partition></partitions></publish>", edge_topics, xml_escape(own));
  const std::string subscribe =
      hub ? fmt::format("<subscribe>{}<partitions><partition>{}</partition></partitions></subscribe>", edge_topics, dds::camera_partition("*"))
          : fmt::format("<subscribe>{}<partitions><partition>{}</partition></partitions></subscribe>", ack_topic,
                        dds::kAckPartition);
  // A hub issued for a federation role: a district writes the district topics only in its own
  // partition and reads the city hub's and the other districts' forwarded windows; the city
  // hub writes its topics in its partition and reads every district's. So the partition a
  // sample comes from names the district that sent it (the city checks the ids against it).
  const auto part = [](const std::string& p) { return fmt::format("<partitions><partition>{}</partition></partitions>", xml_escape(p)); };
  std::string fed_rules;
  if (hub && !district.empty()) {
    fed_rules = fmt::format("<publish>{}{}</publish>\n        <subscribe>{}{}</subscribe>\n        <subscribe>{}{}</subscribe>",
                            topics(dds::kDistrictTopics), part(dds::district_partition(district)), topics(dds::kCityTopics),
                            part(dds::kCityHubPartition), topics(std::initializer_list<const char*>{dds::kTopicSegmentObservation}),
                            part(dds::kDistrictPartitions));
  } else if (hub && city) {
    fed_rules = fmt::format("<publish>{}{}</publish>\n        <subscribe>{}{}</subscribe>", topics(dds::kCityTopics),
                            part(dds::kCityHubPartition), topics(dds::kDistrictTopics), part(dds::kDistrictPartitions));
  }
  const std::string federation =
      fed_rules.empty() ? std::string()
                        : fmt::format("\n      <allow_rule>\n        <domains><id_range><min>0</min><max>230</max></id_range></domains>\n"
                                      "        {}\n      </allow_rule>",
                                      fed_rules);
  return fmt::format(R"(<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{}">
      <subject_name>{}</subject_name>
      <validity><not_before>{}</not_before><not_after>{}</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>230</max></id_range></domains>
        {}
        {}
      </allow_rule>{}
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
)",
                     xml_escape(hub ? "hub" : "camera " + camera_id), xml_escape(subject), xml_time(not_before), xml_time(not_after), publish,
                     subscribe, federation);
}

// The update CA and its code-signing key (site_ca.hpp), written into `dir`.
Status write_update_keys(const fs::path& dir, const std::string& site, UtcTime now, int days) {
  const UtcTime from = now - std::chrono::hours(1);
  const UtcTime until = now + std::chrono::hours(24) * days;
  KeyPtr ca_key(EVP_EC_gen("P-256"));
  KeyPtr key(EVP_EC_gen("P-256"));
  if (!ca_key || !key) return ssl_error("generating the update keys");
  auto ca = make_cert(ca_key.get(), {{"O", "livemap " + site}, {"CN", "livemap update_ca"}}, random_serial(), from, until, nullptr, nullptr,
                      true);
  if (!ca) return std::move(ca).error();
  auto signer = make_cert(key.get(), {{"O", "livemap " + site}, {"CN", "livemap update signing"}}, random_serial(), from, until, ca->get(),
                          ca_key.get(), false, "critical,codeSigning");
  if (!signer) return std::move(signer).error();
  if (auto st = write_cert_and_key(dir / "update_ca.pem", dir / "update_ca.key", ca->get(), ca_key.get()); !st) return st;
  return write_cert_and_key(dir / "update.pem", dir / "update.key", signer->get(), key.get());
}

Status init_ca(const CaInit& request) {
  if (request.dir.empty()) return make_error(ErrorCode::kInvalidArgument, "no CA directory");
  if (fs::exists(request.dir)) return make_error(ErrorCode::kInvalidArgument, "CA directory " + request.dir.string() + " exists; refusing to overwrite a CA");
  if (request.site.empty()) return make_error(ErrorCode::kInvalidArgument, "no site name for the CA");
  const fs::path tmp = request.dir.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot create " + tmp.string() + ": " + ec.message());
  fs::permissions(tmp, fs::perms::owner_all, ec);
  const UtcTime from = request.now - std::chrono::hours(1);
  const UtcTime until = request.now + std::chrono::hours(24) * request.days;
  Ca ca;
  ca.site = request.site;
  for (const auto& [name, cert, key] : {std::tuple{"identity_ca", &ca.identity_cert, &ca.identity_key},
                                        std::tuple{"permissions_ca", &ca.permissions_cert, &ca.permissions_key}}) {
    KeyPtr k(EVP_EC_gen("P-256"));
    if (!k) return ssl_error("generating the CA key");
    auto c = make_cert(k.get(), {{"O", "livemap " + request.site}, {"CN", std::string("livemap ") + name}}, random_serial(), from, until,
                       nullptr, nullptr, true);
    if (!c) return std::move(c).error();
    if (auto st = write_cert_and_key(tmp / (std::string(name) + ".pem"), tmp / (std::string(name) + ".key"), c->get(), k.get()); !st) {
      return st;
    }
    *cert = std::move(*c);
    *key = std::move(k);
  }
  const std::string gov = governance_xml();
  auto signed_gov = smime_sign(gov, ca.permissions_cert.get(), ca.permissions_key.get());
  if (!signed_gov) return std::move(signed_gov).error();
  ca.issued = {{"site", request.site}, {"created", request.now.iso8601()}, {"identities", nlohmann::json::array()}};
  for (const auto& st : {write_text(tmp / "governance.xml", gov), write_text(tmp / "governance.p7s", *signed_gov),
                         write_text(tmp / "issued.json", ca.issued.dump(2) + "\n"), write_crl(tmp, ca, request.now),
                         write_update_keys(tmp, request.site, request.now, request.days)}) {
    if (!st) return st;
  }
  fs::rename(tmp, request.dir, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot rename " + tmp.string() + ": " + ec.message());
  return ok();
}

Result<IssuedIdentity> issue_identity(const IdentityRequest& request) {
  const bool hub = !request.hub_id.empty();
  if (hub == !request.camera_id.empty()) return make_error(ErrorCode::kInvalidArgument, "give exactly one of a camera id and a hub id");
  const std::string id = hub ? request.hub_id : request.camera_id;
  if (id.size() > 31 || id.find_first_of(",=+<>#;\\\"/*?") != std::string::npos) {
    return make_error(ErrorCode::kInvalidArgument, "identity \"" + id + "\" must be at most 31 characters without , = + < > # ; \\ \" / * ?");
  }
  if ((!request.district.empty() || request.city) && !hub) {
    return make_error(ErrorCode::kInvalidArgument, "a federation role (district or city) is a hub identity's; give a hub id");
  }
  if (!request.district.empty() && request.city) return make_error(ErrorCode::kInvalidArgument, "a hub is a district or the city hub, not both");
  if (request.district.size() > 31 || request.district.find_first_of(",=+<>#;\\\"/*?[]") != std::string::npos) {
    return make_error(ErrorCode::kInvalidArgument,
                      "district \"" + request.district + "\" must be at most 31 characters without , = + < > # ; \\ \" / * ? [ ]");
  }
  if (request.out.empty() || fs::exists(request.out)) {
    return make_error(ErrorCode::kInvalidArgument, "identity directory " + request.out.string() + " exists (or none given); refusing to overwrite");
  }
  auto ca = open_ca(request.ca);
  if (!ca) return std::move(ca).error();
  const UtcTime not_before = request.not_before.value_or(request.now - std::chrono::hours(1));
  const UtcTime not_after = not_before + std::chrono::hours(24) * request.days;
  const std::string org = "livemap " + ca->site;
  const std::string role = hub ? "hub" : "camera";
  const std::string subject = fmt::format("CN={},OU={},O={}", id, role, org);
  const uint64_t serial = random_serial();
  KeyPtr key(EVP_EC_gen("P-256"));
  if (!key) return ssl_error("generating the identity key");
  auto cert = make_cert(key.get(), {{"O", org}, {"OU", role}, {"CN", id}}, serial, not_before, not_after, ca->identity_cert.get(),
                        ca->identity_key.get(), false);
  if (!cert) return std::move(cert).error();
  const std::string perms = permissions_xml(subject, hub, request.camera_id, not_before, not_after, request.district, request.city);
  auto signed_perms = smime_sign(perms, ca->permissions_cert.get(), ca->permissions_key.get());
  if (!signed_perms) return std::move(signed_perms).error();
  const fs::path tmp = request.out.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot create " + tmp.string() + ": " + ec.message());
  for (const auto& st : {write_cert_and_key(tmp / "cert.pem", tmp / "key.pem", cert->get(), key.get()),
                         write_text(tmp / "permissions.xml", perms), write_text(tmp / "permissions.p7s", *signed_perms),
                         copy_into(request.ca / "identity_ca.pem", tmp / "identity_ca.pem"),
                         copy_into(request.ca / "permissions_ca.pem", tmp / "permissions_ca.pem"),
                         copy_into(request.ca / "governance.p7s", tmp / "governance.p7s")}) {
    if (!st) return st.error();
  }
  if (hub) {
    if (auto st = copy_into(request.ca / "crl.pem", tmp / "crl.pem"); !st) return st.error();
  }
  ca->issued["identities"].push_back({{"serial", serial}, {"role", role}, {"id", id}, {"subject", subject},
                                      {"not_before", not_before.iso8601()}, {"not_after", not_after.iso8601()}, {"revoked", false}});
  if (auto st = write_text(request.ca / "issued.json", ca->issued.dump(2) + "\n"); !st) return st.error();
  fs::rename(tmp, request.out, ec);
  if (ec) return make_error(ErrorCode::kUnavailable, "cannot rename " + tmp.string() + ": " + ec.message());
  return IssuedIdentity{subject, serial, not_before, not_after};
}

Result<std::string> identity_camera(const fs::path& dir, UtcTime now) {
  for (const char* f : kIdentityFiles) {
    if (!fs::exists(dir / f)) return make_error(ErrorCode::kNotFound, "identity " + dir.string() + " has no " + f + " (livemap-provision identity writes it)");
  }
  auto cert = read_cert(dir / "cert.pem");
  if (!cert) return std::move(cert).error();
  auto ca = read_cert(dir / "identity_ca.pem");
  if (!ca) return std::move(ca).error();
  EVP_PKEY* ca_key = X509_get0_pubkey(ca->get());
  if (!ca_key || X509_verify(cert->get(), ca_key) != 1) {
    ERR_clear_error();
    return make_error(ErrorCode::kInvalidArgument, "identity " + dir.string() + ": cert.pem is not issued by its identity_ca.pem");
  }
  const std::time_t t = static_cast<std::time_t>(now.ms() / 1000);
  if (X509_cmp_time(X509_get0_notAfter(cert->get()), const_cast<std::time_t*>(&t)) <= 0) {
    return make_error(ErrorCode::kInvalidArgument, "identity " + dir.string() + ": cert.pem has expired");
  }
  auto entry = [&](int nid) {
    const X509_NAME* name = X509_get_subject_name(cert->get());
    const int at = X509_NAME_get_index_by_NID(name, nid, -1);
    if (at < 0) return std::string();
    const ASN1_STRING* v = X509_NAME_ENTRY_get_data(X509_NAME_get_entry(name, at));
    return std::string(reinterpret_cast<const char*>(ASN1_STRING_get0_data(v)), static_cast<std::size_t>(ASN1_STRING_length(v)));
  };
  if (entry(NID_organizationalUnitName) != "camera") {
    return make_error(ErrorCode::kInvalidArgument, "identity " + dir.string() + " is not a camera's (OU=" + entry(NID_organizationalUnitName) + ")");
  }
  return entry(NID_commonName);
}

Result<std::vector<uint64_t>> revoke_identity(const fs::path& dir, const std::string& camera_id, std::optional<uint64_t> serial,
                                              UtcTime now) {
  auto ca = open_ca(dir);
  if (!ca) return std::move(ca).error();
  std::vector<uint64_t> revoked;
  bool found = false;
  for (auto& id : ca->issued["identities"]) {
    const bool match = serial ? id.at("serial").get<uint64_t>() == *serial : (id.value("role", "") == "camera" && id.value("id", "") == camera_id);
    if (!match) continue;
    found = true;
    if (id.value("revoked", false)) continue;
    id["revoked"] = true;
    id["revoked_ms"] = now.ms();
    revoked.push_back(id.at("serial").get<uint64_t>());
  }
  if (!found) {
    return make_error(ErrorCode::kNotFound, serial ? fmt::format("no identity with serial {} was issued by this CA", *serial)
                                                   : "no identity was issued for camera \"" + camera_id + "\" by this CA");
  }
  if (auto st = write_crl(dir, *ca, now); !st) return st.error();
  if (auto st = write_text(dir / "issued.json", ca->issued.dump(2) + "\n"); !st) return st.error();
  return revoked;
}

Status init_update_key(const fs::path& dir, UtcTime now, int days) {
  auto ca = open_ca(dir);
  if (!ca) return std::move(ca).error();
  if (fs::exists(dir / "update_ca.pem") || fs::exists(dir / "update.key")) {
    return make_error(ErrorCode::kInvalidArgument, (dir / "update_ca.pem").string() + " exists; refusing to replace the site's update key");
  }
  return write_update_keys(dir, ca->site, now, days);
}

}  // namespace livemap::provision
