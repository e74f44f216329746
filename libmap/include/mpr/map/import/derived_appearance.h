// Derived appearance change: a traversal's color images as a seeded model of the same camera at
// night, written as new image files, for evaluations that need a day/night condition when no
// real night traversal is at hand. Everything produced here is labelled as derived: a
// "; derived: night appearance (...)" note is appended to Traversal::source (a `# derived:` line
// in the manifest) with every parameter and the seed.
//
// The model, per pixel of an 8-bit BGR image (sRGB):
//   1. linearise (sRGB transfer function), scale by `exposure` (the scene is that much darker
//      for the same exposure time) and by the light's colour `cast_bgr` (street lighting is
//      orange-white: less blue);
//   2. sensor noise in linear units of the full-scale signal: photon shot noise of a sensor
//      whose full scale collects `full_well_e` electrons (variance = signal / full_well_e) plus
//      Gaussian read noise of `read_noise` (fraction of full scale);
//   3. the camera's auto gain: the image is brightened by a digital gain that brings its mean
//      linear level back towards the day image's, at most `max_gain` (noise is amplified too);
//   4. back to sRGB, rounded and clipped to 8 bits.
// It is a coarse physical model of low light, not a calibrated night camera: no lamps, no
// lit windows, no motion blur, no headlight glare. Deterministic for a seed (each frame draws
// from seed + its index), independent of threads.
#pragma once

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

struct DerivedNightOptions {
  double exposure = 0.06;            ///< Scene light relative to the day image, in (0, 1].
  double cast_b = 0.62;              ///< Light colour, blue channel gain, in (0, 2].
  double cast_g = 0.92;              ///< Green channel gain, in (0, 2].
  double cast_r = 1.15;              ///< Red channel gain, in (0, 2].
  double full_well_e = 900.0;        ///< Electrons at full scale (shot noise), in [10, 1e6].
  double read_noise = 0.004;         ///< Read noise, fraction of full scale, in [0, 0.1].
  double max_gain = 8.0;             ///< Largest auto gain, in [1, 64].
  uint64_t seed = 1;                 ///< Noise seed; frame k draws from seed + k.
  std::string frames_dir;            ///< Folder the derived images are written to (created).
  std::string image_format = "png";  ///< "png" (lossless) or "jpg" (quality 95).

  /// Names the field out of range.
  Status Validate() const;
  /// The parameters as the derived note shows them.
  std::string ToString() const;
};

/// The night version of one 8-bit BGR (CV_8UC3) or grey (CV_8UC1) image, with noise drawn from
/// `seed`. Error on another image type or invalid options.
Result<cv::Mat> DeriveNightImage(const cv::Mat& image, const DerivedNightOptions& options,
                                 uint64_t seed);

/// Replaces every frame's color image by its night version, written to options.frames_dir as
/// "<frame index>_<original file stem>.<format>" and labels `t` as derived. Depth and infrared
/// are left as they are (active sensors see no night). The images are renamed into place
/// together once all are derived (AtomicOutputBatch). Errors: an unreadable image (names the
/// frame), a folder or file that cannot be written; on error the folder is as it was (an
/// earlier run's images of the same names included).
Status DeriveNightTraversal(const DerivedNightOptions& options, Traversal* t);

}  // namespace mpr::map
