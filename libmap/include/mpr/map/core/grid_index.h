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
