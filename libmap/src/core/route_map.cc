#include "mpr/map/core/route_map.h"

namespace mpr::map {

Channel Channel::HeaderOnly() const {
  Channel c;
  c.name = name;
  c.kind = kind;
  c.modality = modality;
  c.metric = metric;
  c.element_type = element_type;
  c.dimension = dimension;
  c.params = params;
  c.quantization = quantization;
  c.quant_offset = quant_offset;
  c.quant_scale = quant_scale;
  if (c.sparse()) c.bow_indptr = {0};
  return c;
}

int64_t Channel::num_rows() const {
  if (sparse()) return bow_indptr.empty() ? 0 : static_cast<int64_t>(bow_indptr.size()) - 1;
  if (dimension <= 0) return 0;
  if (element_type == ElementType::kFloat32) return static_cast<int64_t>(f32.size()) / dimension;
  // Quantised rows: 8-bit codes take `dimension` bytes, 4-bit codes ceil(dimension / 2).
  const int64_t row_bytes = quantization == Quantization::kQ4 ? (dimension + 1) / 2 : dimension;
  return static_cast<int64_t>(u8.size()) / row_bytes;
}

const Channel* RouteMap::FindChannel(const std::string& name) const {
  for (const Channel& c : channels) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

Channel* RouteMap::FindChannel(const std::string& name) {
  for (Channel& c : channels) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

const AnnIndexData* RouteMap::FindAnn(const std::string& channel) const {
  for (const AnnIndexData& a : ann) {
    if (a.channel == channel) return &a;
  }
  return nullptr;
}

}  // namespace mpr::map
