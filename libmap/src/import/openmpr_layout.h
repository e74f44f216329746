// Private: the OpenMPR of.txt layout, shared by the importer and the ground-truth reader.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map::internal {

/// One parsed of.txt row.
struct OfTxtRow {
  int line = 0;
  GnssFix fix;               ///< From the NMEA lat/lon columns; invalid when both are empty.
  bool has_key = false;      ///< Key-position column present on this row.
  int key = 0;               ///< 0 or 1.
  bool has_gt = false;       ///< Ground-truth column present on this row.
  int64_t gt_one_based = 0;  ///< 1-based database index, or -1 = not in map.
};

/// Parses of.txt (schemas/traversal_manifest.md, "OpenMPR layout"): tab-separated, optional
/// header. Errors name path:line.
Result<std::vector<OfTxtRow>> ReadOfTxt(const std::string& path);

}  // namespace mpr::map::internal
