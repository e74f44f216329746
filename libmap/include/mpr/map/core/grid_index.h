// GNSS spatial grid index over UTM positions (algorithm.md section 3, step 1).
//
// Space is cut into square cells of `cell_size_m` metres, cell (cx, cy) =
// (floor(easting / cell), floor(northing / cell)). Only non-empty cells are stored, sorted by
// (cx, cy), in CSR form: the frames of cell c are frame_index[cell_offset[c] ..
// cell_offset[c+1]), in increasing frame order. Frames without a fix are not in the index.
// The index is plain data (it is stored in the map file); it holds no reference to positions.
// Queries are const and thread-safe.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map {

struct GridIndex {
  double cell_size_m = 15.0;         ///< Cell edge, metres, > 0 (default: the gating radius).
  std::vector<int64_t> cell_x;       ///< Per non-empty cell, floor(easting / cell_size_m).
  std::vector<int64_t> cell_y;       ///< Per non-empty cell, floor(northing / cell_size_m).
  std::vector<int64_t> cell_offset;  ///< Size cells+1, non-decreasing, starts at 0.
  std::vector<int64_t> frame_index;  ///< Frame indices grouped by cell.

  size_t num_cells() const { return cell_x.size(); }

  /// Builds the index. `easting_m`/`northing_m` have one entry per frame; NaN = no fix.
  static Result<GridIndex> Build(const std::vector<double>& easting_m,
                                 const std::vector<double>& northing_m, double cell_size_m);

  /// Reads the positions of frames [first, first + count) into the two vectors (resized to
  /// count; NaN, NaN = no fix).
  using PositionReader =
      std::function<Status(int64_t first, int64_t count, std::vector<double>* easting_m,
                           std::vector<double>* northing_m)>;
  /// Receives frame_index[first_entry, first_entry + entries.size()) of an index of
  /// `total_entries` entries; called in entry order, the runs covering every entry.
  using EntryWriter = std::function<Status(int64_t first_entry, int64_t total_entries,
                                           const std::vector<int64_t>& entries)>;
  /// The index Build makes over the positions of `num_frames` frames, built without holding
  /// the positions or the whole frame_index: one pass over the positions, `block_frames` (>= 1)
  /// at a time, finds the cells; then frame_index goes to `write` in runs of whole cells of at
  /// most `max_entries` (>= 1) entries (a larger cell is a run of its own), one more pass over
  /// the positions per run. Memory: the cells (24 bytes each, up to twice that while
  /// counting), one block of positions and one run. Returns
  /// the cells, offsets and cell size with frame_index left empty (its entries went to
  /// `write`; `write` is not called for an index without entries). Errors: Build's (naming
  /// the frame), an argument out of range, and whatever `read` or `write` returns.
  static Result<GridIndex> BuildStreamed(int64_t num_frames, double cell_size_m,
                                         int64_t block_frames, int64_t max_entries,
                                         const PositionReader& read, const EntryWriter& write);

  /// Indices (increasing) of frames with a fix whose Euclidean UTM distance to (easting_m,
  /// northing_m) is <= radius_m. Exactly what a linear scan over the positions returns;
  /// positions are needed again because cells only bound the search.
  std::vector<int64_t> FramesWithin(const std::vector<double>& frame_easting_m,
                                    const std::vector<double>& frame_northing_m, double easting_m,
                                    double northing_m, double radius_m) const;

  /// Checks the CSR structure (sorted unique cells, offsets, indices < num_frames, each frame
  /// in the cell its position falls in, every frame with a fix present exactly once).
  Status Validate(const std::vector<double>& easting_m,
                  const std::vector<double>& northing_m) const;
};

}  // namespace mpr::map
