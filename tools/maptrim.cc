// maptrim MAP -o OUT.h5 [--frames A:B] [--time A:B] [--segment N]
//         [--bbox LAT0,LON0,LAT1,LON1] [--polygon FILE.geojson] [--min-spacing-m X]
//         [--keep-channels LIST | --drop-channels LIST] [--split-min-gap-frames N]
//         [--storage float32|q8|q4|CHANNEL=STORAGE,...] [--json]
// Writes a smaller map: the frames every given filter keeps, the chosen channels. Thin shell
// over mpr::map::TrimMapFile (map_ops.h, which documents every rule).
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/map/sign/map_signature.h"
#include "sign_key_option.h"
#include "tool_common.h"

namespace {

// A CLI11 check running one of map_ops.h's parsers (so a bad value is a usage error).
template <typename Parse>
CLI::Validator ParsedBy(Parse parse, const std::string& description) {
  return CLI::Validator(
      [parse](std::string& value) -> std::string {
        auto r = parse(value);
        return r.ok() ? std::string() : r.status().message();
      },
      description);
}

}  // namespace

int main(int argc, char** argv) {
  std::string input, output, frames, time, bbox, polygon, keep, drop;
  int segment = -1;
  bool json = false;
  mpr::map::TrimOptions options;
  CLI::App app{
      "maptrim: write a smaller route map. Every given filter must keep a frame (they "
      "intersect); --min-spacing-m then thins what is left. Segments are split where "
      "the filters remove frames from their middle, so sequence votes never cross a gap. "
      "Frames without a GNSS fix are outside any geofence (--bbox, --polygon) and are kept by "
      "--min-spacing-m. BoW rows follow the kept frames; the vocabulary is dropped with the "
      "last BoW channel. A trim that keeps every frame keeps the null sample and the "
      "ungated-search graphs of the channels whose rows it leaves as they were; any other "
      "drops them (and says so)."};
  app.add_option("MAP", input, "Input map (.h5)")->required()->check(CLI::ExistingFile);
  app.add_option("-o,--output", output, "Output map (.h5), written atomically; must not be MAP")
      ->required();
  app.add_option("--frames", frames,
                 "Frame index range A:B, half-open [A, B), 0-based; A: or :B leave a side open")
      ->check(ParsedBy(mpr::map::ParseFrameRange, "A:B"));
  app.add_option("--time", time,
                 "Timestamp range A:B in seconds (the map's timestamp_s), half-open; frames "
                 "without a timestamp are outside")
      ->check(ParsedBy(mpr::map::ParseTimeRange, "A:B"));
  app.add_option("--segment", segment, "Keep only this segment (0-based index)")
      ->check(mpr::tools::FiniteNonNegative());
  app.add_option("--bbox", bbox,
                 "Geofence box LAT0,LON0,LAT1,LON1: two opposite corners, degrees, inclusive")
      ->check(ParsedBy(mpr::map::ParseGeoBox, "LAT0,LON0,LAT1,LON1"));
  app.add_option("--polygon", polygon,
                 "Geofence: GeoJSON file with a Polygon or MultiPolygon (a Feature or "
                 "FeatureCollection of them); holes are respected");
  app.add_option("--min-spacing-m", options.min_spacing_m,
                 "Keep a frame only if it is at least this far (metres, UTM) from the last kept "
                 "frame of its segment; 0 = off")
      ->check(mpr::tools::FiniteNonNegative());
  auto* keep_opt = app.add_option("--keep-channels", keep,
                                  "Comma-separated channels to keep (e.g. gist/color,ldb/color)")
                       ->check(ParsedBy(mpr::map::ParseNameList, "LIST"));
  app.add_option("--drop-channels", drop, "Comma-separated channels to remove")
      ->check(ParsedBy(mpr::map::ParseNameList, "LIST"))
      ->excludes(keep_opt);
  int64_t split_min_gap = -1;
  app.add_option("--split-min-gap-frames", split_min_gap,
                 "Split a segment where at least this many frames were removed between two kept "
                 "ones (0 = never split; default: the smallest gap the map's v_min cannot "
                 "bridge, 2 for v_min = 0.4)")
      ->check(mpr::tools::FiniteNonNegative());
  app.add_flag("--drop-sources", options.drop_sources,
               "Ship without the survey machine's paths: image names become relative to their "
               "segment's folder, traversal and provenance paths become file names (hashes kept)");
  std::vector<std::string> storage;
  app.add_option("--storage", storage,
                 "Convert the float (l2) channels' storage: float32, q8 or q4 (codes trained on "
                 "the kept rows); CHANNEL=STORAGE for one channel, e.g. q8 or gist/color=q4")
      ->delimiter(',');
  std::string sign_key;
  mpr::tools::AddSignKeyOption(app, &sign_key);
  app.add_flag("--json", json, "Print the summary as one JSON object");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    const mpr::map::Status key = mpr::tools::CheckSignKeyOption(sign_key);
    if (!key.ok()) return mpr::tools::Fail(key);
    // The output must replace neither the map, the fence nor the signing key.
    if (mpr::map::Status s = mpr::tools::CheckOutputs({{"-o", output}}, {input, polygon, sign_key});
        !s.ok()) {
      return mpr::tools::Fail(s);
    }
    // The values were checked by the validators above; parse them into the options.
    if (!frames.empty()) options.frames = *mpr::map::ParseFrameRange(frames);
    if (!time.empty()) options.time = *mpr::map::ParseTimeRange(time);
    if (segment >= 0) options.segment = segment;
    if (split_min_gap >= 0) options.split_min_gap_frames = split_min_gap;
    if (!bbox.empty()) options.bbox = *mpr::map::ParseGeoBox(bbox);
    if (!keep.empty()) options.keep_channels = *mpr::map::ParseNameList(keep);
    if (!drop.empty()) options.drop_channels = *mpr::map::ParseNameList(drop);
    if (!storage.empty()) {
      auto spec = mpr::map::ParseStorageSpec(storage);
      if (!spec.ok()) return mpr::tools::Fail(spec.status().WithContext("--storage"));
      options.storage = std::move(spec).value();
    }
    if (!polygon.empty()) {
      auto fence = mpr::map::ReadGeoJsonFenceFile(polygon);
      if (!fence.ok()) return mpr::tools::Fail(fence.status().WithContext("--polygon"));
      options.polygon = std::move(fence).value();
    }
    mpr::map::TrimSummary s;
    auto report = mpr::map::TrimMapFile(input, output, options, &s);
    if (!report.ok()) return mpr::tools::Fail(report.status());
    auto signed_by_key = mpr::tools::SignOutput(output, sign_key);
    if (!signed_by_key.ok()) return mpr::tools::Fail(signed_by_key.status());
    const std::string signed_by = *signed_by_key;
    const int64_t in_bytes = report->input_file_bytes[0];
    const int64_t out_bytes = report->output_file_bytes;
    if (json) {
      nlohmann::json j;
      j["input"] = input;
      j["output"] = output;
      j["signed_by"] = signed_by.empty() ? nlohmann::json(nullptr) : nlohmann::json(signed_by);
      j["input_file_bytes"] = in_bytes;
      j["output_file_bytes"] = out_bytes;
      j["frames_in"] = s.input_frames;
      j["frames_out"] = s.output_frames;
      j["removed_by_filters"] = s.removed_by_filters;
      j["removed_by_spacing"] = s.removed_by_spacing;
      j["segments_in"] = s.input_segments;
      j["segments_out"] = s.output_segments;
      j["split_segments"] = s.split_segments;
      j["channels"] = s.channels;
      j["dropped_channels"] = nlohmann::json::array();
      for (const auto& d : s.dropped_channels) j["dropped_channels"].push_back(d.name);
      j["vocabulary_dropped"] = s.vocabulary_dropped;
      j["ann_kept"] = s.ann_kept;
      j["ann_dropped"] = s.ann_dropped;
      j["calibration_kept"] = s.calibration_kept;
      j["calibration_dropped"] = s.calibration_dropped;
      std::printf("%s\n", mpr::map::JsonText(j, 2).c_str());
      return mpr::tools::kExitOk;
    }
    std::printf("trimmed %s into %s\n", input.c_str(), output.c_str());
    std::printf("  frames:    %lld -> %lld (%lld removed by filters, %lld by spacing)\n",
                static_cast<long long>(s.input_frames), static_cast<long long>(s.output_frames),
                static_cast<long long>(s.removed_by_filters),
                static_cast<long long>(s.removed_by_spacing));
    std::printf("  segments:  %lld -> %lld (%lld extra from splits at gaps)\n",
                static_cast<long long>(s.input_segments), static_cast<long long>(s.output_segments),
                static_cast<long long>(s.split_segments));
    const std::string channels = mpr::tools::JoinNames(s.channels);
    std::printf("  channels:  %s\n", channels.empty() ? "(none)" : channels.c_str());
    for (const auto& d : s.dropped_channels) {
      std::printf("  dropped:   %s\n", d.name.c_str());
    }
    if (s.vocabulary_dropped) std::printf("  vocabulary dropped (no BoW channel left)\n");
    if (!s.ann_kept.empty() || s.calibration_kept) {
      std::string what = s.calibration_kept ? "the null sample" : "";
      if (!s.ann_kept.empty()) {
        what += std::string(what.empty() ? "" : " and ") + "the ungated-search graphs of " +
                mpr::tools::JoinNames(s.ann_kept);
      }
      std::printf("  kept:      %s (every frame and those rows unchanged)\n", what.c_str());
    }
    if (!s.ann_dropped.empty()) {
      const std::string names = mpr::tools::JoinNames(s.ann_dropped);
      std::printf("  dropped:   the ungated-search graphs of %s (mapindex adds them again)\n",
                  names.c_str());
    }
    if (s.calibration_dropped) {
      std::printf(
          "  dropped:   the null sample (mapcalibrate draws it again; without it the "
          "matcher draws one at start-up)\n");
    }
    const int64_t saved = in_bytes >= 0 && out_bytes >= 0 ? in_bytes - out_bytes : 0;
    std::printf("  file size: %s -> %s (%s %s, %.1f%%)\n", mpr::tools::FileSize(in_bytes).c_str(),
                mpr::tools::FileSize(out_bytes).c_str(), saved >= 0 ? "saved" : "grew by",
                mpr::tools::FileSize(saved >= 0 ? saved : -saved).c_str(),
                in_bytes > 0 ? 100.0 * saved / in_bytes : 0.0);
    if (!signed_by.empty()) {
      std::printf("  signed:    by key %s (%s)\n", signed_by.c_str(),
                  mpr::map::SignaturePath(output).c_str());
    }
    return mpr::tools::kExitOk;
  });
}
