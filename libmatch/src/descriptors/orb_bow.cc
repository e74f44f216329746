#include "mpr/match/descriptors/orb_bow.h"

#include "mpr/match/descriptors/json_params.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "descriptors/channel_extractor.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/descriptors/vocabulary.h"

namespace mpr::match {
namespace {

constexpr const char* kFingerprintKey = "vocabulary_fingerprint";

class BowExtractor final : public ChannelExtractor {
 public:
  BowExtractor(const ChannelName& channel, const KindFacts& facts, const ExtractorContext& context,
               OrbOptions orb, Vocabulary vocabulary, std::string fingerprint)
      : ChannelExtractor(channel, facts, context),
        orb_(orb),
        vocabulary_(std::move(vocabulary)),
        fingerprint_(std::move(fingerprint)) {}

  int64_t dimension() const override { return vocabulary_.num_words(); }
  nlohmann::json params() const override {
    nlohmann::json j = orb_.ToJson();
    j[kFingerprintKey] = fingerprint_;
    return j;
  }

  Status Extract(const cv::Mat& image, Descriptor* out) const override {
    if (out == nullptr) return Status::InvalidArgument(channel() + ": null output descriptor");
    MPR_RETURN_IF_ERROR(CheckInput(image));
    auto desc = ExtractOrbDescriptors(image, orb_);
    if (!desc.ok()) return desc.status().WithContext(channel());
    out->f32.clear();
    out->u8.clear();
    out->bow = vocabulary_.Transform(*desc);
    return Status::Ok();
  }

 private:
  OrbOptions orb_;
  Vocabulary vocabulary_;
  std::string fingerprint_;
};

}  // namespace

Status OrbOptions::Validate() const {
  auto bad = [](const std::string& m) { return Status::InvalidArgument("ORB option " + m); };
  if (num_features < 1) return bad("num_features = " + std::to_string(num_features) + " < 1");
  if (!std::isfinite(scale_factor) || scale_factor <= 1.0f || scale_factor > 4.0f) {
    return bad("scale_factor = " + std::to_string(scale_factor) + " is outside (1, 4]");
  }
  if (num_levels < 1 || num_levels > 32) {
    return bad("num_levels = " + std::to_string(num_levels) + " is outside [1, 32]");
  }
  if (edge_threshold < 0) return bad("edge_threshold = " + std::to_string(edge_threshold) + " < 0");
  if (patch_size < 2) return bad("patch_size = " + std::to_string(patch_size) + " < 2");
  if (fast_threshold < 1 || fast_threshold > 255) {
    return bad("fast_threshold = " + std::to_string(fast_threshold) + " is outside [1, 255]");
  }
  return Status::Ok();
}

nlohmann::json OrbOptions::ToJson() const {
  return {{"num_features", num_features}, {"scale_factor", scale_factor},
          {"num_levels", num_levels},     {"edge_threshold", edge_threshold},
          {"patch_size", patch_size},     {"fast_threshold", fast_threshold}};
}

Result<OrbOptions> OrbOptions::FromJson(const nlohmann::json& json) {
  OrbOptions o;
  const ParamReader r(json, "orb");
  MPR_RETURN_IF_ERROR(r.CheckObject(/*null_is_empty=*/true));
  MPR_RETURN_IF_ERROR(r.CheckKeys({"num_features", "scale_factor", "num_levels", "edge_threshold",
                                   "patch_size", "fast_threshold"}));
  MPR_RETURN_IF_ERROR(r.Read("num_features", &o.num_features));
  MPR_RETURN_IF_ERROR(r.Read("num_levels", &o.num_levels));
  MPR_RETURN_IF_ERROR(r.Read("edge_threshold", &o.edge_threshold));
  MPR_RETURN_IF_ERROR(r.Read("patch_size", &o.patch_size));
  MPR_RETURN_IF_ERROR(r.Read("fast_threshold", &o.fast_threshold));
  MPR_RETURN_IF_ERROR(r.Read("scale_factor", &o.scale_factor));
  MPR_RETURN_IF_ERROR(o.Validate());
  return o;
}

Result<cv::Mat> ExtractOrbDescriptors(const cv::Mat& image, const OrbOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (image.empty()) return Status::InvalidArgument("ORB: empty image");
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return Status::InvalidArgument("ORB: image must be CV_8UC1 or CV_8UC3 (BGR), got type " +
                                   std::to_string(image.type()));
  }
  try {
    cv::Mat grey;
    if (image.channels() == 3) {
      cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    } else {
      grey = image;
    }
    // firstLevel 0, WTA_K 2 (256-bit rBRIEF), Harris ranking: the ORB paper's configuration.
    cv::Ptr<cv::ORB> orb =
        cv::ORB::create(options.num_features, options.scale_factor, options.num_levels,
                        options.edge_threshold, /*firstLevel=*/0, /*WTA_K=*/2,
                        cv::ORB::HARRIS_SCORE, options.patch_size, options.fast_threshold);
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    orb->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
    if (descriptors.empty()) return cv::Mat(0, 32, CV_8UC1);
    if (descriptors.type() != CV_8UC1 || descriptors.cols != 32) {
      return Status::Internal("ORB returned descriptors of type " +
                              std::to_string(descriptors.type()) + " and width " +
                              std::to_string(descriptors.cols));
    }
    return descriptors;
  } catch (const cv::Exception& e) {
    return Status::InvalidArgument(std::string("ORB failed: ") + e.what());
  }
}

Result<std::unique_ptr<Extractor>> CreateBowExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind("bow"));
  if (channel.kind != "bow") {
    return Status::InvalidArgument("not a bag-of-words channel");
  }
  if (!facts->Accepts(channel.modality)) {
    return Status::InvalidArgument(std::string("the bag-of-words kind does not accept modality ") +
                                   ModalityName(channel.modality));
  }
  if (context.vocabulary == nullptr || context.vocabulary->empty()) {
    return Status::InvalidArgument("needs a vocabulary (none given)");
  }
  if (context.image_width < 1 || context.image_height < 1) {
    return Status::InvalidArgument("bad working image size");
  }
  if (!params.is_object() && !params.is_null()) {
    return Status::InvalidArgument("params must be a JSON object");
  }
  nlohmann::json orb_json = params.is_null() ? nlohmann::json::object() : params;
  std::string wanted;
  if (const auto it = orb_json.find(kFingerprintKey); it != orb_json.end()) {
    if (!it->is_string()) {
      return Status::InvalidArgument(std::string("param '") + kFingerprintKey +
                                     "' must be a string");
    }
    wanted = it->get<std::string>();
    orb_json.erase(kFingerprintKey);
  }
  auto orb = OrbOptions::FromJson(orb_json);
  if (!orb.ok()) return orb.status();

  const map::VocabularyData& vocab = *context.vocabulary;
  if (vocab.descriptor_bytes != 32) {
    return Status::Mismatch("vocabulary has " + std::to_string(vocab.descriptor_bytes) +
                            "-byte words; ORB descriptors have 32 bytes");
  }
  auto voc = Vocabulary::Create(&vocab);
  if (!voc.ok()) return voc.status();
  const std::string actual = VocabularyFingerprint(vocab);
  if (!vocab.fingerprint.empty() && vocab.fingerprint != actual) {
    return Status::Corrupt("the vocabulary's stored fingerprint " + vocab.fingerprint +
                           " does not match its content (" + actual + ")");
  }
  if (!wanted.empty() && wanted != actual) {
    return Status::Mismatch("made with vocabulary " + wanted + " but the given vocabulary is " +
                            actual);
  }
  return std::unique_ptr<Extractor>(
      std::make_unique<BowExtractor>(channel, *facts, context, *orb, std::move(*voc), actual));
}

double BowSimilarity(const BowVector& a, const BowVector& b) {
  double s = 0;
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i].first < b[j].first) {
      ++i;
    } else if (b[j].first < a[i].first) {
      ++j;
    } else {
      s += static_cast<double>(std::min(a[i].second, b[j].second));
      ++i;
      ++j;
    }
  }
  return std::clamp(s, 0.0, 1.0);
}

}  // namespace mpr::match
