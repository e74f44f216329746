// LDB: local difference binary of X. Yang and K.-T. Cheng, "Local difference binary for
// ultrafast and distinctive feature description", IEEE TPAMI 36(1), 2014, used as a
// whole-image descriptor (algorithm.md section 2, channels ldb/color, ldb/depth, ldb/ir).
//
// The image (working size, no further resampling) is partitioned into g x g cells for each g
// in `grids` (default 2, 3, 4, 5); cell (r, c) covers columns [floor(c*W/g), floor((c+1)*W/g))
// and rows [floor(r*H/g), floor((r+1)*H/g)). Per cell, from one integral image:
//   intensity = mean value of the cell;
//   dx = mean of the right half minus mean of the left half (halves split at the middle
//        column, floor(width/2); for a 1-px-wide cell dx = 0);
//   dy = mean of the bottom half minus mean of the top half.
// For every pair of cells (i < j, cells numbered row-major) of a grid, and for each quantity q
// in the order intensity, dx, dy: bit = 1 if q(i) > q(j), else 0 (ties give 0).
// Bit order: grids in the given order, then pairs (i, j) in lexicographic order, then the
// three quantities; bit k is stored in byte k / 8 at bit position k % 8 (least significant bit
// first). Default 3*(6+36+120+300) = 1386 bits in 174 bytes; the 6 padding bits are zero.
//
// The channel describes one or more *planes* of its image, each with the grids above, and
// concatenates their descriptors (each plane padded to whole bytes, 174 bytes by default):
//   "intensity": the modality's 8-bit image: grey (cv::COLOR_BGR2GRAY) for color, infrared as
//                is, depth via DepthTo8Bit (preprocess.h);
//   "gradient":  the gradient magnitude of the intensity plane, sqrt(gx^2 + gy^2) of the 3x3
//                Sobel derivatives (float, border reflected) - the gradient image of OpenABLE
//                (Arroyo et al. 2016), which the OpenMPR paper cites;
//   "invariant": color only, the illumination-invariant transform (Maddern et al. 2014; as in
//                the OpenMPR paper) I = 0.5 + log(G) - alpha*log(B) - (1-alpha)*log(R),
//                evaluated as 0.5 + (log G - log R) - alpha*(log B - log R) so that a grey pixel
//                gives exactly 0.5; channel values scaled to (0, 1] as max(v, 1)/255 (a zero
//                pixel is treated as 1/255 so the logarithm stays finite).
// Defaults: color {intensity, gradient, invariant} (522 bytes), depth and infrared {intensity,
// gradient} (348 bytes). The paper's exact ldb/color is planes = {invariant} (174 bytes); it
// retrieves worse than the baseline on same-day viewpoint change (docs/descriptors.md), and the
// planes are complementary: the invariant image keeps chromaticity and drops intensity, the
// gradient plane keeps structure. On grey images (R = G = B) the invariant plane is the constant
// 0.5, all its comparisons tie and its bits are zero, so it adds no distance.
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

/// The image planes an LDB channel describes (see the file comment).
enum class LdbPlane { kIntensity, kGradient, kInvariant };

/// "intensity", "gradient", "invariant".
const char* LdbPlaneName(LdbPlane plane);

struct LdbOptions {
  std::vector<int> grids = {2, 3, 4, 5};  ///< Grid sizes, each in [1, 32], no repeats.
  /// Planes in descriptor order, no repeats; "invariant" on color channels only. Empty (the
  /// default) means DefaultLdbPlanes(modality) of the channel.
  std::vector<LdbPlane> planes;
  double alpha = 0.47;  ///< Illumination-invariant transform weight (color only), in [0, 1].
  DepthConversion depth_conversion;  ///< Used by ldb/depth only.

  /// Names the bad field. Modality-independent checks only (see ValidateFor).
  Status Validate() const;
  /// Validate() plus: every plane is allowed on `modality`.
  Status ValidateFor(Modality modality) const;
  /// planes, or DefaultLdbPlanes(modality) when empty.
  std::vector<LdbPlane> ResolvedPlanes(Modality modality) const;
  /// {"grids", "planes" (only when not empty), "alpha", "depth_conversion"}.
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys, wrong types and invalid values are errors
  /// naming the key. Maps written before planes existed carry "color_transform":
  /// "illumination_invariant" reads as planes {invariant}, "grey" as {intensity} (exactly the
  /// extractor that wrote them); giving both keys is an error.
  static Result<LdbOptions> FromJson(const nlohmann::json& j);
  /// Bits of one plane: 3 * sum over grids of C(g*g, 2).
  int NumBits() const;
  /// Bytes of one plane: ceil(NumBits() / 8).
  int NumBytes() const { return (NumBits() + 7) / 8; }
  /// Bytes of a channel's descriptor: NumBytes() * ResolvedPlanes(modality).size().
  int DescriptorBytes(Modality modality) const;
};

/// Color {intensity, gradient, invariant}; depth and infrared {intensity, gradient}.
std::vector<LdbPlane> DefaultLdbPlanes(Modality modality);

/// The illumination-invariant image of a CV_8UC3 BGR image (CV_32FC1), see the file comment.
cv::Mat IlluminationInvariant(const cv::Mat& bgr, double alpha);

/// The gradient plane of a CV_8UC1 image: Sobel gradient magnitude, CV_32FC1.
cv::Mat GradientMagnitude(const cv::Mat& grey);

/// LDB bits of a single-channel image (CV_8UC1 or CV_32FC1, at least max(grids) px per side)
/// into `out` (resized to options.NumBytes()). Errors name the bad type or size.
Status ComputeLdb(const cv::Mat& image, const LdbOptions& options, std::vector<uint8_t>* out);

/// The "ldb" extractor of a channel (DescriptorBytes(modality) bytes). params() is
/// LdbOptions::ToJson() with the planes always written out (resolved for the modality),
/// "alpha" only with the invariant plane and "depth_conversion" only on depth channels.
Result<std::unique_ptr<Extractor>> CreateLdbExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context);

}  // namespace mpr::match
