#include "common/pointcloud/las.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <system_error>

#include <fmt/format.h>

namespace livemap::pointcloud {
namespace {

// LAS is little-endian; every machine livemap runs on (x86-64, arm64) is too.
template <class T>
T get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
template <class T>
void put(std::vector<char>& out, std::size_t at, T v) {
  std::memcpy(out.data() + at, &v, sizeof v);
}
std::string fixed_string(const char* p, std::size_t n) {
  std::size_t len = 0;
  while (len < n && p[len] != '\0') ++len;
  return std::string(p, len);
}

constexpr std::size_t kVlrHeader = 54;
constexpr std::size_t kEvlrHeader = 60;

Error las_error(const std::filesystem::path& f, const std::string& what) {
  return make_error(ErrorCode::kCorrupt, fmt::format("LAS {}: {}", f.string(), what));
}

}  // namespace

int LasHeader::format_size(int f) {
  static constexpr int kSize[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
  return f >= 0 && f <= 10 ? kSize[f] : 0;
}

Result<LasReader> LasReader::open(const std::filesystem::path& file) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) return make_error(ErrorCode::kNotFound, fmt::format("LAS {}: cannot be read: {}", file.string(), ec.message()));
  LasReader r;
  r.path_ = file;
  r.in_.open(file, std::ios::binary);
  if (!r.in_) return make_error(ErrorCode::kIo, fmt::format("LAS {}: cannot be opened", file.string()));
  char h[375] = {};
  const std::size_t got = static_cast<std::size_t>(r.in_.read(h, sizeof h).gcount());
  r.in_.clear();
  if (got < 4 || std::memcmp(h, "LASF", 4) != 0) return las_error(file, "no \"LASF\" file signature: not a LAS file");
  if (got < 227) return las_error(file, fmt::format("truncated: {} bytes, less than the 227-byte public header", size));
  LasHeader& hd = r.header_;
  hd.global_encoding = get<uint16_t>(h + 6);
  hd.version_major = static_cast<uint8_t>(h[24]);
  hd.version_minor = static_cast<uint8_t>(h[25]);
  hd.system_identifier = fixed_string(h + 26, 32);
  hd.generating_software = fixed_string(h + 58, 32);
  hd.header_size = get<uint16_t>(h + 94);
  hd.offset_to_points = get<uint32_t>(h + 96);
  const uint32_t n_vlr = get<uint32_t>(h + 100);
  const int raw_format = static_cast<uint8_t>(h[104]);
  hd.record_length = get<uint16_t>(h + 105);
  hd.point_count = get<uint32_t>(h + 107);
  for (int i = 0; i < 3; ++i) {
    hd.scale[i] = get<double>(h + 131 + 8 * i);
    hd.offset[i] = get<double>(h + 155 + 8 * i);
    hd.max[i] = get<double>(h + 179 + 16 * i);
    hd.min[i] = get<double>(h + 187 + 16 * i);
  }
  if (hd.version_major != 1 || hd.version_minor > 4) {
    return las_error(file, fmt::format("version {}.{}: this reader takes LAS 1.0–1.4", hd.version_major, hd.version_minor));
  }
  // LASzip marks compressed records by setting bit 7 (and, in old writers, bit 6) of the format.
  bool laz = (raw_format & 0xC0) != 0 || file.extension() == ".laz" || file.extension() == ".LAZ";
  if (laz) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("LAS {}: point data format {} is LASzip-compressed (LAZ), which livemap does not decode "
                                  "(Debian 12 packages no LASzip). Decompress it first, e.g. `laszip -i {} -o out.las` "
                                  "(LAStools) or `pdal translate {} out.las`",
                                  file.string(), raw_format, file.filename().string(), file.filename().string()));
  }
  hd.point_format = raw_format;
  const int min_header = hd.version_minor >= 4 ? 375 : hd.version_minor == 3 ? 235 : 227;
  if (hd.header_size < min_header) {
    return las_error(file, fmt::format("header size {} is less than LAS 1.{} requires ({})", hd.header_size, hd.version_minor, min_header));
  }
  if (hd.header_size > size) return las_error(file, fmt::format("truncated: header size {} but the file has {} bytes", hd.header_size, size));
  if (hd.point_format > 10 || (hd.version_minor < 4 && hd.point_format > 5)) {
    return las_error(file, fmt::format("point data format {} is unknown to LAS 1.{} (formats 0–{})", hd.point_format,
                                       hd.version_minor, hd.version_minor < 4 ? 5 : 10));
  }
  if (hd.record_length < LasHeader::format_size(hd.point_format)) {
    return las_error(file, fmt::format("point data record length {} is shorter than point format {} needs ({})", hd.record_length,
                                       hd.point_format, LasHeader::format_size(hd.point_format)));
  }
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(hd.scale[i]) || hd.scale[i] == 0 || !std::isfinite(hd.offset[i])) {
      return las_error(file, fmt::format("{} scale factor {} / offset {} is not usable", "xyz"[i], hd.scale[i], hd.offset[i]));
    }
  }
  uint64_t evlr_start = 0;
  uint32_t n_evlr = 0;
  if (hd.version_minor >= 4) {
    evlr_start = get<uint64_t>(h + 235);
    n_evlr = get<uint32_t>(h + 243);
    const uint64_t count64 = get<uint64_t>(h + 247);
    // Legacy count 0 with a 64-bit count, or both equal: the 64-bit one is the truth.
    if (count64 != 0 || hd.point_count == 0) hd.point_count = count64;
  }
  if (hd.offset_to_points < hd.header_size || hd.offset_to_points > size) {
    return las_error(file, fmt::format("offset to point data {} lies outside the file (header {} bytes, file {} bytes)",
                                       hd.offset_to_points, hd.header_size, size));
  }
  // VLRs sit between the header and the points.
  std::size_t at = hd.header_size;
  for (uint32_t v = 0; v < n_vlr; ++v) {
    if (at + kVlrHeader > hd.offset_to_points) {
      return las_error(file, fmt::format("VLR {} of {} runs past the offset to point data ({})", v + 1, n_vlr, hd.offset_to_points));
    }
    char vh[kVlrHeader];
    r.in_.seekg(static_cast<std::streamoff>(at));
    r.in_.read(vh, kVlrHeader);
    LasVlr vlr;
    vlr.user_id = fixed_string(vh + 2, 16);
    vlr.record_id = get<uint16_t>(vh + 18);
    const uint16_t len = get<uint16_t>(vh + 20);
    vlr.description = fixed_string(vh + 22, 32);
    if (at + kVlrHeader + len > hd.offset_to_points) {
      return las_error(file, fmt::format("VLR {} ({} {}) of {} bytes runs past the offset to point data", v + 1, vlr.user_id,
                                         vlr.record_id, len));
    }
    vlr.data.resize(len);
    r.in_.read(reinterpret_cast<char*>(vlr.data.data()), len);
    if (vlr.user_id == "laszip encoded") {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("LAS {}: carries a LASzip VLR: the points are LAZ-compressed; decompress them first "
                                    "(`laszip -i in.laz -o out.las` or `pdal translate in.laz out.las`)", file.string()));
    }
    hd.vlrs.push_back(std::move(vlr));
    at += kVlrHeader + len;
  }
  const uint64_t data_bytes = hd.point_count * hd.record_length;
  const uint64_t data_end = static_cast<uint64_t>(hd.offset_to_points) + data_bytes;
  if (hd.point_count > (size - hd.offset_to_points) / std::max<uint16_t>(hd.record_length, 1) || data_end > size) {
    return las_error(file, fmt::format("header's point count {} needs {} bytes of {}-byte records after offset {}, but the file "
                                       "has {} bytes there (truncated, or a wrong count): {} whole records",
                                       hd.point_count, data_bytes, hd.record_length, hd.offset_to_points, size - hd.offset_to_points,
                                       (size - hd.offset_to_points) / hd.record_length));
  }
  if (n_evlr > 0) {
    if (evlr_start < data_end || evlr_start > size) {
      return las_error(file, fmt::format("start of first EVLR {} is not after the point records (which end at {}) and inside the "
                                         "file ({} bytes)", evlr_start, data_end, size));
    }
    uint64_t e = evlr_start;
    for (uint32_t v = 0; v < n_evlr; ++v) {
      if (e + kEvlrHeader > size) return las_error(file, fmt::format("EVLR {} of {} runs past the end of the file", v + 1, n_evlr));
      char vh[kEvlrHeader];
      r.in_.seekg(static_cast<std::streamoff>(e));
      r.in_.read(vh, kEvlrHeader);
      LasVlr vlr;
      vlr.extended = true;
      vlr.user_id = fixed_string(vh + 2, 16);
      vlr.record_id = get<uint16_t>(vh + 18);
      const uint64_t len = get<uint64_t>(vh + 20);
      vlr.description = fixed_string(vh + 28, 32);
      if (len > size - e - kEvlrHeader) {
        return las_error(file, fmt::format("EVLR {} ({} {}) of {} bytes runs past the end of the file", v + 1, vlr.user_id, vlr.record_id, len));
      }
      // Only the CRS records are kept in memory; waveform data and the like are skipped.
      if (vlr.user_id == "LASF_Projection") {
        vlr.data.resize(static_cast<std::size_t>(len));
        r.in_.read(reinterpret_cast<char*>(vlr.data.data()), static_cast<std::streamsize>(len));
      }
      hd.vlrs.push_back(std::move(vlr));
      e += kEvlrHeader + len;
    }
  }
  if (!r.in_) return make_error(ErrorCode::kIo, fmt::format("LAS {}: reading the header and VLRs failed", file.string()));
  if (auto st = r.rewind(); !st) return st.error();
  return r;
}

LasCrs LasReader::crs() const {
  LasCrs c;
  for (const auto& v : header_.vlrs) {
    if (v.record_id == 2112 && c.wkt.empty()) {
      // "LASF_Projection" is the standard owner; liblas wrote the same record under its own name.
      std::string w(v.data.begin(), v.data.end());
      while (!w.empty() && (w.back() == '\0' || std::isspace(static_cast<unsigned char>(w.back())))) w.pop_back();
      if (!w.empty() && w != "''") {
        c.wkt = w;
        c.wkt_source = fmt::format("{} record 2112 (OGC WKT)", v.user_id);
      }
    }
    if (v.user_id == "LASF_Projection" && v.record_id == 34735 && v.data.size() >= 8) {
      c.has_geokeys = true;
      const std::size_t n_keys = get<uint16_t>(reinterpret_cast<const char*>(v.data.data()) + 6);
      for (std::size_t k = 0; k < n_keys && 8 + 8 * k + 8 <= v.data.size(); ++k) {
        const char* e = reinterpret_cast<const char*>(v.data.data()) + 8 + 8 * k;
        const uint16_t id = get<uint16_t>(e), location = get<uint16_t>(e + 2), value = get<uint16_t>(e + 6);
        if (location != 0) continue;  // the codes livemap reads are stored inline
        switch (id) {
          case 3072: c.geokey_projected = value; break;
          case 2048: c.geokey_geographic = value; break;
          case 4096: c.geokey_vertical = value; break;
          case 4099: c.geokey_vertical_units = value; break;
          case 3076: c.geokey_linear_units = value; break;
          default: break;
        }
      }
    }
  }
  return c;
}

Status LasReader::rewind() {
  in_.clear();
  in_.seekg(static_cast<std::streamoff>(header_.offset_to_points));
  if (!in_) return make_error(ErrorCode::kIo, fmt::format("LAS {}: cannot seek to the point records", path_.string()));
  next_ = 0;
  return ok();
}

Result<std::size_t> LasReader::read(std::span<LasPoint> out) {
  const uint64_t left = header_.point_count - next_;
  const std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(left, out.size()));
  if (n == 0) return std::size_t{0};
  const std::size_t len = header_.record_length;
  buffer_.resize(n * len);
  in_.read(buffer_.data(), static_cast<std::streamsize>(n * len));
  if (static_cast<std::size_t>(in_.gcount()) != n * len) {
    return las_error(path_, fmt::format("ends inside point record {} of {} (the file is shorter than when it was opened)",
                                        next_ + static_cast<uint64_t>(in_.gcount()) / len + 1, header_.point_count));
  }
  const double sx = header_.scale[0], sy = header_.scale[1], sz = header_.scale[2];
  const double ox = header_.offset[0], oy = header_.offset[1], oz = header_.offset[2];
  const bool extended = header_.point_format >= 6;
  const char* p = buffer_.data();
  for (std::size_t i = 0; i < n; ++i, p += len) {
    LasPoint& q = out[i];
    q.x = get<int32_t>(p) * sx + ox;
    q.y = get<int32_t>(p + 4) * sy + oy;
    q.z = get<int32_t>(p + 8) * sz + oz;
    q.intensity = get<uint16_t>(p + 12);
    const uint8_t b14 = static_cast<uint8_t>(p[14]), b15 = static_cast<uint8_t>(p[15]);
    if (extended) {
      q.return_number = b14 & 0x0F;
      q.number_of_returns = b14 >> 4;
      q.synthetic = (b15 & 0x01) != 0;
      q.withheld = (b15 & 0x04) != 0;
      q.classification = static_cast<uint8_t>(p[16]);
    } else {
      q.return_number = b14 & 0x07;
      q.number_of_returns = (b14 >> 3) & 0x07;
      q.classification = b15 & 0x1F;
      q.synthetic = (b15 & 0x20) != 0;
      q.withheld = (b15 & 0x80) != 0;
    }
  }
  next_ += n;
  return n;
}

Status LasReader::for_each_chunk(const std::function<Status(std::span<const LasPoint>)>& fn, std::size_t chunk) {
  if (auto st = rewind(); !st) return st;
  std::vector<LasPoint> pts(std::max<std::size_t>(chunk, 1));
  for (;;) {
    auto n = read(pts);
    if (!n) return n.error();
    if (*n == 0) return ok();
    if (auto st = fn(std::span<const LasPoint>(pts.data(), *n)); !st) return st;
  }
}

Status write_las(const std::filesystem::path& file, std::span<const LasPoint> points, const LasWriteOptions& o) {
  const int f = o.point_format;
  if (o.version_minor < 0 || o.version_minor > 4) return make_error(ErrorCode::kInvalidArgument, "LAS version must be 1.0–1.4");
  if (f < 0 || f > 10 || (o.version_minor < 4 && f > 5)) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("point format {} cannot be written as LAS 1.{}", f, o.version_minor));
  }
  const bool v14 = o.version_minor >= 4;
  const std::size_t header_size = v14 ? 375 : o.version_minor == 3 ? 235 : 227;
  const std::size_t len = static_cast<std::size_t>(LasHeader::format_size(f));
  const std::size_t wkt_len = o.wkt.empty() ? 0 : o.wkt.size() + 1;
  const std::size_t offset = header_size + (wkt_len ? kVlrHeader + wkt_len : 0);
  std::vector<char> head(offset, 0);
  std::memcpy(head.data(), "LASF", 4);
  put<uint16_t>(head, 6, static_cast<uint16_t>(v14 && wkt_len ? 0x10 : 0));
  head[24] = 1;
  head[25] = static_cast<char>(o.version_minor);
  std::memcpy(head.data() + 26, "livemap", 7);
  std::memcpy(head.data() + 58, "livemap write_las", 17);
  put<uint16_t>(head, 94, static_cast<uint16_t>(header_size));
  put<uint32_t>(head, 96, static_cast<uint32_t>(offset));
  put<uint32_t>(head, 100, wkt_len ? 1u : 0u);
  head[104] = static_cast<char>(f);
  put<uint16_t>(head, 105, static_cast<uint16_t>(len));
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  uint64_t by_return[15] = {};
  for (const auto& p : points) {
    const double v[3] = {p.x, p.y, p.z};
    for (int i = 0; i < 3; ++i) lo[i] = std::min(lo[i], v[i]), hi[i] = std::max(hi[i], v[i]);
    if (p.return_number >= 1 && p.return_number <= 15) ++by_return[p.return_number - 1];
  }
  if (points.empty()) std::fill(lo, lo + 3, 0.0), std::fill(hi, hi + 3, 0.0);
  const bool legacy_fits = points.size() <= UINT32_MAX && f <= 5;
  put<uint32_t>(head, 107, legacy_fits ? static_cast<uint32_t>(points.size()) : 0u);
  for (int r = 0; r < 5; ++r) put<uint32_t>(head, 111 + 4 * r, legacy_fits ? static_cast<uint32_t>(by_return[r]) : 0u);
  for (int i = 0; i < 3; ++i) {
    put<double>(head, 131 + 8 * i, o.scale[i]);
    put<double>(head, 155 + 8 * i, o.offset[i]);
    put<double>(head, 179 + 16 * i, hi[i]);
    put<double>(head, 187 + 16 * i, lo[i]);
  }
  if (v14) {
    put<uint64_t>(head, 247, points.size());
    for (int r = 0; r < 15; ++r) put<uint64_t>(head, 255 + 8 * r, by_return[r]);
  }
  if (wkt_len) {
    const std::size_t at = header_size;
    std::memcpy(head.data() + at + 2, "LASF_Projection", 15);
    put<uint16_t>(head, at + 18, 2112);
    put<uint16_t>(head, at + 20, static_cast<uint16_t>(wkt_len));
    std::memcpy(head.data() + at + 22, "OGC WKT", 7);
    std::memcpy(head.data() + at + kVlrHeader, o.wkt.data(), o.wkt.size());
  }
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) return make_error(ErrorCode::kIo, fmt::format("LAS {}: cannot be created", file.string()));
  out.write(head.data(), static_cast<std::streamsize>(head.size()));
  std::vector<char> rec;
  constexpr std::size_t kBatch = 65536;
  for (std::size_t start = 0; start < points.size(); start += kBatch) {
    const std::size_t n = std::min(kBatch, points.size() - start);
    rec.assign(n * len, 0);
    for (std::size_t i = 0; i < n; ++i) {
      const LasPoint& p = points[start + i];
      const std::size_t b = i * len;
      put<int32_t>(rec, b, static_cast<int32_t>(std::llround((p.x - o.offset[0]) / o.scale[0])));
      put<int32_t>(rec, b + 4, static_cast<int32_t>(std::llround((p.y - o.offset[1]) / o.scale[1])));
      put<int32_t>(rec, b + 8, static_cast<int32_t>(std::llround((p.z - o.offset[2]) / o.scale[2])));
      put<uint16_t>(rec, b + 12, p.intensity);
      if (f >= 6) {
        rec[b + 14] = static_cast<char>((p.return_number & 0x0F) | (p.number_of_returns << 4));
        rec[b + 15] = static_cast<char>((p.synthetic ? 0x01 : 0) | (p.withheld ? 0x04 : 0));
        rec[b + 16] = static_cast<char>(p.classification);
      } else {
        rec[b + 14] = static_cast<char>((p.return_number & 0x07) | ((p.number_of_returns & 0x07) << 3));
        rec[b + 15] = static_cast<char>((p.classification & 0x1F) | (p.synthetic ? 0x20 : 0) | (p.withheld ? 0x80 : 0));
      }
    }
    out.write(rec.data(), static_cast<std::streamsize>(rec.size()));
  }
  out.close();
  if (!out) return make_error(ErrorCode::kIo, fmt::format("LAS {}: writing failed", file.string()));
  return ok();
}

}  // namespace livemap::pointcloud
