// A traversal: one walk (or drive) along a route, an ordered sequence of multimodal frames with
// optional GNSS fixes. This is the in-memory form of a traversal manifest
// (schemas/traversal_manifest.md) and what every importer produces.
#pragma once

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace mpr::map {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// A GNSS fix in WGS84. A frame "has a fix" when lat_deg and lon_deg are both finite.
struct GnssFix {
  double lat_deg = kNaN;     ///< Latitude, degrees, [-90, 90]. NaN = no fix.
  double lon_deg = kNaN;     ///< Longitude, degrees, [-180, 180). NaN = no fix.
  double alt_m = kNaN;       ///< Height above the WGS84 ellipsoid, metres. NaN = unknown.
  double accuracy_m = kNaN;  ///< 1-sigma horizontal accuracy, metres, > 0. NaN = unknown.

  bool valid() const { return std::isfinite(lat_deg) && std::isfinite(lon_deg); }
};

/// One frame of a traversal. Image paths are absolute or relative to the manifest's directory
/// as written in the file; after loading (LoadTraversal) they are absolute.
struct TraversalFrame {
  std::string id;             ///< Unique within the traversal, non-empty.
  double timestamp_s = kNaN;  ///< Seconds (any epoch, e.g. Unix), NaN = unknown.
  std::string color_path;     ///< 8-bit BGR image. Required.
  std::string depth_path;     ///< 16-bit mm or 8-bit depth image; empty = none.
  std::string infrared_path;  ///< 8-bit near-infrared image; empty = none.
  GnssFix fix;                ///< Optional GNSS fix.
};

/// An ordered traversal. `source` describes where it came from (manifest path, OpenMPR folder,
/// image list) for provenance; `warnings` holds non-fatal findings of the importer (e.g.
/// non-monotonic timestamps, "line 12: ..."), which tools print to stderr.
struct Traversal {
  std::string name;    ///< Short name (folder or file stem), used as the map segment name.
  std::string source;  ///< Path the traversal was loaded from.
  std::vector<TraversalFrame> frames;
  std::vector<std::string> warnings;

  bool HasDepth() const;     ///< Every frame has a depth path.
  bool HasInfrared() const;  ///< Every frame has an infrared path.
  size_t NumFixes() const;   ///< Frames with a valid fix.
};

}  // namespace mpr::map
