// TrimMap / TrimMapFile: a smaller map from a bigger one (map_ops.h).
#include "mpr/map/ops/map_ops.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <utility>

#include "map_ops_internal.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

namespace mpr::map {
namespace {

using internal::SegmentOrigin;
using nlohmann::json;

std::string FormatRange(const std::optional<int64_t>& a, const std::optional<int64_t>& b) {
  return (a ? std::to_string(*a) : "") + ":" + (b ? std::to_string(*b) : "");
}

std::string ChannelList(const RouteMap& map) {
  std::string s;
  for (const Channel& c : map.channels) s += (s.empty() ? "" : ", ") + c.name;
  return s.empty() ? "(none)" : s;
}

// The names of the channels to keep, in map order.
Result<std::vector<std::string>> KeptChannels(const RouteMap& map, const TrimOptions& o,
                                              std::vector<DroppedChannel>* dropped) {
  const std::vector<std::string>& listed =
      o.keep_channels.empty() ? o.drop_channels : o.keep_channels;
  for (const std::string& name : listed) {
    if (map.FindChannel(name) == nullptr) {
      return Status::NotFound(
          std::string(o.keep_channels.empty() ? "--drop-channels" : "--keep-channels") +
          ": the map has no channel '" + name + "' (channels: " + ChannelList(map) + ")");
    }
  }
  const std::set<std::string> set(listed.begin(), listed.end());
  std::vector<std::string> kept;
  for (const Channel& c : map.channels) {
    const bool keep = o.keep_channels.empty() ? set.count(c.name) == 0 : set.count(c.name) > 0;
    if (keep) {
      kept.push_back(c.name);
    } else {
      dropped->push_back(
          {c.name, o.keep_channels.empty() ? "in --drop-channels" : "not in --keep-channels"});
    }
  }
  if (kept.empty() && !map.channels.empty()) {
    return Status::InvalidArgument("no channel left: the channel options remove all of " +
                                   ChannelList(map));
  }
  return kept;
}

json TrimConfig(const TrimOptions& o) {
  json c = json::object();
  if (o.frames) c["frames"] = FormatRange(o.frames->begin, o.frames->end);
  if (o.time) {
    c["time"] = (o.time->begin_s ? Num(*o.time->begin_s, 17) : "") + ":" +
                (o.time->end_s ? Num(*o.time->end_s, 17) : "");
  }
  if (o.segment) c["segment"] = *o.segment;
  if (o.bbox) {
    c["bbox"] = {{"min_lat_deg", o.bbox->min_lat_deg},
                 {"min_lon_deg", o.bbox->min_lon_deg},
                 {"max_lat_deg", o.bbox->max_lat_deg},
                 {"max_lon_deg", o.bbox->max_lon_deg}};
  }
  if (o.polygon) {
    c["polygon"] = {{"source", o.polygon->source}, {"polygons", o.polygon->polygons.size()}};
  }
  if (o.min_spacing_m > 0) c["min_spacing_m"] = o.min_spacing_m;
  if (!o.keep_channels.empty()) c["keep_channels"] = o.keep_channels;
  if (!o.drop_channels.empty()) c["drop_channels"] = o.drop_channels;
  if (o.split_min_gap_frames) c["split_min_gap_frames"] = *o.split_min_gap_frames;
  if (o.drop_sources) c["drop_sources"] = true;
  if (!o.storage.empty()) c["storage"] = o.storage.ToJson();
  return c;
}

// floor(1/v_min - 1) + 1 (TrimOptions::split_min_gap_frames), guarded against v_min <= 0.
int64_t DefaultMinGap(double v_min, int64_t frames) {
  if (!(v_min > 0) || !std::isfinite(v_min)) return 1;
  const double g = std::floor(1.0 / v_min - 1.0) + 1.0;
  return g >= static_cast<double>(frames) + 1 ? frames + 1 : std::max<int64_t>(1, g);
}

}  // namespace

Status TrimOptions::Validate() const {
  if (frames) {
    if (frames->begin && *frames->begin < 0) {
      return Status::InvalidArgument("frames.begin = " + std::to_string(*frames->begin) +
                                     " must be >= 0");
    }
    if (frames->end && *frames->end < 0) {
      return Status::InvalidArgument("frames.end = " + std::to_string(*frames->end) +
                                     " must be >= 0");
    }
    if (frames->begin && frames->end && *frames->begin > *frames->end) {
      return Status::InvalidArgument("frames: begin " + std::to_string(*frames->begin) + " > end " +
                                     std::to_string(*frames->end));
    }
  }
  if (time) {
    if ((time->begin_s && !std::isfinite(*time->begin_s)) ||
        (time->end_s && !std::isfinite(*time->end_s))) {
      return Status::InvalidArgument("time: bounds must be finite seconds");
    }
    if (time->begin_s && time->end_s && *time->begin_s > *time->end_s) {
      return Status::InvalidArgument("time: begin " + Num(*time->begin_s, 17) + " > end " +
                                     Num(*time->end_s, 17));
    }
  }
  if (segment && *segment < 0) {
    return Status::InvalidArgument("segment = " + std::to_string(*segment) + " must be >= 0");
  }
  if (bbox) {
    Status st = bbox->Validate();
    if (!st.ok()) return st.WithContext("bbox");
  }
  if (polygon && polygon->polygons.empty()) {
    return Status::InvalidArgument("polygon: the geofence has no polygon");
  }
  if (polygon) {
    for (size_t p = 0; p < polygon->polygons.size(); ++p) {
      const GeoPolygon& poly = polygon->polygons[p];
      if (poly.rings.empty()) {
        return Status::InvalidArgument("polygon.polygons[" + std::to_string(p) + "] has no ring");
      }
      for (size_t r = 0; r < poly.rings.size(); ++r) {
        if (poly.rings[r].size() < 3) {
          return Status::InvalidArgument("polygon.polygons[" + std::to_string(p) + "].rings[" +
                                         std::to_string(r) + "] has fewer than 3 vertices");
        }
      }
    }
  }
  if (!(min_spacing_m >= 0.0) || !std::isfinite(min_spacing_m)) {
    return Status::InvalidArgument("min_spacing_m = " + Num(min_spacing_m) +
                                   " must be finite and >= 0 metres");
  }
  if (!keep_channels.empty() && !drop_channels.empty()) {
    return Status::InvalidArgument("keep_channels and drop_channels are exclusive");
  }
  if (split_min_gap_frames && *split_min_gap_frames < 0) {
    return Status::InvalidArgument(
        "split_min_gap_frames = " + std::to_string(*split_min_gap_frames) + " must be >= 0");
  }
  if (tool.empty()) return Status::InvalidArgument("tool must not be empty");
  return Status::Ok();
}

Result<RouteMap> TrimMap(const RouteMap& input, const TrimOptions& options, TrimSummary* summary) {
  MPR_RETURN_IF_ERROR(options.Validate());
  const int64_t n = static_cast<int64_t>(input.frames.size());
  const int64_t n_seg = static_cast<int64_t>(input.segments.size());
  if (options.frames) {
    for (const auto& bound : {options.frames->begin, options.frames->end}) {
      if (bound && *bound > n) {
        return Status::InvalidArgument(
            "frame range " + FormatRange(options.frames->begin, options.frames->end) + ": bound " +
            std::to_string(*bound) + " is beyond the map's " + std::to_string(n) +
            " frames (valid indices 0.." + std::to_string(n - 1) + ")");
      }
    }
  }
  if (options.segment && *options.segment >= n_seg) {
    return Status::InvalidArgument("segment " + std::to_string(*options.segment) +
                                   ": the map has " + std::to_string(n_seg) + " segments (0.." +
                                   std::to_string(n_seg - 1) + ")");
  }
  for (const Channel& c : input.channels) {
    if (c.num_rows() != n) {
      return Status::InvalidArgument(
          "channel '" + c.name + "' has " + std::to_string(c.num_rows()) + " rows for " +
          std::to_string(n) + " frames (was it read without descriptors?)");
    }
  }
  std::vector<DroppedChannel> dropped;
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> kept, KeptChannels(input, options, &dropped));

  // Filters other than spacing; count what each alone accepts, for the "nothing left" message.
  std::vector<char> base(n, 1);
  int64_t pass_frames = 0, pass_time = 0, pass_segment = 0, pass_bbox = 0, pass_polygon = 0;
  for (int64_t i = 0; i < n; ++i) {
    const MapFrame& f = input.frames[i];
    bool ok = true;
    if (options.frames) {
      const bool p = (!options.frames->begin || i >= *options.frames->begin) &&
                     (!options.frames->end || i < *options.frames->end);
      pass_frames += p;
      ok = ok && p;
    }
    if (options.time) {
      const double t = f.timestamp_s;
      const bool p = std::isfinite(t) && (!options.time->begin_s || t >= *options.time->begin_s) &&
                     (!options.time->end_s || t < *options.time->end_s);
      pass_time += p;
      ok = ok && p;
    }
    if (options.segment) {
      const bool p = f.segment == *options.segment;
      pass_segment += p;
      ok = ok && p;
    }
    if (options.bbox) {
      const bool p = f.gnss_valid() && options.bbox->Contains(f.fix.lat_deg, f.fix.lon_deg);
      pass_bbox += p;
      ok = ok && p;
    }
    if (options.polygon) {
      const bool p = f.gnss_valid() && options.polygon->Contains(f.fix.lat_deg, f.fix.lon_deg);
      pass_polygon += p;
      ok = ok && p;
    }
    base[i] = ok;
  }
  int64_t base_count = 0;
  for (char b : base) base_count += b;
  if (base_count == 0) {
    std::string why;
    auto add = [&](bool on, const char* what, int64_t count) {
      if (on)
        why += std::string(why.empty() ? "" : ", ") + what + " keeps " + std::to_string(count);
    };
    add(options.frames.has_value(), "the frame range", pass_frames);
    add(options.time.has_value(), "the time range", pass_time);
    add(options.segment.has_value(), "the segment filter", pass_segment);
    add(options.bbox.has_value(), "the bounding box", pass_bbox);
    add(options.polygon.has_value(), "the polygon", pass_polygon);
    return Status::InvalidArgument("no frame passes the filters (of " + std::to_string(n) +
                                   " frames: " + (why.empty() ? "none set" : why) +
                                   "; frames without a GNSS fix are outside any geofence)");
  }

  // Spacing, per segment, on the frames the other filters kept.
  std::vector<char> keep = base;
  int64_t removed_by_spacing = 0;
  if (options.min_spacing_m > 0) {
    for (const Segment& seg : input.segments) {
      int64_t ref = -1;
      for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
        if (!keep[i]) continue;
        const MapFrame& f = input.frames[i];
        if (!f.gnss_valid()) continue;  // cannot be measured: kept, reference unchanged
        if (ref >= 0) {
          const MapFrame& r = input.frames[ref];
          const double d = std::hypot(f.easting_m - r.easting_m, f.northing_m - r.northing_m);
          if (!(d >= options.min_spacing_m)) {
            keep[i] = 0;
            ++removed_by_spacing;
            continue;
          }
        }
        ref = i;
      }
    }
  }

  // Frames and segments; a segment is split where the non-spacing filters left a gap the
  // sequence search cannot bridge (see TrimOptions::split_min_gap_frames).
  const int64_t min_gap = options.split_min_gap_frames ? *options.split_min_gap_frames
                                                       : DefaultMinGap(input.matcher.v_min, n);
  RouteMap out;
  out.image_width = input.image_width;
  out.image_height = input.image_height;
  const std::vector<SegmentOrigin> in_origins = internal::FindSegmentOrigins(input);
  std::vector<SegmentOrigin> out_origins;
  std::vector<std::pair<int64_t, int64_t>> runs;  // kept input frame runs [begin, end)
  int64_t extra_splits = 0;
  for (int64_t s = 0; s < n_seg; ++s) {
    const Segment& seg = input.segments[s];
    const SegmentOrigin& origin = in_origins[s];
    int64_t prev = -1;  // previous kept input frame in this segment
    int64_t pieces = 0;
    for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
      if (!keep[i]) continue;
      bool gap = false;
      if (prev >= 0 && min_gap > 0) {
        int64_t removed = 0;  // by the non-spacing filters, between the two kept frames
        for (int64_t k = prev + 1; k < i; ++k) removed += !base[k];
        gap = removed >= min_gap;
      }
      if (prev < 0 || gap) {
        Segment ns;
        ns.name = seg.name;
        ns.source = seg.source;
        ns.first_frame = static_cast<int64_t>(out.frames.size());
        ns.frame_count = 0;
        out.segments.push_back(ns);
        SegmentOrigin o;
        o.source = seg.source;
        o.name = seg.name;
        o.space = origin.space;
        o.first_frame = origin.SourceIndex(i - seg.first_frame);
        out_origins.push_back(o);
        ++pieces;
      }
      MapFrame f = input.frames[i];
      f.segment = static_cast<int32_t>(out.segments.size() - 1);
      out.frames.push_back(std::move(f));
      ++out.segments.back().frame_count;
      SegmentOrigin& o = out_origins.back();
      o.frame_count = out.segments.back().frame_count;
      o.last_frame = origin.SourceIndex(i - seg.first_frame);
      if (!runs.empty() && runs.back().second == i) {
        ++runs.back().second;
      } else {
        runs.emplace_back(i, i + 1);
      }
      prev = i;
    }
    if (pieces > 1) extra_splits += pieces - 1;
  }

  // Zone kept; 0 when no fix remains (the schema ties utm_zone to the presence of fixes).
  bool any_fix = false;
  for (const MapFrame& f : out.frames) any_fix = any_fix || f.gnss_valid();
  out.utm_zone = any_fix ? input.utm_zone : 0;
  out.utm_north = any_fix ? input.utm_north : true;

  bool any_sparse = false;
  for (const std::string& name : kept) {
    const Channel& src = *input.FindChannel(name);
    Channel c = internal::CopyChannelHeader(src);
    for (const auto& [b, e] : runs) internal::AppendChannelRows(src, b, e, &c);
    any_sparse = any_sparse || c.sparse();
    out.channels.push_back(std::move(c));
  }
  const bool vocabulary_dropped = !any_sparse && !input.vocabulary.empty();
  if (any_sparse) out.vocabulary = input.vocabulary;
  out.matcher = input.matcher;
  internal::PruneMatcherWeights(&out);
  internal::KeepReferencedNetworks({&input}, &out);
  MPR_RETURN_IF_ERROR(internal::RebuildGrid(input.grid.cell_size_m, &out));
  MPR_RETURN_IF_ERROR(ApplyStorage(options.storage, &out));

  // The null sample and the ungated-search graphs are computed from the frames and the rows:
  // while the trim keeps every frame (so every segment as it was) and a channel's rows as they
  // were (no other storage), they still hold and are kept (a trim that only drops source paths
  // or channels need not rebuild them); otherwise they are dropped.
  const bool every_frame = runs.size() == 1 && runs[0].first == 0 && runs[0].second == n;
  auto unchanged = [&](const std::string& name) {
    const Channel* before = input.FindChannel(name);
    const Channel* after = out.FindChannel(name);
    return every_frame && before != nullptr && after != nullptr &&
           internal::SameRows(*before, *after);
  };
  std::vector<std::string> ann_kept, ann_dropped;
  for (const AnnIndexData& a : input.ann) {  // of the kept channels (the others are gone)
    if (std::find(kept.begin(), kept.end(), a.channel) == kept.end()) continue;
    if (unchanged(a.channel)) {
      out.ann.push_back(a);
      ann_kept.push_back(a.channel);
    } else {
      ann_dropped.push_back(a.channel);
    }
  }
  bool calibration_kept = !input.calibration.empty() && every_frame;
  for (const std::string& name : kept) calibration_kept = calibration_kept && unchanged(name);
  if (calibration_kept) {
    out.calibration = input.calibration;
    out.calibration.channels.clear();
    for (const CalibrationChannelData& c : input.calibration.channels) {
      if (out.FindChannel(c.channel) != nullptr) out.calibration.channels.push_back(c);
    }
  }

  out.provenance = input.provenance;
  json config = TrimConfig(options);
  config["split_min_gap_frames"] = min_gap;  // the effective value
  config["segment_origins"] = internal::OriginsToJson(out_origins);
  std::vector<ProvenanceInput> prov_inputs;
  ProvenanceInput pi;
  pi.role = "map";
  pi.path = options.input_name;
  pi.sha256 = options.input_sha256;
  prov_inputs.push_back(std::move(pi));
  out.provenance.push_back(
      internal::MakeProvenance(options.tool, std::move(config), std::move(prov_inputs)));
  if (options.drop_sources) StripSourcePaths(&out);

  if (summary != nullptr) {
    *summary = TrimSummary();
    summary->input_frames = n;
    summary->output_frames = static_cast<int64_t>(out.frames.size());
    summary->removed_by_filters = n - base_count;
    summary->removed_by_spacing = removed_by_spacing;
    summary->input_segments = n_seg;
    summary->output_segments = static_cast<int64_t>(out.segments.size());
    summary->split_segments = extra_splits;
    summary->channels = kept;
    summary->dropped_channels = dropped;
    summary->vocabulary_dropped = vocabulary_dropped;
    summary->ann_kept = ann_kept;
    summary->ann_dropped = ann_dropped;
    summary->calibration_kept = calibration_kept;
    summary->calibration_dropped = !input.calibration.empty() && !calibration_kept;
  }
  return out;
}

Result<FileOpReport> TrimMapFile(const std::string& input_path, const std::string& output_path,
                                 const TrimOptions& options, TrimSummary* summary) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (output_path.empty()) return Status::InvalidArgument("no output path given");
  if (SameFile(input_path, output_path)) {
    return Status::InvalidArgument("output " + output_path + " is the same file as input " +
                                   input_path + "; refusing to overwrite the input map");
  }
  FileOpReport report;
  report.input_paths = {input_path};
  report.output_path = output_path;
  TrimOptions opts = options;
  if (opts.input_name.empty()) opts.input_name = input_path;

  // Read only the channels that are kept: the headers first, to resolve the names.
  ReadOptions read;
  std::vector<DroppedChannel> dropped;
  bool had_vocabulary = false;
  const bool channel_filter = !opts.keep_channels.empty() || !opts.drop_channels.empty();
  if (channel_filter) {
    ReadOptions headers_only;
    headers_only.load_descriptors = false;
    MPR_ASSIGN_OR_RETURN(RouteMap headers, ReadRouteMap(input_path, headers_only));
    Result<std::vector<std::string>> kept = KeptChannels(headers, opts, &dropped);
    if (!kept.ok()) return kept.status().WithContext(input_path);
    read.channels = *kept;
    had_vocabulary = !headers.vocabulary.fingerprint.empty();
  }
  MPR_ASSIGN_OR_RETURN(RouteMap input, ReadRouteMap(input_path, read));
  if (opts.input_sha256.empty()) {
    MPR_ASSIGN_OR_RETURN(opts.input_sha256, Sha256File(input_path));
  }
  std::error_code ec;
  const auto in_size = std::filesystem::file_size(input_path, ec);
  report.input_file_bytes.push_back(ec ? -1 : static_cast<int64_t>(in_size));

  // The channel selection was done by the reader; trim the rest.
  TrimOptions run = opts;
  run.keep_channels.clear();
  run.drop_channels.clear();
  TrimSummary local;
  Result<RouteMap> trimmed = TrimMap(input, run, &local);
  if (!trimmed.ok()) return trimmed.status().WithContext(input_path);
  if (channel_filter) {
    // Describe the request as given, in the provenance entry and the summary.
    json& config = trimmed->provenance.back().config;
    json c = TrimConfig(opts);
    c["split_min_gap_frames"] = config["split_min_gap_frames"];
    c["segment_origins"] = config["segment_origins"];
    config = std::move(c);
    local.dropped_channels = dropped;
    local.vocabulary_dropped = had_vocabulary && trimmed->vocabulary.empty();
  }
  if (opts.drop_sources) StripSourcePaths(&*trimmed);  // the rebuilt config too
  if (summary != nullptr) *summary = local;
  MPR_RETURN_IF_ERROR(WriteRouteMap(*trimmed, output_path));
  const auto out_size = std::filesystem::file_size(output_path, ec);
  report.output_file_bytes = ec ? -1 : static_cast<int64_t>(out_size);
  return report;
}

}  // namespace mpr::map
