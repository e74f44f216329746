// Channel headers for the tests' and benchmarks' hand-made route maps. Header-only (it needs
// only the map model), so that the benchmarks, which do not link the test main, use it too.
#pragma once

#include <cstdint>
#include <string>

#include "mpr/map/core/route_map.h"

namespace mpr::test {

/// The channel "<kind>/<modality>" with its metric, element type and dimension, no params and
/// no rows (the caller fills them).
inline map::Channel ChannelHeader(const std::string& kind, const std::string& modality,
                                  const std::string& metric, map::ElementType element_type,
                                  int64_t dimension) {
  map::Channel c;
  c.name = kind + "/" + modality;
  c.kind = kind;
  c.modality = modality;
  c.metric = metric;
  c.element_type = element_type;
  c.dimension = dimension;
  return c;
}

}  // namespace mpr::test
