// Names shared by the map reader, writer and upgrade code: the on-disk vocabulary of
// schemas/route_map_v1.md. Private to libmap.
#pragma once

#include <string>

#include "mpr/map/core/route_map.h"

namespace mpr::map::format {

inline constexpr const char* kMapFormat = "mpr-route-map";          ///< Root `format` of a map.
inline constexpr const char* kVocabularyFormat = "mpr-vocabulary";  ///< ... of a vocabulary file.

inline constexpr const char* kElementFloat32 = "float32";
inline constexpr const char* kElementUint8 = "uint8";

/// Quantised l2 channels (schema >= 1.2): a string attribute "q8"/"q4" and two float32
/// datasets [dimension] on the channel group (core/channel_storage.h).
inline constexpr const char* kQuantizationAttribute = "quantization";
inline constexpr const char* kQuantOffset = "quant_offset";
inline constexpr const char* kQuantScale = "quant_scale";

inline const char* ElementTypeName(ElementType t) {
  return t == ElementType::kFloat32 ? kElementFloat32 : kElementUint8;
}

/// HDF5 group of a channel: "/channels/<kind>/<modality>" (relative: "<kind>/<modality>").
inline std::string ChannelGroupName(const Channel& c) { return c.kind + "/" + c.modality; }

}  // namespace mpr::map::format
