#include "mpr/match/descriptors/preprocess.h"

#include "mpr/map/core/file_util.h"
#include "mpr/match/descriptors/json_params.h"

#include <cmath>
#include <fstream>
#include <set>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace mpr::match {

namespace {

std::string TypeName(const cv::Mat& m) {
  if (m.empty()) return "an empty image";
  return cv::typeToString(m.type()) + " " + std::to_string(m.cols) + "x" + std::to_string(m.rows);
}

bool Is8Bit(const cv::Mat& m) { return m.depth() == CV_8U; }

}  // namespace

Result<cv::Mat> LoadImage(const std::string& path, Modality modality) {
  // Read once: a truncated JPEG or PNG, or one too large to decode, is refused here (libjpeg
  // would only warn and OpenCV fill in the missing rows), then decoded from the same bytes.
  auto bytes = map::ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  MPR_RETURN_IF_ERROR(map::CheckImageBytes(path, bytes->data(), bytes->size()));
  cv::Mat raw;
  // Color and infrared photos are turned upright by their EXIF Orientation tag, as every viewer
  // shows them (a phone held in portrait writes landscape pixels and Orientation 6): any flags
  // but IMREAD_UNCHANGED make OpenCV apply it, and these keep the bit depth and the channels
  // for the checks below. Depth is decoded exactly as stored.
  const int flags = modality == Modality::kDepth ? cv::IMREAD_UNCHANGED
                                                 : cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR;
  try {
    if (!bytes->empty()) {
      raw = cv::imdecode(cv::Mat(1, static_cast<int>(bytes->size()), CV_8U, bytes->data()), flags);
    }
  } catch (const cv::Exception& e) {
    return Status::IoError(path + ": cannot decode image: " + e.what());
  }
  if (raw.empty()) {
    return Status::NotFound(path + ": cannot read image (missing file or unknown format)");
  }
  const int ch = raw.channels();
  switch (modality) {
    case Modality::kColor: {
      if (!Is8Bit(raw)) {
        return Status::InvalidArgument(path + ": color image must be 8-bit, got " + TypeName(raw));
      }
      cv::Mat out;
      if (ch == 3) return raw;
      if (ch == 1) {
        cv::cvtColor(raw, out, cv::COLOR_GRAY2BGR);
      } else if (ch == 4) {
        cv::cvtColor(raw, out, cv::COLOR_BGRA2BGR);
      } else {
        return Status::InvalidArgument(path + ": color image has " + std::to_string(ch) +
                                       " channels");
      }
      return out;
    }
    case Modality::kInfrared: {
      if (!Is8Bit(raw)) {
        return Status::InvalidArgument(path + ": infrared image must be 8-bit, got " +
                                       TypeName(raw));
      }
      cv::Mat out;
      if (ch == 1) return raw;
      if (ch == 3) {
        cv::cvtColor(raw, out, cv::COLOR_BGR2GRAY);
      } else if (ch == 4) {
        cv::cvtColor(raw, out, cv::COLOR_BGRA2GRAY);
      } else {
        return Status::InvalidArgument(path + ": infrared image has " + std::to_string(ch) +
                                       " channels");
      }
      return out;
    }
    case Modality::kDepth: {
      if (ch != 1) {
        return Status::InvalidArgument(path + ": depth image must have one channel, got " +
                                       TypeName(raw));
      }
      if (raw.type() != CV_16UC1 && raw.type() != CV_8UC1) {
        return Status::InvalidArgument(path + ": depth image must be 16-bit (mm) or 8-bit, got " +
                                       TypeName(raw));
      }
      return raw;
    }
  }
  return Status::Internal("bad modality");
}

Status CheckModalityImage(const cv::Mat& image, Modality modality) {
  bool good = false;
  const char* expected = "";
  switch (modality) {
    case Modality::kColor:
      good = image.type() == CV_8UC3;
      expected = "CV_8UC3 (BGR)";
      break;
    case Modality::kInfrared:
      good = image.type() == CV_8UC1;
      expected = "CV_8UC1";
      break;
    case Modality::kDepth:
      good = image.type() == CV_16UC1 || image.type() == CV_8UC1;
      expected = "CV_16UC1 (mm) or CV_8UC1";
      break;
  }
  if (image.empty()) good = false;
  if (good) return Status::Ok();
  return Status::InvalidArgument(std::string(ModalityName(modality)) + " image must be " +
                                 expected + ", got " + TypeName(image));
}

Status CheckExtractorInput(const std::string& channel, const cv::Mat& image, Modality modality,
                           int width, int height) {
  MPR_RETURN_IF_ERROR(CheckModalityImage(image, modality).WithContext(channel));
  if (image.cols != width || image.rows != height) {
    return Status::InvalidArgument(channel + ": image is " + std::to_string(image.cols) + "x" +
                                   std::to_string(image.rows) + ", the working size is " +
                                   std::to_string(width) + "x" + std::to_string(height) +
                                   " (call Preprocess first)");
  }
  return Status::Ok();
}

Result<cv::Mat> Preprocess(const cv::Mat& image, Modality modality, int width, int height) {
  if (width < 8 || height < 8 || width > 8192 || height > 8192) {
    return Status::InvalidArgument("working size " + std::to_string(width) + "x" +
                                   std::to_string(height) + " is outside [8, 8192] px");
  }
  MPR_RETURN_IF_ERROR(CheckModalityImage(image, modality));
  const std::string size = std::to_string(image.cols) + "x" + std::to_string(image.rows);
  if (image.cols < kMinImageSide || image.rows < kMinImageSide) {
    return Status::InvalidArgument(std::string(ModalityName(modality)) + " image is " + size +
                                   " px, smaller than the " + std::to_string(kMinImageSide) + "x" +
                                   std::to_string(kMinImageSide) + " px minimum");
  }
  if (width > kMaxEnlargement * image.cols || height > kMaxEnlargement * image.rows) {
    return Status::InvalidArgument(std::string(ModalityName(modality)) + " image is " + size +
                                   " px: enlarging it to the working size " +
                                   std::to_string(width) + "x" + std::to_string(height) +
                                   " would take more than " + std::to_string(kMaxEnlargement) +
                                   "x per side (choose a smaller --image-size)");
  }
  if (image.cols == width && image.rows == height) return image;
  cv::Mat out;
  int interpolation = cv::INTER_NEAREST;
  if (modality != Modality::kDepth) {
    // INTER_AREA averages over the source footprint when shrinking; when enlarging OpenCV's
    // INTER_AREA degenerates to bilinear anyway, so say so explicitly.
    interpolation =
        (width <= image.cols && height <= image.rows) ? cv::INTER_AREA : cv::INTER_LINEAR;
  }
  cv::resize(image, out, cv::Size(width, height), 0, 0, interpolation);
  return out;
}

Status DepthConversion::Validate() const {
  if (!(std::isfinite(min_mm) && min_mm >= 1.0)) {
    return Status::InvalidArgument("depth_conversion.min_mm must be >= 1, got " +
                                   std::to_string(min_mm));
  }
  if (!(std::isfinite(max_mm) && max_mm > min_mm && max_mm <= 65534.0)) {
    return Status::InvalidArgument("depth_conversion.max_mm must be in (min_mm, 65534], got " +
                                   std::to_string(max_mm));
  }
  return Status::Ok();
}

nlohmann::json DepthConversion::ToJson() const {
  return {{"min_mm", min_mm},
          {"max_mm", max_mm},
          {"scale", scale == Scale::kLinear ? "linear" : "inverse"}};
}

Result<DepthConversion> DepthConversion::FromJson(const nlohmann::json& j) {
  DepthConversion c;
  const ParamReader r(j, "depth_conversion");
  MPR_RETURN_IF_ERROR(r.CheckObject());
  MPR_RETURN_IF_ERROR(r.CheckKeys({"min_mm", "max_mm", "scale"}));
  MPR_RETURN_IF_ERROR(r.Read("min_mm", &c.min_mm));
  MPR_RETURN_IF_ERROR(r.Read("max_mm", &c.max_mm));
  if (r.Has("scale")) {
    std::string s;
    MPR_RETURN_IF_ERROR(r.Read("scale", &s));
    if (s == "linear") {
      c.scale = Scale::kLinear;
    } else if (s == "inverse") {
      c.scale = Scale::kInverse;
    } else {
      return r.Error("scale", "must be \"linear\" or \"inverse\", got \"" + s + "\"");
    }
  }
  MPR_RETURN_IF_ERROR(c.Validate());
  return c;
}

cv::Mat DepthTo8Bit(const cv::Mat& depth, const DepthConversion& conversion) {
  if (depth.type() == CV_8UC1) return depth;
  if (depth.type() != CV_16UC1) return cv::Mat();
  // A 65536-entry lookup table: one pass over the image, exact and branch-free.
  thread_local std::vector<uint8_t> lut;
  thread_local DepthConversion lut_for;
  thread_local bool lut_valid = false;
  if (!lut_valid || lut_for.min_mm != conversion.min_mm || lut_for.max_mm != conversion.max_mm ||
      lut_for.scale != conversion.scale) {
    lut.assign(65536, 0);
    const double lo = conversion.min_mm, hi = conversion.max_mm;
    for (int v = 1; v < 65535; ++v) {
      const double d = std::min(std::max(static_cast<double>(v), lo), hi);
      const double t = conversion.scale == DepthConversion::Scale::kLinear
                           ? (d - lo) / (hi - lo)
                           : (1.0 / d - 1.0 / hi) / (1.0 / lo - 1.0 / hi);
      lut[v] = static_cast<uint8_t>(1 + std::lround(254.0 * t));
    }
    lut_for = conversion;
    lut_valid = true;
  }
  cv::Mat out(depth.size(), CV_8UC1);
  for (int r = 0; r < depth.rows; ++r) {
    const uint16_t* src = depth.ptr<uint16_t>(r);
    uint8_t* dst = out.ptr<uint8_t>(r);
    for (int c = 0; c < depth.cols; ++c) dst[c] = lut[src[c]];
  }
  return out;
}

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.type() == CV_8UC1) return image;
  if (image.type() != CV_8UC3) return cv::Mat();
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

cv::Mat ToDescribable8Bit(const cv::Mat& image, Modality modality,
                          const DepthConversion& conversion) {
  if (modality == Modality::kDepth) return DepthTo8Bit(image, conversion);
  return ToGrey(image);
}

}  // namespace mpr::match
