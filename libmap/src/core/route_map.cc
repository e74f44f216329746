#include "mpr/map/core/route_map.h"

namespace mpr::map {

int64_t Channel::num_rows() const {
  if (sparse()) return bow_indptr.empty() ? 0 : static_cast<int64_t>(bow_indptr.size()) - 1;
  if (dimension <= 0) return 0;
  const size_t n = element_type == ElementType::kFloat32 ? f32.size() : u8.size();
  return static_cast<int64_t>(n) / dimension;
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
