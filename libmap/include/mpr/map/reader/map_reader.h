// Reading and validating route-map files (writing: mpr/map/writer/map_writer.h) (HDF5,
// schemas/route_map_v1.md).
//
// The on-disk layout is documented in schemas/route_map_v1.md and listed object by object in
// schemas/route_map_v1.schema.json (a test checks the writer against it in both directions).
// HDF5 stays private to these functions: nothing here exposes an HDF5 type.
//
// Versioning: the root attributes `schema_version_major` / `schema_version_minor` name the
// layout. ReadRouteMap refuses a file whose major version is newer than kSchemaVersionMajor
// (StatusCode::kUnsupportedVersion, naming the file and both versions) and upgrades older
// layouts in memory (see map_upgrade.cc; v0 is the documented pre-release layout). A newer
// minor version of the same major is read (unknown extra objects are ignored).
//
// Errors: every failure names the file and the HDF5 object (group/dataset/attribute) at fault.
// A failed checksum or a decompression error is StatusCode::kCorrupt naming the dataset; a
// missing required object is kCorrupt; a file that is not HDF5 or does not exist is kNotFound /
// kIoError / kCorrupt with the path.
//
// Thread-safety: the Debian HDF5 build is not thread-safe; these functions take a process-wide
// lock around every HDF5 call, so they may be called from several threads (they serialise).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/sign/map_signature.h"

namespace mpr::map {

/// What ReadRouteMap loads.
struct ReadOptions {
  /// Channel names ("gist/color", ...) to load; empty = all. The other channels are not in
  /// the result at all and their datasets are not read. Unknown name = kNotFound naming it.
  /// The vocabulary's arrays are read only if a selected channel is a BoW channel (or all
  /// channels are selected); its scalars and fingerprint are always read.
  std::vector<std::string> channels;
  /// false: only metadata, frames, segments, grid, matcher params, provenance and the channel
  /// headers (name, kind, modality, metric, element type, dimension, params) are loaded; the
  /// channels' arrays and the vocabulary's arrays stay empty (vocabulary scalars and
  /// fingerprint are still read). Such a map does not pass ValidateRouteMap.
  bool load_descriptors = true;
  /// With load_descriptors false: read the vocabulary's arrays anyway (a caller that reads
  /// the rows block by block with ReadChannelRows and validates them needs it).
  bool load_vocabulary = false;
  /// false: the frames, the grid index (but its cell size) and the calibration sample are not
  /// read (frames, grid arrays and calibration stay empty; the segments are checked against the
  /// stored frame count, so their frame_count values add up to it). Needs load_descriptors = false.
  /// For a caller that reads the frames block by block with ReadFrameRows.
  bool load_frames = true;
  /// With load_descriptors the ungated-search graphs of the loaded channels are read, but for
  /// these channels' ("<kind>/<modality>"): theirs are neither read nor checked, for a caller
  /// that rebuilds or drops them (mapindex) and so must open a map whose graphs would be
  /// refused.
  std::vector<std::string> skip_ann;
  /// false: the frames' color/depth/infrared source names are not read (they stay empty). A
  /// matcher reports frame ids, never sources; skipping them saves their strings' memory.
  bool frame_sources = true;
  /// Set: the frames are handed to this function in order, in blocks of at most
  /// kFrameSinkBlockRows frames (`first` = index of the block's first frame, `total` = the map's
  /// frame count; the function may move the frames out of `block`), instead of being kept in
  /// RouteMap::frames, which stays empty. The checks are the same as without it (for a file with
  /// several faults the first one reported may differ: a block's faults are found before the next
  /// block is read); a non-OK status it returns ends the read with that status. It is called with
  /// the process-wide HDF5 lock held: it must not wait for another thread's map I/O. Lets a reader
  /// keep the frames in a form of its own (the matcher's compact frame table) without ever holding
  /// every frame as a MapFrame. Needs load_frames = true.
  std::function<Status(int64_t first, int64_t total, std::vector<MapFrame>* block)> frame_sink;
  /// Verify HDF5 Fletcher32 checksums of chunked datasets while reading (a mismatch is kCorrupt
  /// naming the dataset). false skips the check (faster; corruption may go unnoticed).
  bool verify_checksums = true;
  /// Non-empty: the file must carry a valid signature by one of these keys
  /// (VerifyMapFile, map_signature.h), checked on the file's bytes before HDF5 opens it; a
  /// refused map is never parsed. Empty: no signature check.
  TrustedKeys trusted_keys;

  /// kInvalidArgument naming `channels` if a name is empty or listed twice, load_frames =
  /// false with load_descriptors = true, or a frame_sink with load_frames = false.
  Status Validate() const;
};

/// Frames per block handed to ReadOptions::frame_sink (the last block may be shorter).
inline constexpr int64_t kFrameSinkBlockRows = 65536;

/// Reads a map file. Older schema versions are upgraded in memory (result has the current
/// schema version); a newer major version is kUnsupportedVersion. Every shape, element type
/// and index the decoder relies on (array lengths, CSR offsets, word ids, segment bounds, grid
/// offsets, gnss_valid vs coordinates) is checked before use (kCorrupt naming the object); the
/// full semantic checks (UTM vs lat/lon, L1 norms, grid vs positions, ...) are
/// ValidateRouteMap's. None of the readers here throws: sizes a file declares that this
/// process cannot hold (an old-schema map upgraded on reading too) are kCorrupt naming the file.
Result<RouteMap> ReadRouteMap(const std::string& path, const ReadOptions& options = {});

/// Stored extent of one channel of a map file.
struct ChannelExtent {
  std::string name;         ///< "<kind>/<modality>".
  int64_t rows = 0;         ///< The channel's `rows` attribute.
  int64_t bow_entries = 0;  ///< Length of a BoW channel's word/weight arrays; 0 if dense.
};

/// The derived parts a map file carries, from its object names only (no array is read; older
/// schema versions are upgraded first): the calibrated decision's null sample (/calibration)
/// and the channels with an ungated-search graph (/ann), which a merge does not carry over.
struct DerivedParts {
  bool calibration = false;
  std::vector<std::string> ann_channels;  ///< "<kind>/<modality>", in name order.
};
/// Errors as ReadRouteMap.
Result<DerivedParts> ReadDerivedParts(const std::string& path);

/// Every channel's extent, in the map's channel order, from attributes and dataset shapes only
/// (no array is read; older schema versions are upgraded first). Lets a caller size an output
/// before reading rows (MergeMapFiles). Errors as ReadRouteMap.
Result<std::vector<ChannelExtent>> ReadChannelExtents(const std::string& path);

/// Frames [first_row, first_row + count) of a map file, as ReadRouteMap returns them (each
/// frame's `segment` as stored), reading only those rows of the /frames datasets (hyperslabs),
/// with the checks ReadRouteMap makes of them (shapes, gnss_valid vs coordinates). Frames
/// outside the map: kInvalidArgument. An older schema version is upgraded in memory on every
/// call, as for ReadChannelRows.
Result<std::vector<MapFrame>> ReadFrameRows(const std::string& path, int64_t first_row,
                                            int64_t count, bool verify_checksums = true);

/// Rows [first_row, first_row + count) of the named channels (in the order given), each with
/// its header: dense rows as stored, BoW rows as CSR with bow_indptr starting at 0. Reads only
/// those rows (hyperslabs), so a large map can be processed block by block. Checks as
/// ReadRouteMap does for these rows (shapes, element types, CSR offsets, word ids below the
/// channel dimension and the vocabulary's word count). Unknown channel: kNotFound naming it;
/// rows outside the map: kInvalidArgument. An older schema version is upgraded in memory on
/// every call (the whole file is then read each time).
Result<std::vector<Channel>> ReadChannelRows(const std::string& path,
                                             const std::vector<std::string>& channels,
                                             int64_t first_row, int64_t count,
                                             bool verify_checksums = true);

/// The schema version (major, minor) a map file was written with, from its root attributes,
/// without upgrading or reading anything else. Errors: missing/unreadable file, not a map.
Result<std::pair<int, int>> ReadMapSchemaVersion(const std::string& path);

/// Checks every in-memory invariant of the schema; the message names the first violation
/// ("frames[12].lat_deg = 95 is outside [-90, 90]"). Checks: segments cover the frames in
/// order; frame ids non-empty and unique; lat/lon ranges; fix <-> finite UTM; UTM agrees with
/// lat/lon in the map's zone (within 0.01 m); utm_zone in 1..60 iff some frame has a fix;
/// channel names/kinds/metrics/element types/shapes; BoW rows sorted, weights > 0,
/// L1-normalised, word ids < vocabulary words; vocabulary tree structure and fingerprint;
/// grid index consistent with the positions; matcher parameter ranges; image size > 0;
/// ungated-search graphs (ValidateAnnIndex, at most one per channel).
Status ValidateRouteMap(const RouteMap& map);

/// Checks a null sample (route_map.h, CalibrationData) against a map of `frames` frames, all
/// but whether its channels are in the map: exclusion and same-place attributes, walk length
/// and radii in range (<= kMaxCalibrationFrames), one walk_start (0/1, the first 1), frame,
/// best match (-1 or a frame) and ratio (in [0, 1], not NaN) per pseudo-query and channel. An
/// empty sample passes. ValidateRouteMap runs it; in-memory views (libmatch MapView) too.
Status ValidateCalibrationData(const CalibrationData& calibration, int64_t frames);

/// For a program that owns its process (the command-line tools), called first thing: HDF5's
/// own shutdown at exit is skipped. HDF5 1.10 crashes there (SIGSEGV) on a file whose close
/// failed, e.g. on a full disk, after the tool has reported the error and cleaned up; every
/// file this library opens is closed by its owner before exit. Libraries and host processes
/// (Python with h5py) keep HDF5's default. Has no effect once HDF5 is in use.
void SkipHdf5ShutdownAtExit();

/// Checks one ungated-search graph (route_map.h, AnnIndexData) against the channel it indexes
/// (the map's channel of that name) in a map of `num_frames` frames: the channel is dense
/// (metric l2 or hamming), method "hnsw", m in 2..256, ef_construction >= 1,
/// one level in 1..64 per frame, max_level = max(levels) - 1, entry_point a frame on the top
/// layer, offsets start at 0 and step by exactly 2*m + (levels[i]-1)*m, neighbors has
/// offsets[frames] slots each a frame index or -1, and where both carry a row digest (schema
/// >= 1.6) the graph's rows_sha256 equals the channel's. The message names the channel and
/// the field ("ann 'ldb/color': neighbors[1234] = 99999 is not a frame index or -1"). The
/// reader runs it on every graph it loads, so a matcher never follows a link out of range.
Status ValidateAnnIndex(const AnnIndexData& ann, const Channel& channel, int64_t num_frames);

/// Each channel of `map` that carries a stored row digest (Channel::rows_sha256, schema >= 1.6)
/// holds the rows it was computed from: the digest recomputed from the rows (which must be
/// loaded) is kCorrupt naming the channel if it differs. Channels without one pass.
Status CheckRowDigests(const RouteMap& map);

/// Reads the whole file (every dataset, checksums verified) and validates it, each channel's
/// stored row digest (schema >= 1.6) recomputed from its rows (CheckRowDigests). The message
/// names the file and the first violation.
Status ValidateMapFile(const std::string& path);

/// Reads a standalone vocabulary file (same /vocabulary group layout as in a map, plus the
/// root `format` = "mpr-vocabulary" and version attributes). Structure is validated.
Result<VocabularyData> ReadVocabularyFile(const std::string& path);

/// Checks the vocabulary tree: sizes agree (node_descriptor = nodes x descriptor_bytes),
/// root is node 0 with parent -1, parents precede children (BFS order), at most `branching`
/// children per node, node depth <= `depth`, leaves <-> words a bijection onto 0..words-1,
/// IDF finite and >= 0, fingerprint 64 lowercase hex chars equal to
/// ComputeVocabularyFingerprint(). An empty vocabulary (no nodes, no words, empty fingerprint)
/// is valid.
Status ValidateVocabulary(const VocabularyData& vocabulary);

/// Lowercase hex SHA-256 of the vocabulary's content, exactly as match::VocabularyFingerprint
/// (libmatch vocabulary.h) defines it: "mpr-vocabulary-v1\0", int32 branching, depth,
/// descriptor_bytes, uint64 nodes, node_parent (int32), node_descriptor (bytes), node_word
/// (int32), uint64 words, word_idf (float32 bit patterns), all little-endian. Computed here too
/// so that libmap can validate a map without linking libmatch.
std::string ComputeVocabularyFingerprint(const VocabularyData& vocabulary);

}  // namespace mpr::map
