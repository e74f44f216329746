// Derived GNSS for traversals that have none, and seeded noise for traversals whose fixes are
// too perfect (e.g. a query traversal that carries the database traversal's GPS). Everything
// produced here is labelled as derived: a "; derived: ..." note is appended to
// Traversal::source, which WriteManifest turns into a `# derived: ...` line
// (schemas/traversal_manifest.md).
//
// Deterministic: the same inputs and seed give the same output (the random numbers come from
// std::mt19937_64, whose sequence the C++ standard fixes, converted to uniforms/normals by code
// in this library, not by implementation-defined std:: distributions; only libm's rounding of
// log/cos/exp could differ across platforms). Thread-safe (no shared state).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

/// A real GNSS receiver log (as /work/shared/datasets/gnss_tracks/*/track.csv).
struct GnssTrack {
  std::string source;                ///< Path it was read from.
  std::vector<double> utc_unix_s;    ///< Per sample, seconds (NaN if absent).
  std::vector<GnssFix> fixes;        ///< Per sample, valid lat/lon; alt_m may be NaN.
  std::vector<double> arc_length_m;  ///< Geodesic distance along the track from sample 0.

  double length_m() const { return arc_length_m.empty() ? 0.0 : arc_length_m.back(); }
};

/// Reads a track CSV with a header containing lat (or lat_deg) and lon (or lon_deg), and
/// optionally utc_unix_s, alt_m, speed_mps (ignored). Rows with empty lat/lon are skipped.
/// Errors: malformed rows, out-of-range lat/lon (file:line), fewer than 2 samples, zero length.
Result<GnssTrack> ReadGnssTrack(const std::string& path);

/// How to lay a track along a traversal.
struct DeriveTrackOptions {
  /// Walking speed, m/s, > 0: consecutive frames are speed_mps * frame_interval_s apart along
  /// the track. Ignored when fit_to_track.
  double speed_mps = 1.4;
  /// Seconds between frames, > 0 (positions depend on the frame index only, never on the
  /// frames' timestamps, so two traversals whose frame i shows the same place get the same
  /// position for frame i).
  double frame_interval_s = 1.0;
  /// Spread the traversal over the whole track instead (spacing = length / (frames - 1)).
  bool fit_to_track = false;
  /// Picks the start point: arc length of frame 0 = U * (track length - span), U uniform in
  /// [0, 1) from mt19937_64(seed); seed 0 starts at the beginning of the track.
  uint64_t seed = 0;

  /// Names the bad field.
  Status Validate() const;
};

/// Sets every frame's fix to the track position at arc length start + k * spacing (geodesic
/// interpolation between samples; altitude linear; accuracy_m NaN) and appends
/// "; derived: gnss laid along track <path> (...)" to t->source. Error (kInvalidArgument) when
/// the traversal's span is longer than the track (suggests fit_to_track or a lower speed),
/// or the traversal is empty. Existing fixes are replaced.
Status DeriveGnssFromTrack(const GnssTrack& track, const DeriveTrackOptions& options, Traversal* t);

/// Seeded, temporally correlated position noise.
///
/// Model: independent first-order Gauss-Markov (AR(1)) processes in east and north,
///   x_k = phi_k * x_{k-1} + sqrt(1 - phi_k^2) * sigma * n_k,  phi_k = exp(-dt_k / tau),
/// started from the stationary distribution (x_0 = sigma * n_0), n_k standard normal. So each
/// axis has standard deviation sigma_m at every frame and autocorrelation exp(-|dt| / tau);
/// the horizontal error has RMS sqrt(2) * sigma_m and median 1.1774 * sigma_m (Rayleigh).
/// Sizing from real logs (gnss_tracks/summary.json, median_cross_pass_dist_m = d): the
/// difference of two independent passes has per-axis sigma sqrt(2) * sigma, whose Rayleigh
/// median is 1.665 * sigma, so sigma_m = d / 1.665 (SigmaFromCrossPassMedian); e.g. the
/// fenix 2 watch's d = 4.9 m gives sigma_m = 2.94 m. This is an upper bound on receiver noise
/// (d also holds the walker's lateral offset between passes).
struct GnssNoiseOptions {
  double sigma_m = 3.0;              ///< Per-axis 1-sigma, metres, >= 0.
  double correlation_time_s = 30.0;  ///< tau, seconds, > 0 (real GNSS errors wander slowly).
  /// Seconds between frames, > 0, used for dt when the frames' timestamps are not all finite
  /// and strictly increasing (otherwise dt comes from the timestamps).
  double frame_interval_s = 1.0;
  uint64_t seed = 1;  ///< Random seed; same seed = same noise.
  /// Set accuracy_m of noisy fixes to sigma_m * sqrt(2) (the horizontal RMS); off = keep.
  bool set_accuracy = true;

  Status Validate() const;
};

/// Per-axis sigma matching a median cross-pass distance (see GnssNoiseOptions), metres.
double SigmaFromCrossPassMedian(double median_cross_pass_dist_m);

/// Adds the noise to every valid fix of *t (frames without a fix keep none; the process still
/// advances through them). Appends "; derived: gnss noise (...)" to t->source. Error when no
/// frame has a fix or the options are invalid.
Status AddGnssNoise(const GnssNoiseOptions& options, Traversal* t);

/// The "derived: ..." notes of a traversal's source string (empty = nothing derived).
std::vector<std::string> DerivedNotes(const Traversal& t);

}  // namespace mpr::map
