#include "mpr/match/descriptors/descriptor.h"

#include <map>
#include <mutex>

#include "mpr/map/core/enum_names.h"

#include "mpr/match/descriptors/gist.h"
#include "mpr/match/descriptors/ldb.h"
#include "mpr/match/descriptors/orb_bow.h"

namespace mpr::match {

namespace {

// "ir" after "infrared": names print as "infrared", and "ir" parses as an alias.
constexpr map::EnumName<Modality> kModalityNames[] = {{Modality::kColor, "color"},
                                                      {Modality::kDepth, "depth"},
                                                      {Modality::kInfrared, "infrared"},
                                                      {Modality::kInfrared, "ir"}};
constexpr map::EnumName<Metric> kMetricNames[] = {
    {Metric::kL2, "l2"}, {Metric::kHamming, "hamming"}, {Metric::kBowL1, "bow_l1"}};

}  // namespace

const char* ModalityName(Modality m) { return map::NameOf(kModalityNames, m, "unknown"); }

Result<Modality> ParseModality(const std::string& name) {
  return map::ParseName(kModalityNames, name, "modality");
}

const char* MetricName(Metric m) { return map::NameOf(kMetricNames, m, "unknown"); }

Result<Metric> ParseMetric(const std::string& name) {
  return map::ParseName(kMetricNames, name, "metric");
}

const std::vector<KindFacts>& AllKinds() {
  // The one table of per-kind facts. Weights: OpenMPR paper, Table 3 ("Optimal"); 0 where the
  // paper has no such channel (BoW is not computed on depth, CNN only on color).
  static const std::vector<KindFacts> kKinds = {
      // kind, element type, metric, higher_is_closer, color, depth, ir, weights c/d/ir
      {"gist", map::ElementType::kFloat32, Metric::kL2, false, true, true, true, 1.579, 1.091,
       0.987},
      {"ldb", map::ElementType::kUint8, Metric::kHamming, false, true, true, true, 0.526, 0.623,
       0.840},
      {"bow", map::ElementType::kFloat32, Metric::kBowL1, true, true, false, true, 1.245, 0.0,
       1.685},
      {"cnn", map::ElementType::kFloat32, Metric::kL2, false, true, false, false, 1.422, 0.0, 0.0},
  };
  return kKinds;
}

Result<const KindFacts*> FindKind(const std::string& kind) {
  for (const KindFacts& k : AllKinds()) {
    if (kind == k.kind) return &k;
  }
  return Status::InvalidArgument("unknown descriptor kind \"" + kind +
                                 "\" (expected gist, ldb, bow or cnn)");
}

std::string ChannelName::ToString() const { return kind + "/" + ModalityName(modality); }

bool KindFacts::Accepts(Modality m) const {
  switch (m) {
    case Modality::kColor:
      return accepts_color;
    case Modality::kDepth:
      return accepts_depth;
    case Modality::kInfrared:
      return accepts_infrared;
  }
  return false;
}

namespace {

double WeightOf(const KindFacts& facts, Modality m) {
  switch (m) {
    case Modality::kColor:
      return facts.paper_weight_color;
    case Modality::kDepth:
      return facts.paper_weight_depth;
    case Modality::kInfrared:
      return facts.paper_weight_infrared;
  }
  return 0.0;
}

}  // namespace

Result<ChannelName> ParseChannelName(const std::string& name) {
  const size_t slash = name.find('/');
  if (slash == std::string::npos || name.find('/', slash + 1) != std::string::npos) {
    return Status::InvalidArgument("channel name \"" + name +
                                   "\" is not of the form <kind>/<modality> (e.g. gist/color)");
  }
  auto facts = FindKind(name.substr(0, slash));
  if (!facts.ok()) return facts.status().WithContext("channel \"" + name + "\"");
  auto modality = ParseModality(name.substr(slash + 1));
  if (!modality.ok()) return modality.status().WithContext("channel \"" + name + "\"");
  if (!(*facts)->Accepts(*modality)) {
    return Status::InvalidArgument("channel \"" + name + "\": descriptor kind \"" + (*facts)->kind +
                                   "\" is not computed on " + ModalityName(*modality) + " images");
  }
  ChannelName out;
  out.kind = (*facts)->kind;
  out.modality = *modality;
  return out;
}

const std::vector<std::string>& PaperChannels() {
  static const std::vector<std::string> kChannels = {"bow/color",  "bow/infrared",  "gist/color",
                                                     "gist/depth", "gist/infrared", "ldb/color",
                                                     "ldb/depth",  "ldb/infrared",  "cnn/color"};
  return kChannels;
}

double PaperWeight(const std::string& channel) {
  auto parsed = ParseChannelName(channel);
  if (!parsed.ok()) return 0.0;
  auto facts = FindKind(parsed->kind);
  if (!facts.ok()) return 0.0;
  return WeightOf(**facts, parsed->modality);
}

namespace {

// Creators of kinds living in optional libraries (cnn). Guarded by RegistryMutex().
std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, ExtractorCreateFn>& Registry() {
  static std::map<std::string, ExtractorCreateFn> r;
  return r;
}

}  // namespace

void RegisterExtractorKind(const std::string& kind, ExtractorCreateFn create) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  Registry()[kind] = std::move(create);
}

Result<std::unique_ptr<Extractor>> CreateExtractor(const std::string& channel,
                                                   const nlohmann::json& params,
                                                   const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const ChannelName name, ParseChannelName(channel));
  if (context.image_width < 8 || context.image_height < 8 || context.image_width > 8192 ||
      context.image_height > 8192) {
    return Status::InvalidArgument("channel " + name.ToString() + ": working image size " +
                                   std::to_string(context.image_width) + "x" +
                                   std::to_string(context.image_height) +
                                   " is outside [8, 8192] px");
  }
  if (!params.is_null() && !params.is_object()) {
    return Status::InvalidArgument("channel " + name.ToString() +
                                   ": params must be a JSON object, got " + params.dump());
  }
  const nlohmann::json p = params.is_null() ? nlohmann::json::object() : params;
  Result<std::unique_ptr<Extractor>> made = Status::Internal("no creator");
  if (name.kind == "gist") {
    made = CreateGistExtractor(name, p, context);
  } else if (name.kind == "ldb") {
    made = CreateLdbExtractor(name, p, context);
  } else if (name.kind == "bow") {
    made = CreateBowExtractor(name, p, context);
  } else {
    ExtractorCreateFn create;
    {
      std::lock_guard<std::mutex> lock(RegistryMutex());
      auto it = Registry().find(name.kind);
      if (it != Registry().end()) create = it->second;
    }
    if (!create) {
      return Status::NotFound("channel " + name.ToString() + ": descriptor kind \"" + name.kind +
                              "\" is not available in this program (for cnn, link "
                              "mpr::match_cnn and call RegisterCnnExtractor())");
    }
    made = create(name, p, context);
  }
  if (!made.ok()) return made.status().WithContext("channel " + name.ToString());
  return made;
}

map::Channel MakeChannelHeader(const Extractor& extractor) {
  map::Channel c;
  const KindFacts& facts = extractor.facts();
  c.name = extractor.channel();
  c.kind = facts.kind;
  c.modality = ModalityName(extractor.modality());
  c.metric = MetricName(facts.metric);
  c.element_type = facts.element_type;
  c.dimension = extractor.dimension();
  c.params = extractor.params();
  return c;
}

}  // namespace mpr::match
