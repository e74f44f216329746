#include "mpr/match/tune/params_file.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <set>
#include <sstream>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/matcher/map_view.h"

namespace mpr::match {
namespace {

using map::Num;

}  // namespace

Status MatcherParamsFile::Validate() const {
  for (const auto& [name, w] : weights) {
    auto canonical = CanonicalChannelName(name);
    if (!canonical.ok()) return canonical.status().WithContext("weights");
    if (!(std::isfinite(w) && w >= 0)) {
      return Status::InvalidArgument("weights['" + name + "'] = " + Num(w, 17) +
                                     " must be finite and >= 0");
    }
  }
  if (n_q && *n_q < 1)
    return Status::InvalidArgument("n_q = " + std::to_string(*n_q) + " must be >= 1");
  if (v_min && !(std::isfinite(*v_min) && *v_min >= 0)) {
    return Status::InvalidArgument("v_min = " + Num(*v_min, 17) + " must be finite and >= 0");
  }
  if (v_max && !std::isfinite(*v_max)) {
    return Status::InvalidArgument("v_max = " + Num(*v_max, 17) + " must be finite");
  }
  if (v_min && v_max && *v_max < *v_min) {
    return Status::InvalidArgument("v_max = " + Num(*v_max, 17) +
                                   " is below v_min = " + Num(*v_min, 17));
  }
  if (threshold && !(*threshold >= 0 && *threshold < 1)) {
    return Status::InvalidArgument("threshold = " + Num(*threshold, 17) + " must be in [0, 1)");
  }
  if (gnss_radius_m && !(std::isfinite(*gnss_radius_m) && *gnss_radius_m > 0)) {
    return Status::InvalidArgument("gnss_radius_m = " + Num(*gnss_radius_m, 17) +
                                   " must be finite and > 0");
  }
  if (confidence_threshold && !(*confidence_threshold >= 0 && *confidence_threshold < 1)) {
    return Status::InvalidArgument("confidence_threshold = " + Num(*confidence_threshold, 17) +
                                   " must be in [0, 1)");
  }
  return Status::Ok();
}

MatcherParamsFile ParamsFileFromMatcherParams(const map::MatcherParams& params,
                                              const nlohmann::json& provenance) {
  MatcherParamsFile f;
  f.weights = params.weights;
  f.n_q = params.n_q;
  f.v_min = params.v_min;
  f.v_max = params.v_max;
  f.threshold = params.threshold;
  f.gnss_radius_m = params.gnss_radius_m;
  f.confidence_threshold = params.confidence_threshold;
  f.provenance = provenance.is_null() ? nlohmann::json::object() : provenance;
  return f;
}

Status WriteMatcherParamsFile(const MatcherParamsFile& file, const std::string& path) {
  Status st = file.Validate();
  if (!st.ok()) return st.WithContext(path);
  nlohmann::json j;
  j["format"] = kMatcherParamsFormat;
  j["version"] = kMatcherParamsVersion;
  j["weights"] = nlohmann::json::object();
  for (const auto& [name, w] : file.weights) j["weights"][name] = w;
  if (file.n_q) j["n_q"] = *file.n_q;
  if (file.v_min) j["v_min"] = *file.v_min;
  if (file.v_max) j["v_max"] = *file.v_max;
  if (file.threshold) j["threshold"] = *file.threshold;
  if (file.gnss_radius_m) j["gnss_radius_m"] = *file.gnss_radius_m;
  if (file.confidence_threshold) j["confidence_threshold"] = *file.confidence_threshold;
  j["provenance"] = file.provenance;
  return map::WriteFileAtomically(path, j.dump(2) + "\n");
}

Result<MatcherParamsFile> ReadMatcherParamsFile(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(std::string text, map::ReadFileToString(path));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    return Status::ParseError(path + ": not JSON: " + e.what());
  }
  if (!j.is_object()) return Status::ParseError(path + ": the top level must be a JSON object");
  MatcherParamsFile f;
  static const std::set<std::string> kKeys = {
      "format", "version",   "weights",       "n_q",        "v_min",
      "v_max",  "threshold", "gnss_radius_m", "provenance", "confidence_threshold"};
  for (const auto& item : j.items()) {
    if (!kKeys.count(item.key())) {
      return Status::ParseError(path + ": unknown key \"" + item.key() + "\"");
    }
  }
  if (!j.contains("format") || !j["format"].is_string() || j["format"] != kMatcherParamsFormat) {
    return Status::ParseError(path + ": \"format\" must be \"" + kMatcherParamsFormat + "\"");
  }
  if (!j.contains("version") || !j["version"].is_number_integer()) {
    return Status::ParseError(path + ": \"version\" must be an integer");
  }
  if (j["version"].is_number_unsigned() ? j["version"].get<uint64_t>() < 1
                                        : j["version"].get<int64_t>() < 1) {
    return Status::ParseError(path + ": \"version\" " + j["version"].dump() + " must be >= 1");
  }
  // Compared as a 64-bit integer: get<int>() would wrap 2^32 + 1 to 1.
  if (j["version"].is_number_unsigned() &&
      j["version"].get<uint64_t>() > static_cast<uint64_t>(kMatcherParamsVersion)) {
    return Status::UnsupportedVersion(path + ": version " + j["version"].dump() +
                                      " is newer than this build reads (" +
                                      std::to_string(kMatcherParamsVersion) + ")");
  }
  auto number = [&](const char* key, std::optional<double>* out) -> Status {
    if (!j.contains(key)) return Status::Ok();
    if (!j[key].is_number()) return Status::ParseError(path + ": \"" + key + "\" must be a number");
    *out = j[key].get<double>();
    return Status::Ok();
  };
  if (j.contains("weights")) {
    if (!j["weights"].is_object()) {
      return Status::ParseError(path + ": \"weights\" must be an object of channel: weight");
    }
    for (const auto& item : j["weights"].items()) {
      if (!item.value().is_number()) {
        return Status::ParseError(path + ": weights[\"" + item.key() + "\"] must be a number");
      }
      auto canonical = CanonicalChannelName(item.key());
      if (!canonical.ok()) return canonical.status().WithContext(path + ": weights");
      f.weights[*canonical] = item.value().get<double>();
    }
  }
  if (j.contains("n_q")) {
    if (!j["n_q"].is_number_integer())
      return Status::ParseError(path + ": \"n_q\" must be an integer");
    // Range-checked before narrowing (4294967303 is not n_q = 7); an unsigned value beyond
    // int64 is out of range too.
    const nlohmann::json& v = j["n_q"];
    const bool in_range = v.is_number_unsigned()
                              ? v.get<uint64_t>() <= static_cast<uint64_t>(map::kMaxWindowQueries)
                              : v.get<int64_t>() <= map::kMaxWindowQueries;
    const int64_t n_q = in_range ? v.get<int64_t>() : 0;
    if (n_q < 1) {
      return Status::InvalidArgument(path + ": n_q = " + v.dump() + " must be in [1, " +
                                     std::to_string(map::kMaxWindowQueries) + "]");
    }
    f.n_q = static_cast<int>(n_q);
  }
  MPR_RETURN_IF_ERROR(number("v_min", &f.v_min));
  MPR_RETURN_IF_ERROR(number("v_max", &f.v_max));
  MPR_RETURN_IF_ERROR(number("threshold", &f.threshold));
  MPR_RETURN_IF_ERROR(number("gnss_radius_m", &f.gnss_radius_m));
  MPR_RETURN_IF_ERROR(number("confidence_threshold", &f.confidence_threshold));
  if (j.contains("provenance")) f.provenance = j["provenance"];
  Status st = f.Validate();
  if (!st.ok()) return Status(st.code(), path + ": " + st.message());
  return f;
}

void ApplyMatcherParamsFile(const MatcherParamsFile& file, MatcherOptions* options) {
  std::set<std::string> enabled;
  for (const auto& c : options->channels) {
    auto canonical = CanonicalChannelName(c);
    enabled.insert(canonical.ok() ? *canonical : c);
  }
  std::set<std::string> given;
  for (const auto& [name, w] : options->weights) {
    auto canonical = CanonicalChannelName(name);
    given.insert(canonical.ok() ? *canonical : name);
  }
  for (const auto& [name, w] : file.weights) {
    if (!enabled.empty() && !enabled.count(name)) continue;
    if (given.count(name)) continue;
    options->weights[name] = w;
  }
  if (!options->n_q) options->n_q = file.n_q;
  if (!options->v_min) options->v_min = file.v_min;
  if (!options->v_max) options->v_max = file.v_max;
  if (!options->threshold) options->threshold = file.threshold;
  if (!options->gnss_radius_m) options->gnss_radius_m = file.gnss_radius_m;
  if (!options->confidence_threshold) options->confidence_threshold = file.confidence_threshold;
}

std::optional<int32_t> ProvenanceDecisionRevision(const MatcherParamsFile& file) {
  if (!file.provenance.is_object()) return std::nullopt;
  const auto it = file.provenance.find("decision_revision");
  if (it == file.provenance.end() || !it->is_number()) return std::nullopt;
  const double v = it->get<double>();
  if (!(v >= 1 && v <= 2147483647.0) || v != std::floor(v)) return std::nullopt;
  return static_cast<int32_t>(v);
}

Status CheckParamsFileChannels(const MatcherParamsFile& file,
                               const std::vector<std::string>& map_channels,
                               const std::string& file_name, const std::string& map_name) {
  for (const auto& [name, w] : file.weights) {
    if (std::find(map_channels.begin(), map_channels.end(), name) == map_channels.end()) {
      return Status::Mismatch(file_name + ": weights name channel '" + name + "', which the map " +
                              map_name + " does not have");
    }
  }
  return Status::Ok();
}

Status WriteMatcherParamsIntoMap(const std::string& path, const map::MatcherParams& params) {
  MPR_ASSIGN_OR_RETURN(map::RouteMap m, map::ReadRouteMap(path));
  for (const auto& [name, w] : params.weights) {
    if (m.FindChannel(name) == nullptr) {
      return Status::Mismatch(path + ": weights name channel '" + name +
                              "', which the map does not have");
    }
  }
  // Channels the tuning did not cover (a --channels subset) keep their stored weights.
  std::map<std::string, double> weights = m.matcher.weights;
  for (const auto& [name, w] : params.weights) weights[name] = w;
  m.matcher = params;
  m.matcher.weights = weights;
  Status st = map::WriteRouteMap(m, path);
  if (!st.ok()) return st.WithContext(path);
  return Status::Ok();
}

}  // namespace mpr::match
