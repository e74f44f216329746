// MergeMaps / MergeMapFiles: several route maps into one (map_ops.h).
#include "mpr/map/ops/map_ops.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <unordered_map>
#include <utility>

#include "map_ops_internal.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

namespace mpr::map {
namespace {

using internal::SegmentOrigin;
using nlohmann::json;

// What differs between two channels' headers (and BoW vocabularies); "" if they agree.
std::string ChannelDifference(const Channel& a, const RouteMap& map_a, const Channel& b,
                              const RouteMap& map_b) {
  auto diff = [](const char* field, const std::string& x, const std::string& y) {
    return std::string(field) + " '" + x + "' vs '" + y + "'";
  };
  if (a.kind != b.kind) return diff("kind", a.kind, b.kind);
  if (a.modality != b.modality) return diff("modality", a.modality, b.modality);
  if (a.metric != b.metric) return diff("metric", a.metric, b.metric);
  if (a.element_type != b.element_type) {
    return diff("element type", internal::ElementTypeName(a.element_type),
                internal::ElementTypeName(b.element_type));
  }
  if (a.dimension != b.dimension) {
    return diff("dimension", std::to_string(a.dimension), std::to_string(b.dimension));
  }
  // Quantised rows are concatenated as they are, so every input must share the quantisation
  // (not re-quantised: that would add a second rounding). Shards are built float32, merged,
  // and the merged map converted once (maptrim --storage).
  if (a.quantization != b.quantization) {
    return diff("storage", StorageName(a), StorageName(b));
  }
  if (a.quant_offset != b.quant_offset || a.quant_scale != b.quant_scale) {
    return "quantisation parameters (quant_offset/quant_scale trained on each input's own "
           "rows; merge float32 maps and quantise the result with maptrim --storage)";
  }
  std::string p = internal::DescribeJsonDifference(a.params, b.params, "params");
  if (!p.empty()) return "extractor " + p;
  if (a.sparse() && map_a.vocabulary.fingerprint != map_b.vocabulary.fingerprint) {
    return diff("vocabulary fingerprint", map_a.vocabulary.fingerprint,
                map_b.vocabulary.fingerprint);
  }
  return "";
}

// Channel names kept in the output (input 0's order), or the mismatch error.
Result<std::vector<std::string>> ChooseChannels(const std::vector<const RouteMap*>& in,
                                                const std::vector<std::string>& names, bool common,
                                                std::vector<DroppedChannel>* dropped) {
  const RouteMap& first = *in[0];
  std::vector<std::string> kept;
  if (!common) {
    for (size_t k = 1; k < in.size(); ++k) {
      for (const Channel& c : first.channels) {
        if (in[k]->FindChannel(c.name) == nullptr) {
          return Status::Mismatch(names[k] + " has no channel '" + c.name + "' but " + names[0] +
                                  " has (use --common-channels to keep only shared channels)");
        }
      }
      for (const Channel& c : in[k]->channels) {
        if (first.FindChannel(c.name) == nullptr) {
          return Status::Mismatch(names[k] + " has channel '" + c.name + "' but " + names[0] +
                                  " has not (use --common-channels to keep only shared "
                                  "channels)");
        }
      }
    }
  }
  for (const Channel& c : first.channels) {
    std::string reason;
    for (size_t k = 1; k < in.size() && reason.empty(); ++k) {
      const Channel* other = in[k]->FindChannel(c.name);
      if (other == nullptr) {
        reason = "missing in " + names[k];
        continue;
      }
      const std::string d = ChannelDifference(c, first, *other, *in[k]);
      if (!d.empty()) {
        if (!common) {
          return Status::Mismatch("channel '" + c.name + "' of " + names[k] + " differs from " +
                                  names[0] + ": " + d);
        }
        reason = d + " (" + names[0] + " vs " + names[k] + ")";
      }
    }
    if (reason.empty()) {
      kept.push_back(c.name);
    } else {
      dropped->push_back({c.name, reason});
    }
  }
  if (common) {
    // Channels absent from input 0 are not common either; list them for the summary.
    std::set<std::string> listed(kept.begin(), kept.end());
    for (const DroppedChannel& d : *dropped) listed.insert(d.name);
    for (size_t k = 1; k < in.size(); ++k) {
      for (const Channel& c : in[k]->channels) {
        if (listed.insert(c.name).second) {
          dropped->push_back({c.name, "missing in " + names[0]});
        }
      }
    }
  }
  bool any_channel = false;
  for (const RouteMap* m : in) any_channel = any_channel || !m->channels.empty();
  if (kept.empty() && any_channel) {
    std::string why;
    for (const DroppedChannel& d : *dropped) {
      why += (why.empty() ? "" : "; ") + d.name + ": " + d.reason;
    }
    return Status::Mismatch("the inputs share no agreeing channel (" + why + ")");
  }
  return kept;
}

}  // namespace

Status MergeOptions::Validate() const {
  if (!(grid_cell_size_m >= 0.0) || !std::isfinite(grid_cell_size_m)) {
    return Status::InvalidArgument("grid_cell_size_m = " + std::to_string(grid_cell_size_m) +
                                   " must be 0 (inputs' size) or a finite size > 0 metres");
  }
  if (tool.empty()) return Status::InvalidArgument("tool must not be empty");
  return Status::Ok();
}

Result<RouteMap> MergeMaps(const std::vector<const RouteMap*>& inputs, const MergeOptions& options,
                           MergeSummary* summary) {
  MPR_RETURN_IF_ERROR(options.Validate());
  const size_t n_in = inputs.size();
  if (n_in == 0) return Status::InvalidArgument("MergeMaps: no input map");
  for (size_t k = 0; k < n_in; ++k) {
    if (inputs[k] == nullptr) {
      return Status::InvalidArgument("MergeMaps: input #" + std::to_string(k + 1) + " is null");
    }
  }
  auto check_size = [&](const std::vector<std::string>& v, const char* field) -> Status {
    if (!v.empty() && v.size() != n_in) {
      return Status::InvalidArgument(std::string(field) + " has " + std::to_string(v.size()) +
                                     " entries for " + std::to_string(n_in) + " inputs");
    }
    return Status::Ok();
  };
  MPR_RETURN_IF_ERROR(check_size(options.input_names, "input_names"));
  MPR_RETURN_IF_ERROR(check_size(options.input_sha256, "input_sha256"));
  MPR_RETURN_IF_ERROR(check_size(options.id_prefixes, "id_prefixes"));
  std::vector<std::string> names(n_in);
  for (size_t k = 0; k < n_in; ++k) {
    names[k] = options.input_names.empty() || options.input_names[k].empty()
                   ? "input #" + std::to_string(k + 1)
                   : options.input_names[k];
  }
  const RouteMap& first = *inputs[0];

  // Things every input must share.
  for (size_t k = 1; k < n_in; ++k) {
    const RouteMap& m = *inputs[k];
    if (m.image_width != first.image_width || m.image_height != first.image_height) {
      return Status::Mismatch(
          "working image size of " + names[k] + " (" + std::to_string(m.image_width) + "x" +
          std::to_string(m.image_height) + ") differs from " + names[0] + " (" +
          std::to_string(first.image_width) + "x" + std::to_string(first.image_height) +
          "); descriptors computed at different sizes cannot be compared");
    }
    if (options.grid_cell_size_m == 0.0 && m.grid.cell_size_m != first.grid.cell_size_m) {
      return Status::Mismatch("grid cell size of " + names[k] + " (" +
                              std::to_string(m.grid.cell_size_m) + " m) differs from " + names[0] +
                              " (" + std::to_string(first.grid.cell_size_m) +
                              " m); set MergeOptions::grid_cell_size_m (--grid-cell-size-m)");
    }
  }
  int64_t total_frames = 0;
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *inputs[k];
    const int64_t nf = static_cast<int64_t>(m.frames.size());
    for (const Channel& c : m.channels) {
      if (c.num_rows() != nf) {
        return Status::InvalidArgument(
            "channel '" + c.name + "' of " + names[k] + " has " + std::to_string(c.num_rows()) +
            " rows for " + std::to_string(nf) + " frames (was it read without descriptors?)");
      }
    }
    total_frames += nf;
  }

  std::vector<DroppedChannel> dropped;
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> kept,
                       ChooseChannels(inputs, names, options.common_channels, &dropped));

  RouteMap out;
  out.image_width = first.image_width;
  out.image_height = first.image_height;

  // One UTM zone for the union: what a build of all these frames would choose.
  std::vector<GnssFix> fixes;
  fixes.reserve(total_frames);
  for (const RouteMap* m : inputs) {
    for (const MapFrame& f : m->frames) fixes.push_back(f.fix);
  }
  bool any_fix = false;
  for (const GnssFix& f : fixes) any_fix = any_fix || f.valid();
  if (any_fix) {
    MPR_ASSIGN_OR_RETURN(auto zone, ChooseMapZone(fixes));
    out.utm_zone = zone.first;
    out.utm_north = zone.second;
  }

  // Frames (ids unique across inputs) and segments (shards joined).
  int64_t reprojected = 0, joined = 0;
  std::unordered_map<std::string, size_t> id_owner;
  id_owner.reserve(total_frames);
  std::vector<SegmentOrigin> out_origins;
  out.frames.reserve(total_frames);
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *inputs[k];
    const std::string prefix = options.id_prefixes.empty() ? "" : options.id_prefixes[k];
    const bool same_zone = m.utm_zone == out.utm_zone && m.utm_north == out.utm_north;
    const std::vector<SegmentOrigin> origins = internal::FindSegmentOrigins(m);
    const int64_t frame_base = static_cast<int64_t>(out.frames.size());
    for (size_t s = 0; s < m.segments.size(); ++s) {
      const Segment& seg = m.segments[s];
      bool join = false;
      if (options.join_shards && s == 0 && k > 0 && !out.segments.empty() &&
          out.frames.size() == static_cast<size_t>(frame_base)) {
        const Segment& prev = out.segments.back();
        const SegmentOrigin& po = out_origins.back();
        const SegmentOrigin& so = origins[s];
        join = prev.source == seg.source && prev.name == seg.name && po.ContinuedBy(so);
      }
      if (join) {
        Segment& prev = out.segments.back();
        SegmentOrigin& po = out_origins.back();
        prev.frame_count += seg.frame_count;
        po.frame_count += seg.frame_count;
        po.last_frame = origins[s].last_frame;
        ++joined;
      } else {
        Segment ns = seg;
        ns.first_frame = frame_base + seg.first_frame;
        out.segments.push_back(ns);
        SegmentOrigin o = origins[s];
        out_origins.push_back(o);
      }
      const int32_t out_seg = static_cast<int32_t>(out.segments.size() - 1);
      for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
        MapFrame f = m.frames[i];
        f.id = prefix + f.id;
        f.segment = out_seg;
        auto [it, fresh] = id_owner.emplace(f.id, k);
        if (!fresh) {
          const std::string where = it->second == k
                                        ? "twice in " + names[k]
                                        : "in both " + names[it->second] + " and " + names[k];
          return Status::Mismatch("frame id '" + f.id + "' occurs " + where +
                                  "; frame ids must be unique (use --prefix-ids / "
                                  "MergeOptions::id_prefixes)");
        }
        if (!f.gnss_valid()) {
          f.easting_m = f.northing_m = kNaN;
        } else if (!same_zone) {
          Result<UtmPoint> p = ToUtm(f.fix.lat_deg, f.fix.lon_deg, out.utm_zone, out.utm_north);
          if (!p.ok()) {
            return p.status().WithContext("re-projecting frame '" + f.id + "' of " + names[k] +
                                          " into UTM zone " + std::to_string(out.utm_zone) +
                                          (out.utm_north ? "N" : "S"));
          }
          f.easting_m = p->easting_m;
          f.northing_m = p->northing_m;
          ++reprojected;
        }
        out.frames.push_back(std::move(f));
      }
    }
    if (out.frames.size() != static_cast<size_t>(frame_base) + m.frames.size()) {
      return Status::InvalidArgument("segments of " + names[k] + " do not cover its " +
                                     std::to_string(m.frames.size()) + " frames");
    }
  }

  // Channels: rows concatenated in input order.
  bool any_sparse = false;
  for (const std::string& name : kept) {
    Channel c = internal::CopyChannelHeader(*first.FindChannel(name));
    for (const RouteMap* m : inputs) {
      const Channel& src = *m->FindChannel(name);
      internal::AppendChannelRows(src, 0, src.num_rows(), &c);
    }
    any_sparse = any_sparse || c.sparse();
    out.channels.push_back(std::move(c));
  }
  if (any_sparse) out.vocabulary = first.vocabulary;
  out.matcher = first.matcher;
  internal::PruneMatcherWeights(&out);
  internal::KeepReferencedNetworks(inputs, &out);

  const double cell =
      options.grid_cell_size_m > 0.0 ? options.grid_cell_size_m : first.grid.cell_size_m;
  MPR_RETURN_IF_ERROR(internal::RebuildGrid(cell, &out));

  // Provenance: every input's history, then this merge.
  std::vector<ProvenanceInput> prov_inputs;
  for (size_t k = 0; k < n_in; ++k) {
    out.provenance.insert(out.provenance.end(), inputs[k]->provenance.begin(),
                          inputs[k]->provenance.end());
    ProvenanceInput pi;
    pi.role = "map";
    pi.path = names[k];
    pi.sha256 = options.input_sha256.empty() ? "" : options.input_sha256[k];
    prov_inputs.push_back(std::move(pi));
  }
  json dropped_json = json::array();
  for (const DroppedChannel& d : dropped) {
    dropped_json.push_back({{"channel", d.name}, {"reason", d.reason}});
  }
  json config = {{"common_channels", options.common_channels},
                 {"join_shards", options.join_shards},
                 {"id_prefixes", options.id_prefixes},
                 {"grid_cell_size_m", cell},
                 {"dropped_channels", dropped_json},
                 {"joined_segments", joined},
                 {"segment_origins", internal::OriginsToJson(out_origins)}};
  out.provenance.push_back(
      internal::MakeProvenance(options.tool, std::move(config), std::move(prov_inputs)));

  if (summary != nullptr) {
    *summary = MergeSummary();
    for (const RouteMap* m : inputs) {
      summary->input_frames.push_back(static_cast<int64_t>(m->frames.size()));
    }
    summary->output_frames = static_cast<int64_t>(out.frames.size());
    summary->output_segments = static_cast<int64_t>(out.segments.size());
    summary->joined_segments = joined;
    summary->channels = kept;
    summary->dropped_channels = dropped;
    summary->utm_zone = out.utm_zone;
    summary->utm_north = out.utm_north;
    summary->reprojected_frames = reprojected;
  }
  return out;
}

Result<FileOpReport> MergeMapFiles(const std::vector<std::string>& input_paths,
                                   const std::string& output_path, const MergeOptions& options,
                                   MergeSummary* summary) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (input_paths.empty()) return Status::InvalidArgument("no input map given");
  if (output_path.empty()) return Status::InvalidArgument("no output path given");
  for (const std::string& in : input_paths) {
    if (SameFile(in, output_path)) {
      return Status::InvalidArgument("output " + output_path + " is the same file as input " + in +
                                     "; refusing to overwrite an input map");
    }
  }
  for (size_t i = 0; i < input_paths.size(); ++i) {
    for (size_t j = i + 1; j < input_paths.size(); ++j) {
      if (SameFile(input_paths[i], input_paths[j])) {
        return Status::InvalidArgument("input " + input_paths[j] + " is the same file as input " +
                                       input_paths[i] + " (a map cannot be merged with itself)");
      }
    }
  }
  FileOpReport report;
  report.input_paths = input_paths;
  report.output_path = output_path;
  MergeOptions opts = options;
  if (opts.input_names.empty()) opts.input_names = input_paths;
  const bool hash = opts.input_sha256.empty();
  std::vector<RouteMap> maps;
  maps.reserve(input_paths.size());
  for (const std::string& path : input_paths) {
    MPR_ASSIGN_OR_RETURN(RouteMap m, ReadRouteMap(path));
    maps.push_back(std::move(m));
    if (hash) {
      MPR_ASSIGN_OR_RETURN(std::string digest, Sha256File(path));
      opts.input_sha256.push_back(std::move(digest));
    }
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    report.input_file_bytes.push_back(ec ? -1 : static_cast<int64_t>(size));
  }
  std::vector<const RouteMap*> ptrs;
  for (const RouteMap& m : maps) ptrs.push_back(&m);
  MPR_ASSIGN_OR_RETURN(RouteMap merged, MergeMaps(ptrs, opts, summary));
  maps.clear();  // free the inputs before the writer's buffers
  MPR_RETURN_IF_ERROR(WriteRouteMap(merged, output_path));
  std::error_code ec;
  const auto size = std::filesystem::file_size(output_path, ec);
  report.output_file_bytes = ec ? -1 : static_cast<int64_t>(size);
  return report;
}

}  // namespace mpr::map
