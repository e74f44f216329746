// MergeMaps / MergeMapFiles: several route maps into one (map_ops.h).
#include "mpr/map/ops/map_ops.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <type_traits>
#include <unordered_map>
#include <utility>
#ifdef __GLIBC__
#include <malloc.h>
#include <unistd.h>
#endif

#include "map_ops_internal.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

namespace mpr::map {
namespace {

using internal::SegmentOrigin;
using nlohmann::json;

// True if `m` is one shard of a sharded mapbuild, as written (its last provenance entry is
// that build's, with a shard count above 1): a trimmed or merged map, or a whole build, is not.
bool IsBuildShard(const RouteMap& m) {
  if (m.provenance.empty()) return false;
  const Provenance& p = m.provenance.back();
  if (p.tool != "mapbuild" || !p.config.is_object()) return false;
  const auto shard = p.config.find("shard");
  if (shard == p.config.end() || !shard->is_object()) return false;
  const auto count = shard->find("count");
  return count != shard->end() && count->is_number_integer() && count->get<int64_t>() > 1;
}

// What differs between two maps' stored matcher parameters, "field a vs b, ..."; "" if none.
// Weights are compared for the `kept` channels (absent = "none").
std::string MatcherDifference(const MatcherParams& a, const MatcherParams& b,
                              const std::vector<std::string>& kept) {
  std::string out;
  auto add = [&out](const std::string& field, const std::string& x, const std::string& y) {
    if (x != y) out += (out.empty() ? "" : ", ") + field + " " + x + " vs " + y;
  };
  add("n_q", std::to_string(a.n_q), std::to_string(b.n_q));
  add("v_min", Num(a.v_min), Num(b.v_min));
  add("v_max", Num(a.v_max), Num(b.v_max));
  add("threshold", Num(a.threshold), Num(b.threshold));
  add("gnss_radius_m", Num(a.gnss_radius_m), Num(b.gnss_radius_m));
  auto ct = [](const std::optional<double>& t) { return t ? Num(*t) : std::string("unset"); };
  add("confidence_threshold", ct(a.confidence_threshold), ct(b.confidence_threshold));
  auto rev = [](const std::optional<int32_t>& r) {
    return r ? std::to_string(*r) : std::string("unset");
  };
  add("decision_revision", rev(a.decision_revision), rev(b.decision_revision));
  auto weight = [](const MatcherParams& m, const std::string& name) {
    const auto it = m.weights.find(name);
    return it == m.weights.end() ? std::string("none") : Num(it->second);
  };
  for (const std::string& name : kept) add("weight of " + name, weight(a, name), weight(b, name));
  return out;
}

// What differs between two channels' headers (and BoW vocabularies); "" if they agree.
std::string ChannelDifference(const Channel& a, const RouteMap& map_a, const Channel& b,
                              const RouteMap& map_b) {
  auto diff = [](const char* field, const std::string& x, const std::string& y) {
    return std::string(field) + " '" + x + "' vs '" + y + "'";
  };
  if (a.kind != b.kind) return diff("kind", a.kind, b.kind);
  if (a.modality != b.modality) return diff("modality", a.modality, b.modality);
  if (a.metric != b.metric) return diff("metric", a.metric, b.metric);
  // Quantised rows (their element type follows the storage) are concatenated as they are, so every
  // input must share the quantisation (not re-quantised: that would add a second rounding). Shards
  // are built float32, merged, and the merged map converted once (maptrim --storage).
  if (a.quantization != b.quantization) {
    return diff("storage", StorageName(a), StorageName(b)) +
           " (give every input one storage first: maptrim --storage, e.g. float32 for all, "
           "then quantise the merged map)";
  }
  if (a.element_type != b.element_type) {
    return diff("element type", internal::ElementTypeName(a.element_type),
                internal::ElementTypeName(b.element_type));
  }
  if (a.dimension != b.dimension) {
    return diff("dimension", std::to_string(a.dimension), std::to_string(b.dimension));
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

// What the merge needs of one input besides its frames and rows: its header (channel headers,
// vocabulary, networks, matcher, provenance, segments, image size, grid cell, UTM zone; the
// frames and rows may be absent), its frame count and its segment origins.
struct InputInfo {
  const RouteMap* header = nullptr;
  int64_t frames = 0;
  std::vector<SegmentOrigin> origins;
  DerivedParts derived;  // What the input carries that the merge drops.
};

// The parts of the merged map fixed by the inputs' headers.
struct MergePlan {
  std::vector<std::string> names;
  std::vector<std::string> kept;
  std::vector<DroppedChannel> dropped;
  int64_t total_frames = 0;
  std::vector<std::vector<int32_t>> segment_of;  // per input, per own segment: output segment
  std::vector<SegmentOrigin> out_origins;
  int64_t joined = 0;
  std::vector<std::string> warnings;
  double cell = 0;
  bool any_sparse = false;
};

Result<std::vector<std::string>> InputNames(size_t n_in, const MergeOptions& options) {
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
  return names;
}

// Checks what every input must share, chooses the channels and joins the segments; fills the
// plan and out's image size, segments and channel headers (no rows).
Status PlanMerge(const std::vector<InputInfo>& in, const MergeOptions& options, MergePlan* plan,
                 RouteMap* out) {
  const size_t n_in = in.size();
  const std::vector<std::string>& names = plan->names;
  const RouteMap& first = *in[0].header;
  for (size_t k = 1; k < n_in; ++k) {
    const RouteMap& m = *in[k].header;
    if (m.image_width != first.image_width || m.image_height != first.image_height) {
      return Status::Mismatch(
          "working image size of " + names[k] + " (" + std::to_string(m.image_width) + "x" +
          std::to_string(m.image_height) + ") differs from " + names[0] + " (" +
          std::to_string(first.image_width) + "x" + std::to_string(first.image_height) +
          "); descriptors computed at different sizes cannot be compared");
    }
    if (options.grid_cell_size_m == 0.0 && m.grid.cell_size_m != first.grid.cell_size_m) {
      return Status::Mismatch("grid cell size of " + names[k] + " (" + Num(m.grid.cell_size_m) +
                              " m) differs from " + names[0] + " (" + Num(first.grid.cell_size_m) +
                              " m); set MergeOptions::grid_cell_size_m (--grid-cell-size-m)");
    }
  }
  plan->total_frames = 0;
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *in[k].header;
    int64_t next = 0;
    for (const Segment& seg : m.segments) {
      if (seg.first_frame != next || seg.frame_count < 1 || seg.frame_count > in[k].frames - next) {
        next = -1;
        break;
      }
      next += seg.frame_count;
    }
    if (next != in[k].frames) {
      return Status::InvalidArgument("segments of " + names[k] + " do not cover its " +
                                     std::to_string(in[k].frames) + " frames");
    }
    plan->total_frames += in[k].frames;
  }
  std::vector<const RouteMap*> headers;
  for (const InputInfo& i : in) headers.push_back(i.header);
  MPR_ASSIGN_OR_RETURN(plan->kept,
                       ChooseChannels(headers, names, options.common_channels, &plan->dropped));

  out->image_width = first.image_width;
  out->image_height = first.image_height;
  plan->cell = options.grid_cell_size_m > 0.0 ? options.grid_cell_size_m : first.grid.cell_size_m;

  // Segments: each input keeps its own, shards of one build are joined.
  plan->segment_of.assign(n_in, {});
  plan->out_origins.clear();
  plan->joined = 0;
  plan->warnings.clear();
  std::vector<size_t> input_of;   // per output segment: the input it came from
  std::vector<bool> shard(n_in);  // the input is one shard of a sharded build, as written
  for (size_t k = 0; k < n_in; ++k) shard[k] = IsBuildShard(*in[k].header);
  int64_t frame_base = 0;
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *in[k].header;
    const std::vector<SegmentOrigin>& origins = in[k].origins;
    for (size_t s = 0; s < m.segments.size(); ++s) {
      const Segment& seg = m.segments[s];
      bool join = false;
      if (options.join_shards && s == 0 && k > 0 && !out->segments.empty()) {
        const Segment& prev = out->segments.back();
        const SegmentOrigin& po = plan->out_origins.back();
        join = prev.source == seg.source && prev.name == seg.name && po.ContinuedBy(origins[s]);
      }
      if (join) {
        Segment& prev = out->segments.back();
        SegmentOrigin& po = plan->out_origins.back();
        prev.frame_count += seg.frame_count;
        po.frame_count += seg.frame_count;
        po.last_frame = origins[s].last_frame;
        ++plan->joined;
      } else {
        // Earlier parts of the same traversal from another input: given out of order (shard
        // 3 before shard 1), they cannot be joined, and the route has a break where it has
        // none; from another build of the traversal list (it changed between the shards),
        // their frames do not line up. Each said once per part.
        const SegmentOrigin& o = origins[s];
        bool order_said = false, build_said = false;
        for (size_t e = 0; e < plan->out_origins.size(); ++e) {
          const SegmentOrigin& p = plan->out_origins[e];
          if (input_of[e] == k || p.source != o.source || p.name != o.name) continue;
          if (p.space == o.space) {
            if (order_said || o.first_frame < 0 || p.first_frame <= o.last_frame) continue;
            plan->warnings.push_back(
                "input #" + std::to_string(k + 1) + " (" + plan->names[k] + ") holds frames " +
                std::to_string(o.first_frame) + ".." + std::to_string(o.last_frame) + " of " +
                Quote(o.name) + ", which come before frames " + std::to_string(p.first_frame) +
                ".." + std::to_string(p.last_frame) + " of input #" +
                std::to_string(input_of[e] + 1) + " (" + plan->names[input_of[e]] +
                "): the inputs are out of order, so these parts stay separate segments (give the "
                "shards of one build in order to join them)");
            order_said = true;
          } else if (!build_said && shard[k] && shard[input_of[e]] && !p.space.empty() &&
                     !o.space.empty()) {
            plan->warnings.push_back(
                "input #" + std::to_string(k + 1) + " (" + plan->names[k] + ") continues " +
                Quote(o.name) + " from another build of " + Quote(o.source) + " than input #" +
                std::to_string(input_of[e] + 1) + " (" + plan->names[input_of[e]] +
                "): the traversal changed between the shards; build every "
                "shard from one version");
            build_said = true;
          }
        }
        Segment ns = seg;
        ns.first_frame = frame_base + seg.first_frame;
        out->segments.push_back(ns);
        plan->out_origins.push_back(origins[s]);
        input_of.push_back(k);
      }
      plan->segment_of[k].push_back(static_cast<int32_t>(out->segments.size() - 1));
    }
    frame_base += in[k].frames;
  }
  // Shards of one build that leave frames out (a shard missing, or one of another split): the
  // build's frames ("space" = the build's traversal list and frame count) are checked for gaps.
  // Only sets made of shards as written: a trimmed piece or a whole build of the same
  // traversals is a part by choice.
  std::map<std::string, std::vector<std::pair<int64_t, int64_t>>> covered;
  std::set<std::string> unknown;  // bounds not known (skipped frames inside), or not a shard
  for (size_t e = 0; e < plan->out_origins.size(); ++e) {
    const SegmentOrigin& o = plan->out_origins[e];
    if (o.space.rfind("mapbuild:", 0) != 0) continue;
    if (!shard[input_of[e]] || o.first_frame < 0 || o.last_frame < o.first_frame) {
      unknown.insert(o.space);
      continue;
    }
    covered[o.space].push_back({o.first_frame, o.last_frame});
  }
  for (auto& [space, parts] : covered) {
    if (unknown.count(space) > 0) continue;
    int64_t total = -1;
    const size_t colon = space.rfind(':');
    if (colon != std::string::npos) total = std::atoll(space.c_str() + colon + 1);
    if (total <= 0) continue;
    std::sort(parts.begin(), parts.end());
    std::vector<std::string> gaps;
    int64_t next = 0;
    for (const auto& [a, b] : parts) {
      if (a > next) gaps.push_back(std::to_string(next) + ".." + std::to_string(a - 1));
      next = std::max(next, b + 1);
    }
    if (next < total) gaps.push_back(std::to_string(next) + ".." + std::to_string(total - 1));
    if (gaps.empty()) continue;
    std::string list;
    for (const std::string& g : gaps) list += (list.empty() ? "" : ", ") + g;
    plan->warnings.push_back("frames " + list + " of a sharded build of " + std::to_string(total) +
                             " frames are in no input (a shard missing?): the merged map lacks "
                             "them");
  }

  // The output keeps input 0's matcher parameters: another input's differing ones are said.
  for (size_t k = 1; k < n_in; ++k) {
    const std::string d = MatcherDifference(first.matcher, in[k].header->matcher, plan->kept);
    if (d.empty()) continue;
    plan->warnings.push_back("input #" + std::to_string(k + 1) + " (" + plan->names[k] +
                             ") stores other matcher parameters than input #1 (" + d +
                             "); the merged map keeps input #1's (set others afterwards with "
                             "maptune --write, or at match time)");
  }

  // Channel headers in input 0's order.
  plan->any_sparse = false;
  for (const std::string& name : plan->kept) {
    out->channels.push_back(internal::CopyChannelHeader(*first.FindChannel(name)));
    plan->any_sparse = plan->any_sparse || out->channels.back().sparse();
  }
  return Status::Ok();
}

// The UTM zone of the union: what a build of all these frames would choose.
Status ChooseZone(const std::vector<GnssFix>& fixes, RouteMap* out) {
  bool any_fix = false;
  for (const GnssFix& f : fixes) any_fix = any_fix || f.valid();
  if (!any_fix) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(auto zone, ChooseMapZone(fixes));
  out->utm_zone = zone.first;
  out->utm_north = zone.second;
  return Status::Ok();
}

// One frame of input k as merged: id prefixed, UTM position in the output zone. The segment
// index is left to the caller.
Status MergeFrame(const std::string& prefix, bool same_zone, const RouteMap& out,
                  const std::string& input_name, MapFrame* f, int64_t* reprojected) {
  f->id = prefix + f->id;
  if (!f->gnss_valid()) {
    f->easting_m = f->northing_m = kNaN;
  } else if (!same_zone) {
    Result<UtmPoint> p = ToUtm(f->fix.lat_deg, f->fix.lon_deg, out.utm_zone, out.utm_north);
    if (!p.ok()) {
      return p.status().WithContext("re-projecting frame '" + f->id + "' of " + input_name +
                                    " into UTM zone " + std::to_string(out.utm_zone) +
                                    (out.utm_north ? "N" : "S"));
    }
    f->easting_m = p->easting_m;
    f->northing_m = p->northing_m;
    ++*reprojected;
  }
  return Status::Ok();
}

Status DuplicateId(const MergePlan& plan, const std::string& id, size_t owner, size_t k) {
  const std::string where = owner == k ? "twice in " + plan.names[k]
                                       : "in both " + plan.names[owner] + " and " + plan.names[k];
  return Status::Mismatch("frame id '" + id + "' occurs " + where +
                          "; frame ids must be unique (use --prefix-ids / "
                          "MergeOptions::id_prefixes)");
}

// Everything after frames and rows: vocabulary, matcher, networks, provenance, summary.
void FinishMerge(const std::vector<InputInfo>& in, const MergePlan& plan,
                 const MergeOptions& options, int64_t reprojected, RouteMap* out,
                 MergeSummary* summary) {
  const RouteMap& first = *in[0].header;
  if (plan.any_sparse && out->vocabulary.empty()) out->vocabulary = first.vocabulary;
  out->matcher = first.matcher;
  internal::PruneMatcherWeights(out);
  std::vector<const RouteMap*> headers;
  for (const InputInfo& i : in) headers.push_back(i.header);
  internal::KeepReferencedNetworks(headers, out);

  // Provenance: every input's history, then this merge.
  std::vector<ProvenanceInput> prov_inputs;
  for (size_t k = 0; k < in.size(); ++k) {
    out->provenance.insert(out->provenance.end(), in[k].header->provenance.begin(),
                           in[k].header->provenance.end());
    ProvenanceInput pi;
    pi.role = "map";
    pi.path = plan.names[k];
    pi.sha256 = options.input_sha256.empty() ? "" : options.input_sha256[k];
    prov_inputs.push_back(std::move(pi));
  }
  json dropped_json = json::array();
  for (const DroppedChannel& d : plan.dropped) {
    dropped_json.push_back({{"channel", d.name}, {"reason", d.reason}});
  }
  json config = {{"common_channels", options.common_channels},
                 {"join_shards", options.join_shards},
                 {"id_prefixes", options.id_prefixes},
                 {"grid_cell_size_m", plan.cell},
                 {"dropped_channels", dropped_json},
                 {"joined_segments", plan.joined},
                 {"segment_origins", internal::OriginsToJson(plan.out_origins)}};
  out->provenance.push_back(
      internal::MakeProvenance(options.tool, std::move(config), std::move(prov_inputs)));

  if (summary != nullptr) {
    *summary = MergeSummary();
    for (const InputInfo& i : in) summary->input_frames.push_back(i.frames);
    summary->output_frames = plan.total_frames;
    summary->output_segments = static_cast<int64_t>(out->segments.size());
    summary->joined_segments = plan.joined;
    summary->warnings = plan.warnings;
    summary->channels = plan.kept;
    summary->dropped_channels = plan.dropped;
    summary->utm_zone = out->utm_zone;
    summary->utm_north = out->utm_north;
    summary->reprojected_frames = reprojected;
    for (const InputInfo& i : in) {
      summary->calibration_dropped = summary->calibration_dropped || i.derived.calibration;
    }
    for (const std::string& c : plan.kept) {  // In the output's channel order.
      const bool graph = std::any_of(in.begin(), in.end(), [&](const InputInfo& i) {
        const auto& a = i.derived.ann_channels;
        return std::find(a.begin(), a.end(), c) != a.end();
      });
      if (graph) summary->ann_dropped.push_back(c);
    }
  }
}

}  // namespace

Status MergeOptions::Validate() const {
  if (!(grid_cell_size_m >= 0.0) || !std::isfinite(grid_cell_size_m)) {
    return Status::InvalidArgument("grid_cell_size_m = " + std::to_string(grid_cell_size_m) +
                                   " must be 0 (inputs' size) or a finite size > 0 metres");
  }
  if (tool.empty()) return Status::InvalidArgument("tool must not be empty");
  if (id_hash_run < 0) {
    return Status::InvalidArgument("id_hash_run = " + std::to_string(id_hash_run) +
                                   " must be >= 0");
  }
  if (block_rows < 0) {
    return Status::InvalidArgument("block_rows = " + std::to_string(block_rows) + " must be >= 0");
  }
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
  MergePlan plan;
  MPR_ASSIGN_OR_RETURN(plan.names, InputNames(n_in, options));
  std::vector<InputInfo> in(n_in);
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *inputs[k];
    in[k].header = &m;
    in[k].frames = static_cast<int64_t>(m.frames.size());
    in[k].derived.calibration = !m.calibration.empty();
    for (const AnnIndexData& a : m.ann) in[k].derived.ann_channels.push_back(a.channel);
    for (const Channel& c : m.channels) {
      if (c.num_rows() != in[k].frames) {
        return Status::InvalidArgument("channel '" + c.name + "' of " + plan.names[k] + " has " +
                                       std::to_string(c.num_rows()) + " rows for " +
                                       std::to_string(in[k].frames) +
                                       " frames (was it read without descriptors?)");
      }
    }
    in[k].origins = internal::FindSegmentOrigins(m);
  }
  RouteMap out;
  MPR_RETURN_IF_ERROR(PlanMerge(in, options, &plan, &out));

  std::vector<GnssFix> fixes;
  fixes.reserve(plan.total_frames);
  for (const RouteMap* m : inputs) {
    for (const MapFrame& f : m->frames) fixes.push_back(f.fix);
  }
  MPR_RETURN_IF_ERROR(ChooseZone(fixes, &out));

  // Frames (ids unique across inputs), in segment order.
  int64_t reprojected = 0;
  std::unordered_map<std::string, size_t> id_owner;
  id_owner.reserve(plan.total_frames);
  out.frames.reserve(plan.total_frames);
  for (size_t k = 0; k < n_in; ++k) {
    const RouteMap& m = *inputs[k];
    const std::string prefix = options.id_prefixes.empty() ? "" : options.id_prefixes[k];
    const bool same_zone = m.utm_zone == out.utm_zone && m.utm_north == out.utm_north;
    for (size_t s = 0; s < m.segments.size(); ++s) {
      const Segment& seg = m.segments[s];
      for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
        MapFrame f = m.frames[i];
        f.segment = plan.segment_of[k][s];
        auto [it, fresh] = id_owner.emplace(prefix + f.id, k);
        if (!fresh) return DuplicateId(plan, prefix + f.id, it->second, k);
        MPR_RETURN_IF_ERROR(MergeFrame(prefix, same_zone, out, plan.names[k], &f, &reprojected));
        out.frames.push_back(std::move(f));
      }
    }
  }

  // Channels: rows concatenated in input order.
  for (Channel& c : out.channels) {
    for (const RouteMap* m : inputs) {
      const Channel& src = *m->FindChannel(c.name);
      internal::AppendChannelRows(src, 0, src.num_rows(), &c);
    }
  }
  MPR_RETURN_IF_ERROR(internal::RebuildGrid(plan.cell, &out));
  FinishMerge(in, plan, options, reprojected, &out, summary);
  return out;
}

namespace {

// MergeMapFiles' second pass reads, validates and writes about this many bytes of frame
// records and rows at a time (MergeOptions::block_rows = 0).
constexpr int64_t kBlockBytes = int64_t{8} << 20;
// Frames of an input read at a time in the first pass (ids, fixes and widths only).
constexpr int64_t kFrameBlockRows = int64_t{1} << 15;

// Gives the pages of freed blocks back to the system. Each block's buffers (rows, frame
// records, columns) are freed before the next block allocates them again, but glibc keeps
// freed heap memory mapped and, its mmap threshold having grown to the block size, serves
// the next block's buffers from a fragmented heap: without this the resident set grew by
// about one block over the merge (measured, docs/benchmarks.md "Map merge").
void ReleaseFreedMemory() {
#ifdef __GLIBC__
  malloc_trim(0);
#endif
}

// Fixed-size records (trivially copyable) in a temporary file beside the merge's output (on
// the output's file system, whatever /tmp is), unlinked as soon as it is open so that it
// vanishes when closed or when the process dies; written in order and read back block by
// block: the merge's per-frame values (id hashes, fixes) go here, not into memory.
template <typename T>
class SpillFile {
  static_assert(std::is_trivially_copyable_v<T>, "records are copied as bytes");

 public:
  explicit SpillFile(std::string near_path) : near_path_(std::move(near_path)) {}
  SpillFile(const SpillFile&) = delete;
  SpillFile& operator=(const SpillFile&) = delete;
  ~SpillFile() {
    if (file_ != nullptr) std::fclose(file_);
  }
  Status Append(const T& value) {
    if (file_ == nullptr) MPR_RETURN_IF_ERROR(Open());
    buffer_.push_back(value);
    ++size_;
    return buffer_.size() >= kBuffer ? Flush() : Status::Ok();
  }
  int64_t size() const { return size_; }
  // Records [first, first + count) into `out`.
  Status Read(int64_t first, int64_t count, std::vector<T>* out) {
    MPR_RETURN_IF_ERROR(Flush());
    out->resize(static_cast<size_t>(count));
    if (count == 0) return Status::Ok();
    if (file_ == nullptr || first < 0 || count > size_ - first) {
      return Status::Internal("merge: records " + std::to_string(first) + " + " +
                              std::to_string(count) + " of a spill file of " +
                              std::to_string(size_));
    }
    errno = 0;
    if (fseeko(file_, static_cast<off_t>(first) * static_cast<off_t>(sizeof(T)), SEEK_SET) != 0 ||
        std::fread(out->data(), sizeof(T), out->size(), file_) != out->size()) {
      return Failure("reading", std::ferror(file_) != 0);
    }
    return Status::Ok();
  }

 private:
  static constexpr size_t kBuffer = size_t{1} << 14;
  Status Open() {
    std::filesystem::path p(near_path_);
    std::string name = (p.parent_path().empty() ? std::string() : p.parent_path().string() + "/") +
                       "." + p.filename().string() + ".spill-XXXXXX";
    const int fd = mkstemp(name.data());
    if (fd < 0) return Failure("creating", true, name);
    unlink(name.c_str());  // nameless from now on: removed when closed
    file_ = fdopen(fd, "w+b");
    if (file_ == nullptr) {
      const Status s = Failure("opening", true, name);
      close(fd);
      return s;
    }
    return Status::Ok();
  }
  Status Flush() {
    if (buffer_.empty()) return Status::Ok();
    errno = 0;
    if (fseeko(file_, 0, SEEK_END) != 0 ||
        std::fwrite(buffer_.data(), sizeof(T), buffer_.size(), file_) != buffer_.size()) {
      return Failure("writing", true);
    }
    buffer_.clear();
    return Status::Ok();
  }
  Status Failure(const char* what, bool with_errno, const std::string& name = "") const {
    return Status::IoError(std::string("merge: ") + what + " a temporary file beside " +
                           near_path_ + (name.empty() ? "" : " (" + name + ")") +
                           (with_errno && errno != 0 ? std::string(": ") + std::strerror(errno)
                                                     : std::string(": incomplete")));
  }
  std::string near_path_;
  std::FILE* file_ = nullptr;
  std::vector<T> buffer_;
  int64_t size_ = 0;
};

// A valid fix's coordinates, as spilled.
struct SpilledFix {
  double lat_deg;
  double lon_deg;
};

// Frames' values read back from a spill file at a time, and id hashes sorted at a time in the
// repeated-id search (MergeMapFiles: 512 KiB and 8 MiB; one pass over the hashes per run).
constexpr int64_t kSpillBlock = int64_t{1} << 16;
constexpr int64_t kHashRun = int64_t{1} << 20;

// 64-bit FNV-1a of a frame id: the streaming merge keeps only these (and resolves equal hashes
// exactly), not every id string.
uint64_t IdHash(const std::string& prefix, const std::string& id) {
  uint64_t h = 1469598103934665603ull;
  for (const std::string* part : {&prefix, &id}) {
    for (unsigned char c : *part) {
      h ^= c;
      h *= 1099511628211ull;
    }
  }
  return h;
}

}  // namespace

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
  const size_t n_in = input_paths.size();
  FileOpReport report;
  report.input_paths = input_paths;
  report.output_path = output_path;
  MergeOptions opts = options;
  if (opts.input_names.empty()) opts.input_names = input_paths;
  const bool hash = opts.input_sha256.empty();
  MergePlan plan;
  MPR_ASSIGN_OR_RETURN(plan.names, InputNames(n_in, opts));
  auto prefix_of = [&](size_t k) {
    return opts.id_prefixes.empty() ? std::string() : opts.id_prefixes[k];
  };

  // Frames are read in blocks of at most this many (pass 1 and pass 2), so no input's frame
  // records are ever held whole.
  const int64_t frame_block =
      opts.block_rows > 0 ? opts.block_rows : std::max<int64_t>(1024, kFrameBlockRows);

  // Pass 1, one input at a time: headers (no frames, grid or rows), frame count, segment
  // origins, the fixes (for the zone), id hashes and string widths. Only these small
  // per-frame values are kept.
  std::vector<RouteMap> headers(n_in);
  std::vector<InputInfo> in(n_in);
  std::vector<std::vector<ChannelExtent>> extents(n_in);
  // Per-frame values, spilled to temporary files rather than held: the valid fixes (for the
  // zone) and the merged ids' hashes (for the clash check).
  // Each is closed (and its disk space freed) as soon as its search is done.
  std::optional<SpillFile<SpilledFix>> fixes(std::in_place, output_path);
  std::optional<SpillFile<uint64_t>> id_hashes(std::in_place, output_path);
  std::vector<int64_t> frame_base(n_in, 0);
  std::set<std::string> network_seen;
  StreamedMapLayout layout;
  for (size_t k = 0; k < n_in; ++k) {
    const std::string& path = input_paths[k];
    ReadOptions ro;
    ro.load_descriptors = false;
    ro.load_frames = false;
    MPR_ASSIGN_OR_RETURN(headers[k], ReadRouteMap(path, ro));
    RouteMap& m = headers[k];
    if (hash) {
      MPR_ASSIGN_OR_RETURN(std::string digest, Sha256File(path));
      opts.input_sha256.push_back(std::move(digest));
    }
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    report.input_file_bytes.push_back(ec ? -1 : static_cast<int64_t>(size));
    MPR_ASSIGN_OR_RETURN(extents[k], ReadChannelExtents(path));
    MPR_ASSIGN_OR_RETURN(in[k].derived, ReadDerivedParts(path));

    in[k].header = &m;
    in[k].frames = 0;
    for (const Segment& seg : m.segments) in[k].frames += seg.frame_count;
    frame_base[k] = k == 0 ? 0 : frame_base[k - 1] + in[k - 1].frames;
    const std::string prefix = prefix_of(k);
    for (int64_t b = 0; b < in[k].frames; b += frame_block) {
      MPR_ASSIGN_OR_RETURN(std::vector<MapFrame> frames,
                           ReadFrameRows(path, b, std::min(frame_block, in[k].frames - b)));
      for (const MapFrame& f : frames) {
        if (f.fix.valid()) MPR_RETURN_IF_ERROR(fixes->Append({f.fix.lat_deg, f.fix.lon_deg}));
        MPR_RETURN_IF_ERROR(id_hashes->Append(IdHash(prefix, f.id)));
        layout.id_width = std::max(layout.id_width, prefix.size() + f.id.size());
        layout.color_source_width = std::max(layout.color_source_width, f.color_source.size());
        layout.depth_source_width = std::max(layout.depth_source_width, f.depth_source.size());
        layout.infrared_source_width =
            std::max(layout.infrared_source_width, f.infrared_source.size());
      }
      frames = {};
      ReleaseFreedMemory();
    }
    // The segment origins are read from the provenance (no frame needed).
    in[k].origins = internal::FindSegmentOrigins(m);
    // One copy of each embedded network is enough (shards of one build all carry it).
    auto& nets = m.networks;
    nets.erase(std::remove_if(
                   nets.begin(), nets.end(),
                   [&](const EmbeddedNetwork& n) { return !network_seen.insert(n.sha256).second; }),
               nets.end());
  }
  RouteMap out;
  MPR_RETURN_IF_ERROR(PlanMerge(in, opts, &plan, &out));
  if (fixes->size() > 0) {
    std::vector<SpilledFix> block;
    auto read = [&](int64_t first, int64_t count, std::vector<double>* lat,
                    std::vector<double>* lon) -> Status {
      MPR_RETURN_IF_ERROR(fixes->Read(first, count, &block));
      lat->resize(block.size());
      lon->resize(block.size());
      for (size_t i = 0; i < block.size(); ++i) {
        (*lat)[i] = block[i].lat_deg;
        (*lon)[i] = block[i].lon_deg;
      }
      return Status::Ok();
    };
    MPR_ASSIGN_OR_RETURN(auto zone, ChooseMapZoneStreamed(fixes->size(), kSpillBlock, read));
    out.utm_zone = zone.first;
    out.utm_north = zone.second;
  }
  fixes.reset();

  // Frame ids unique across inputs: only hashes are kept (on disk); they are searched for
  // repeats in runs of about kHashRun (hash mod runs = run), each sorted in memory. A repeated
  // hash is resolved on the ids themselves, and the clash reported is the first one in output
  // order, as MergeMaps reports it.
  std::set<uint64_t> repeated;
  {
    const int64_t run_size = opts.id_hash_run > 0 ? opts.id_hash_run : kHashRun;
    const uint64_t runs =
        static_cast<uint64_t>(std::max<int64_t>(1, (id_hashes->size() + run_size - 1) / run_size));
    std::vector<uint64_t> block, run;
    for (uint64_t r = 0; r < runs; ++r) {
      run.clear();
      for (int64_t b = 0; b < id_hashes->size(); b += kSpillBlock) {
        MPR_RETURN_IF_ERROR(
            id_hashes->Read(b, std::min(kSpillBlock, id_hashes->size() - b), &block));
        for (uint64_t h : block) {
          if (h % runs == r) run.push_back(h);
        }
      }
      std::sort(run.begin(), run.end());
      for (size_t a = 1; a < run.size(); ++a) {
        if (run[a] == run[a - 1]) repeated.insert(run[a]);
      }
    }
  }
  id_hashes.reset();
  if (!repeated.empty()) {
    // Read again block by block, as in pass 1: only the ids with a repeated hash are held.
    std::map<std::string, size_t> owner;  // ids with a repeated hash -> first input
    for (size_t k = 0; k < n_in; ++k) {
      const std::string prefix = prefix_of(k);
      for (int64_t b = 0; b < in[k].frames; b += frame_block) {
        MPR_ASSIGN_OR_RETURN(
            std::vector<MapFrame> frames,
            ReadFrameRows(input_paths[k], b, std::min(frame_block, in[k].frames - b)));
        for (const MapFrame& f : frames) {
          if (repeated.count(IdHash(prefix, f.id)) == 0) continue;
          auto [it, fresh] = owner.emplace(prefix + f.id, k);
          if (!fresh) return DuplicateId(plan, prefix + f.id, it->second, k);
        }
      }
    }
  }

  // The output, sized from the headers.
  layout.frames = plan.total_frames;
  for (const Channel& c : out.channels) {
    layout.channels.push_back(c);
    int64_t entries = 0;
    for (size_t k = 0; k < n_in && c.sparse(); ++k) {
      for (const ChannelExtent& e : extents[k]) {
        if (e.name == c.name) entries += e.bow_entries;
      }
    }
    layout.bow_entries.push_back(entries);
  }
  const std::vector<int64_t> layout_bow_entries = layout.bow_entries;
  MPR_ASSIGN_OR_RETURN(std::unique_ptr<StreamedMapWriter> writer,
                       StreamedMapWriter::Create(output_path, std::move(layout)));

  // Pass 2, one input at a time, in blocks of rows: its frames and kept rows are read,
  // merged, validated as a piece of the output (ValidateRouteMap: everything the merged map's
  // validation would check of these frames and rows) and appended.
  MatcherParams matcher = headers[0].matcher;
  {
    RouteMap probe;
    probe.channels = out.channels;
    probe.matcher = matcher;
    internal::PruneMatcherWeights(&probe);
    matcher = probe.matcher;
  }
  // Rows per block: about kBlockBytes of frame records and descriptors.
  int64_t row_bytes = 256;  // frame fields
  for (size_t c = 0; c < out.channels.size(); ++c) {
    const Channel& ch = out.channels[c];
    if (ch.sparse()) {
      row_bytes += 8 * (layout_bow_entries[c] / std::max<int64_t>(1, plan.total_frames) + 1);
    } else {
      row_bytes += ch.dimension * (ch.element_type == ElementType::kFloat32 ? 4 : 1);
    }
  }
  const int64_t block_rows = opts.block_rows > 0
                                 ? opts.block_rows
                                 : std::clamp<int64_t>(kBlockBytes / row_bytes, 1024, 1 << 20);
  int64_t reprojected = 0;
  for (size_t k = 0; k < n_in; ++k) {
    const std::string& path = input_paths[k];
    ReadOptions ro;
    ro.load_descriptors = false;
    ro.load_frames = false;
    ro.load_vocabulary = k == 0 && plan.any_sparse;
    MPR_ASSIGN_OR_RETURN(RouteMap m, ReadRouteMap(path, ro));
    int64_t frames_now = 0;
    for (const Segment& seg : m.segments) frames_now += seg.frame_count;
    if (frames_now != in[k].frames || m.segments.size() != headers[k].segments.size()) {
      return Status::IoError(path + ": changed while being merged");
    }
    if (ro.load_vocabulary) out.vocabulary = std::move(m.vocabulary);
    const std::string prefix = prefix_of(k);
    const bool same_zone = m.utm_zone == out.utm_zone && m.utm_north == out.utm_north;
    const int64_t nf = in[k].frames;
    size_t seg_at = 0;  // local segment of the block's first frame
    for (int64_t b = 0; b < nf; b += block_rows) {
      const int64_t e = std::min(nf, b + block_rows);
      MPR_ASSIGN_OR_RETURN(std::vector<MapFrame> frames, ReadFrameRows(path, b, e - b));
      RouteMap piece;
      piece.image_width = out.image_width;
      piece.image_height = out.image_height;
      piece.utm_north = out.utm_north;
      piece.frames.reserve(frames.size());
      std::vector<int32_t> local_segment;  // of each frame of the block
      local_segment.reserve(frames.size());
      bool any_fix = false;
      for (int64_t i = b; i < e; ++i) {
        while (i >= m.segments[seg_at].first_frame + m.segments[seg_at].frame_count) ++seg_at;
        local_segment.push_back(static_cast<int32_t>(seg_at));
        MapFrame& f = frames[i - b];
        MPR_RETURN_IF_ERROR(MergeFrame(prefix, same_zone, out, plan.names[k], &f, &reprojected));
        any_fix = any_fix || f.gnss_valid();
        f.segment = local_segment.back() - local_segment.front();
        if (piece.segments.size() <= static_cast<size_t>(f.segment)) {
          Segment seg = m.segments[seg_at];
          seg.first_frame = i - b;
          seg.frame_count = 0;
          piece.segments.push_back(seg);
        }
        ++piece.segments.back().frame_count;
        piece.frames.push_back(std::move(f));
      }
      frames = {};
      piece.utm_zone = any_fix ? out.utm_zone : 0;
      MPR_ASSIGN_OR_RETURN(piece.channels, ReadChannelRows(path, plan.kept, b, e - b));
      piece.vocabulary = std::move(out.vocabulary);
      piece.matcher = matcher;
      Status valid = internal::RebuildGrid(plan.cell, &piece);
      if (valid.ok()) {
        valid =
            ValidateRouteMap(piece).WithContext(plan.names[k] + ": frames " + std::to_string(b) +
                                                ".." + std::to_string(e - 1) + " as merged");
      }
      out.vocabulary = std::move(piece.vocabulary);
      MPR_RETURN_IF_ERROR(valid);
      for (int64_t i = b; i < e; ++i) {
        piece.frames[i - b].segment = plan.segment_of[k][local_segment[i - b]];
      }
      MPR_RETURN_IF_ERROR(writer->AppendFrames(piece.frames));
      for (size_t c = 0; c < piece.channels.size(); ++c) {
        MPR_RETURN_IF_ERROR(writer->AppendChannelRows(c, piece.channels[c]));
      }
      piece = RouteMap();
      ReleaseFreedMemory();
    }
  }

  out.grid.cell_size_m = plan.cell;  // The writer builds the grid from the frames written.
  FinishMerge(in, plan, opts, reprojected, &out, summary);
  MPR_RETURN_IF_ERROR(writer->Finish(std::move(out)));
  writer.reset();
  std::error_code ec;
  const auto size = std::filesystem::file_size(output_path, ec);
  report.output_file_bytes = ec ? -1 : static_cast<int64_t>(size);
  return report;
}

}  // namespace mpr::map
