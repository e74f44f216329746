// Image loading and preprocessing shared by every extractor (algorithm.md
// section 1): one working size per map, depth resized with nearest neighbour and
// its 16-bit range kept, a documented depth -> 8-bit conversion for GIST and LDB, and grey
// conversion where a descriptor needs it.
//
// All functions are pure (no shared state) and safe to call from many threads at once.
#pragma once

#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// Loads an image file for a modality (color and infrared turned upright by their EXIF
/// Orientation tag, as viewers show them; depth exactly as stored), then:
/// - color: CV_8UC3 BGR. Grey files are expanded to three equal channels, BGRA drops alpha;
///   16-bit color is an error naming the file.
/// - infrared: CV_8UC1. Color IR files are converted to grey (BGR -> Y of ITU-R BT.601, as
///   cv::COLOR_BGR2GRAY); 16-bit IR is an error.
/// - depth: CV_16UC1 (millimetres, 0 and 65535 = invalid) or CV_8UC1, kept as stored;
///   3-channel depth is an error.
/// A missing or unreadable file is an error naming the path; so is a truncated JPEG
/// (map::CheckJpegComplete, kCorrupt), which libjpeg alone would decode with its missing rows
/// filled in. The file is read once and decoded from those bytes.
Result<cv::Mat> LoadImage(const std::string& path, Modality modality);

/// Checks `image` has the type LoadImage produces for `modality`; the message names the
/// modality, the expected and the actual type and size.
Status CheckModalityImage(const cv::Mat& image, Modality modality);

/// What every extractor checks before it describes an image: CheckModalityImage, and that the
/// image is `width` x `height` px (the extractor's working size). Messages start with `channel`.
Status CheckExtractorInput(const std::string& channel, const cv::Mat& image, Modality modality,
                           int width, int height);

/// Smallest image side Preprocess accepts, px.
inline constexpr int kMinImageSide = 8;
/// Largest enlargement per side Preprocess makes (working size / image size).
inline constexpr int kMaxEnlargement = 8;

/// Resizes to the working size `width` x `height` (px, each in [8, 8192]): cv::INTER_AREA for
/// color and infrared (INTER_LINEAR when enlarging), cv::INTER_NEAREST for depth (never blended
/// across depth edges, 16-bit values kept exactly). An image already at the working size is
/// returned as is (shared data, not copied). Fails on a type CheckModalityImage refuses, on an
/// image with a side below kMinImageSide px and on one that would have to be enlarged more than
/// kMaxEnlargement times on either side (an up-sampled thumbnail describes nothing real).
Result<cv::Mat> Preprocess(const cv::Mat& image, Modality modality, int width, int height);

/// How a depth image becomes the 8-bit image GIST and LDB describe. Recorded in the params of
/// every depth channel (key "depth_conversion").
///
/// For CV_16UC1 (millimetres): a pixel value v of 0 or 65535 (invalid) -> 0; otherwise
/// d = clamp(v, min_mm, max_mm) and
///   linear:  out = 1 + round(254 * (d - min_mm) / (max_mm - min_mm))        (near dark)
///   inverse: out = 1 + round(254 * (1/d - 1/max_mm) / (1/min_mm - 1/max_mm)) (near bright)
/// so valid pixels map to [1, 255] and invalid ones to 0. CV_8UC1 depth is used unchanged
/// (its scale is unknown; 0 keeps meaning invalid).
struct DepthConversion {
  enum class Scale { kLinear, kInverse };
  double min_mm = 300.0;         ///< Near clamp, millimetres, in [1, max_mm).
  double max_mm = 8000.0;        ///< Far clamp, millimetres, in (min_mm, 65534].
  Scale scale = Scale::kLinear;  ///< "linear" or "inverse" in JSON.

  /// Names the bad field ("depth_conversion.min_mm ...").
  Status Validate() const;
  /// {"min_mm":..., "max_mm":..., "scale":"linear"|"inverse"}.
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys, wrong types and invalid values are errors
  /// naming the key.
  static Result<DepthConversion> FromJson(const nlohmann::json& j);
};

/// Depth -> CV_8UC1 per `conversion` (see DepthConversion). Precondition: `depth` is CV_16UC1
/// or CV_8UC1 and `conversion` is valid; any other type gives an empty Mat.
cv::Mat DepthTo8Bit(const cv::Mat& depth, const DepthConversion& conversion);

/// Grey CV_8UC1 for descriptors that need it: CV_8UC3 BGR -> cv::COLOR_BGR2GRAY; CV_8UC1 is
/// returned as is (shared data). Any other type gives an empty Mat.
cv::Mat ToGrey(const cv::Mat& image);

/// The 8-bit single-channel image GIST/LDB describe for a grey-valued modality: infrared as
/// is, depth through DepthTo8Bit. Precondition: CheckModalityImage(image, modality) is OK and
/// modality is not kColor.
cv::Mat ToDescribable8Bit(const cv::Mat& image, Modality modality,
                          const DepthConversion& conversion);

}  // namespace mpr::match
