// Reads route maps and vocabularies (schemas/route_map_v1.md). Every shape, element type and
// index the decoder relies on is checked before it is used, so a damaged or hostile file gives
// a kCorrupt error naming the object, never an out-of-range access.
#include "mpr/map/reader/map_reader.h"

#include <algorithm>
#include <cmath>
#include <new>
#include <set>
#include <utility>

#include "h5/h5.h"
#include "h5/map_format.h"
#include "map_upgrade.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

std::string DimsText(const std::vector<uint64_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

// Reads a numeric dataset and checks its shape.
template <typename T>
Status ReadExact(const h5::Group& g, const std::string& name, const std::vector<uint64_t>& shape,
                 std::vector<T>* out) {
  std::vector<uint64_t> dims;
  MPR_RETURN_IF_ERROR(g.ReadArray(name, out, &dims));
  if (dims != shape) {
    return Status::Corrupt(g.Where(name) + ": shape " + DimsText(dims) + ", expected " +
                           DimsText(shape));
  }
  return Status::Ok();
}

// Checks a dataset's shape and element type without reading it.
Status CheckShape(const h5::Group& g, const std::string& name, h5::DType dtype,
                  const std::vector<uint64_t>& shape) {
  MPR_ASSIGN_OR_RETURN(h5::DatasetInfo info, g.DatasetInfoOf(name));
  if (info.dtype != dtype) {
    return Status::Corrupt(g.Where(name) + ": element type " + h5::DTypeName(info.dtype) +
                           ", expected " + h5::DTypeName(dtype));
  }
  if (info.dims != shape) {
    return Status::Corrupt(g.Where(name) + ": shape " + DimsText(info.dims) + ", expected " +
                           DimsText(shape));
  }
  return Status::Ok();
}

Result<std::vector<std::string>> ReadStringsExact(const h5::Group& g, const std::string& name,
                                                  uint64_t n) {
  // The shape first: a dataset that claims far more strings than expected is refused before
  // any buffer is sized by it.
  MPR_ASSIGN_OR_RETURN(h5::DatasetInfo info, g.DatasetInfoOf(name));
  if (info.dims.size() != 1 || info.dims[0] != n) {
    return Status::Corrupt(g.Where(name) + ": shape " + DimsText(info.dims) + ", expected [" +
                           std::to_string(n) + "]");
  }
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> v, g.ReadStrings(name));
  if (v.size() != n) {
    return Status::Corrupt(g.Where(name) + ": " + std::to_string(v.size()) + " strings, expected " +
                           std::to_string(n));
  }
  return v;
}

Result<nlohmann::json> ReadJsonAttribute(const h5::Group& g, const std::string& name) {
  MPR_ASSIGN_OR_RETURN(std::string text, g.ReadStringAttribute(name));
  nlohmann::json value = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded()) {
    return Status::Corrupt(g.Where() + ": attribute '" + name + "' is not valid JSON");
  }
  return value;
}

Result<int64_t> ReadCount(const h5::Group& g) {
  MPR_ASSIGN_OR_RETURN(int64_t n, g.ReadInt64Attribute("count"));
  if (n < 0 || n > (int64_t{1} << 40)) {
    return Status::Corrupt(g.Where() + ": attribute 'count' = " + std::to_string(n) +
                           " is out of range");
  }
  return n;
}

// Frames [first, first + n) of the /frames group `g` of `count` frames, appended to `out`.
// sources = false: the three source-name datasets are checked for their length only, not read.
Status ReadFrameRange(const h5::Group& g, uint64_t count, uint64_t first, uint64_t n,
                      std::vector<MapFrame>* out, bool sources = true) {
  auto strings = [&](const char* name, bool read = true) -> Result<std::vector<std::string>> {
    if (!read) {
      MPR_ASSIGN_OR_RETURN(h5::DatasetInfo info, g.DatasetInfoOf(name));
      if (info.dims != std::vector<uint64_t>{count}) {
        return Status::Corrupt(g.Where(name) + ": shape " + DimsText(info.dims) + ", expected [" +
                               std::to_string(count) + "]");
      }
      return std::vector<std::string>(n);
    }
    uint64_t rows = 0;
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> v, g.ReadStringRows(name, first, n, &rows));
    if (rows != count) {
      return Status::Corrupt(g.Where(name) + ": " + std::to_string(rows) + " strings, expected " +
                             std::to_string(count));
    }
    return v;
  };
  auto numbers = [&](const char* name, auto* v) -> Status {
    std::vector<uint64_t> dims;
    MPR_RETURN_IF_ERROR(g.ReadRows(name, first, n, v, &dims));
    if (dims != std::vector<uint64_t>{count}) {
      return Status::Corrupt(g.Where(name) + ": shape " + DimsText(dims) + ", expected [" +
                             std::to_string(count) + "]");
    }
    return Status::Ok();
  };
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> id, strings("id"));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> color, strings("color_source", sources));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> depth, strings("depth_source", sources));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> infrared, strings("infrared_source", sources));
  std::vector<double> timestamp, lat, lon, alt, acc, east, north;
  std::vector<uint8_t> valid;
  std::vector<int32_t> segment;
  MPR_RETURN_IF_ERROR(numbers("timestamp_s", &timestamp));
  MPR_RETURN_IF_ERROR(numbers("lat_deg", &lat));
  MPR_RETURN_IF_ERROR(numbers("lon_deg", &lon));
  MPR_RETURN_IF_ERROR(numbers("alt_m", &alt));
  MPR_RETURN_IF_ERROR(numbers("accuracy_m", &acc));
  MPR_RETURN_IF_ERROR(numbers("easting_m", &east));
  MPR_RETURN_IF_ERROR(numbers("northing_m", &north));
  MPR_RETURN_IF_ERROR(numbers("gnss_valid", &valid));
  MPR_RETURN_IF_ERROR(numbers("segment", &segment));
  const size_t base = out->size();
  out->resize(base + n);
  for (size_t i = 0; i < n; ++i) {
    MapFrame& f = (*out)[base + i];
    f.id = std::move(id[i]);
    f.color_source = std::move(color[i]);
    f.depth_source = std::move(depth[i]);
    f.infrared_source = std::move(infrared[i]);
    f.timestamp_s = timestamp[i];
    f.fix.lat_deg = lat[i];
    f.fix.lon_deg = lon[i];
    f.fix.alt_m = alt[i];
    f.fix.accuracy_m = acc[i];
    f.easting_m = east[i];
    f.northing_m = north[i];
    f.segment = segment[i];
    // gnss_valid is redundant with the coordinates (kept for stock tools); they must agree.
    if (valid[i] > 1 || (valid[i] == 1) != f.gnss_valid()) {
      return Status::Corrupt(g.Where("gnss_valid") + ": row " + std::to_string(first + i) + " is " +
                             std::to_string(valid[i]) + " but lat/lon are " +
                             (f.gnss_valid() ? "finite" : "not both finite"));
    }
  }
  return Status::Ok();
}

// Every frame's segment must index map->segments (read before the frames).
Status CheckFrameSegments(const h5::Group& root, const RouteMap& map, uint64_t first,
                          const std::vector<MapFrame>& frames) {
  const uint64_t segments = map.segments.size();
  for (size_t i = 0; i < frames.size(); ++i) {
    const int32_t s = frames[i].segment;
    if (s < 0 || static_cast<uint64_t>(s) >= segments) {
      return Status::Corrupt(root.Where("frames/segment") + ": row " + std::to_string(first + i) +
                             " = " + std::to_string(s) + " is not a segment index (< " +
                             std::to_string(segments) + ")");
    }
  }
  return Status::Ok();
}

// The frames into map->frames, or block by block into options.frame_sink. The segments are
// read first.
Status ReadFrames(const h5::Group& root, uint64_t count, const ReadOptions& options,
                  RouteMap* map) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("frames"));
  map->frames.clear();
  if (!options.frame_sink) {
    map->frames.reserve(count);
    MPR_RETURN_IF_ERROR(ReadFrameRange(g, count, 0, count, &map->frames, options.frame_sources));
    return CheckFrameSegments(root, *map, 0, map->frames);
  }
  const uint64_t block_rows = static_cast<uint64_t>(kFrameSinkBlockRows);
  std::vector<MapFrame> block;
  for (uint64_t first = 0; first < count; first += block_rows) {
    block.clear();
    const uint64_t n = std::min(block_rows, count - first);
    MPR_RETURN_IF_ERROR(ReadFrameRange(g, count, first, n, &block, options.frame_sources));
    MPR_RETURN_IF_ERROR(CheckFrameSegments(root, *map, first, block));
    MPR_RETURN_IF_ERROR(
        options.frame_sink(static_cast<int64_t>(first), static_cast<int64_t>(count), &block));
  }
  return Status::Ok();
}

// `total`: the map's frame count (the frames themselves may not be loaded).
Status ReadSegments(const h5::Group& root, int64_t total, RouteMap* map) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("segments"));
  MPR_ASSIGN_OR_RETURN(int64_t count, ReadCount(g));
  const uint64_t n = static_cast<uint64_t>(count);
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> name, ReadStringsExact(g, "name", n));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> source, ReadStringsExact(g, "source", n));
  std::vector<int64_t> first, frames;
  MPR_RETURN_IF_ERROR(ReadExact(g, "first_frame", {n}, &first));
  MPR_RETURN_IF_ERROR(ReadExact(g, "frame_count", {n}, &frames));
  int64_t next = 0;
  map->segments.resize(n);
  for (size_t s = 0; s < n; ++s) {
    if (first[s] != next || frames[s] < 1 || frames[s] > total - next) {
      return Status::Corrupt(g.Where() + ": segment " + std::to_string(s) + " (first_frame " +
                             std::to_string(first[s]) + ", frame_count " +
                             std::to_string(frames[s]) + ") does not continue at frame " +
                             std::to_string(next) + " within " + std::to_string(total) + " frames");
    }
    next += frames[s];
    map->segments[s] = Segment{std::move(name[s]), first[s], frames[s], std::move(source[s])};
  }
  if (next != total) {
    return Status::Corrupt(g.Where() + ": segments cover " + std::to_string(next) + " of " +
                           std::to_string(total) + " frames");
  }
  return Status::Ok();
}

Status ReadVocabularyGroup(const h5::Group& root, bool load_arrays, VocabularyData* v) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("vocabulary"));
  MPR_ASSIGN_OR_RETURN(v->branching, g.ReadInt32Attribute("branching"));
  MPR_ASSIGN_OR_RETURN(v->depth, g.ReadInt32Attribute("depth"));
  MPR_ASSIGN_OR_RETURN(v->descriptor_bytes, g.ReadInt32Attribute("descriptor_bytes"));
  MPR_ASSIGN_OR_RETURN(int64_t nodes, g.ReadInt64Attribute("node_count"));
  MPR_ASSIGN_OR_RETURN(int64_t words, g.ReadInt64Attribute("word_count"));
  MPR_ASSIGN_OR_RETURN(v->fingerprint, g.ReadStringAttribute("fingerprint"));
  MPR_ASSIGN_OR_RETURN(v->params, ReadJsonAttribute(g, "params"));
  if (nodes < 1 || words < 1 || words > nodes || v->descriptor_bytes < 1 ||
      v->descriptor_bytes > 4096) {
    return Status::Corrupt(g.Where() + ": node_count " + std::to_string(nodes) + ", word_count " +
                           std::to_string(words) + ", descriptor_bytes " +
                           std::to_string(v->descriptor_bytes) + " are inconsistent");
  }
  const uint64_t un = static_cast<uint64_t>(nodes);
  const uint64_t uw = static_cast<uint64_t>(words);
  const uint64_t ub = static_cast<uint64_t>(v->descriptor_bytes);
  if (!load_arrays) {
    MPR_RETURN_IF_ERROR(CheckShape(g, "node_parent", h5::DType::kInt32, {un}));
    MPR_RETURN_IF_ERROR(CheckShape(g, "node_descriptor", h5::DType::kUint8, {un, ub}));
    MPR_RETURN_IF_ERROR(CheckShape(g, "node_word", h5::DType::kInt32, {un}));
    MPR_RETURN_IF_ERROR(CheckShape(g, "word_idf", h5::DType::kFloat32, {uw}));
    return Status::Ok();
  }
  MPR_RETURN_IF_ERROR(ReadExact(g, "node_parent", {un}, &v->node_parent));
  MPR_RETURN_IF_ERROR(ReadExact(g, "node_descriptor", {un, ub}, &v->node_descriptor));
  MPR_RETURN_IF_ERROR(ReadExact(g, "node_word", {un}, &v->node_word));
  MPR_RETURN_IF_ERROR(ReadExact(g, "word_idf", {uw}, &v->word_idf));
  for (size_t i = 0; i < un; ++i) {
    if (v->node_parent[i] < -1 || v->node_parent[i] >= nodes) {
      return Status::Corrupt(g.Where("node_parent") + ": row " + std::to_string(i) + " = " +
                             std::to_string(v->node_parent[i]) + " is not a node index");
    }
    if (v->node_word[i] < -1 || v->node_word[i] >= words) {
      return Status::Corrupt(g.Where("node_word") + ": row " + std::to_string(i) + " = " +
                             std::to_string(v->node_word[i]) + " is not a word index");
    }
  }
  return Status::Ok();
}

// The optional /networks group (absent in maps without embedded networks, which stay valid).
Status ReadNetworks(const h5::Group& root, RouteMap* map) {
  if (!root.Has("networks")) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("networks"));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> names, g.ChildNames());
  for (const std::string& name : names) {
    MPR_ASSIGN_OR_RETURN(h5::Group e, g.OpenGroup(name));
    EmbeddedNetwork n;
    n.sha256 = name;
    MPR_ASSIGN_OR_RETURN(n.file_name, e.ReadStringAttribute("file_name"));
    MPR_ASSIGN_OR_RETURN(int64_t size, e.ReadInt64Attribute("size_bytes"));
    if (size < 1) {
      return Status::Corrupt(e.Where() + ": size_bytes " + std::to_string(size) + " < 1");
    }
    MPR_RETURN_IF_ERROR(ReadExact(e, "bytes", {static_cast<uint64_t>(size)}, &n.bytes));
    const std::string hash = Sha256Hex(n.bytes.data(), n.bytes.size());
    if (hash != name) {
      return Status::Corrupt(e.Where("bytes") + ": content has SHA-256 " + hash +
                             ", not the group's name");
    }
    map->networks.push_back(std::move(n));
  }
  return Status::Ok();
}

struct ChannelEntry {
  int32_t index = 0;
  std::string group;  // relative to /channels
};

Status ReadChannel(const h5::Group& g, int64_t frames, bool load, int64_t vocabulary_words,
                   Channel* c) {
  MPR_ASSIGN_OR_RETURN(c->name, g.ReadStringAttribute("name"));
  MPR_ASSIGN_OR_RETURN(c->kind, g.ReadStringAttribute("kind"));
  MPR_ASSIGN_OR_RETURN(c->modality, g.ReadStringAttribute("modality"));
  MPR_ASSIGN_OR_RETURN(c->metric, g.ReadStringAttribute("metric"));
  MPR_ASSIGN_OR_RETURN(std::string element, g.ReadStringAttribute("element_type"));
  MPR_ASSIGN_OR_RETURN(c->dimension, g.ReadInt64Attribute("dimension"));
  MPR_ASSIGN_OR_RETURN(int64_t rows, g.ReadInt64Attribute("rows"));
  MPR_ASSIGN_OR_RETURN(c->params, ReadJsonAttribute(g, "params"));
  if (element == format::kElementFloat32) {
    c->element_type = ElementType::kFloat32;
  } else if (element == format::kElementUint8) {
    c->element_type = ElementType::kUint8;
  } else {
    return Status::Corrupt(g.Where() + ": element_type '" + element + "' is not float32 or uint8");
  }
  if (g.path() != "/channels/" + c->kind + "/" + c->modality ||
      c->name != c->kind + "/" + c->modality) {
    return Status::Corrupt(g.Where() + ": channel name '" + c->name + "' (kind '" + c->kind +
                           "', modality '" + c->modality + "') does not match its group");
  }
  if (c->dimension < 1 || c->dimension > (int64_t{1} << 31)) {
    return Status::Corrupt(g.Where() + ": dimension " + std::to_string(c->dimension) +
                           " is out of range");
  }
  if (rows != frames) {
    return Status::Corrupt(g.Where() + ": rows = " + std::to_string(rows) + " but the map has " +
                           std::to_string(frames) + " frames");
  }
  const uint64_t n = static_cast<uint64_t>(frames);
  const uint64_t dim = static_cast<uint64_t>(c->dimension);
  // Quantised l2 channels (schema >= 1.2): the attribute `quantization` and per-dimension
  // quant_offset / quant_scale; absent in every other channel and in older maps.
  if (g.HasAttribute(format::kQuantizationAttribute)) {
    MPR_ASSIGN_OR_RETURN(std::string q, g.ReadStringAttribute(format::kQuantizationAttribute));
    if (q == QuantizationName(Quantization::kQ8)) {
      c->quantization = Quantization::kQ8;
    } else if (q == QuantizationName(Quantization::kQ4)) {
      c->quantization = Quantization::kQ4;
    } else {
      return Status::Corrupt(g.Where() + ": quantization '" + q + "' is not q8 or q4");
    }
    if (c->metric != "l2" || c->element_type != ElementType::kUint8 || c->sparse()) {
      return Status::Corrupt(g.Where() + ": quantization " + q +
                             " needs metric l2 and element_type uint8 (has " + c->metric + ", " +
                             element + ")");
    }
    // Read even for a header-only read (2 x dimension floats): the quantisation is part of the
    // channel's header (streamed merges copy and compare it, and decode rows read in blocks).
    MPR_RETURN_IF_ERROR(ReadExact(g, format::kQuantOffset, {dim}, &c->quant_offset));
    MPR_RETURN_IF_ERROR(ReadExact(g, format::kQuantScale, {dim}, &c->quant_scale));
  }
  if (!c->sparse()) {
    const h5::DType dtype =
        c->element_type == ElementType::kFloat32 ? h5::DType::kFloat32 : h5::DType::kUint8;
    const uint64_t row =
        c->quantized() ? static_cast<uint64_t>(CodeBytes(c->dimension, c->quantization)) : dim;
    if (!load) return CheckShape(g, "data", dtype, {n, row});
    if (c->element_type == ElementType::kFloat32) return ReadExact(g, "data", {n, dim}, &c->f32);
    return ReadExact(g, "data", {n, row}, &c->u8);
  }
  // Sparse BoW rows (CSR).
  if (!load) {
    MPR_RETURN_IF_ERROR(CheckShape(g, "indptr", h5::DType::kInt64, {n + 1}));
    MPR_ASSIGN_OR_RETURN(h5::DatasetInfo word_info, g.DatasetInfoOf("word"));
    MPR_RETURN_IF_ERROR(CheckShape(g, "word", h5::DType::kUint32, word_info.dims));
    return CheckShape(g, "weight", h5::DType::kFloat32, word_info.dims);
  }
  MPR_RETURN_IF_ERROR(ReadExact(g, "indptr", {n + 1}, &c->bow_indptr));
  std::vector<uint64_t> dims;
  MPR_RETURN_IF_ERROR(g.ReadArray("word", &c->bow_word, &dims));
  if (dims.size() != 1) return Status::Corrupt(g.Where("word") + ": must be 1-D");
  const uint64_t nnz = dims[0];
  MPR_RETURN_IF_ERROR(ReadExact(g, "weight", {nnz}, &c->bow_weight));
  if (c->bow_indptr[0] != 0 || static_cast<uint64_t>(c->bow_indptr[n]) != nnz) {
    return Status::Corrupt(g.Where("indptr") + ": must start at 0 and end at the entry count " +
                           std::to_string(nnz) + " (is " + std::to_string(c->bow_indptr[0]) +
                           " .. " + std::to_string(c->bow_indptr[n]) + ")");
  }
  for (size_t r = 0; r < n; ++r) {
    if (c->bow_indptr[r + 1] < c->bow_indptr[r]) {
      return Status::Corrupt(g.Where("indptr") + ": decreases at row " + std::to_string(r));
    }
  }
  const uint64_t word_limit =
      vocabulary_words > 0 ? std::min<uint64_t>(dim, static_cast<uint64_t>(vocabulary_words)) : dim;
  for (size_t k = 0; k < nnz; ++k) {
    if (c->bow_word[k] >= word_limit) {
      return Status::Corrupt(g.Where("word") + ": entry " + std::to_string(k) + " = " +
                             std::to_string(c->bow_word[k]) + " is not below " +
                             std::to_string(word_limit) +
                             " (channel dimension / vocabulary words)");
    }
  }
  return Status::Ok();
}

// The optional `rows_sha256` attribute of a channel or graph group (schema >= 1.6): 64
// lowercase hex digits, or "" when absent.
Result<std::string> ReadRowsDigest(const h5::Group& g) {
  if (!g.HasAttribute("rows_sha256")) return std::string();
  MPR_ASSIGN_OR_RETURN(std::string d, g.ReadStringAttribute("rows_sha256"));
  if (d.size() != 64 || d.find_first_not_of("0123456789abcdef") != std::string::npos) {
    return Status::Corrupt(g.Where("rows_sha256") + " = '" + d +
                           "' is not 64 lowercase hex digits");
  }
  return d;
}

Status ReadChannels(const h5::Group& root, const ReadOptions& options, int64_t frames,
                    RouteMap* map, bool* need_vocabulary) {
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.OpenGroup("channels"));
  MPR_ASSIGN_OR_RETURN(int64_t count, ReadCount(channels));
  // Discover /channels/<kind>/<modality> groups (metadata only).
  std::vector<ChannelEntry> entries;
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> kinds, channels.ChildNames());
  for (const std::string& kind : kinds) {
    MPR_ASSIGN_OR_RETURN(h5::Group kind_group, channels.OpenGroup(kind));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> modalities, kind_group.ChildNames());
    for (const std::string& modality : modalities) {
      MPR_ASSIGN_OR_RETURN(h5::Group c, kind_group.OpenGroup(modality));
      MPR_ASSIGN_OR_RETURN(int32_t index, c.ReadInt32Attribute("index"));
      entries.push_back({index, kind + "/" + modality});
    }
  }
  if (static_cast<int64_t>(entries.size()) != count) {
    return Status::Corrupt(channels.Where() + ": count = " + std::to_string(count) + " but " +
                           std::to_string(entries.size()) + " channel groups exist");
  }
  std::sort(entries.begin(), entries.end(),
            [](const ChannelEntry& a, const ChannelEntry& b) { return a.index < b.index; });
  for (size_t i = 0; i < entries.size(); ++i) {
    if (entries[i].index != static_cast<int32_t>(i)) {
      return Status::Corrupt(channels.Where(entries[i].group) + ": index " +
                             std::to_string(entries[i].index) +
                             " (channel indices must be 0..count-1, each once)");
    }
  }
  // Which channels to load.
  std::set<std::string> wanted(options.channels.begin(), options.channels.end());
  for (const std::string& name : wanted) {
    const bool known = std::any_of(entries.begin(), entries.end(),
                                   [&](const ChannelEntry& e) { return e.group == name; });
    if (!known) {
      std::string available;
      for (const ChannelEntry& e : entries) available += (available.empty() ? "" : ", ") + e.group;
      return Status::NotFound(root.file() + ": no channel '" + name + "' in the map (has: " +
                              (available.empty() ? "none" : available) + ")");
    }
  }
  *need_vocabulary = false;
  for (const ChannelEntry& e : entries) {
    if (!wanted.empty() && wanted.count(e.group) == 0) continue;
    if (e.group.rfind("bow/", 0) == 0) *need_vocabulary = true;
  }
  const int64_t vocabulary_words = map->vocabulary.num_words();
  for (const ChannelEntry& e : entries) {
    if (!wanted.empty() && wanted.count(e.group) == 0) continue;
    MPR_ASSIGN_OR_RETURN(h5::Group g, channels.OpenGroup(e.group));
    Channel c;
    MPR_RETURN_IF_ERROR(ReadChannel(g, frames, options.load_descriptors, vocabulary_words, &c));
    MPR_ASSIGN_OR_RETURN(c.rows_sha256, ReadRowsDigest(g));
    map->channels.push_back(std::move(c));
  }
  return Status::Ok();
}

// `frames`: the map's frame count.
Status ReadGrid(const h5::Group& root, int64_t frames, RouteMap* map) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("grid"));
  GridIndex& grid = map->grid;
  MPR_ASSIGN_OR_RETURN(grid.cell_size_m, g.ReadDoubleAttribute("cell_size_m"));
  std::vector<uint64_t> dims;
  MPR_RETURN_IF_ERROR(g.ReadArray("cell_x", &grid.cell_x, &dims));
  if (dims.size() != 1) return Status::Corrupt(g.Where("cell_x") + ": must be 1-D");
  const uint64_t cells = dims[0];
  MPR_RETURN_IF_ERROR(ReadExact(g, "cell_y", {cells}, &grid.cell_y));
  MPR_RETURN_IF_ERROR(g.ReadArray("cell_offset", &grid.cell_offset, &dims));
  if (dims.size() != 1 || (dims[0] != cells + 1 && !(cells == 0 && dims[0] == 0))) {
    return Status::Corrupt(g.Where("cell_offset") + ": shape " + DimsText(dims) +
                           ", expected [cells + 1] = [" + std::to_string(cells + 1) + "]");
  }
  MPR_RETURN_IF_ERROR(g.ReadArray("frame_index", &grid.frame_index, &dims));
  if (dims.size() != 1) return Status::Corrupt(g.Where("frame_index") + ": must be 1-D");
  if (!(grid.cell_size_m > 0) || !std::isfinite(grid.cell_size_m)) {
    return Status::Corrupt(g.Where() + ": cell_size_m = " + std::to_string(grid.cell_size_m) +
                           " must be finite and > 0");
  }
  if (!grid.cell_offset.empty()) {
    if (grid.cell_offset.front() != 0 ||
        grid.cell_offset.back() != static_cast<int64_t>(grid.frame_index.size())) {
      return Status::Corrupt(g.Where("cell_offset") + ": must start at 0 and end at " +
                             std::to_string(grid.frame_index.size()));
    }
    for (size_t c = 0; c + 1 < grid.cell_offset.size(); ++c) {
      if (grid.cell_offset[c + 1] < grid.cell_offset[c]) {
        return Status::Corrupt(g.Where("cell_offset") + ": decreases at cell " + std::to_string(c));
      }
    }
  } else if (!grid.frame_index.empty()) {
    return Status::Corrupt(g.Where("frame_index") + ": entries without cells");
  }
  for (size_t k = 0; k < grid.frame_index.size(); ++k) {
    if (grid.frame_index[k] < 0 || grid.frame_index[k] >= frames) {
      return Status::Corrupt(g.Where("frame_index") + ": entry " + std::to_string(k) + " = " +
                             std::to_string(grid.frame_index[k]) + " is not a frame index");
    }
  }
  return Status::Ok();
}

Status ReadMatcher(const h5::Group& root, RouteMap* map) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("matcher"));
  MatcherParams& m = map->matcher;
  MPR_ASSIGN_OR_RETURN(nlohmann::json weights, ReadJsonAttribute(g, "weights"));
  if (!weights.is_object()) return Status::Corrupt(g.Where() + ": 'weights' must be a JSON object");
  m.weights.clear();
  for (const auto& [name, w] : weights.items()) {
    if (!w.is_number()) {
      return Status::Corrupt(g.Where() + ": weight of '" + name + "' is not a number");
    }
    m.weights[name] = w.get<double>();
  }
  MPR_ASSIGN_OR_RETURN(m.n_q, g.ReadInt32Attribute("n_q"));
  MPR_ASSIGN_OR_RETURN(m.v_min, g.ReadDoubleAttribute("v_min"));
  MPR_ASSIGN_OR_RETURN(m.v_max, g.ReadDoubleAttribute("v_max"));
  MPR_ASSIGN_OR_RETURN(m.threshold, g.ReadDoubleAttribute("threshold"));
  MPR_ASSIGN_OR_RETURN(m.gnss_radius_m, g.ReadDoubleAttribute("gnss_radius_m"));
  m.confidence_threshold.reset();
  if (g.HasAttribute("confidence_threshold")) {
    MPR_ASSIGN_OR_RETURN(double c, g.ReadDoubleAttribute("confidence_threshold"));
    m.confidence_threshold = c;
  }
  m.decision_revision.reset();
  if (g.HasAttribute("decision_revision")) {
    MPR_ASSIGN_OR_RETURN(int32_t r, g.ReadInt32Attribute("decision_revision"));
    m.decision_revision = r;
  }
  return Status::Ok();
}

// The optional null sample of the calibrated decision (schema >= 1.1). Shapes and indices are
// checked here; ValidateRouteMap checks the rest.
// `frames`: the map's frame count.
Status ReadCalibration(const h5::Group& root, int64_t frames, RouteMap* map) {
  if (!root.HasGroup("calibration")) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("calibration"));
  CalibrationData& c = map->calibration;
  // Samples written before schema 1.3 carry no `exclusion` attribute: they excluded whole walks.
  c.exclusion = "walk";
  if (g.HasAttribute("exclusion")) {
    MPR_ASSIGN_OR_RETURN(c.exclusion, g.ReadStringAttribute("exclusion"));
  }
  c.same_place_radius_m.reset();
  if (g.HasAttribute("same_place_radius_m")) {  // Schema >= 1.4: the same-place rule.
    MPR_ASSIGN_OR_RETURN(double radius, g.ReadDoubleAttribute("same_place_radius_m"));
    if (!(std::isfinite(radius) && radius >= 0)) {
      return Status::Corrupt(g.Where("same_place_radius_m") + " = " + Num(radius) +
                             " must be finite and >= 0");
    }
    c.same_place_radius_m = radius;
  }
  c.same_place_loops = false;
  if (g.HasAttribute("same_place_loops")) {  // Schema >= 1.5: revisits within a segment too.
    MPR_ASSIGN_OR_RETURN(int32_t loops, g.ReadInt32Attribute("same_place_loops"));
    if (loops != 0 && loops != 1) {
      return Status::Corrupt(g.Where("same_place_loops") + " = " + std::to_string(loops) +
                             " must be 0 or 1");
    }
    c.same_place_loops = loops == 1;
  }
  MPR_ASSIGN_OR_RETURN(c.walk_length, g.ReadInt32Attribute("walk_length"));
  MPR_ASSIGN_OR_RETURN(c.exclusion_radius_frames, g.ReadInt64Attribute("exclusion_radius_frames"));
  MPR_ASSIGN_OR_RETURN(c.rival_radius_frames, g.ReadInt64Attribute("rival_radius_frames"));
  MPR_ASSIGN_OR_RETURN(c.max_pseudo_queries, g.ReadInt32Attribute("max_pseudo_queries"));
  if (c.walk_length < 1 || c.walk_length > kMaxCalibrationFrames || c.exclusion_radius_frames < 0 ||
      c.exclusion_radius_frames > kMaxCalibrationFrames || c.rival_radius_frames < 0 ||
      c.rival_radius_frames > kMaxCalibrationFrames) {
    return Status::Corrupt(g.Where() + ": walk_length " + std::to_string(c.walk_length) +
                           ", exclusion_radius_frames " +
                           std::to_string(c.exclusion_radius_frames) + ", rival_radius_frames " +
                           std::to_string(c.rival_radius_frames) + ": out of range (1 / 0 / 0 .. " +
                           std::to_string(kMaxCalibrationFrames) + ")");
  }
  MPR_ASSIGN_OR_RETURN(int64_t count, ReadCount(g));
  const uint64_t n = static_cast<uint64_t>(count);
  MPR_RETURN_IF_ERROR(ReadExact(g, "frame", {n}, &c.frame));
  MPR_RETURN_IF_ERROR(ReadExact(g, "walk_start", {n}, &c.walk_start));
  for (uint64_t i = 0; i < n; ++i) {
    if (c.frame[i] < 0 || c.frame[i] >= frames) {
      return Status::Corrupt(g.Where("frame") + ": entry " + std::to_string(i) + " = " +
                             std::to_string(c.frame[i]) + " is not a frame index");
    }
  }
  MPR_ASSIGN_OR_RETURN(h5::Group channels, g.OpenGroup("channels"));
  MPR_ASSIGN_OR_RETURN(int64_t num_channels, ReadCount(channels));
  for (const Channel& ch : map->channels) {
    // Only the loaded channels' samples are read.
    if (!channels.HasGroup(ch.kind)) continue;
    MPR_ASSIGN_OR_RETURN(h5::Group kind, channels.OpenGroup(ch.kind));
    if (!kind.HasGroup(ch.modality)) continue;
    CalibrationChannelData cc;
    cc.channel = ch.name;
    MPR_ASSIGN_OR_RETURN(h5::Group cg, kind.OpenGroup(ch.modality));
    MPR_RETURN_IF_ERROR(ReadExact(cg, "best", {n}, &cc.best));
    MPR_RETURN_IF_ERROR(ReadExact(cg, "ratio", {n}, &cc.ratio));
    for (uint64_t i = 0; i < n; ++i) {
      if (cc.best[i] < -1 || cc.best[i] >= frames) {
        return Status::Corrupt(cg.Where("best") + ": entry " + std::to_string(i) + " = " +
                               std::to_string(cc.best[i]) + " is not a frame index or -1");
      }
      if (!(cc.ratio[i] >= 0 && cc.ratio[i] <= 1)) {
        return Status::Corrupt(cg.Where("ratio") + ": entry " + std::to_string(i) +
                               " is outside [0, 1]");
      }
    }
    c.channels.push_back(std::move(cc));
  }
  (void)num_channels;
  return Status::Ok();
}

// The optional ungated-search graphs (schema >= 1.2), of the loaded channels only. Every graph
// is validated in full here (links in range, offsets consistent): a matcher follows its links
// without further checks.
// `frames`: the map's frame count.
Status ReadAnn(const h5::Group& root, int64_t frames, const std::vector<std::string>& skip,
               RouteMap* map) {
  if (!root.HasGroup("ann")) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("ann"));
  MPR_ASSIGN_OR_RETURN(int64_t count, ReadCount(g));
  (void)count;
  const uint64_t n = static_cast<uint64_t>(frames);
  for (const Channel& ch : map->channels) {
    if (std::find(skip.begin(), skip.end(), ch.name) != skip.end()) continue;
    if (!g.HasGroup(ch.kind)) continue;
    MPR_ASSIGN_OR_RETURN(h5::Group kind, g.OpenGroup(ch.kind));
    if (!kind.HasGroup(ch.modality)) continue;
    MPR_ASSIGN_OR_RETURN(h5::Group a, kind.OpenGroup(ch.modality));
    AnnIndexData d;
    d.channel = ch.name;
    MPR_ASSIGN_OR_RETURN(d.method, a.ReadStringAttribute("method"));
    MPR_ASSIGN_OR_RETURN(d.m, a.ReadInt32Attribute("m"));
    MPR_ASSIGN_OR_RETURN(d.ef_construction, a.ReadInt32Attribute("ef_construction"));
    MPR_ASSIGN_OR_RETURN(d.max_level, a.ReadInt32Attribute("max_level"));
    MPR_ASSIGN_OR_RETURN(d.entry_point, a.ReadInt32Attribute("entry_point"));
    MPR_ASSIGN_OR_RETURN(d.rows_sha256, ReadRowsDigest(a));
    if (!d.rows_sha256.empty() && ch.rows_sha256.empty()) {
      return Status::Corrupt(a.Where("rows_sha256") +
                             ": the graph is bound to rows but its channel carries no digest");
    }
    MPR_RETURN_IF_ERROR(ReadExact(a, "levels", {n}, &d.levels));
    MPR_RETURN_IF_ERROR(ReadExact(a, "offsets", {n + 1}, &d.offsets));
    std::vector<uint64_t> dims;
    MPR_RETURN_IF_ERROR(a.ReadArray("neighbors", &d.neighbors, &dims));
    if (dims.size() != 1) {
      return Status::Corrupt(a.Where("neighbors") + ": shape " + DimsText(dims) +
                             ", expected one dimension");
    }
    MPR_RETURN_IF_ERROR(ValidateAnnIndex(d, ch, static_cast<int64_t>(n)).WithContext(a.Where()));
    map->ann.push_back(std::move(d));
  }
  return Status::Ok();
}

Status ReadProvenance(const h5::Group& root, RouteMap* map) {
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("provenance"));
  MPR_ASSIGN_OR_RETURN(int64_t count, ReadCount(g));
  for (int64_t i = 0; i < count; ++i) {
    MPR_ASSIGN_OR_RETURN(h5::Group e, g.OpenGroup(std::to_string(i)));
    Provenance p;
    MPR_ASSIGN_OR_RETURN(p.tool, e.ReadStringAttribute("tool"));
    MPR_ASSIGN_OR_RETURN(p.tool_version, e.ReadStringAttribute("tool_version"));
    MPR_ASSIGN_OR_RETURN(p.created_utc, e.ReadStringAttribute("created_utc"));
    MPR_ASSIGN_OR_RETURN(p.config, ReadJsonAttribute(e, "config"));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> role, e.ReadStrings("input_role"));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> path,
                         ReadStringsExact(e, "input_path", role.size()));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> sha,
                         ReadStringsExact(e, "input_sha256", role.size()));
    for (size_t k = 0; k < role.size(); ++k) {
      p.inputs.push_back({std::move(role[k]), std::move(path[k]), std::move(sha[k])});
    }
    MPR_ASSIGN_OR_RETURN(p.skipped_frames, e.ReadStrings("skipped_frames"));
    map->provenance.push_back(std::move(p));
  }
  return Status::Ok();
}

Result<RouteMap> DecodeMap(const h5::Group& root, const ReadOptions& options) {
  RouteMap map;
  map.schema_major = kSchemaVersionMajor;
  map.schema_minor = kSchemaVersionMinor;
  MPR_ASSIGN_OR_RETURN(map.image_width, root.ReadInt32Attribute("image_width_px"));
  MPR_ASSIGN_OR_RETURN(map.image_height, root.ReadInt32Attribute("image_height_px"));
  MPR_ASSIGN_OR_RETURN(map.utm_zone, root.ReadInt32Attribute("utm_zone"));
  MPR_ASSIGN_OR_RETURN(std::string hemisphere, root.ReadStringAttribute("utm_hemisphere"));
  if (hemisphere != "north" && hemisphere != "south") {
    return Status::Corrupt(root.Where() + ": utm_hemisphere '" + hemisphere +
                           "' is not 'north' or 'south'");
  }
  map.utm_north = hemisphere == "north";
  if (map.utm_zone < 0 || map.utm_zone > 60) {
    return Status::Corrupt(root.Where() + ": utm_zone " + std::to_string(map.utm_zone) +
                           " is outside 0..60");
  }
  int64_t frame_count = 0;
  {
    MPR_ASSIGN_OR_RETURN(h5::Group frames, root.OpenGroup("frames"));
    MPR_ASSIGN_OR_RETURN(frame_count, ReadCount(frames));
  }
  MPR_RETURN_IF_ERROR(ReadSegments(root, frame_count, &map));
  if (options.load_frames) {
    MPR_RETURN_IF_ERROR(ReadFrames(root, static_cast<uint64_t>(frame_count), options, &map));
  }
  // Vocabulary before channels (BoW word ids are checked against it). Its arrays are loaded
  // with the descriptors, unless a channel subset without any BoW channel was asked for.
  const bool has_vocabulary = root.HasGroup("vocabulary");
  bool need_vocabulary = false;
  {
    // Discover which channels are wanted before deciding on the vocabulary arrays.
    RouteMap probe;
    ReadOptions headers = options;
    headers.load_descriptors = false;
    MPR_RETURN_IF_ERROR(ReadChannels(root, headers, frame_count, &probe, &need_vocabulary));
  }
  if (has_vocabulary) {
    MPR_RETURN_IF_ERROR(ReadVocabularyGroup(
        root,
        (options.load_descriptors && (need_vocabulary || options.channels.empty())) ||
            options.load_vocabulary,
        &map.vocabulary));
  }
  bool unused = false;
  MPR_RETURN_IF_ERROR(ReadChannels(root, options, frame_count, &map, &unused));
  MPR_RETURN_IF_ERROR(ReadNetworks(root, &map));
  // The grid index (but its cell size) and the calibration sample refer to frames: read with
  // them.
  if (options.load_frames) {
    MPR_RETURN_IF_ERROR(ReadGrid(root, frame_count, &map));
  } else {  // the cell size only
    MPR_ASSIGN_OR_RETURN(h5::Group g, root.OpenGroup("grid"));
    MPR_ASSIGN_OR_RETURN(map.grid.cell_size_m, g.ReadDoubleAttribute("cell_size_m"));
    if (!(map.grid.cell_size_m > 0) || !std::isfinite(map.grid.cell_size_m)) {
      return Status::Corrupt(g.Where() + ": cell_size_m = " + std::to_string(map.grid.cell_size_m) +
                             " must be finite and > 0");
    }
  }
  MPR_RETURN_IF_ERROR(ReadMatcher(root, &map));
  if (options.load_frames) MPR_RETURN_IF_ERROR(ReadCalibration(root, frame_count, &map));
  // The graphs are search structures over the descriptor rows: read with them.
  if (options.load_descriptors) {
    MPR_RETURN_IF_ERROR(ReadAnn(root, frame_count, options.skip_ann, &map));
  }
  MPR_RETURN_IF_ERROR(ReadProvenance(root, &map));
  return map;
}

}  // namespace

Status ReadOptions::Validate() const {
  std::set<std::string> seen;
  for (const std::string& name : channels) {
    if (name.empty()) return Status::InvalidArgument("ReadOptions.channels: empty channel name");
    if (!seen.insert(name).second) {
      return Status::InvalidArgument("ReadOptions.channels: '" + name + "' listed twice");
    }
  }
  if (!load_frames && load_descriptors) {
    return Status::InvalidArgument(
        "ReadOptions.load_frames = false needs load_descriptors = false (rows without frames)");
  }
  if (!load_frames && frame_sink) {
    return Status::InvalidArgument("ReadOptions.frame_sink needs load_frames = true");
  }
  return Status::Ok();
}

void SkipHdf5ShutdownAtExit() { h5::DisableShutdownAtExit(); }

namespace {

// Sizes come from the file: one that declares more than this process can hold (a corrupt or
// crafted extent, an old-schema map upgraded on reading) is an error value naming the file,
// never an exception out of the reader.
template <typename Fn>
auto Guarded(const std::string& path, Fn&& fn) -> decltype(fn()) {
  try {
    return fn();
  } catch (const std::bad_alloc&) {
    return Status::Corrupt(path +
                           ": out of memory reading the map (its declared sizes exceed what "
                           "this process can hold)");
  } catch (const std::exception& e) {
    return Status::Internal(path + ": unexpected exception reading the map: " + e.what());
  } catch (...) {
    return Status::Internal(path + ": unexpected exception reading the map");
  }
}

Result<RouteMap> ReadRouteMapUnguarded(const std::string& path, const ReadOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_RETURN_IF_ERROR(VerifyMapFile(path, options.trusted_keys));  // before HDF5 sees it
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(
      internal::OpenedMap opened,
      internal::OpenMapForReading(path, format::kMapFormat, options.verify_checksums));
  return DecodeMap(opened.file.Root(), options);
}

Result<std::vector<ChannelExtent>> ReadChannelExtentsUnguarded(const std::string& path) {
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(internal::OpenedMap opened,
                       internal::OpenMapForReading(path, format::kMapFormat, true));
  const h5::Group root = opened.file.Root();
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.OpenGroup("channels"));
  std::vector<std::pair<int32_t, ChannelExtent>> found;
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> kinds, channels.ChildNames());
  for (const std::string& kind : kinds) {
    MPR_ASSIGN_OR_RETURN(h5::Group kind_group, channels.OpenGroup(kind));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> modalities, kind_group.ChildNames());
    for (const std::string& modality : modalities) {
      MPR_ASSIGN_OR_RETURN(h5::Group g, kind_group.OpenGroup(modality));
      ChannelExtent e;
      e.name = kind + "/" + modality;
      MPR_ASSIGN_OR_RETURN(int32_t index, g.ReadInt32Attribute("index"));
      MPR_ASSIGN_OR_RETURN(e.rows, g.ReadInt64Attribute("rows"));
      if (kind == "bow") {
        MPR_ASSIGN_OR_RETURN(h5::DatasetInfo word, g.DatasetInfoOf("word"));
        if (word.dims.size() != 1) return Status::Corrupt(g.Where("word") + ": must be 1-D");
        e.bow_entries = static_cast<int64_t>(word.dims[0]);
      }
      found.push_back({index, std::move(e)});
    }
  }
  std::sort(found.begin(), found.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<ChannelExtent> out;
  for (auto& f : found) out.push_back(std::move(f.second));
  return out;
}

Result<std::vector<MapFrame>> ReadFrameRowsUnguarded(const std::string& path, int64_t first_row,
                                                     int64_t count, bool verify_checksums) {
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(internal::OpenedMap opened,
                       internal::OpenMapForReading(path, format::kMapFormat, verify_checksums));
  MPR_ASSIGN_OR_RETURN(h5::Group g, opened.file.Root().OpenGroup("frames"));
  MPR_ASSIGN_OR_RETURN(int64_t frames, ReadCount(g));
  if (first_row < 0 || count < 0 || first_row > frames || count > frames - first_row) {
    return Status::InvalidArgument(path + ": frames " + std::to_string(first_row) + " + " +
                                   std::to_string(count) + " are outside its " +
                                   std::to_string(frames) + " frames");
  }
  std::vector<MapFrame> out;
  out.reserve(static_cast<size_t>(count));
  MPR_RETURN_IF_ERROR(ReadFrameRange(g, static_cast<uint64_t>(frames),
                                     static_cast<uint64_t>(first_row), static_cast<uint64_t>(count),
                                     &out));
  return out;
}

Result<std::vector<Channel>> ReadChannelRowsUnguarded(const std::string& path,
                                                      const std::vector<std::string>& channels,
                                                      int64_t first_row, int64_t count,
                                                      bool verify_checksums) {
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(internal::OpenedMap opened,
                       internal::OpenMapForReading(path, format::kMapFormat, verify_checksums));
  const h5::Group root = opened.file.Root();
  MPR_ASSIGN_OR_RETURN(h5::Group frames_group, root.OpenGroup("frames"));
  MPR_ASSIGN_OR_RETURN(int64_t frames, ReadCount(frames_group));
  if (first_row < 0 || count < 0 || first_row > frames || count > frames - first_row) {
    return Status::InvalidArgument(path + ": rows " + std::to_string(first_row) + " + " +
                                   std::to_string(count) + " are outside its " +
                                   std::to_string(frames) + " frames");
  }
  int64_t vocabulary_words = 0;
  if (root.HasGroup("vocabulary")) {
    MPR_ASSIGN_OR_RETURN(h5::Group v, root.OpenGroup("vocabulary"));
    MPR_ASSIGN_OR_RETURN(vocabulary_words, v.ReadInt64Attribute("word_count"));
  }
  MPR_ASSIGN_OR_RETURN(h5::Group channels_group, root.OpenGroup("channels"));
  const uint64_t first = static_cast<uint64_t>(first_row), n = static_cast<uint64_t>(count);
  std::vector<Channel> out;
  for (const std::string& name : channels) {
    if (!channels_group.HasGroup(name)) {
      return Status::NotFound(path + ": no channel '" + name + "' in the map");
    }
    MPR_ASSIGN_OR_RETURN(h5::Group g, channels_group.OpenGroup(name));
    Channel c;
    MPR_RETURN_IF_ERROR(ReadChannel(g, frames, /*load=*/false, vocabulary_words, &c));
    std::vector<uint64_t> dims;
    if (!c.sparse()) {
      if (c.element_type == ElementType::kFloat32) {
        MPR_RETURN_IF_ERROR(g.ReadRows("data", first, n, &c.f32, &dims));
      } else {
        MPR_RETURN_IF_ERROR(g.ReadRows("data", first, n, &c.u8, &dims));
      }
      out.push_back(std::move(c));
      continue;
    }
    MPR_RETURN_IF_ERROR(g.ReadRows("indptr", first, n + 1, &c.bow_indptr, &dims));
    MPR_ASSIGN_OR_RETURN(h5::DatasetInfo word_info, g.DatasetInfoOf("word"));
    const int64_t nnz = word_info.dims.size() == 1 ? static_cast<int64_t>(word_info.dims[0]) : -1;
    const int64_t lo = c.bow_indptr.front(), hi = c.bow_indptr.back();
    if (nnz < 0 || lo < 0 || hi < lo || hi > nnz || (first_row == 0 && lo != 0) ||
        (first_row + count == frames && hi != nnz)) {
      return Status::Corrupt(g.Where("indptr") + ": rows " + std::to_string(first_row) + " + " +
                             std::to_string(count) + " span entries " + std::to_string(lo) +
                             " .. " + std::to_string(hi) + " of " + std::to_string(nnz));
    }
    for (size_t r = 0; r + 1 < c.bow_indptr.size(); ++r) {
      if (c.bow_indptr[r + 1] < c.bow_indptr[r]) {
        return Status::Corrupt(g.Where("indptr") + ": decreases at row " +
                               std::to_string(first + r));
      }
    }
    for (int64_t& p : c.bow_indptr) p -= lo;
    const uint64_t e0 = static_cast<uint64_t>(lo), ne = static_cast<uint64_t>(hi - lo);
    MPR_RETURN_IF_ERROR(g.ReadRows("word", e0, ne, &c.bow_word, &dims));
    MPR_RETURN_IF_ERROR(g.ReadRows("weight", e0, ne, &c.bow_weight, &dims));
    const uint64_t dim = static_cast<uint64_t>(c.dimension);
    const uint64_t word_limit =
        vocabulary_words > 0 ? std::min<uint64_t>(dim, static_cast<uint64_t>(vocabulary_words))
                             : dim;
    for (size_t k = 0; k < c.bow_word.size(); ++k) {
      if (c.bow_word[k] >= word_limit) {
        return Status::Corrupt(g.Where("word") + ": entry " + std::to_string(e0 + k) + " = " +
                               std::to_string(c.bow_word[k]) + " is not below " +
                               std::to_string(word_limit) +
                               " (channel dimension / vocabulary words)");
      }
    }
    out.push_back(std::move(c));
  }
  return out;
}

Result<std::pair<int, int>> ReadMapSchemaVersionUnguarded(const std::string& path) {
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(h5::File file, h5::File::Open(path, h5::File::Mode::kReadOnly));
  h5::Group root = file.Root();
  MPR_ASSIGN_OR_RETURN(std::string format_name, root.ReadStringAttribute("format"));
  if (format_name != format::kMapFormat) {
    return Status::Corrupt(path + ": root attribute 'format' is '" + format_name + "', expected '" +
                           format::kMapFormat + "'");
  }
  MPR_ASSIGN_OR_RETURN(int major, root.ReadInt32Attribute("schema_version_major"));
  MPR_ASSIGN_OR_RETURN(int minor, root.ReadInt32Attribute("schema_version_minor"));
  return std::make_pair(major, minor);
}

Result<VocabularyData> ReadVocabularyFileUnguarded(const std::string& path) {
  h5::Lock lock;
  MPR_ASSIGN_OR_RETURN(internal::OpenedMap opened,
                       internal::OpenMapForReading(path, format::kVocabularyFormat, true));
  VocabularyData v;
  MPR_RETURN_IF_ERROR(ReadVocabularyGroup(opened.file.Root(), true, &v));
  MPR_RETURN_IF_ERROR(ValidateVocabulary(v).WithContext(path));
  return v;
}

}  // namespace

Result<RouteMap> ReadRouteMap(const std::string& path, const ReadOptions& options) {
  return Guarded(path, [&] { return ReadRouteMapUnguarded(path, options); });
}

Result<std::vector<ChannelExtent>> ReadChannelExtents(const std::string& path) {
  return Guarded(path, [&] { return ReadChannelExtentsUnguarded(path); });
}

Result<DerivedParts> ReadDerivedParts(const std::string& path) {
  return Guarded(path, [&]() -> Result<DerivedParts> {
    h5::Lock lock;
    MPR_ASSIGN_OR_RETURN(internal::OpenedMap opened,
                         internal::OpenMapForReading(path, format::kMapFormat, true));
    const h5::Group root = opened.file.Root();
    DerivedParts parts;
    parts.calibration = root.HasGroup("calibration");
    if (root.HasGroup("ann")) {
      MPR_ASSIGN_OR_RETURN(h5::Group ann, root.OpenGroup("ann"));
      MPR_ASSIGN_OR_RETURN(std::vector<std::string> kinds, ann.ChildNames());
      for (const std::string& kind : kinds) {
        if (!ann.HasGroup(kind)) continue;  // A dataset is no graph.
        MPR_ASSIGN_OR_RETURN(h5::Group kind_group, ann.OpenGroup(kind));
        MPR_ASSIGN_OR_RETURN(std::vector<std::string> modalities, kind_group.ChildNames());
        for (const std::string& modality : modalities) {
          if (kind_group.HasGroup(modality)) parts.ann_channels.push_back(kind + "/" + modality);
        }
      }
    }
    return parts;
  });
}

Result<std::vector<MapFrame>> ReadFrameRows(const std::string& path, int64_t first_row,
                                            int64_t count, bool verify_checksums) {
  return Guarded(path,
                 [&] { return ReadFrameRowsUnguarded(path, first_row, count, verify_checksums); });
}

Result<std::pair<int, int>> ReadMapSchemaVersion(const std::string& path) {
  return Guarded(path, [&] { return ReadMapSchemaVersionUnguarded(path); });
}

Result<VocabularyData> ReadVocabularyFile(const std::string& path) {
  return Guarded(path, [&] { return ReadVocabularyFileUnguarded(path); });
}

Result<std::vector<Channel>> ReadChannelRows(const std::string& path,
                                             const std::vector<std::string>& channels,
                                             int64_t first_row, int64_t count,
                                             bool verify_checksums) {
  return Guarded(path, [&] {
    return ReadChannelRowsUnguarded(path, channels, first_row, count, verify_checksums);
  });
}

}  // namespace mpr::map
