// mapmerge MAP1 MAP2 [...] -o OUT.h5 [--common-channels] [--prefix-ids] [--no-join-shards]
//          [--grid-cell-size-m X] [--json]
// Merges route maps into one (each input keeps its segments; shards of one build are joined).
// Thin shell over mpr::map::MergeMapFiles (map_ops.h, which documents every rule).
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/map/sign/map_signature.h"
#include "sign_key_option.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  std::vector<std::string> inputs;
  std::string output;
  bool prefix_ids = false, no_join = false, json = false;
  mpr::map::MergeOptions options;
  CLI::App app{
      "mapmerge: merge route maps into one. Frames are concatenated in input order and "
      "re-indexed, each input keeps its segments (consecutive shards of one build are joined), "
      "one UTM zone is chosen for the union (frames of other zones are re-projected), the grid "
      "index is rebuilt and every input's provenance is kept. Channels must agree (kind, "
      "modality, metric, type, dimension, extractor parameters, vocabulary fingerprint) "
      "unless --common-channels. Matcher parameters come from the first map."};
  app.add_option("MAPS", inputs, "Input maps (.h5), at least two, in route order")
      ->required()
      ->expected(2, -1)
      ->check(CLI::ExistingFile);
  app.add_option("-o,--output", output,
                 "Output map (.h5), written atomically; must not be an input")
      ->required();
  app.add_flag("--common-channels", options.common_channels,
               "Keep only the channels every input has and agrees on (the others are dropped "
               "and listed) instead of failing on a mismatch");
  app.add_flag("--prefix-ids", prefix_ids,
               "Prefix every frame id with its input's file stem and ':' (for inputs whose frame "
               "ids clash)");
  app.add_flag("--no-join-shards", no_join,
               "Keep every input's segments apart even where one continues the other");
  app.add_option("--grid-cell-size-m", options.grid_cell_size_m,
                 "Grid index cell edge of the output, metres (default: the inputs' common size; "
                 "inputs that differ need this)")
      ->check(mpr::tools::FinitePositive());
  std::string sign_key;
  mpr::tools::AddSignKeyOption(app, &sign_key);
  app.add_flag("--json", json, "Print the summary as one JSON object");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    const mpr::map::Status key = mpr::tools::CheckSignKeyOption(sign_key);
    if (!key.ok()) return mpr::tools::Fail(key);
    {
      // The output must replace neither an input map nor the signing key.
      std::vector<std::string> read = inputs;
      read.push_back(sign_key);
      if (mpr::map::Status s = mpr::tools::CheckOutputs({{"-o", output}}, read); !s.ok()) {
        return mpr::tools::Fail(s);
      }
    }
    options.join_shards = !no_join;
    if (prefix_ids) {
      std::set<std::string> seen;
      for (const std::string& in : inputs) {
        const std::string stem = std::filesystem::path(in).stem().string();
        if (!seen.insert(stem).second) {
          return mpr::tools::Fail("--prefix-ids: two inputs have the file stem '" + stem +
                                  "'; rename one so the prefixes differ");
        }
        options.id_prefixes.push_back(stem + ":");
      }
    }
    mpr::map::MergeSummary summary;
    auto report = mpr::map::MergeMapFiles(inputs, output, options, &summary);
    if (!report.ok()) return mpr::tools::Fail(report.status());
    auto signed_by_key = mpr::tools::SignOutput(output, sign_key);
    if (!signed_by_key.ok()) return mpr::tools::Fail(signed_by_key.status());
    const std::string signed_by = *signed_by_key;
    int64_t in_bytes = 0;
    for (int64_t b : report->input_file_bytes) in_bytes += b;
    for (const std::string& w : summary.warnings) mpr::tools::Warn(w);
    if (json) {
      nlohmann::json j;
      j["output"] = output;
      j["signed_by"] = signed_by.empty() ? nlohmann::json(nullptr) : nlohmann::json(signed_by);
      j["output_file_bytes"] = report->output_file_bytes;
      j["inputs"] = nlohmann::json::array();
      for (size_t k = 0; k < inputs.size(); ++k) {
        j["inputs"].push_back({{"path", inputs[k]},
                               {"frames", summary.input_frames[k]},
                               {"file_bytes", report->input_file_bytes[k]}});
      }
      j["frames"] = summary.output_frames;
      j["segments"] = summary.output_segments;
      j["joined_segments"] = summary.joined_segments;
      j["warnings"] = summary.warnings;
      j["channels"] = summary.channels;
      j["dropped_channels"] = nlohmann::json::array();
      for (const auto& d : summary.dropped_channels) {
        j["dropped_channels"].push_back({{"channel", d.name}, {"reason", d.reason}});
      }
      j["utm"] = {{"zone", summary.utm_zone}, {"north", summary.utm_north}};
      j["reprojected_frames"] = summary.reprojected_frames;
      j["ann_dropped"] = summary.ann_dropped;
      j["calibration_dropped"] = summary.calibration_dropped;
      std::printf("%s\n", mpr::map::JsonText(j, 2).c_str());
      return mpr::tools::kExitOk;
    }
    std::printf("merged %zu maps into %s\n", inputs.size(), output.c_str());
    for (size_t k = 0; k < inputs.size(); ++k) {
      std::printf("  input %zu:  %s (%lld frames, %s)\n", k + 1, inputs[k].c_str(),
                  static_cast<long long>(summary.input_frames[k]),
                  mpr::tools::FileSize(report->input_file_bytes[k]).c_str());
    }
    std::printf("  frames:    %lld in %lld segments (%lld joined across inputs)\n",
                static_cast<long long>(summary.output_frames),
                static_cast<long long>(summary.output_segments),
                static_cast<long long>(summary.joined_segments));
    const std::string channels = mpr::tools::JoinNames(summary.channels);
    std::printf("  channels:  %s\n", channels.empty() ? "(none)" : channels.c_str());
    for (const auto& d : summary.dropped_channels) {
      std::printf("  dropped:   %s (%s)\n", d.name.c_str(), d.reason.c_str());
    }
    if (summary.utm_zone > 0) {
      std::printf("  utm zone:  %d%s (%lld frames re-projected)\n", summary.utm_zone,
                  summary.utm_north ? "N" : "S",
                  static_cast<long long>(summary.reprojected_frames));
    } else {
      std::printf("  utm zone:  none (no frame has a fix)\n");
    }
    if (!summary.ann_dropped.empty()) {
      const std::string names = mpr::tools::JoinNames(summary.ann_dropped);
      std::printf(
          "  dropped:   the inputs' ungated-search graphs of %s (mapindex builds them "
          "for the merged map)\n",
          names.c_str());
    }
    if (summary.calibration_dropped) {
      std::printf(
          "  dropped:   the inputs' null samples (mapcalibrate draws one for the merged map; "
          "without it the matcher draws one at start-up)\n");
    }
    std::printf("  file size: %s (inputs together %s)\n",
                mpr::tools::FileSize(report->output_file_bytes).c_str(),
                mpr::tools::FileSize(in_bytes).c_str());
    if (!signed_by.empty()) {
      std::printf("  signed:    by key %s (%s)\n", signed_by.c_str(),
                  mpr::map::SignaturePath(output).c_str());
    }
    return mpr::tools::kExitOk;
  });
}
