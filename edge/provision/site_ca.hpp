// The site's certificate authority for DDS Security (OMG DDS Security 1.1 builtin plugins):
// identities for every unit and the hub, the signed governance document and each
// participant's signed permissions, and a revocation list. The CA directory stays on the
// provisioning machine; units receive only what `issue_identity` writes.
//
//   CA/                          (livemap-provision ca init --dir CA)
//     identity_ca.pem, identity_ca.key        signs every identity certificate
//     permissions_ca.pem, permissions_ca.key  signs governance and permissions
//     governance.xml, governance.p7s          the site's rules (S/MIME signed)
//     crl.pem                                 revoked identities, signed by the identity CA
//     issued.json                             every identity issued: serial, subject, validity, revoked
//     update_ca.pem, update_ca.key            the update CA: the keyring of RAUC on every unit's image
//     update.pem, update.key                  signs update bundles (extended key usage codeSigning)
//
//   OUT/                         (livemap-provision identity --ca CA --camera ID -o OUT)
//     cert.pem, key.pem (0600)                the participant's ECDSA P-256 identity
//     permissions.xml, permissions.p7s        what it may publish and subscribe
//     identity_ca.pem, permissions_ca.pem, governance.p7s
//     crl.pem                                 (hub identities only: the hub refuses revoked units)
//
// Governance: unauthenticated participants refused, join access control on, discovery and
// liveliness encrypted, every submessage of every livemap topic encrypted and authenticated
// with AES-GCM under its endpoint's own keys, read and write access control on (why this
// level: governance_xml). Permissions: a unit may publish the edge topics only in its camera's
// partition ("cam/<id>") and subscribe only to HubAck in the ack partition; the hub subscribes
// to the edge topics in "cam/*" and publishes HubAck. A hub issued as a federation's district D
// also writes the district topics in "city/d/D" and reads "city/hub" (and the windows of
// "city/d/*"); one issued as the city hub writes "city/hub" and reads "city/d/*".
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"

namespace livemap::provision {

struct CaInit {
  std::filesystem::path dir;  // must not exist yet
  std::string site;           // goes into every subject's O=
  int days = 3650;            // the CAs' validity
  UtcTime now;
};
Status init_ca(const CaInit& request);

// The site's update signing key, for a CA made before `init_ca` wrote one: a separate CA
// (update_ca.pem, which units trust for updates only) and its code-signing certificate
// (update.pem/update.key, which signs RAUC bundles: boards/common/update-bundle.sh). Kept
// apart from the identity CA so that no unit's DDS identity, whose key is on the unit, can
// sign an update. Refuses to replace existing update keys.
Status init_update_key(const std::filesystem::path& ca_dir, UtcTime now, int days = 3650);

struct IdentityRequest {
  std::filesystem::path ca;
  std::string camera_id;      // a unit's identity ...
  std::string hub_id;         // ... or the hub's (exactly one of the two)
  // A hub's role in a federation (common/dds/federation.hpp): the district it may speak for,
  // or the city hub. Neither: the hub may not join a federation's link.
  std::string district;
  bool city = false;
  std::filesystem::path out;  // created; must not exist
  int days = 825;             // the identity's validity
  UtcTime now;
  std::optional<UtcTime> not_before;  // default: now − 1 h (clock spread between units)
};
struct IssuedIdentity {
  std::string subject;  // RFC 4514 form, e.g. "CN=cam-a,O=livemap demo"
  uint64_t serial = 0;
  UtcTime not_before, not_after;
};
Result<IssuedIdentity> issue_identity(const IdentityRequest& request);

// Adds the identities of `camera_id` (every serial issued for it) or of one `serial` to the
// CA's revocation list and re-signs it; copy CA/crl.pem to the hub's security directory
// (the hub reloads it). Returns the serials revoked now.
Result<std::vector<uint64_t>> revoke_identity(const std::filesystem::path& ca, const std::string& camera_id,
                                              std::optional<uint64_t> serial, UtcTime now);

// Checks an identity directory as `issue_identity` wrote it (every file present, the
// certificate issued by its identity_ca.pem and valid at `now`) and returns the camera it
// speaks as; an error names what is wrong (a hub's identity is not a camera's).
Result<std::string> identity_camera(const std::filesystem::path& dir, UtcTime now);
inline constexpr const char* kIdentityFiles[] = {"cert.pem", "key.pem", "identity_ca.pem", "permissions_ca.pem", "governance.p7s",
                                                 "permissions.p7s", "permissions.xml"};

// The permissions a participant is granted (the XML before signing), for tests and review.
// `district` / `city`: a hub's federation role (IdentityRequest).
std::string permissions_xml(const std::string& subject, bool hub, const std::string& camera_id, UtcTime not_before,
                            UtcTime not_after, const std::string& district = {}, bool city = false);
std::string governance_xml();

}  // namespace livemap::provision
