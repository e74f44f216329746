// Writing route-map and vocabulary files atomically (HDF5, schemas/route_map_v1.md). Every
// file is validated through the reader's checks (mpr/map/reader/map_reader.h) before it is
// written. Thread-safety: as the reader (a process-wide lock serialises HDF5 calls).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::map {

/// Validates `map` (ValidateRouteMap) and writes it atomically to `path`: a temporary file in
/// the same directory is renamed onto `path` only when complete, so on any failure `path` is
/// untouched and no temporary file remains. The written schema version is always the current
/// one (map.schema_major/minor are ignored).
Status WriteRouteMap(const RouteMap& map, const std::string& path);

/// The shape of a map written piece by piece (StreamedMapWriter): known before the first row.
struct StreamedMapLayout {
  int64_t frames = 0;  ///< Total frames, >= 0.
  /// Channel headers (name, kind, modality, metric, element type, dimension, params) in map
  /// order; their row arrays are ignored.
  std::vector<Channel> channels;
  /// Per channel: total CSR entries (bow_word / bow_weight length) of a BoW channel, 0 for a
  /// dense one. One entry per channel.
  std::vector<int64_t> bow_entries;
  /// Longest string, in bytes, of each frames string column (0 allowed: stored as width 1).
  size_t id_width = 0;
  size_t color_source_width = 0;
  size_t depth_source_width = 0;
  size_t infrared_source_width = 0;

  Status Validate() const;  ///< Sizes agree, frames >= 0, headers name valid channels.
};

/// Writes a map file whose frames and channel rows arrive in order, piece by piece, so that a
/// map larger than memory can be assembled (mapmerge of many shards): the frames and channel
/// datasets are created with their final shapes at Create and filled by hyperslab writes; the
/// rest (segments, vocabulary, networks, grid, matcher, provenance) is written by Finish. The
/// file is the one WriteRouteMap would write for the same content (same objects, types,
/// chunking and filters; HDF5 object order may differ). Atomic like WriteRouteMap: written
/// under a temporary name, renamed onto `path` by Finish; destroying the writer without a
/// successful Finish removes the temporary file.
/// Validation is split: the caller validates each piece's content (MergeMapFiles runs
/// ValidateRouteMap on every input piece); the writer checks shapes and counts as rows arrive
/// and, in Finish, that every frame and row was written, the segments cover the frames and
/// the vocabulary is valid; the grid index is built by Finish from the written positions, so it
/// matches them by construction. A header with a calibration sample or ungated-search graphs is
/// refused (neither is written here: mapcalibrate / mapindex add them to the finished map).
/// Threads: holds the process-wide HDF5 lock from Create until it is destroyed; use it from
/// one thread (other threads' map I/O waits meanwhile).
class StreamedMapWriter {
 public:
  /// Creates the temporary file and the frames and channel datasets.
  static Result<std::unique_ptr<StreamedMapWriter>> Create(const std::string& path,
                                                           StreamedMapLayout layout);
  ~StreamedMapWriter();
  StreamedMapWriter(const StreamedMapWriter&) = delete;
  StreamedMapWriter& operator=(const StreamedMapWriter&) = delete;

  /// Appends frames after those already written (their `segment` indices refer to the
  /// segments given to Finish). More frames than the layout's is kInvalidArgument.
  Status AppendFrames(const std::vector<MapFrame>& frames);
  /// Appends `rows`' rows to channel `channel` (index in the layout) after those already
  /// written; `rows` has the channel's header, dense rows or CSR rows with bow_indptr starting
  /// at 0 (offsets are shifted onto the entries already written).
  Status AppendChannelRows(size_t channel, const Channel& rows);
  /// Writes everything else from `header` (image size, UTM zone, segments, vocabulary,
  /// networks, matcher, provenance; its frames and channels are ignored; its calibration must
  /// be empty, a streamed map has none), checks completeness and the header (as
  /// ValidateRouteMap would), closes the file and renames it onto the path. The grid index is
  /// built here from the positions written (GridIndex::BuildStreamed over the file's own
  /// frames, read back block by block: the writer never holds a position per frame), with
  /// cell size header.grid.cell_size_m; header.grid must carry no cells or frame indices.
  Status Finish(RouteMap header);

  struct Impl;

 private:
  explicit StreamedMapWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Writes a standalone vocabulary file atomically (structure validated first).
Status WriteVocabularyFile(const VocabularyData& vocabulary, const std::string& path);

}  // namespace mpr::map
