// Matcher parameter files (schemas/matcher_params.md): the JSON a tuning run writes
// (maptune --params-out) and the matcher reads (mapmatch --params), plus writing tuned
// parameters into a map file (maptune --write).
//
// Every field is optional in a file; absent fields leave the matcher's own resolution (the
// map's stored parameters) in charge. All functions are thread-safe (no shared state).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {

/// "format" value of a parameter file.
inline constexpr const char* kMatcherParamsFormat = "mpr-matcher-params";
/// "version" this library writes and reads.
inline constexpr int kMatcherParamsVersion = 1;

/// The content of a parameter file.
struct MatcherParamsFile {
  std::map<std::string, double> weights;  ///< Canonical channel name -> lambda, finite >= 0.
  std::optional<int> n_q;                 ///< >= 1.
  std::optional<double> v_min;            ///< Finite, >= 0.
  std::optional<double> v_max;            ///< Finite, >= v_min.
  std::optional<double> threshold;        ///< [0, 1).
  std::optional<double> gnss_radius_m;    ///< Finite, > 0.
  /// The calibrated decision's confidence threshold, [0, 1) (MatcherOptions).
  std::optional<double> confidence_threshold;
  nlohmann::json provenance = nlohmann::json::object();  ///< Free-form (tool, time, inputs).

  /// Range checks; the message names the field.
  Status Validate() const;
};

/// A file holding every field of `params` (and `provenance`).
MatcherParamsFile ParamsFileFromMatcherParams(const map::MatcherParams& params,
                                              const nlohmann::json& provenance);

/// Validates and writes `file` atomically as JSON (schemas/matcher_params.md).
Status WriteMatcherParamsFile(const MatcherParamsFile& file, const std::string& path);

/// Reads and validates a parameter file. Errors name the file and the field: not JSON, wrong
/// "format", a newer "version", unknown keys, wrong types, out-of-range values, a channel name
/// that does not parse.
Result<MatcherParamsFile> ReadMatcherParamsFile(const std::string& path);

/// Fills the fields of `options` that are still unset (std::nullopt; weights of enabled
/// channels without an entry) from `file`, so values given explicitly (e.g. on the command
/// line) win. If options->channels is non-empty, file weights of channels not enabled are
/// ignored; otherwise all file weights are taken. The result is checked later by
/// MatcherOptions::Validate / Resolve against the map.
void ApplyMatcherParamsFile(const MatcherParamsFile& file, MatcherOptions* options);

/// The calibrated decision's revision that `file`'s provenance records (maptune's
/// "decision_revision": the one its confidence threshold was chosen under), if it is a whole
/// number in [1, INT32_MAX]; none otherwise (not recorded, or not a revision).
std::optional<int32_t> ProvenanceDecisionRevision(const MatcherParamsFile& file);

/// kMismatch naming `file_name`, the channel and `map_name` if `file` weights a channel that
/// is not among `map_channels` (every channel the map stores, not only those a run loads:
/// a weight for a channel the run leaves out is ignored by ApplyMatcherParamsFile, one for a
/// channel the map lacks is a file made for another map).
Status CheckParamsFileChannels(const MatcherParamsFile& file,
                               const std::vector<std::string>& map_channels,
                               const std::string& file_name, const std::string& map_name);

/// Reads the map at `path` whole, replaces its matcher parameters by `params` (weights must
/// name channels of the map; stored weights of channels `params` does not name are kept), and
/// writes it back atomically to the same path (WriteRouteMap:
/// the file is untouched on any failure). Errors name the file and the field.
Status WriteMatcherParamsIntoMap(const std::string& path, const map::MatcherParams& params);

}  // namespace mpr::match
