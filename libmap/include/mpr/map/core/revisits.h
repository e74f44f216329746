// Places a walk shows twice within one segment (a loop back to its start, an out-and-back
// route, a detour that crosses itself), found from the frames' positions alone. The calibrated
// decision (libmatch calibration.h) treats such frames as one place, as it treats frames of
// two segments whose positions coincide: neither is the other's rival, and a pseudo-query's
// exclusion holds both.
//
// The rule, for frames f < g of one segment, both with a position (UTM metres):
//   - close:  |p(f) - p(g)| <= radius + max(h(f), h(g)), h = HalfStepM (capped at 10 radius);
//   - the walk left the place between them, seen from both ends: a frame k in (f, g) lies
//     farther than D(f) = 2 (radius + h(f)) from f, and a frame k' in (f, g) farther than D(g)
//     from g (each end's own place size: one long step elsewhere, a gap in the fixes, does not
//     hide the loops of the rest of the map).
// A walker standing still, or GNSS noise around one spot, never leaves by 2 radius (40 m at the
// default), so it makes no revisit (unless one fix jumps out farther than that: the frames of
// the stop before and after it are then joined, which they may be, as they show one place); a
// straight walk has no frame beyond f and g that comes back to f. Near the turning point of an
// out-and-back walk the way there and the way back are not joined where the walk did not get
// 2 (radius + h) away between them (within about 2 radius of the turn). Frames without a
// position show no known place.
#pragma once

#include <cstdint>
#include <vector>

namespace mpr::map {

/// Metres within which two frames show one place, the calibrated decision's default
/// (libmatch CalibrationOptions::same_place_radius_m): twice the worst median cross-pass
/// distance of the bundled real receivers.
inline constexpr double kSamePlaceRadiusM = 20.0;

/// Half the longer of frame j's steps to its positioned neighbours j - 1, j + 1 of the same
/// segment (`segment[k] == segment[j]`), metres, at most `cap_m`; 0 when j has no position or
/// no such neighbour. `easting_m`, `northing_m` and `segment` have one entry per frame.
double HalfStepM(const std::vector<double>& easting_m, const std::vector<double>& northing_m,
                 const std::vector<int32_t>& segment, int64_t j, double cap_m);

/// The same-segment revisits of a map, as adjacency lists of runs: the partners of frame j are
/// the frames of the runs run_first[k] .. run_last[k] for k in offset[j] .. offset[j + 1] - 1
/// (runs disjoint and increasing; a pass of a loop is one run, or a few where GNSS noise
/// drops a frame, so laps of a circuit cost runs rather than frames). Symmetric (g is a partner of
/// f iff f is one of g). Immutable once built; safe to share between threads.
struct SegmentRevisits {
  std::vector<int64_t> offset;     ///< frames + 1 entries, offset[0] = 0; empty when none.
  std::vector<int64_t> run_first;  ///< Per run, its first frame.
  std::vector<int64_t> run_last;   ///< Per run, its last frame (>= run_first).

  bool empty() const { return run_first.empty(); }
  /// Number of frames that have at least one partner.
  int64_t num_revisited_frames() const;
  /// Number of partners of all frames together (each pair counted from both of its frames).
  int64_t num_partners() const;
  /// Appends the partners of frame j, increasing (nothing for a frame out of range), to *out.
  void AppendPartners(int64_t j, std::vector<int64_t>* out) const;
};

/// The revisits (rule above) of the frames with positions (`easting_m[j]`, `northing_m[j]`;
/// NaN = no position) in segments `segment[j]` (frames stored segment by segment). Empty when
/// radius_m is not > 0 (or not finite). Cost: a tree of bounding boxes over the frames, then
/// per positioned frame two searches for where the walk leaves it and one search for its
/// partners among the frames beyond those (a walker standing still for S frames costs
/// O(log n) per frame, not S); memory: runs of consecutive partners (a pass of a revisited
/// place is one or a few runs), 16 bytes each.
SegmentRevisits FindSegmentRevisits(const std::vector<double>& easting_m,
                                    const std::vector<double>& northing_m,
                                    const std::vector<int32_t>& segment, double radius_m);

}  // namespace mpr::map
