// Test-only construction of route maps for the map-operation tests (map_ops_test.cc, the
// make_ops_test_map program of the tool tests, the trimmed-map matcher test).
//
// Geometry is real: fixes come from the Nordland GPS track (../shared/datasets/nordland_64x32/
// gps_summer.csv, 1417 real fixes about 250 m apart, crossing from UTM zone 32 into 33).
// Descriptors are random (seeded), with the shapes and types of the real channels, so that
// tests can check row bookkeeping exactly; the vocabulary is a small random valid tree.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::test {

/// Reads a GNSS CSV with a header and rows `frame_file,lat_deg,lon_deg` (the datasets' layout).
map::Result<std::vector<map::GnssFix>> ReadGpsCsv(const std::string& path);

/// A small valid vocabulary (depth 2, `branching` children per node, branching^2 words) with
/// random node descriptors and IDF weights from `seed`; fingerprint computed.
map::VocabularyData MakeTestVocabulary(uint32_t seed, int32_t branching = 6);

/// What MakeTestMap builds.
struct TestMapSpec {
  int64_t frames = 120;                 ///< Frames of the whole map.
  std::vector<int64_t> segment_frames;  ///< Frames per segment (sum = frames); empty = one.
  /// Channels, from "gist/color" (1152 float), "gist/depth" (384 float), "ldb/color" (174 B),
  /// "ldb/infrared" (174 B), "bow/color" (BoW over the vocabulary).
  std::vector<std::string> channels = {"gist/color", "ldb/color", "bow/color"};
  uint32_t seed = 1;                ///< Descriptor seed.
  uint32_t vocabulary_seed = 7;     ///< Vocabulary seed (same seed = same fingerprint).
  std::vector<map::GnssFix> track;  ///< Fixes; frame i takes track[track_offset + i * stride].
  int64_t track_offset = 0;
  int64_t track_stride = 1;
  int64_t every_nth_without_fix = 13;         ///< Frames i with i % n == n-1 get no fix; 0 = none.
  std::string id_prefix = "frame-";           ///< Frame ids are id_prefix + zero-padded index.
  std::string source = "/surveys/route.csv";  ///< Segment s source = source + "#" + s if several.
  std::string name = "route";
  double t0_s = 1.7e9;  ///< Timestamp of frame 0; frame i at t0_s + 10 i.
  double cell_size_m = 300.0;
  int32_t image_width = 320;
  int32_t image_height = 240;
  nlohmann::json gist_params = {{"scales", 3}, {"orientations", 8}, {"grid", 4}};
};

/// A valid map (ValidateRouteMap passes) built as mapbuild would build it: one UTM zone chosen
/// with ChooseMapZone, grid index with cell_size_m, paper-like weights, and a provenance entry
/// {tool "mapbuild", config {"traversals": [sources...], "shard": {index 0, count 1,
/// first_frame 0, end_frame frames, total_frames frames}}}. Frame i of every map built from
/// the same spec (except frames) has the same descriptors and fix.
map::RouteMap MakeTestMap(const TestMapSpec& spec);

/// Shard k of n of `full` (a MakeTestMap map), as `mapbuild --shard` builds it from the same
/// inputs: the frames [floor(k*T/n), floor((k+1)*T/n)) with their rows, the shard's own UTM
/// zone (ChooseMapZone over its fixes; frames re-projected), its own grid, and a provenance
/// shard record. Built directly, not with TrimMap, so that it checks TrimMap/MergeMaps
/// independently.
map::RouteMap MakeShard(const map::RouteMap& full, int k, int n);

/// Every content field of two maps equal (frames, segments, channels and their data,
/// vocabulary, grid, matcher, zone, image size); provenance is not compared. Returns "" if
/// equal, else a description of the first difference.
std::string ContentDifference(const map::RouteMap& a, const map::RouteMap& b);

}  // namespace mpr::test
