// GIST: the spatial envelope descriptor of A. Oliva and A. Torralba, "Modeling the shape of the
// scene: a holistic representation of the spatial envelope", IJCV 42(3), 2001 (algorithm.md
// section 2, channels gist/color, gist/depth, gist/ir).
//
// Pipeline, per grey channel (color: each of B, G, R in that order):
//  1. Area-resample the preprocessed image to the internal size internal_width x
//     internal_height (default 128x96, the working 320x240 aspect; the original LMgist code
//     works at 256x256). Depth first goes through DepthTo8Bit (preprocess.h).
//  2. x = log(1 + I), I in [0, 255]; mirror-pad by `padding` px on every side (FFT grid
//     (W+2p) x (H+2p), default 160x128).
//  3. Prefilter (whitening + local contrast normalisation), in the frequency domain with the
//     Gaussian L(f) = exp(-(f / s)^2), s = prefilter_cutoff / sqrt(ln 2) (L = 1/2 at the
//     cut-off, f in cycles/pixel): y = x - lowpass(x);  z = y / (contrast_epsilon +
//     sqrt(|lowpass(y^2)|)).
//  4. Gabor bank in the frequency domain: num_scales x num_orientations one-sided filters
//       G_so(f, theta) = exp(-(f / f_s - 1)^2 / (2 radial_sigma^2))
//                        * exp(-wrap(theta - theta_o)^2 / (2 angular_sigma_o^2))
//     with f_s = max_frequency / scale_ratio^s (cycles/pixel), theta_o = o * pi /
//     num_orientations, angular_sigma_o = angular_width * pi / num_orientations.
//     The response magnitude |IFFT(Z * G)| is averaged over a grid x grid partition of the
//     unpadded W x H region: grid*grid values per filter.
//  5. Order of the output: channel, scale, orientation, cell row, cell column (row-major).
//
// Speed (design): the magnitude is only averaged over cells, so each filter's response is
// evaluated on a decimated sample lattice: an M-point inverse DFT of the spectrum folded modulo
// M gives the exact full-resolution response at every (N/M)-th pixel (no approximation in the
// samples); only the cell averages use the lattice instead of every pixel. M is the smallest
// lattice that divides the FFT grid, keeps cell and padding boundaries on lattice points and
// holds `oversampling` x the filter's frequency extent (where G >= lattice_level); gains
// <= support_threshold are dropped from the (sparse) filters.
// `decimate = false` computes every pixel (the reference the tests compare against).
// FFTW3 plans and all filters are made once per options value and shared (immutable) by every
// extractor with the same options, across threads.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {

struct GistOptions {
  int internal_width = 128;        ///< Internal image width, px, in [16, 1024].
  int internal_height = 96;        ///< Internal image height, px, in [16, 1024].
  int padding = 16;                ///< Mirror padding per side, px, [0, 256], < internal size.
  int num_scales = 3;              ///< Gabor scales, in [1, 8].
  int num_orientations = 8;        ///< Gabor orientations per scale, in [1, 32].
  int grid = 4;                    ///< Cells per side for magnitude averaging, in [1, 16].
  double max_frequency = 0.3;      ///< Centre frequency of the finest scale, cycles/px, (0, 0.5].
  double scale_ratio = 1.85;       ///< Ratio between successive scale frequencies, > 1.
  double radial_sigma = 0.378;     ///< Radial Gaussian width relative to f_s, in (0, 2].
  double angular_width = 0.72;     ///< Angular sigma in units of pi/num_orientations, (0, 4].
  double prefilter_cutoff = 0.03;  ///< Whitening/contrast Gaussian half-power freq, c/px, (0, 0.5].
  double contrast_epsilon = 0.2;   ///< Added to the local standard deviation, > 0.
  bool decimate = true;            ///< Evaluate responses on a decimated lattice (see above).
  double oversampling = 1.0;       ///< Lattice size / filter support width, in [1, 4].
  double support_threshold = 1e-4;   ///< Filter gains <= this are dropped (sparsity), [0, 0.1].
  double lattice_level = 0.05;       ///< Gain level bounding the filter extent that sizes the
                                     ///< decimated lattice, in (0, 0.5].
  DepthConversion depth_conversion;  ///< Used by gist/depth only.

  /// Names the bad field.
  Status Validate() const;
  /// Every field (depth_conversion nested).
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys, wrong types and invalid values are errors
  /// naming the key.
  static Result<GistOptions> FromJson(const nlohmann::json& j);
  /// Values per grey channel: num_scales * num_orientations * grid * grid.
  int ValuesPerChannel() const { return num_scales * num_orientations * grid * grid; }
};

class GistFilterBank;  // Private: filters, lattices, FFTW plans (src/descriptors/gist.cc).

/// GIST of one grey or color image. Immutable after construction; Compute() is const and
/// thread-safe (scratch buffers are per call).
class Gist {
 public:
  /// Precondition: options.Validate() is OK (Create checks it).
  static Result<std::unique_ptr<Gist>> Create(const GistOptions& options);

  const GistOptions& options() const { return options_; }

  /// GIST of a CV_8UC1 (ValuesPerChannel() floats) or CV_8UC3 image (3x, channels B, G, R).
  /// Any size >= 8x8; other types are an error. `out` is resized.
  Status Compute(const cv::Mat& image, std::vector<float>* out) const;

  /// One grey channel, already at the internal size, CV_32FC1 with values in [0, 255].
  /// Writes ValuesPerChannel() floats to `out`.
  void ComputeInternal(const cv::Mat& grey_internal, float* out) const;

 private:
  Gist(const GistOptions& options, std::shared_ptr<const GistFilterBank> bank);
  GistOptions options_;
  std::shared_ptr<const GistFilterBank> bank_;
};

/// The "gist" extractor of a channel (color: 1152 floats by default, depth/infrared 384).
/// params() is GistOptions::ToJson(), with the "depth_conversion" key on depth channels only
/// (FromJson accepts it anywhere).
Result<std::unique_ptr<Extractor>> CreateGistExtractor(const ChannelName& channel,
                                                       const nlohmann::json& params,
                                                       const ExtractorContext& context);

}  // namespace mpr::match
