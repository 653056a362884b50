// ASPRS LAS 1.0–1.4 point clouds: a streaming reader (point formats 0–10, scale and offset,
// return numbers, classification, VLRs and EVLRs) and a writer for the same layout.
//
// The reader holds one chunk of records at a time, so a file larger than memory streams
// through it. It checks the header against the file before anything is read and refuses
// LASzip-compressed files (LAZ), which Debian 12 cannot decode, with the command that
// decompresses them. Layout: ASPRS "LAS Specification 1.4 – R15" (2019), tables 3–17.
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "common/core/result.hpp"

namespace livemap::pointcloud {

// One point, in the file's coordinates (scale and offset applied, file units).
struct LasPoint {
  double x = 0, y = 0, z = 0;
  uint16_t intensity = 0;
  uint8_t return_number = 0;     // 1 = first return; 0 where the file leaves it unset
  uint8_t number_of_returns = 0;
  uint8_t classification = 0;    // ASPRS class (2 = ground, 6 = building, 7/18 = noise)
  bool withheld = false;         // flagged to be ignored by the producer
  bool synthetic = false;
};

struct LasVlr {
  std::string user_id;
  uint16_t record_id = 0;
  std::string description;
  std::vector<uint8_t> data;
  bool extended = false;  // an EVLR (LAS 1.4, after the point records)
};

struct LasHeader {
  int version_major = 1, version_minor = 2;
  uint16_t global_encoding = 0;
  std::string system_identifier, generating_software;
  uint16_t header_size = 0;
  uint32_t offset_to_points = 0;
  int point_format = 0;          // 0–10
  uint16_t record_length = 0;    // may exceed the format's size (extra bytes)
  uint64_t point_count = 0;      // the 1.4 64-bit count where present, else the legacy one
  double scale[3] = {1, 1, 1};
  double offset[3] = {0, 0, 0};
  double min[3] = {0, 0, 0};
  double max[3] = {0, 0, 0};
  std::vector<LasVlr> vlrs;      // VLRs, then EVLRs

  bool wkt_flag() const { return (global_encoding & 0x10) != 0; }
  // The bytes a record of this point format holds at least (table 7–17 sizes).
  static int format_size(int point_format);
};

// The CRS a LAS file declares: the WKT record (2112) or the GeoTIFF keys (34735–34737).
struct LasCrs {
  std::string wkt;              // OGC WKT as the file stores it; empty if only keys
  std::string wkt_source;       // which record it came from, for messages
  int geokey_projected = 0;     // ProjectedCSTypeGeoKey (3072); 32767 = user-defined
  int geokey_geographic = 0;    // GeographicTypeGeoKey (2048)
  int geokey_vertical = 0;      // VerticalCSTypeGeoKey (4096)
  int geokey_vertical_units = 0;  // VerticalUnitsGeoKey (4099), an EPSG unit code
  int geokey_linear_units = 0;    // ProjLinearUnitsGeoKey (3076)
  bool has_geokeys = false;
  bool empty() const { return wkt.empty() && !has_geokeys; }
};

class LasReader {
 public:
  // Opens and checks a file: signature, version, header and record sizes, point format, the
  // point count against the file's size, the VLRs. Errors name the file and the field.
  static Result<LasReader> open(const std::filesystem::path& file);

  const LasHeader& header() const { return header_; }
  const std::filesystem::path& path() const { return path_; }
  LasCrs crs() const;

  // Decodes the next points into out (up to out.size()); returns how many were read, 0 at the
  // end. A short read (the file shrank under us) is an error.
  Result<std::size_t> read(std::span<LasPoint> out);
  // Streams every point from the start, chunk by chunk.
  Status for_each_chunk(const std::function<Status(std::span<const LasPoint>)>& fn, std::size_t chunk = 65536);
  Status rewind();

 private:
  LasReader() = default;
  std::filesystem::path path_;
  LasHeader header_;
  std::ifstream in_;
  uint64_t next_ = 0;
  std::vector<char> buffer_;
};

// Writes a LAS file (1.2 or 1.4; any point format the version allows). Used by tests, the
// benchmarks and tools that re-encode clouds; bounds and return counts are computed.
struct LasWriteOptions {
  int version_minor = 2;
  int point_format = 3;
  double scale[3] = {0.01, 0.01, 0.01};
  double offset[3] = {0, 0, 0};
  std::string wkt;              // stored as a 2112 record (and the WKT flag set in 1.4)
};
Status write_las(const std::filesystem::path& file, std::span<const LasPoint> points, const LasWriteOptions& options = {});

}  // namespace livemap::pointcloud
