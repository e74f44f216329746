// Writes route maps and vocabularies in the layout of schemas/route_map_v1.md.
#include "mpr/map/writer/map_writer.h"

#include <utility>

#include "h5/h5.h"
#include "h5/map_format.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"

namespace mpr::map {
namespace {

// JSON text of a value; dump() throws on invalid UTF-8, which becomes an error naming `what`.
Result<std::string> JsonText(const nlohmann::json& value, const std::string& what) {
  try {
    return value.dump();
  } catch (const std::exception& e) {
    return Status::InvalidArgument(what + ": cannot be serialised as JSON: " + e.what());
  }
}

std::vector<uint64_t> Dims1(size_t n) { return {static_cast<uint64_t>(n)}; }

Status WriteFrames(const RouteMap& map, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("frames"));
  const size_t n = map.frames.size();
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(n)));
  std::vector<std::string> id(n), color(n), depth(n), infrared(n);
  std::vector<double> timestamp(n), lat(n), lon(n), alt(n), acc(n), east(n), north(n);
  std::vector<uint8_t> valid(n);
  std::vector<int32_t> segment(n);
  for (size_t i = 0; i < n; ++i) {
    const MapFrame& f = map.frames[i];
    id[i] = f.id;
    color[i] = f.color_source;
    depth[i] = f.depth_source;
    infrared[i] = f.infrared_source;
    timestamp[i] = f.timestamp_s;
    lat[i] = f.fix.lat_deg;
    lon[i] = f.fix.lon_deg;
    alt[i] = f.fix.alt_m;
    acc[i] = f.fix.accuracy_m;
    east[i] = f.easting_m;
    north[i] = f.northing_m;
    valid[i] = f.gnss_valid() ? 1 : 0;
    segment[i] = f.segment;
  }
  MPR_RETURN_IF_ERROR(g.WriteStrings("id", id));
  MPR_RETURN_IF_ERROR(g.WriteStrings("color_source", color));
  MPR_RETURN_IF_ERROR(g.WriteStrings("depth_source", depth));
  MPR_RETURN_IF_ERROR(g.WriteStrings("infrared_source", infrared));
  MPR_RETURN_IF_ERROR(g.WriteArray("timestamp_s", Dims1(n), timestamp.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("lat_deg", Dims1(n), lat.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("lon_deg", Dims1(n), lon.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("alt_m", Dims1(n), alt.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("accuracy_m", Dims1(n), acc.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("easting_m", Dims1(n), east.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("northing_m", Dims1(n), north.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("gnss_valid", Dims1(n), valid.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("segment", Dims1(n), segment.data()));
  return Status::Ok();
}

Status WriteSegments(const RouteMap& map, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("segments"));
  const size_t n = map.segments.size();
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(n)));
  std::vector<std::string> name(n), source(n);
  std::vector<int64_t> first(n), count(n);
  for (size_t i = 0; i < n; ++i) {
    name[i] = map.segments[i].name;
    source[i] = map.segments[i].source;
    first[i] = map.segments[i].first_frame;
    count[i] = map.segments[i].frame_count;
  }
  MPR_RETURN_IF_ERROR(g.WriteStrings("name", name));
  MPR_RETURN_IF_ERROR(g.WriteStrings("source", source));
  MPR_RETURN_IF_ERROR(g.WriteArray("first_frame", Dims1(n), first.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("frame_count", Dims1(n), count.data()));
  return Status::Ok();
}

Status WriteChannels(const RouteMap& map, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.CreateGroup("channels"));
  MPR_RETURN_IF_ERROR(channels.WriteAttribute("count", static_cast<int64_t>(map.channels.size())));
  for (size_t i = 0; i < map.channels.size(); ++i) {
    const Channel& c = map.channels[i];
    MPR_ASSIGN_OR_RETURN(h5::Group g, channels.CreateGroup(format::ChannelGroupName(c)));
    MPR_ASSIGN_OR_RETURN(std::string params, JsonText(c.params, "channel " + c.name + " params"));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("index", static_cast<int32_t>(i)));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("name", c.name));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("kind", c.kind));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("modality", c.modality));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("metric", c.metric));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("element_type", format::ElementTypeName(c.element_type)));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("dimension", c.dimension));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("rows", c.num_rows()));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("params", params));
    const uint64_t rows = static_cast<uint64_t>(c.num_rows());
    if (c.sparse()) {
      MPR_RETURN_IF_ERROR(g.WriteArray("indptr", Dims1(c.bow_indptr.size()), c.bow_indptr.data()));
      MPR_RETURN_IF_ERROR(g.WriteArray("word", Dims1(c.bow_word.size()), c.bow_word.data()));
      MPR_RETURN_IF_ERROR(g.WriteArray("weight", Dims1(c.bow_weight.size()), c.bow_weight.data()));
    } else {
      // Row length in elements: floats, Hamming bytes, or packed codes.
      const int64_t row = c.element_type == ElementType::kFloat32 ? c.dimension : RowBytes(c);
      const std::vector<uint64_t> dims = {rows, static_cast<uint64_t>(row)};
      if (c.quantized()) {
        MPR_RETURN_IF_ERROR(g.WriteAttribute(format::kQuantizationAttribute,
                                             std::string(QuantizationName(c.quantization))));
        MPR_RETURN_IF_ERROR(g.WriteArray(format::kQuantOffset, Dims1(c.quant_offset.size()),
                                         c.quant_offset.data()));
        MPR_RETURN_IF_ERROR(
            g.WriteArray(format::kQuantScale, Dims1(c.quant_scale.size()), c.quant_scale.data()));
      }
      if (c.element_type == ElementType::kFloat32) {
        MPR_RETURN_IF_ERROR(g.WriteArray("data", dims, c.f32.data()));
      } else {
        MPR_RETURN_IF_ERROR(g.WriteArray("data", dims, c.u8.data()));
      }
    }
  }
  return Status::Ok();
}

Status WriteVocabularyGroup(const VocabularyData& v, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("vocabulary"));
  MPR_ASSIGN_OR_RETURN(std::string params, JsonText(v.params, "vocabulary params"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("branching", v.branching));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("depth", v.depth));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("descriptor_bytes", v.descriptor_bytes));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("node_count", v.num_nodes()));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("word_count", v.num_words()));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("fingerprint", v.fingerprint));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("params", params));
  const uint64_t nodes = static_cast<uint64_t>(v.num_nodes());
  MPR_RETURN_IF_ERROR(g.WriteArray("node_parent", {nodes}, v.node_parent.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("node_descriptor",
                                   {nodes, static_cast<uint64_t>(v.descriptor_bytes)},
                                   v.node_descriptor.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("node_word", {nodes}, v.node_word.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("word_idf", Dims1(v.word_idf.size()), v.word_idf.data()));
  return Status::Ok();
}

// /networks/<sha256>/bytes (uint8) with attributes file_name and size_bytes, one group per
// embedded network file.
Status WriteNetworks(const std::vector<EmbeddedNetwork>& networks, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("networks"));
  for (const EmbeddedNetwork& n : networks) {
    MPR_ASSIGN_OR_RETURN(h5::Group e, g.CreateGroup(n.sha256));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("file_name", n.file_name));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("size_bytes", static_cast<int64_t>(n.bytes.size())));
    MPR_RETURN_IF_ERROR(e.WriteArray("bytes", Dims1(n.bytes.size()), n.bytes.data()));
  }
  return Status::Ok();
}

Status WriteGrid(const GridIndex& grid, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("grid"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("cell_size_m", grid.cell_size_m));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_x", Dims1(grid.cell_x.size()), grid.cell_x.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_y", Dims1(grid.cell_y.size()), grid.cell_y.data()));
  MPR_RETURN_IF_ERROR(
      g.WriteArray("cell_offset", Dims1(grid.cell_offset.size()), grid.cell_offset.data()));
  MPR_RETURN_IF_ERROR(
      g.WriteArray("frame_index", Dims1(grid.frame_index.size()), grid.frame_index.data()));
  return Status::Ok();
}

Status WriteMatcher(const MatcherParams& m, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("matcher"));
  nlohmann::json weights = nlohmann::json::object();
  for (const auto& [name, w] : m.weights) weights[name] = w;
  MPR_ASSIGN_OR_RETURN(std::string weights_text, JsonText(weights, "matcher weights"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("weights", weights_text));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("n_q", m.n_q));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("v_min", m.v_min));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("v_max", m.v_max));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("threshold", m.threshold));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("gnss_radius_m", m.gnss_radius_m));
  if (m.confidence_threshold) {
    MPR_RETURN_IF_ERROR(g.WriteAttribute("confidence_threshold", *m.confidence_threshold));
  }
  return Status::Ok();
}

Status WriteCalibration(const CalibrationData& c, h5::Group& root) {
  if (c.empty()) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("calibration"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("walk_length", c.walk_length));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("exclusion_radius_frames", c.exclusion_radius_frames));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("rival_radius_frames", c.rival_radius_frames));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("max_pseudo_queries", c.max_pseudo_queries));
  const size_t n = c.frame.size();
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(n)));
  MPR_RETURN_IF_ERROR(g.WriteArray("frame", Dims1(n), c.frame.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("walk_start", Dims1(n), c.walk_start.data()));
  MPR_ASSIGN_OR_RETURN(h5::Group channels, g.CreateGroup("channels"));
  MPR_RETURN_IF_ERROR(channels.WriteAttribute("count", static_cast<int64_t>(c.channels.size())));
  for (const CalibrationChannelData& cc : c.channels) {
    MPR_ASSIGN_OR_RETURN(h5::Group ch, channels.CreateGroup(cc.channel));
    MPR_RETURN_IF_ERROR(ch.WriteArray("best", Dims1(n), cc.best.data()));
    MPR_RETURN_IF_ERROR(ch.WriteArray("ratio", Dims1(n), cc.ratio.data()));
  }
  return Status::Ok();
}

Status WriteAnn(const std::vector<AnnIndexData>& list, h5::Group& root) {
  if (list.empty()) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("ann"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(list.size())));
  for (const AnnIndexData& a : list) {
    MPR_ASSIGN_OR_RETURN(h5::Group ch, g.CreateGroup(a.channel));
    MPR_RETURN_IF_ERROR(ch.WriteAttribute("method", a.method));
    MPR_RETURN_IF_ERROR(ch.WriteAttribute("m", a.m));
    MPR_RETURN_IF_ERROR(ch.WriteAttribute("ef_construction", a.ef_construction));
    MPR_RETURN_IF_ERROR(ch.WriteAttribute("max_level", a.max_level));
    MPR_RETURN_IF_ERROR(ch.WriteAttribute("entry_point", a.entry_point));
    MPR_RETURN_IF_ERROR(ch.WriteArray("levels", Dims1(a.levels.size()), a.levels.data()));
    MPR_RETURN_IF_ERROR(ch.WriteArray("offsets", Dims1(a.offsets.size()), a.offsets.data()));
    MPR_RETURN_IF_ERROR(ch.WriteArray("neighbors", Dims1(a.neighbors.size()), a.neighbors.data()));
  }
  return Status::Ok();
}

Status WriteProvenance(const std::vector<Provenance>& list, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("provenance"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(list.size())));
  for (size_t i = 0; i < list.size(); ++i) {
    const Provenance& p = list[i];
    MPR_ASSIGN_OR_RETURN(h5::Group e, g.CreateGroup(std::to_string(i)));
    MPR_ASSIGN_OR_RETURN(std::string config,
                         JsonText(p.config, "provenance[" + std::to_string(i) + "] config"));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("tool", p.tool));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("tool_version", p.tool_version));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("created_utc", p.created_utc));
    MPR_RETURN_IF_ERROR(e.WriteAttribute("config", config));
    std::vector<std::string> role, path, sha;
    for (const ProvenanceInput& in : p.inputs) {
      role.push_back(in.role);
      path.push_back(in.path);
      sha.push_back(in.sha256);
    }
    MPR_RETURN_IF_ERROR(e.WriteStrings("input_role", role));
    MPR_RETURN_IF_ERROR(e.WriteStrings("input_path", path));
    MPR_RETURN_IF_ERROR(e.WriteStrings("input_sha256", sha));
    MPR_RETURN_IF_ERROR(e.WriteStrings("skipped_frames", p.skipped_frames));
  }
  return Status::Ok();
}

Status WriteVersionAttributes(const char* format_name, h5::Group& root) {
  MPR_RETURN_IF_ERROR(root.WriteAttribute("format", format_name));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("schema_version_major", kSchemaVersionMajor));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("schema_version_minor", kSchemaVersionMinor));
  return Status::Ok();
}

Status WriteMapContents(const RouteMap& map, h5::Group& root) {
  MPR_RETURN_IF_ERROR(WriteVersionAttributes(format::kMapFormat, root));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("image_width_px", map.image_width));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("image_height_px", map.image_height));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("utm_zone", map.utm_zone));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("utm_hemisphere", map.utm_north ? "north" : "south"));
  MPR_RETURN_IF_ERROR(WriteFrames(map, root));
  MPR_RETURN_IF_ERROR(WriteSegments(map, root));
  MPR_RETURN_IF_ERROR(WriteChannels(map, root));
  if (!map.vocabulary.empty()) MPR_RETURN_IF_ERROR(WriteVocabularyGroup(map.vocabulary, root));
  if (!map.networks.empty()) MPR_RETURN_IF_ERROR(WriteNetworks(map.networks, root));
  MPR_RETURN_IF_ERROR(WriteGrid(map.grid, root));
  MPR_RETURN_IF_ERROR(WriteMatcher(map.matcher, root));
  MPR_RETURN_IF_ERROR(WriteCalibration(map.calibration, root));
  MPR_RETURN_IF_ERROR(WriteAnn(map.ann, root));
  MPR_RETURN_IF_ERROR(WriteProvenance(map.provenance, root));
  return Status::Ok();
}

// Creates the temporary file, lets `fill` write the root group, closes and renames it.
template <typename Fill>
Status WriteAtomically(const std::string& path, Fill fill) {
  h5::Lock lock;
  AtomicOutput out(path);
  {
    MPR_ASSIGN_OR_RETURN(h5::File file, h5::File::Create(out.temp_path()));
    {
      h5::Group root = file.Root();
      MPR_RETURN_IF_ERROR(fill(root));
    }
    MPR_RETURN_IF_ERROR(file.Close());
  }
  return out.Commit();
}

}  // namespace

Status WriteRouteMap(const RouteMap& map, const std::string& path) {
  MPR_RETURN_IF_ERROR(
      ValidateRouteMap(map).WithContext(path + ": refusing to write an invalid map"));
  return WriteAtomically(path, [&map](h5::Group& root) { return WriteMapContents(map, root); });
}

Status WriteVocabularyFile(const VocabularyData& vocabulary, const std::string& path) {
  MPR_RETURN_IF_ERROR(ValidateVocabulary(vocabulary)
                          .WithContext(path + ": refusing to write an invalid vocabulary"));
  if (vocabulary.empty()) {
    return Status::InvalidArgument(path + ": refusing to write an empty vocabulary");
  }
  return WriteAtomically(path, [&vocabulary](h5::Group& root) {
    MPR_RETURN_IF_ERROR(WriteVersionAttributes(format::kVocabularyFormat, root));
    return WriteVocabularyGroup(vocabulary, root);
  });
}

}  // namespace mpr::map
