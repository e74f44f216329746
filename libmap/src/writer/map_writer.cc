// Writes route maps and vocabularies in the layout of schemas/route_map_v1.md.
#include "mpr/map/writer/map_writer.h"

#include <algorithm>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <utility>

#include "h5/h5.h"
#include "h5/map_format.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/rows_digest.h"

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

// The frame records as the columns of /frames (one vector per dataset), in frame order.
struct FrameColumns {
  explicit FrameColumns(const std::vector<MapFrame>& frames) {
    for (const MapFrame& f : frames) {
      id.push_back(f.id);
      color.push_back(f.color_source);
      depth.push_back(f.depth_source);
      infrared.push_back(f.infrared_source);
      timestamp.push_back(f.timestamp_s);
      lat.push_back(f.fix.lat_deg);
      lon.push_back(f.fix.lon_deg);
      alt.push_back(f.fix.alt_m);
      acc.push_back(f.fix.accuracy_m);
      east.push_back(f.easting_m);
      north.push_back(f.northing_m);
      valid.push_back(f.gnss_valid() ? 1 : 0);
      segment.push_back(f.segment);
    }
  }
  std::vector<std::string> id, color, depth, infrared;
  std::vector<double> timestamp, lat, lon, alt, acc, east, north;
  std::vector<uint8_t> valid;
  std::vector<int32_t> segment;
};

Status WriteFrames(const RouteMap& map, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("frames"));
  const size_t n = map.frames.size();
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(n)));
  const FrameColumns c(map.frames);
  MPR_RETURN_IF_ERROR(g.WriteStrings("id", c.id));
  MPR_RETURN_IF_ERROR(g.WriteStrings("color_source", c.color));
  MPR_RETURN_IF_ERROR(g.WriteStrings("depth_source", c.depth));
  MPR_RETURN_IF_ERROR(g.WriteStrings("infrared_source", c.infrared));
  MPR_RETURN_IF_ERROR(g.WriteArray("timestamp_s", Dims1(n), c.timestamp.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("lat_deg", Dims1(n), c.lat.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("lon_deg", Dims1(n), c.lon.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("alt_m", Dims1(n), c.alt.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("accuracy_m", Dims1(n), c.acc.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("easting_m", Dims1(n), c.east.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("northing_m", Dims1(n), c.north.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("gnss_valid", Dims1(n), c.valid.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("segment", Dims1(n), c.segment.data()));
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

// A channel group's attributes (and a quantised channel's code tables), the same for the
// whole-map and the streamed writers; `rows` is the number of rows the group will hold.
Status WriteChannelHeader(const Channel& c, size_t index, int64_t rows, h5::Group& g) {
  MPR_ASSIGN_OR_RETURN(std::string params, JsonText(c.params, "channel " + c.name + " params"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("index", static_cast<int32_t>(index)));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("name", c.name));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("kind", c.kind));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("modality", c.modality));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("metric", c.metric));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("element_type", format::ElementTypeName(c.element_type)));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("dimension", c.dimension));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("rows", rows));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("params", params));
  if (c.quantized()) {
    MPR_RETURN_IF_ERROR(g.WriteAttribute(format::kQuantizationAttribute,
                                         std::string(QuantizationName(c.quantization))));
    MPR_RETURN_IF_ERROR(
        g.WriteArray(format::kQuantOffset, Dims1(c.quant_offset.size()), c.quant_offset.data()));
    MPR_RETURN_IF_ERROR(
        g.WriteArray(format::kQuantScale, Dims1(c.quant_scale.size()), c.quant_scale.data()));
  }
  return Status::Ok();
}

// `digests` (out): each channel's row digest, computed from its rows, by name.
Status WriteChannels(const RouteMap& map, h5::Group& root,
                     std::map<std::string, std::string>* digests) {
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.CreateGroup("channels"));
  MPR_RETURN_IF_ERROR(channels.WriteAttribute("count", static_cast<int64_t>(map.channels.size())));
  for (size_t i = 0; i < map.channels.size(); ++i) {
    const Channel& c = map.channels[i];
    MPR_ASSIGN_OR_RETURN(h5::Group g, channels.CreateGroup(format::ChannelGroupName(c)));
    MPR_RETURN_IF_ERROR(WriteChannelHeader(c, i, c.num_rows(), g));
    const std::string digest = ChannelRowsSha256(c);
    if (digest.empty()) return Status::Internal("SHA-256 is not available (OpenSSL)");
    MPR_RETURN_IF_ERROR(g.WriteAttribute("rows_sha256", digest));
    (*digests)[c.name] = digest;
    const uint64_t rows = static_cast<uint64_t>(c.num_rows());
    if (c.sparse()) {
      MPR_RETURN_IF_ERROR(g.WriteArray("indptr", Dims1(c.bow_indptr.size()), c.bow_indptr.data()));
      MPR_RETURN_IF_ERROR(g.WriteArray("word", Dims1(c.bow_word.size()), c.bow_word.data()));
      MPR_RETURN_IF_ERROR(g.WriteArray("weight", Dims1(c.bow_weight.size()), c.bow_weight.data()));
    } else {
      // Row length in elements: floats, Hamming bytes, or packed codes.
      const int64_t row = c.element_type == ElementType::kFloat32 ? c.dimension : RowBytes(c);
      const std::vector<uint64_t> dims = {rows, static_cast<uint64_t>(row)};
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

// The /grid group's cell size and cells (not its frame_index).
Status WriteGridCells(const GridIndex& grid, h5::Group& g) {
  MPR_RETURN_IF_ERROR(g.WriteAttribute("cell_size_m", grid.cell_size_m));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_x", Dims1(grid.cell_x.size()), grid.cell_x.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_y", Dims1(grid.cell_y.size()), grid.cell_y.data()));
  return g.WriteArray("cell_offset", Dims1(grid.cell_offset.size()), grid.cell_offset.data());
}

Status WriteGrid(const GridIndex& grid, h5::Group& root) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("grid"));
  MPR_RETURN_IF_ERROR(WriteGridCells(grid, g));
  return g.WriteArray("frame_index", Dims1(grid.frame_index.size()), grid.frame_index.data());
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
  if (m.decision_revision) {
    MPR_RETURN_IF_ERROR(g.WriteAttribute("decision_revision", *m.decision_revision));
  }
  return Status::Ok();
}

Status WriteCalibration(const CalibrationData& c, h5::Group& root) {
  if (c.empty()) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("calibration"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("exclusion", c.exclusion));
  if (c.same_place_radius_m) {
    MPR_RETURN_IF_ERROR(g.WriteAttribute("same_place_radius_m", *c.same_place_radius_m));
  }
  if (c.same_place_loops) {
    MPR_RETURN_IF_ERROR(g.WriteAttribute("same_place_loops", int32_t{1}));
  }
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

// `digests`: the channels' row digests as written (WriteChannels). A graph bound to other rows
// than its channel's is refused: it was built before the rows changed.
Status WriteAnn(const std::vector<AnnIndexData>& list,
                const std::map<std::string, std::string>& digests, h5::Group& root) {
  if (list.empty()) return Status::Ok();
  for (const AnnIndexData& a : list) {
    const auto it = digests.find(a.channel);
    if (!a.rows_sha256.empty() && (it == digests.end() || it->second != a.rows_sha256)) {
      return Status::InvalidArgument("ann '" + a.channel +
                                     "': the graph was built over other rows than the channel "
                                     "holds now (its rows changed since): mapindex MAP builds "
                                     "it again");
    }
  }
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("ann"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("count", static_cast<int64_t>(list.size())));
  for (const AnnIndexData& a : list) {
    MPR_ASSIGN_OR_RETURN(h5::Group ch, g.CreateGroup(a.channel));
    if (!a.rows_sha256.empty())
      MPR_RETURN_IF_ERROR(ch.WriteAttribute("rows_sha256", a.rows_sha256));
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
  std::map<std::string, std::string> digests;
  MPR_RETURN_IF_ERROR(WriteChannels(map, root, &digests));
  if (!map.vocabulary.empty()) MPR_RETURN_IF_ERROR(WriteVocabularyGroup(map.vocabulary, root));
  if (!map.networks.empty()) MPR_RETURN_IF_ERROR(WriteNetworks(map.networks, root));
  MPR_RETURN_IF_ERROR(WriteGrid(map.grid, root));
  MPR_RETURN_IF_ERROR(WriteMatcher(map.matcher, root));
  MPR_RETURN_IF_ERROR(WriteCalibration(map.calibration, root));
  MPR_RETURN_IF_ERROR(WriteAnn(map.ann, digests, root));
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

// ---------------------------------------------------------------------------------------------
// StreamedMapWriter

namespace {

// One channel's datasets and how far they are filled.
struct StreamedChannel {
  h5::RowWriter data;    // dense rows
  h5::RowWriter indptr;  // BoW rows
  h5::RowWriter word;
  h5::RowWriter weight;
  int64_t rows = 0;
  int64_t entries = 0;
  std::optional<ChannelRowsDigest> digest;  // of the rows appended so far
};

}  // namespace

struct StreamedMapWriter::Impl {
  Impl(const std::string& path, StreamedMapLayout l) : out(path), layout(std::move(l)) {}
  // Declaration order = reverse destruction order: datasets close before the file, the file
  // before the temporary is removed, all under the lock.
  h5::Lock lock;
  AtomicOutput out;
  StreamedMapLayout layout;
  h5::File file;
  h5::RowWriter id, color, depth, infrared, timestamp, lat, lon, alt, acc, east, north, valid,
      segment;
  std::vector<StreamedChannel> channels;
  int64_t frames = 0;
  std::vector<std::pair<int32_t, int64_t>> segment_runs;  // (segment, frames) in frame order
  bool finished = false;
};

Status StreamedMapLayout::Validate() const {
  if (frames < 0) return Status::InvalidArgument("streamed map layout: frames < 0");
  if (bow_entries.size() != channels.size()) {
    return Status::InvalidArgument("streamed map layout: " + std::to_string(bow_entries.size()) +
                                   " bow_entries for " + std::to_string(channels.size()) +
                                   " channels");
  }
  // Enough to create the datasets; Finish checks the headers fully (ValidateRouteMap rules).
  std::set<std::string> names;
  for (size_t i = 0; i < channels.size(); ++i) {
    const Channel& c = channels[i];
    const std::string where = "streamed map layout: channels[" + std::to_string(i) + "]";
    if (c.kind.empty() || c.modality.empty() || c.name != c.kind + "/" + c.modality ||
        !names.insert(c.name).second) {
      return Status::InvalidArgument(where + ": name '" + c.name + "' is not a unique '" +
                                     "<kind>/<modality>'");
    }
    if (c.dimension < 1) {
      return Status::InvalidArgument(where + ": dimension " + std::to_string(c.dimension) + " < 1");
    }
    if (bow_entries[i] < 0 || (!c.sparse() && bow_entries[i] != 0)) {
      return Status::InvalidArgument(where + ": " + std::to_string(bow_entries[i]) +
                                     " BoW entries");
    }
  }
  return Status::Ok();
}

StreamedMapWriter::StreamedMapWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

StreamedMapWriter::~StreamedMapWriter() {
  if (impl_ == nullptr) return;
  h5::Lock lock;  // the datasets and the file close under the lock
  impl_.reset();
}

Result<std::unique_ptr<StreamedMapWriter>> StreamedMapWriter::Create(const std::string& path,
                                                                     StreamedMapLayout layout) {
  MPR_RETURN_IF_ERROR(layout.Validate().WithContext(path));
  for (Channel& c : layout.channels) c = c.HeaderOnly();
  auto impl = std::make_unique<Impl>(path, std::move(layout));
  Impl& w = *impl;
  MPR_ASSIGN_OR_RETURN(w.file, h5::File::Create(w.out.temp_path()));
  h5::Group root = w.file.Root();
  const uint64_t n = static_cast<uint64_t>(w.layout.frames);
  {
    MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("frames"));
    MPR_RETURN_IF_ERROR(g.WriteAttribute("count", w.layout.frames));
    MPR_ASSIGN_OR_RETURN(w.id, g.CreateStrings("id", n, w.layout.id_width));
    MPR_ASSIGN_OR_RETURN(w.color, g.CreateStrings("color_source", n, w.layout.color_source_width));
    MPR_ASSIGN_OR_RETURN(w.depth, g.CreateStrings("depth_source", n, w.layout.depth_source_width));
    MPR_ASSIGN_OR_RETURN(w.infrared,
                         g.CreateStrings("infrared_source", n, w.layout.infrared_source_width));
    const std::vector<uint64_t> d = {n};
    MPR_ASSIGN_OR_RETURN(w.timestamp, g.CreateArray("timestamp_s", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.lat, g.CreateArray("lat_deg", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.lon, g.CreateArray("lon_deg", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.alt, g.CreateArray("alt_m", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.acc, g.CreateArray("accuracy_m", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.east, g.CreateArray("easting_m", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.north, g.CreateArray("northing_m", h5::DType::kFloat64, d));
    MPR_ASSIGN_OR_RETURN(w.valid, g.CreateArray("gnss_valid", h5::DType::kUint8, d));
    MPR_ASSIGN_OR_RETURN(w.segment, g.CreateArray("segment", h5::DType::kInt32, d));
  }
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.CreateGroup("channels"));
  MPR_RETURN_IF_ERROR(
      channels.WriteAttribute("count", static_cast<int64_t>(w.layout.channels.size())));
  for (size_t i = 0; i < w.layout.channels.size(); ++i) {
    const Channel& c = w.layout.channels[i];
    MPR_ASSIGN_OR_RETURN(h5::Group g, channels.CreateGroup(format::ChannelGroupName(c)));
    MPR_RETURN_IF_ERROR(WriteChannelHeader(c, i, w.layout.frames, g));
    StreamedChannel sc;
    sc.digest.emplace(c, w.layout.frames);
    if (c.sparse()) {
      const uint64_t nnz = static_cast<uint64_t>(w.layout.bow_entries[i]);
      MPR_ASSIGN_OR_RETURN(sc.indptr, g.CreateArray("indptr", h5::DType::kInt64, {n + 1}));
      MPR_ASSIGN_OR_RETURN(sc.word, g.CreateArray("word", h5::DType::kUint32, {nnz}));
      MPR_ASSIGN_OR_RETURN(sc.weight, g.CreateArray("weight", h5::DType::kFloat32, {nnz}));
      const int64_t zero = 0;
      MPR_RETURN_IF_ERROR(sc.indptr.Write(0, 1, &zero));
    } else {
      const h5::DType t =
          c.element_type == ElementType::kFloat32 ? h5::DType::kFloat32 : h5::DType::kUint8;
      // Row length in elements: floats, Hamming bytes, or packed codes (as WriteRouteMap).
      const int64_t row = c.element_type == ElementType::kFloat32 ? c.dimension : RowBytes(c);
      MPR_ASSIGN_OR_RETURN(sc.data, g.CreateArray("data", t, {n, static_cast<uint64_t>(row)}));
    }
    w.channels.push_back(std::move(sc));
  }
  return std::unique_ptr<StreamedMapWriter>(new StreamedMapWriter(std::move(impl)));
}

Status StreamedMapWriter::AppendFrames(const std::vector<MapFrame>& frames) {
  Impl& w = *impl_;
  if (w.finished) return Status::Internal("StreamedMapWriter: frames appended after Finish");
  const size_t n = frames.size();
  if (static_cast<int64_t>(n) > w.layout.frames - w.frames) {
    return Status::InvalidArgument(w.out.final_path() + ": " + std::to_string(w.frames + n) +
                                   " frames appended to a map of " +
                                   std::to_string(w.layout.frames));
  }
  const FrameColumns c(frames);
  for (const MapFrame& f : frames) {
    if (w.segment_runs.empty() || w.segment_runs.back().first != f.segment) {
      w.segment_runs.push_back({f.segment, 0});
    }
    ++w.segment_runs.back().second;
  }
  const uint64_t at = static_cast<uint64_t>(w.frames);
  MPR_RETURN_IF_ERROR(w.id.WriteStrings(at, c.id));
  MPR_RETURN_IF_ERROR(w.color.WriteStrings(at, c.color));
  MPR_RETURN_IF_ERROR(w.depth.WriteStrings(at, c.depth));
  MPR_RETURN_IF_ERROR(w.infrared.WriteStrings(at, c.infrared));
  MPR_RETURN_IF_ERROR(w.timestamp.Write(at, n, c.timestamp.data()));
  MPR_RETURN_IF_ERROR(w.lat.Write(at, n, c.lat.data()));
  MPR_RETURN_IF_ERROR(w.lon.Write(at, n, c.lon.data()));
  MPR_RETURN_IF_ERROR(w.alt.Write(at, n, c.alt.data()));
  MPR_RETURN_IF_ERROR(w.acc.Write(at, n, c.acc.data()));
  MPR_RETURN_IF_ERROR(w.east.Write(at, n, c.east.data()));
  MPR_RETURN_IF_ERROR(w.north.Write(at, n, c.north.data()));
  MPR_RETURN_IF_ERROR(w.valid.Write(at, n, c.valid.data()));
  MPR_RETURN_IF_ERROR(w.segment.Write(at, n, c.segment.data()));
  w.frames += static_cast<int64_t>(n);
  return Status::Ok();
}

Status StreamedMapWriter::AppendChannelRows(size_t channel, const Channel& rows) {
  Impl& w = *impl_;
  if (w.finished) return Status::Internal("StreamedMapWriter: rows appended after Finish");
  if (channel >= w.channels.size()) {
    return Status::Internal("StreamedMapWriter: channel " + std::to_string(channel) +
                            " is not in the layout");
  }
  const Channel& c = w.layout.channels[channel];
  StreamedChannel& sc = w.channels[channel];
  const std::string where = w.out.final_path() + ": channel '" + c.name + "'";
  if (rows.name != c.name || rows.element_type != c.element_type || rows.dimension != c.dimension ||
      rows.quantization != c.quantization || rows.quant_offset != c.quant_offset ||
      rows.quant_scale != c.quant_scale) {
    return Status::InvalidArgument(where + ": rows of channel '" + rows.name + "' (type " +
                                   format::ElementTypeName(rows.element_type) + ", dimension " +
                                   std::to_string(rows.dimension) + ") do not fit");
  }
  const int64_t n = rows.num_rows();
  // Whole rows only, and CSR offsets that never go back (what is written is what is hashed).
  if (!c.sparse()) {
    const size_t stored =
        c.element_type == ElementType::kFloat32 ? rows.f32.size() : rows.u8.size();
    const int64_t per_row = c.element_type == ElementType::kFloat32 ? c.dimension : RowBytes(c);
    if (static_cast<int64_t>(stored) != n * per_row) {
      return Status::InvalidArgument(where + ": " + std::to_string(stored) +
                                     " values are not whole rows of " + std::to_string(per_row));
    }
  } else if (!std::is_sorted(rows.bow_indptr.begin(), rows.bow_indptr.end())) {
    return Status::InvalidArgument(where + ": CSR row offsets go back");
  }
  if (n > w.layout.frames - sc.rows) {
    return Status::InvalidArgument(where + ": " + std::to_string(sc.rows + n) +
                                   " rows appended to a map of " + std::to_string(w.layout.frames) +
                                   " frames");
  }
  const uint64_t at = static_cast<uint64_t>(sc.rows);
  if (c.sparse()) {
    const int64_t nnz = static_cast<int64_t>(rows.bow_word.size());
    if (rows.bow_indptr.empty() || rows.bow_indptr.front() != 0 || rows.bow_indptr.back() != nnz ||
        rows.bow_weight.size() != rows.bow_word.size()) {
      return Status::InvalidArgument(where + ": CSR rows must start at 0 and end at their " +
                                     std::to_string(nnz) + " entries");
    }
    if (nnz > w.layout.bow_entries[channel] - sc.entries) {
      return Status::InvalidArgument(where + ": more BoW entries than the layout's " +
                                     std::to_string(w.layout.bow_entries[channel]));
    }
    std::vector<int64_t> indptr(rows.bow_indptr.begin() + 1, rows.bow_indptr.end());
    for (int64_t& v : indptr) v += sc.entries;
    MPR_RETURN_IF_ERROR(sc.indptr.Write(at + 1, indptr.size(), indptr.data()));
    const uint64_t e = static_cast<uint64_t>(sc.entries);
    MPR_RETURN_IF_ERROR(sc.word.Write(e, rows.bow_word.size(), rows.bow_word.data()));
    MPR_RETURN_IF_ERROR(sc.weight.Write(e, rows.bow_weight.size(), rows.bow_weight.data()));
    sc.entries += nnz;
  } else if (c.element_type == ElementType::kFloat32) {
    MPR_RETURN_IF_ERROR(sc.data.Write(at, static_cast<uint64_t>(n), rows.f32.data()));
  } else {
    MPR_RETURN_IF_ERROR(sc.data.Write(at, static_cast<uint64_t>(n), rows.u8.data()));
  }
  sc.digest->Add(rows);
  sc.rows += n;
  return Status::Ok();
}

namespace {

// Frames per block and frame indices per run of the streamed grid build (GridIndex::
// BuildStreamed): 1 MiB of positions read back and 8 MiB of frame indices at a time (one pass
// over the positions per run).
constexpr int64_t kGridBlockFrames = int64_t{1} << 16;
constexpr int64_t kGridRunEntries = int64_t{1} << 20;

// The grid index over the positions written to `root`'s /frames (read back block by block;
// a frame whose gnss_valid is 0, i.e. whose lat/lon is not a valid fix, counts as
// unpositioned, as GridIndex::Build is given NaN for it), written as WriteGrid writes one,
// without holding the positions or the whole frame index.
Status WriteStreamedGrid(h5::Group& root, int64_t frames, double cell_size_m) {
  MPR_ASSIGN_OR_RETURN(h5::Group in, root.OpenGroup("frames"));
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("grid"));
  std::vector<uint8_t> valid;
  std::vector<uint64_t> dims;
  auto read = [&](int64_t first, int64_t count, std::vector<double>* e,
                  std::vector<double>* n) -> Status {
    const uint64_t f = static_cast<uint64_t>(first), c = static_cast<uint64_t>(count);
    MPR_RETURN_IF_ERROR(in.ReadRows("easting_m", f, c, e, &dims));
    MPR_RETURN_IF_ERROR(in.ReadRows("northing_m", f, c, n, &dims));
    MPR_RETURN_IF_ERROR(in.ReadRows("gnss_valid", f, c, &valid, &dims));
    for (size_t i = 0; i < e->size(); ++i) {
      if (valid[i] == 0) (*e)[i] = (*n)[i] = kNaN;
    }
    return Status::Ok();
  };
  h5::RowWriter index;
  auto write = [&](int64_t first, int64_t total, const std::vector<int64_t>& entries) -> Status {
    if (first == 0) {
      MPR_ASSIGN_OR_RETURN(
          index, g.CreateArray("frame_index", h5::DType::kInt64, {static_cast<uint64_t>(total)}));
    }
    return index.Write(static_cast<uint64_t>(first), entries.size(), entries.data());
  };
  MPR_ASSIGN_OR_RETURN(GridIndex grid,
                       GridIndex::BuildStreamed(frames, cell_size_m, kGridBlockFrames,
                                                kGridRunEntries, read, write));
  index = h5::RowWriter();
  MPR_RETURN_IF_ERROR(WriteGridCells(grid, g));
  if (grid.cell_offset.back() == 0) {  // no entry was written
    const std::vector<int64_t> none;
    MPR_RETURN_IF_ERROR(g.WriteArray("frame_index", Dims1(0), none.data()));
  }
  return Status::Ok();
}

}  // namespace

Status StreamedMapWriter::Finish(RouteMap header) {
  Impl& w = *impl_;
  if (w.finished) return Status::Internal("StreamedMapWriter: Finish called twice");
  const std::string& path = w.out.final_path();
  // Completeness.
  if (w.frames != w.layout.frames) {
    return Status::InvalidArgument(path + ": " + std::to_string(w.frames) + " of " +
                                   std::to_string(w.layout.frames) + " frames were written");
  }
  for (size_t i = 0; i < w.channels.size(); ++i) {
    const StreamedChannel& sc = w.channels[i];
    if (sc.rows != w.layout.frames || sc.entries != w.layout.bow_entries[i]) {
      return Status::InvalidArgument(path + ": channel '" + w.layout.channels[i].name +
                                     "': " + std::to_string(sc.rows) + " rows and " +
                                     std::to_string(sc.entries) + " BoW entries written, " +
                                     std::to_string(w.layout.frames) + " and " +
                                     std::to_string(w.layout.bow_entries[i]) + " expected");
    }
  }
  if (!header.calibration.empty()) {
    return Status::InvalidArgument(path + ": a streamed map carries no calibration sample");
  }
  if (!header.ann.empty()) {  // It would be dropped silently: no graph is written here.
    return Status::InvalidArgument(path +
                                   ": a streamed map carries no ungated-search graph (index the "
                                   "finished map with mapindex)");
  }
  // Segments cover the written frames in order, and every frame names its segment.
  int64_t next = 0;
  for (size_t s = 0; s < header.segments.size(); ++s) {
    const Segment& seg = header.segments[s];
    if (seg.first_frame != next || seg.frame_count < 1) {
      return Status::InvalidArgument(path + ": segment " + std::to_string(s) +
                                     " does not continue at frame " + std::to_string(next));
    }
    next += seg.frame_count;
  }
  bool runs_match = next == w.frames && w.segment_runs.size() == header.segments.size();
  for (size_t s = 0; runs_match && s < w.segment_runs.size(); ++s) {
    runs_match = w.segment_runs[s].first == static_cast<int32_t>(s) &&
                 w.segment_runs[s].second == header.segments[s].frame_count;
  }
  if (!runs_match) {
    return Status::InvalidArgument(path + ": the frames' segment indices do not match the " +
                                   std::to_string(header.segments.size()) + " segments");
  }
  if (header.grid.num_cells() != 0 || !header.grid.frame_index.empty()) {
    return Status::InvalidArgument(path +
                                   ": the header carries a grid index; a streamed map's "
                                   "grid is built by the writer (give its cell size only)");
  }
  // Everything else is checked as ValidateRouteMap checks it, on a map without frames.
  {
    RouteMap probe;
    probe.image_width = header.image_width;
    probe.image_height = header.image_height;
    probe.vocabulary = std::move(header.vocabulary);
    probe.networks = std::move(header.networks);
    probe.matcher = header.matcher;
    probe.provenance = std::move(header.provenance);
    probe.grid.cell_size_m = header.grid.cell_size_m;
    probe.channels = w.layout.channels;
    Status st = ValidateRouteMap(probe);
    header.vocabulary = std::move(probe.vocabulary);
    header.networks = std::move(probe.networks);
    header.provenance = std::move(probe.provenance);
    MPR_RETURN_IF_ERROR(st.WithContext(path + ": refusing to write an invalid map"));
  }
  {
    h5::Group root = w.file.Root();
    MPR_RETURN_IF_ERROR(WriteVersionAttributes(format::kMapFormat, root));
    MPR_RETURN_IF_ERROR(root.WriteAttribute("image_width_px", header.image_width));
    MPR_RETURN_IF_ERROR(root.WriteAttribute("image_height_px", header.image_height));
    MPR_RETURN_IF_ERROR(root.WriteAttribute("utm_zone", header.utm_zone));
    MPR_RETURN_IF_ERROR(
        root.WriteAttribute("utm_hemisphere", header.utm_north ? "north" : "south"));
    MPR_RETURN_IF_ERROR(WriteSegments(header, root));
    if (!header.vocabulary.empty()) {
      MPR_RETURN_IF_ERROR(WriteVocabularyGroup(header.vocabulary, root));
    }
    if (!header.networks.empty()) MPR_RETURN_IF_ERROR(WriteNetworks(header.networks, root));
    MPR_RETURN_IF_ERROR(
        WriteStreamedGrid(root, w.frames, header.grid.cell_size_m).WithContext(path));
    MPR_RETURN_IF_ERROR(WriteMatcher(header.matcher, root));
    MPR_RETURN_IF_ERROR(WriteProvenance(header.provenance, root));
    MPR_ASSIGN_OR_RETURN(h5::Group channels, root.OpenGroup("channels"));
    for (size_t i = 0; i < w.channels.size(); ++i) {
      MPR_ASSIGN_OR_RETURN(h5::Group g,
                           channels.OpenGroup(format::ChannelGroupName(w.layout.channels[i])));
      const std::string digest = w.channels[i].digest->Finish();
      if (digest.empty()) return Status::Internal("SHA-256 is not available (OpenSSL)");
      MPR_RETURN_IF_ERROR(g.WriteAttribute("rows_sha256", digest));
    }
  }
  // Close every dataset, then the file, then rename.
  for (h5::RowWriter* r : {&w.id, &w.color, &w.depth, &w.infrared, &w.timestamp, &w.lat, &w.lon,
                           &w.alt, &w.acc, &w.east, &w.north, &w.valid, &w.segment}) {
    *r = h5::RowWriter();
  }
  w.channels.clear();
  MPR_RETURN_IF_ERROR(w.file.Close());
  MPR_RETURN_IF_ERROR(w.out.Commit());
  w.finished = true;
  return Status::Ok();
}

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
