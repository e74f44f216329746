#include "mpr/match/descriptors/ldb.h"

#include "mpr/match/descriptors/json_params.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>

#include <opencv2/imgproc.hpp>

#include "descriptors/channel_extractor.h"
#include "mpr/map/core/enum_names.h"

namespace mpr::match {

namespace {

constexpr map::EnumName<LdbPlane> kLdbPlaneNames[] = {{LdbPlane::kIntensity, "intensity"},
                                                      {LdbPlane::kGradient, "gradient"},
                                                      {LdbPlane::kInvariant, "invariant"}};

Result<LdbPlane> ParseLdbPlane(const std::string& name) {
  Result<LdbPlane> plane = map::ParseName(kLdbPlaneNames, name, "plane");
  if (!plane.ok()) return plane.status().WithContext("ldb.planes");
  return plane;
}

}  // namespace

const char* LdbPlaneName(LdbPlane plane) { return map::NameOf(kLdbPlaneNames, plane, "?"); }

std::vector<LdbPlane> DefaultLdbPlanes(Modality modality) {
  if (modality == Modality::kColor) {
    return {LdbPlane::kIntensity, LdbPlane::kGradient, LdbPlane::kInvariant};
  }
  return {LdbPlane::kIntensity, LdbPlane::kGradient};
}

Status LdbOptions::Validate() const {
  if (grids.empty()) return Status::InvalidArgument("ldb.grids must not be empty");
  std::set<int> seen;
  for (int g : grids) {
    if (g < 1 || g > 32) {
      return Status::InvalidArgument("ldb.grids: grid size " + std::to_string(g) +
                                     " is outside [1, 32]");
    }
    if (!seen.insert(g).second) {
      return Status::InvalidArgument("ldb.grids: grid size " + std::to_string(g) + " repeated");
    }
  }
  std::set<LdbPlane> seen_planes;
  for (LdbPlane p : planes) {
    if (!seen_planes.insert(p).second) {
      return Status::InvalidArgument(std::string("ldb.planes: plane \"") + LdbPlaneName(p) +
                                     "\" repeated");
    }
  }
  if (!(alpha >= 0.0 && alpha <= 1.0)) {
    return Status::InvalidArgument("ldb.alpha must be in [0, 1], got " + std::to_string(alpha));
  }
  return depth_conversion.Validate();
}

Status LdbOptions::ValidateFor(Modality modality) const {
  MPR_RETURN_IF_ERROR(Validate());
  if (modality != Modality::kColor &&
      std::find(planes.begin(), planes.end(), LdbPlane::kInvariant) != planes.end()) {
    return Status::InvalidArgument(
        std::string("ldb.planes: \"invariant\" needs a color image, the channel is ") +
        ModalityName(modality));
  }
  return Status::Ok();
}

std::vector<LdbPlane> LdbOptions::ResolvedPlanes(Modality modality) const {
  return planes.empty() ? DefaultLdbPlanes(modality) : planes;
}

int LdbOptions::DescriptorBytes(Modality modality) const {
  return NumBytes() * static_cast<int>(ResolvedPlanes(modality).size());
}

nlohmann::json LdbOptions::ToJson() const {
  nlohmann::json j = {{"grids", grids}, {"alpha", alpha}};
  if (!planes.empty()) {
    nlohmann::json names = nlohmann::json::array();
    for (LdbPlane p : planes) names.push_back(LdbPlaneName(p));
    j["planes"] = names;
  }
  j["depth_conversion"] = depth_conversion.ToJson();
  return j;
}

Result<LdbOptions> LdbOptions::FromJson(const nlohmann::json& j) {
  LdbOptions o;
  const ParamReader r(j, "ldb");
  MPR_RETURN_IF_ERROR(r.CheckObject());
  MPR_RETURN_IF_ERROR(
      r.CheckKeys({"grids", "planes", "color_transform", "alpha", "depth_conversion"}));
  if (r.Has("planes") && r.Has("color_transform")) {
    return Status::InvalidArgument(
        "ldb: give \"planes\" or the older \"color_transform\", not both");
  }
  MPR_RETURN_IF_ERROR(r.Read("grids", &o.grids));
  if (r.Has("planes")) {
    std::vector<std::string> names;
    MPR_RETURN_IF_ERROR(r.Read("planes", &names));
    if (names.empty()) return r.Error("planes", "must be a non-empty array of plane names");
    o.planes.clear();
    for (const std::string& name : names) {
      MPR_ASSIGN_OR_RETURN(LdbPlane plane, ParseLdbPlane(name));
      o.planes.push_back(plane);
    }
  }
  if (r.Has("color_transform")) {
    // Maps written before "planes": the one-plane extractor that wrote them.
    std::string t;
    MPR_RETURN_IF_ERROR(r.Read("color_transform", &t));
    if (t == "illumination_invariant") {
      o.planes = {LdbPlane::kInvariant};
    } else if (t == "grey") {
      o.planes = {LdbPlane::kIntensity};
    } else {
      return r.Error("color_transform", "must be \"illumination_invariant\" or \"grey\", got \"" +
                                            t + "\" (newer maps use \"planes\")");
    }
  }
  MPR_RETURN_IF_ERROR(r.Read("alpha", &o.alpha));
  if (r.Has("depth_conversion")) {
    MPR_ASSIGN_OR_RETURN(o.depth_conversion, DepthConversion::FromJson(j.at("depth_conversion")));
  }
  MPR_RETURN_IF_ERROR(o.Validate());
  return o;
}

int LdbOptions::NumBits() const {
  int bits = 0;
  for (int g : grids) bits += 3 * (g * g) * (g * g - 1) / 2;
  return bits;
}

cv::Mat IlluminationInvariant(const cv::Mat& bgr, double alpha) {
  // log(max(v, 1) / 255) for every 8-bit value: a 256-entry table, so the transform costs three
  // lookups per pixel.
  std::array<float, 256> lg;
  for (int v = 0; v < 256; ++v) lg[v] = static_cast<float>(std::log(std::max(v, 1) / 255.0));
  const float a = static_cast<float>(alpha);
  cv::Mat out(bgr.size(), CV_32FC1);
  for (int r = 0; r < bgr.rows; ++r) {
    const uint8_t* src = bgr.ptr<uint8_t>(r);
    float* dst = out.ptr<float>(r);
    for (int c = 0; c < bgr.cols; ++c) {
      const uint8_t* p = src + 3 * c;  // B, G, R
      // 0.5 + log G - a log B - (1 - a) log R, arranged so that R = G = B gives exactly 0.5.
      const float lr = lg[p[2]];
      dst[c] = 0.5f + (lg[p[1]] - lr) - a * (lg[p[0]] - lr);
    }
  }
  return out;
}

cv::Mat GradientMagnitude(const cv::Mat& grey) {
  cv::Mat gx, gy, mag;
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3, 1.0, 0.0, cv::BORDER_REFLECT_101);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3, 1.0, 0.0, cv::BORDER_REFLECT_101);
  cv::magnitude(gx, gy, mag);
  return mag;
}

Status ComputeLdb(const cv::Mat& image, const LdbOptions& options, std::vector<uint8_t>* out) {
  MPR_RETURN_IF_ERROR(options.Validate());  // an empty grid list has no largest grid
  if (image.type() != CV_8UC1 && image.type() != CV_32FC1) {
    return Status::InvalidArgument(
        "LDB needs a CV_8UC1 or CV_32FC1 image, got " +
        (image.empty() ? std::string("an empty image") : cv::typeToString(image.type())));
  }
  const int max_grid = *std::max_element(options.grids.begin(), options.grids.end());
  if (image.cols < max_grid || image.rows < max_grid) {
    return Status::InvalidArgument("LDB: image " + std::to_string(image.cols) + "x" +
                                   std::to_string(image.rows) + " is smaller than the " +
                                   std::to_string(max_grid) + "x" + std::to_string(max_grid) +
                                   " grid");
  }
  cv::Mat sum;
  cv::integral(image, sum, CV_64F);
  // Sum over columns [x0, x1) and rows [y0, y1).
  auto box = [&sum](int x0, int y0, int x1, int y1) {
    return sum.at<double>(y1, x1) - sum.at<double>(y0, x1) - sum.at<double>(y1, x0) +
           sum.at<double>(y0, x0);
  };
  out->assign(static_cast<size_t>(options.NumBytes()), 0);
  uint8_t* bits = out->data();
  int k = 0;
  std::vector<std::array<double, 3>> q;
  const int w = image.cols, h = image.rows;
  for (int g : options.grids) {
    q.resize(static_cast<size_t>(g) * g);
    for (int r = 0; r < g; ++r) {
      const int y0 = r * h / g, y1 = (r + 1) * h / g, ym = y0 + (y1 - y0) / 2;
      for (int c = 0; c < g; ++c) {
        const int x0 = c * w / g, x1 = (c + 1) * w / g, xm = x0 + (x1 - x0) / 2;
        std::array<double, 3>& v = q[static_cast<size_t>(r) * g + c];
        v[0] = box(x0, y0, x1, y1) / (static_cast<double>(x1 - x0) * (y1 - y0));
        v[1] = (xm > x0 && x1 > xm) ? box(xm, y0, x1, y1) / (double(x1 - xm) * (y1 - y0)) -
                                          box(x0, y0, xm, y1) / (double(xm - x0) * (y1 - y0))
                                    : 0.0;
        v[2] = (ym > y0 && y1 > ym) ? box(x0, ym, x1, y1) / (double(x1 - x0) * (y1 - ym)) -
                                          box(x0, y0, x1, ym) / (double(x1 - x0) * (ym - y0))
                                    : 0.0;
      }
    }
    const int n = g * g;
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j < n; ++j) {
        for (int t = 0; t < 3; ++t, ++k) {
          if (q[i][t] > q[j][t]) bits[k >> 3] |= static_cast<uint8_t>(1u << (k & 7));
        }
      }
    }
  }
  return Status::Ok();
}

namespace {

class LdbExtractor final : public ChannelExtractor {
 public:
  LdbExtractor(const ChannelName& channel, const LdbOptions& options, const KindFacts& facts,
               const ExtractorContext& context)
      : ChannelExtractor(channel, facts, context),
        options_(options),
        planes_(options.ResolvedPlanes(channel.modality)),
        needs_intensity_(std::any_of(planes_.begin(), planes_.end(),
                                     [](LdbPlane p) { return p != LdbPlane::kInvariant; })) {}

  int64_t dimension() const override {
    return static_cast<int64_t>(options_.NumBytes()) * static_cast<int64_t>(planes_.size());
  }

  nlohmann::json params() const override {
    LdbOptions resolved = options_;
    resolved.planes = planes_;
    nlohmann::json j = resolved.ToJson();
    if (std::find(planes_.begin(), planes_.end(), LdbPlane::kInvariant) == planes_.end()) {
      j.erase("alpha");
    }
    if (modality() != Modality::kDepth) j.erase("depth_conversion");
    return j;
  }

  Status Extract(const cv::Mat& image, Descriptor* out) const override {
    MPR_RETURN_IF_ERROR(CheckInput(image));
    Status s;
    // The intensity plane, made once and only when a plane needs it (the paper's one-plane
    // ldb/color describes the invariant image alone).
    cv::Mat intensity;
    if (needs_intensity_) {
      intensity = modality() == Modality::kColor
                      ? ToGrey(image)
                      : ToDescribable8Bit(image, modality(), options_.depth_conversion);
    }
    out->f32.clear();
    out->bow.clear();
    out->u8.clear();
    out->u8.reserve(static_cast<size_t>(dimension()));
    std::vector<uint8_t> bits;
    for (LdbPlane plane : planes_) {
      switch (plane) {
        case LdbPlane::kIntensity:
          s = ComputeLdb(intensity, options_, &bits);
          break;
        case LdbPlane::kGradient:
          s = ComputeLdb(GradientMagnitude(intensity), options_, &bits);
          break;
        case LdbPlane::kInvariant:
          s = ComputeLdb(IlluminationInvariant(image, options_.alpha), options_, &bits);
          break;
      }
      if (!s.ok()) break;
      out->u8.insert(out->u8.end(), bits.begin(), bits.end());
    }
    return s.ok() ? s : s.WithContext(channel());
  }

 private:
  LdbOptions options_;
  std::vector<LdbPlane> planes_;
  bool needs_intensity_;  ///< Some plane is the intensity image or derived from it.
};

}  // namespace

Result<std::unique_ptr<Extractor>> CreateLdbExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind("ldb"));
  MPR_ASSIGN_OR_RETURN(LdbOptions options, LdbOptions::FromJson(params));
  MPR_RETURN_IF_ERROR(options.ValidateFor(channel.modality));
  const int max_grid = *std::max_element(options.grids.begin(), options.grids.end());
  if (context.image_width < max_grid || context.image_height < max_grid) {
    return Status::InvalidArgument("ldb.grids: grid " + std::to_string(max_grid) +
                                   " exceeds the working image size");
  }
  return std::unique_ptr<Extractor>(new LdbExtractor(channel, options, *facts, context));
}

}  // namespace mpr::match
