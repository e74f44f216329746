#include "mpr/map/core/traversal.h"

#include <algorithm>

namespace mpr::map {

bool Traversal::HasDepth() const {
  return !frames.empty() && std::all_of(frames.begin(), frames.end(), [](const TraversalFrame& f) {
    return !f.depth_path.empty();
  });
}

bool Traversal::HasInfrared() const {
  return !frames.empty() && std::all_of(frames.begin(), frames.end(), [](const TraversalFrame& f) {
    return !f.infrared_path.empty();
  });
}

size_t Traversal::NumFixes() const {
  return static_cast<size_t>(std::count_if(frames.begin(), frames.end(),
                                           [](const TraversalFrame& f) { return f.fix.valid(); }));
}

}  // namespace mpr::map
