// Writing route-map and vocabulary files atomically (HDF5, schemas/route_map_v1.md). Every
// file is validated through the reader's checks (mpr/map/reader/map_reader.h) before it is
// written. Thread-safety: as the reader (a process-wide lock serialises HDF5 calls).
#pragma once

#include <string>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::map {

/// Validates `map` (ValidateRouteMap) and writes it atomically to `path`: a temporary file in
/// the same directory is renamed onto `path` only when complete, so on any failure `path` is
/// untouched and no temporary file remains. The written schema version is always the current
/// one (map.schema_major/minor are ignored).
Status WriteRouteMap(const RouteMap& map, const std::string& path);

/// Writes a standalone vocabulary file atomically (structure validated first).
Status WriteVocabularyFile(const VocabularyData& vocabulary, const std::string& path);

}  // namespace mpr::map
