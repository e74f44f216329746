// Opening a map file for reading at the current schema version: version checks and the
// registry of in-place upgrade steps for older layouts (map_upgrade.cc). Private to libmap.
#pragma once

#include <string>
#include <vector>

#include "h5/h5.h"
#include "mpr/map/core/status.h"

namespace mpr::map::internal {

/// One upgrade step: rewrites an in-memory copy of a file of layout version `from` into layout
/// `to` (the next version). `apply` edits the groups/datasets/attributes below `root` in place;
/// the driver then sets the root version attributes to `to`. `path` is for messages.
struct UpgradeStep {
  int from_major = 0;
  int from_minor = 0;
  int to_major = 0;
  int to_minor = 0;
  const char* description = "";
  Status (*apply)(h5::Group& root, const std::string& path) = nullptr;
};

/// The registered steps, in version order.
const std::vector<UpgradeStep>& UpgradeSteps();

/// A map file opened for decoding with the current layout.
struct OpenedMap {
  h5::File file;
  int file_major = 0;  ///< Version the file was written with.
  int file_minor = 0;
  std::vector<std::string> applied_steps;  ///< Descriptions of the upgrade steps applied.
};

/// Opens `path`, checks root `format` == `expected_format` and the version: a newer major is
/// kUnsupportedVersion naming the file and both versions; the current major (any minor) is
/// opened read-only as is; an older version is loaded into memory and upgraded step by step
/// (kUnsupportedVersion if no step leads on from some version).
Result<OpenedMap> OpenMapForReading(const std::string& path, const char* expected_format,
                                    bool verify_checksums);

}  // namespace mpr::map::internal
