// The descriptor interface: one extractor per channel (descriptor kind on one modality),
// the per-kind facts table, and the factory (algorithm.md section 2).
//
// Images given to Extract() are already preprocessed by Preprocess() (preprocess.h): resized to
// the map's working size; color CV_8UC3 (BGR), infrared CV_8UC1, depth CV_16UC1 (mm) or CV_8UC1.
// Extractors are immutable after creation: Extract() is const and safe to call from many
// threads at once on one extractor.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::match {

using map::Result;
using map::Status;

enum class Modality { kColor, kDepth, kInfrared };
enum class Metric { kL2, kHamming, kBowL1 };

/// "color", "depth", "infrared" <-> Modality. Parse fails with a message naming the text.
const char* ModalityName(Modality m);
Result<Modality> ParseModality(const std::string& name);
/// "l2", "hamming", "bow_l1" <-> Metric.
const char* MetricName(Metric m);
Result<Metric> ParseMetric(const std::string& name);

/// A sparse bag-of-words vector: (word id, weight) with strictly increasing word ids, weights
/// > 0 and sum of weights 1 (L1-normalised); empty if the image had no keypoints.
using BowVector = std::vector<std::pair<uint32_t, float>>;

/// One frame's descriptor in one channel. Exactly one member is used, per the channel's
/// element type / kind: f32 (L2 kinds), u8 (packed bits, Hamming), bow (BoW).
struct Descriptor {
  std::vector<float> f32;
  std::vector<uint8_t> u8;
  BowVector bow;
};

/// Facts of one descriptor kind: the single table every part of the code consults.
struct KindFacts {
  const char* kind;               ///< "gist", "ldb", "bow", "cnn".
  map::ElementType element_type;  ///< Storage of a row.
  Metric metric;
  bool higher_is_closer;  ///< True for similarities (BoW), false for distances.
  bool accepts_color, accepts_depth, accepts_infrared;
  double paper_weight_color, paper_weight_depth, paper_weight_infrared;  ///< Table 3; 0 = n/a.

  /// True if the kind is computed on images of modality `m` (accepts_color, ...).
  bool Accepts(Modality m) const;
};

/// The table of all kinds (in a fixed order: gist, ldb, bow, cnn).
const std::vector<KindFacts>& AllKinds();
/// Facts of a kind; error names the unknown kind.
Result<const KindFacts*> FindKind(const std::string& kind);

/// A parsed channel name "<kind>/<modality>" (modality "ir" is accepted for "infrared").
struct ChannelName {
  std::string kind;
  Modality modality = Modality::kColor;
  std::string ToString() const;  ///< Canonical "<kind>/<modality>" (e.g. "bow/infrared").
};
/// Parses and checks the kind accepts the modality ("bow/depth" is refused).
Result<ChannelName> ParseChannelName(const std::string& name);
/// The paper's nine channels in canonical order (algorithm.md section 2 table).
const std::vector<std::string>& PaperChannels();
/// Paper weight (Table 3 "Optimal") of a channel, 0 if unknown.
double PaperWeight(const std::string& channel);

class Extractor;

/// What an extractor may need beyond its own parameters. Pointers are borrowed and must
/// outlive the extractors created with them.
struct ExtractorContext {
  int image_width = 320;  ///< Working image size, px.
  int image_height = 240;
  const map::VocabularyData* vocabulary = nullptr;  ///< Required for "bow".
  /// Network files carried by the map ("cnn"; RouteMap::networks); null = none.
  const std::vector<map::EmbeddedNetwork>* networks = nullptr;
  /// Hex SHA-256 hashes of embedded networks this device trusts beyond the shipped ones
  /// ("cnn"; see mpr/match/cnn/cnn.h). An embedded network not trusted is refused.
  std::vector<std::string> trusted_network_sha256;
};

/// Computes one channel's descriptor from a preprocessed image. Immutable; thread-safe.
class Extractor {
 public:
  virtual ~Extractor() = default;
  /// Canonical channel name, e.g. "gist/color".
  virtual const std::string& channel() const = 0;
  virtual const KindFacts& facts() const = 0;
  virtual Modality modality() const = 0;
  /// Elements per row (floats, bytes, or vocabulary words for BoW).
  virtual int64_t dimension() const = 0;
  /// Every parameter needed to rebuild this exact extractor (stored as the channel's params).
  virtual nlohmann::json params() const = 0;
  /// Computes the descriptor; fails (never throws) on an image of the wrong type or size.
  virtual Status Extract(const cv::Mat& image, Descriptor* out) const = 0;
};

/// Creates an extractor for `channel` with `params` (missing keys take defaults; unknown keys
/// and out-of-range values are errors naming the key). `params` as returned by params() of an
/// extractor rebuild the identical extractor.
using ExtractorCreateFn = std::function<Result<std::unique_ptr<Extractor>>(
    const ChannelName& channel, const nlohmann::json& params, const ExtractorContext& context)>;

Result<std::unique_ptr<Extractor>> CreateExtractor(const std::string& channel,
                                                   const nlohmann::json& params,
                                                   const ExtractorContext& context);

/// Registers the creator of a kind that lives in an optional library (the CNN kind lives in
/// mpr::match_cnn, which calls this from RegisterCnnExtractor()). Thread-safe.
void RegisterExtractorKind(const std::string& kind, ExtractorCreateFn create);

/// Fills a map::Channel's metadata (name, kind, modality, metric, element type, dimension,
/// params) from an extractor; the data arrays are left empty.
map::Channel MakeChannelHeader(const Extractor& extractor);

}  // namespace mpr::match
