// The digest of a channel's stored rows: what binds an ungated-search graph to the rows it was
// built over (schemas/route_map_v1.md, "Row digests"). A graph searched over other rows than
// its own follows links that lead nowhere near the query, so a map whose graph does not match
// its channel is refused when it is read.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "mpr/map/core/route_map.h"

namespace mpr::map {

/// SHA-256 (lowercase hex) over, in order: "mpr-channel-rows-v1" and a NUL byte; the channel's
/// metric, element type ("float32" / "uint8") and storage (StorageName: float32, q8, q4,
/// binary, sparse), each followed by a NUL byte; its dimension and row count as int64
/// little-endian; the count of quant_offset values as int64, those values, the count of quant_scale
/// values, those values (float32 bit patterns, little-endian); then every row in order: a dense
/// row's bytes as stored (float32 little-endian, or bytes), a BoW row as its entry count (uint32),
/// its word ids (uint32) and its weights (float32), all little-endian. Depends only on the rows as
/// stored: the same rows give the same digest whatever wrote them (a build, a trim, a merge).
///
/// Fed piece by piece (a streamed writer) or at once (ChannelRowsSha256). Never throws: if
/// OpenSSL cannot compute SHA-256 (not on a working system) the digest is "", which callers
/// report as an error. Not thread-safe; move-only.
class ChannelRowsDigest {
 public:
  /// Starts the digest of a channel with `header`'s metric, element type, storage, dimension
  /// and code tables, holding `rows` rows (only `header`'s header fields are read).
  ChannelRowsDigest(const Channel& header, int64_t rows);
  ~ChannelRowsDigest();
  ChannelRowsDigest(ChannelRowsDigest&&) noexcept;
  ChannelRowsDigest& operator=(ChannelRowsDigest&&) noexcept;
  ChannelRowsDigest(const ChannelRowsDigest&) = delete;
  ChannelRowsDigest& operator=(const ChannelRowsDigest&) = delete;

  /// Adds every row `piece` holds (the next rows of the channel, in order; same header).
  void Add(const Channel& piece);
  /// The digest ("" if SHA-256 failed); the object is spent afterwards (a second call returns
  /// "").
  std::string Finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The digest of every row `c` holds (ChannelRowsDigest over c.num_rows() rows).
std::string ChannelRowsSha256(const Channel& c);

}  // namespace mpr::map
