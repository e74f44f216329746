#include "mpr/map/import/derived_appearance.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "import/import_common.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

namespace fs = std::filesystem;

double SrgbToLinear(double v) {
  return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
}

double LinearToSrgb(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

Status InRange(const char* name, double v, double lo, double hi) {
  if (std::isfinite(v) && v >= lo && v <= hi) return Status::Ok();
  return Status::InvalidArgument(std::string("night.") + name + " = " + Num(v) + " is outside [" +
                                 Num(lo) + ", " + Num(hi) + "]");
}

}  // namespace

Status DerivedNightOptions::Validate() const {
  if (!(exposure > 0 && exposure <= 1)) {
    return Status::InvalidArgument("night.exposure = " + Num(exposure) + " is outside (0, 1]");
  }
  MPR_RETURN_IF_ERROR(InRange("cast_b", cast_b, 1e-3, 2));
  MPR_RETURN_IF_ERROR(InRange("cast_g", cast_g, 1e-3, 2));
  MPR_RETURN_IF_ERROR(InRange("cast_r", cast_r, 1e-3, 2));
  MPR_RETURN_IF_ERROR(InRange("full_well_e", full_well_e, 10, 1e6));
  MPR_RETURN_IF_ERROR(InRange("read_noise", read_noise, 0, 0.1));
  MPR_RETURN_IF_ERROR(InRange("max_gain", max_gain, 1, 64));
  if (image_format != "png" && image_format != "jpg") {
    return Status::InvalidArgument("night.image_format must be png or jpg, got " +
                                   Quote(image_format));
  }
  return Status::Ok();
}

std::string DerivedNightOptions::ToString() const {
  return "exposure " + Num(exposure) + ", light cast b/g/r " + Num(cast_b) + "/" + Num(cast_g) +
         "/" + Num(cast_r) + ", full well " + Num(full_well_e) + " e-, read noise " +
         Num(read_noise) + ", auto gain <= " + Num(max_gain) + ", seed " + std::to_string(seed);
}

Result<cv::Mat> DeriveNightImage(const cv::Mat& image, const DerivedNightOptions& options,
                                 uint64_t seed) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (image.empty() || (image.type() != CV_8UC3 && image.type() != CV_8UC1)) {
    return Status::InvalidArgument("night: the image must be 8-bit BGR or grey");
  }
  const int channels = image.channels();
  std::array<double, 256> lin;
  for (int v = 0; v < 256; ++v) lin[v] = SrgbToLinear(v / 255.0);
  const std::array<double, 3> cast = {options.cast_b, options.cast_g, options.cast_r};

  // Steps 1-2: darker, tinted, noisy linear signal.
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const size_t n = image.total() * channels;
  std::vector<double> signal(n);
  double day_sum = 0, night_sum = 0;
  size_t k = 0;
  for (int r = 0; r < image.rows; ++r) {
    const uint8_t* p = image.ptr<uint8_t>(r);
    for (int c = 0; c < image.cols * channels; ++c, ++k) {
      const double day = lin[p[c]];
      const double mean = day * options.exposure * (channels == 3 ? cast[c % 3] : 1.0);
      const double sd =
          std::sqrt(mean / options.full_well_e + options.read_noise * options.read_noise);
      signal[k] = mean + sd * normal(rng);
      day_sum += day;
      night_sum += mean;
    }
  }
  // Step 3: auto gain towards the day image's mean level, bounded.
  const double gain =
      night_sum > 0 ? std::clamp(day_sum / night_sum, 1.0, options.max_gain) : options.max_gain;
  // Step 4: back to 8-bit sRGB.
  cv::Mat out(image.size(), image.type());
  k = 0;
  for (int r = 0; r < out.rows; ++r) {
    uint8_t* q = out.ptr<uint8_t>(r);
    for (int c = 0; c < out.cols * channels; ++c, ++k) {
      q[c] = static_cast<uint8_t>(std::lround(255.0 * LinearToSrgb(signal[k] * gain)));
    }
  }
  return out;
}

Status DeriveNightTraversal(const DerivedNightOptions& options, Traversal* t) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (options.frames_dir.empty()) {
    return Status::InvalidArgument("night: a folder for the derived images is needed");
  }
  std::error_code ec;
  fs::create_directories(options.frames_dir, ec);
  if (!fs::is_directory(options.frames_dir)) {
    return Status::IoError(options.frames_dir + ": cannot create the folder for derived images" +
                           (ec ? ": " + ec.message() : ""));
  }
  const std::string dir = internal::AbsolutePath(options.frames_dir, ".");
  // Under temporary names until every image is derived: a failure leaves the folder as it was
  // (an earlier run's images of the same names included).
  AtomicOutputBatch staged;
  std::vector<int> params;
  if (options.image_format == "jpg") params = {cv::IMWRITE_JPEG_QUALITY, 95};
  std::vector<unsigned char> encoded;
  std::vector<std::string> paths(t->frames.size());
  for (size_t i = 0; i < t->frames.size(); ++i) {
    const TraversalFrame& f = t->frames[i];
    auto read = internal::ReadImageChecked(f.color_path, cv::IMREAD_COLOR);
    if (!read.ok()) {
      return read.status().WithContext("frame " + Quote(f.id) + ": color image");
    }
    const cv::Mat& day = *read;
    if (day.empty()) {
      return Status::InvalidArgument("frame " + Quote(f.id) + ": color image " +
                                     Quote(f.color_path) + " cannot be read");
    }
    Result<cv::Mat> night = DeriveNightImage(day, options, options.seed + i);
    if (!night.ok()) {
      return night.status().WithContext("frame " + Quote(f.id));
    }
    const std::string out = dir + "/" + std::to_string(i) + "_" +
                            fs::path(f.color_path).stem().string() + "." + options.image_format;
    if (!cv::imencode("." + options.image_format, *night, encoded, params)) {
      return Status::Internal("encoding " + out + " failed");
    }
    MPR_RETURN_IF_ERROR(staged.Write(out, encoded.data(), encoded.size()));
    paths[i] = out;
  }
  MPR_RETURN_IF_ERROR(staged.Commit());
  for (size_t i = 0; i < t->frames.size(); ++i) t->frames[i].color_path = paths[i];
  t->source += "; derived: night appearance (" + options.ToString() + ") of the color images";
  return Status::Ok();
}

}  // namespace mpr::map
