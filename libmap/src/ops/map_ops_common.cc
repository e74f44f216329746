// Helpers shared by merge and trim, and the command-line value parsers of map_ops.h.
#include "map_ops_internal.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <map>
#include <set>
#include <utility>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/ops/map_ops.h"

#ifndef MPR_VERSION
#define MPR_VERSION "unknown"
#endif

namespace mpr::map {
namespace internal {

using nlohmann::json;

int64_t SegmentOrigin::SourceIndex(int64_t k) const {
  if (k < 0 || k >= frame_count) return -1;
  if (dense()) return first_frame + k;
  if (k == 0) return first_frame;
  if (k == frame_count - 1) return last_frame;
  return -1;
}

bool SegmentOrigin::ContinuedBy(const SegmentOrigin& next) const {
  return !space.empty() && space == next.space && source == next.source && name == next.name &&
         last_frame >= 0 && next.first_frame >= 0 && next.first_frame == last_frame + 1;
}

namespace {

int64_t JsonIndex(const json& j, const char* key) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number_integer()) return -1;
  const int64_t v = it->get<int64_t>();
  return v < 0 ? -1 : v;
}

std::string JsonString(const json& j, const char* key) {
  auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

std::vector<SegmentOrigin> UnknownOrigins(const RouteMap& map) {
  std::vector<SegmentOrigin> out;
  for (const Segment& seg : map.segments) {
    SegmentOrigin o;
    o.source = seg.source;
    o.name = seg.name;
    o.frame_count = seg.frame_count;
    out.push_back(std::move(o));
  }
  return out;
}

// Parses a recorded origins array; empty if it does not describe `map`'s segments.
std::vector<SegmentOrigin> OriginsFromJson(const json& j, const RouteMap& map) {
  std::vector<SegmentOrigin> out;
  if (!j.is_array() || j.size() != map.segments.size()) return {};
  for (size_t s = 0; s < j.size(); ++s) {
    const json& e = j[s];
    if (!e.is_object()) return {};
    const Segment& seg = map.segments[s];
    SegmentOrigin o;
    o.source = JsonString(e, "source");
    o.name = JsonString(e, "name");
    o.space = JsonString(e, "space");
    o.frame_count = JsonIndex(e, "frame_count");
    o.first_frame = JsonIndex(e, "first_frame");
    o.last_frame = JsonIndex(e, "last_frame");
    if (o.source != seg.source || o.name != seg.name || o.frame_count != seg.frame_count) {
      return {};
    }
    // An inconsistent record (span shorter than the frames it holds) is not trusted.
    if (o.first_frame >= 0 && o.last_frame >= 0 &&
        o.last_frame - o.first_frame + 1 < o.frame_count) {
      o.first_frame = o.last_frame = -1;
    }
    out.push_back(std::move(o));
  }
  return out;
}

// Origins of a map made by mapbuild from its provenance.config["shard"] record (map_builder.h:
// {"index", "count", "first_frame", "end_frame", "total_frames"} over the concatenated frames
// of config["traversals"]); empty if `entry` is no such record or does not fit the map.
std::vector<SegmentOrigin> OriginsFromBuild(const Provenance& entry, const RouteMap& map) {
  if (!entry.config.is_object()) return {};
  auto shard = entry.config.find("shard");
  if (shard == entry.config.end() || !shard->is_object()) return {};
  const int64_t first = JsonIndex(*shard, "first_frame");
  const int64_t end = JsonIndex(*shard, "end_frame");
  const int64_t total = JsonIndex(*shard, "total_frames");
  if (first < 0 || end <= first || total < end) return {};
  const int64_t skipped = static_cast<int64_t>(entry.skipped_frames.size());
  // The segments cover the frames (a map read with or without its frames).
  int64_t frames = 0;
  for (const Segment& seg : map.segments) frames += seg.frame_count;
  if (frames + skipped != end - first) return {};
  auto traversals = entry.config.find("traversals");
  const std::string listed = traversals == entry.config.end() ? "" : traversals->dump();
  const std::string space =
      "mapbuild:" + Sha256Hex(listed.data(), listed.size()) + ":" + std::to_string(total);
  std::vector<SegmentOrigin> out = UnknownOrigins(map);
  for (size_t s = 0; s < out.size(); ++s) {
    SegmentOrigin& o = out[s];
    o.space = space;
    if (skipped == 0) {  // map frame i is global frame first + i
      o.first_frame = first + map.segments[s].first_frame;
      o.last_frame = o.first_frame + o.frame_count - 1;
    }
  }
  // With skipped frames only the shard's ends are known; a build does not split segments at
  // skipped frames, so joining shards there matches one build.
  if (!out.empty()) {
    out.front().first_frame = first;
    out.back().last_frame = end - 1;
  }
  return out;
}

}  // namespace

std::vector<SegmentOrigin> FindSegmentOrigins(const RouteMap& map) {
  for (auto it = map.provenance.rbegin(); it != map.provenance.rend(); ++it) {
    if (it->config.is_object()) {
      auto o = it->config.find("segment_origins");
      if (o != it->config.end()) {
        std::vector<SegmentOrigin> found = OriginsFromJson(*o, map);
        if (!found.empty()) return found;
      }
    }
    std::vector<SegmentOrigin> built = OriginsFromBuild(*it, map);
    if (!built.empty()) return built;
  }
  return UnknownOrigins(map);
}

json OriginsToJson(const std::vector<SegmentOrigin>& origins) {
  json a = json::array();
  for (const SegmentOrigin& o : origins) {
    a.push_back({{"source", o.source},
                 {"name", o.name},
                 {"space", o.space},
                 {"frame_count", o.frame_count},
                 {"first_frame", o.first_frame},
                 {"last_frame", o.last_frame}});
  }
  return a;
}

Provenance MakeProvenance(const std::string& tool, json config,
                          std::vector<ProvenanceInput> inputs) {
  Provenance p;
  p.tool = tool;
  p.tool_version = MPR_VERSION;
  p.created_utc = UtcNowIso8601();
  p.config = std::move(config);
  p.inputs = std::move(inputs);
  return p;
}

Status RebuildGrid(double cell_size_m, RouteMap* map) {
  std::vector<double> e(map->frames.size()), n(map->frames.size());
  for (size_t i = 0; i < map->frames.size(); ++i) {
    const MapFrame& f = map->frames[i];
    const bool fix = f.gnss_valid();
    e[i] = fix ? f.easting_m : kNaN;
    n[i] = fix ? f.northing_m : kNaN;
  }
  Result<GridIndex> grid = GridIndex::Build(e, n, cell_size_m);
  if (!grid.ok()) return grid.status().WithContext("rebuilding the grid index");
  map->grid = std::move(grid).value();
  return Status::Ok();
}

const char* ElementTypeName(ElementType type) {
  return type == ElementType::kFloat32 ? "float32" : "uint8";
}

std::string DescribeJsonDifference(const json& a, const json& b, const std::string& prefix) {
  if (a == b) return "";
  if (a.is_object() && b.is_object()) {
    std::set<std::string> keys;
    for (auto it = a.begin(); it != a.end(); ++it) keys.insert(it.key());
    for (auto it = b.begin(); it != b.end(); ++it) keys.insert(it.key());
    for (const std::string& k : keys) {
      const std::string path = prefix + "." + k;
      const bool in_a = a.contains(k), in_b = b.contains(k);
      if (in_a && !in_b) return path + ": " + a[k].dump() + " vs (absent)";
      if (!in_a && in_b) return path + ": (absent) vs " + b[k].dump();
      std::string d = DescribeJsonDifference(a[k], b[k], path);
      if (!d.empty()) return d;
    }
  }
  if (a.is_array() && b.is_array() && a.size() == b.size()) {
    for (size_t i = 0; i < a.size(); ++i) {
      std::string d = DescribeJsonDifference(a[i], b[i], prefix + "[" + std::to_string(i) + "]");
      if (!d.empty()) return d;
    }
  }
  std::string da = a.dump(), db = b.dump();
  constexpr size_t kMax = 120;
  if (da.size() > kMax) da = da.substr(0, kMax) + "...";
  if (db.size() > kMax) db = db.substr(0, kMax) + "...";
  return prefix + ": " + da + " vs " + db;
}

Channel CopyChannelHeader(const Channel& src) { return src.HeaderOnly(); }

bool SameRows(const Channel& a, const Channel& b) {
  return a.metric == b.metric && a.element_type == b.element_type && a.dimension == b.dimension &&
         a.quantization == b.quantization && a.quant_offset == b.quant_offset &&
         a.quant_scale == b.quant_scale && a.f32 == b.f32 && a.u8 == b.u8 &&
         a.bow_indptr == b.bow_indptr && a.bow_word == b.bow_word && a.bow_weight == b.bow_weight;
}

void AppendChannelRows(const Channel& src, int64_t begin, int64_t end, Channel* dst) {
  if (end <= begin) return;
  if (src.sparse()) {
    const int64_t lo = src.bow_indptr[begin], hi = src.bow_indptr[end];
    const int64_t base = dst->bow_indptr.back() - lo;
    for (int64_t r = begin + 1; r <= end; ++r) dst->bow_indptr.push_back(src.bow_indptr[r] + base);
    dst->bow_word.insert(dst->bow_word.end(), src.bow_word.begin() + lo, src.bow_word.begin() + hi);
    dst->bow_weight.insert(dst->bow_weight.end(), src.bow_weight.begin() + lo,
                           src.bow_weight.begin() + hi);
  } else if (src.element_type == ElementType::kFloat32) {
    dst->f32.insert(dst->f32.end(), src.f32.begin() + begin * src.dimension,
                    src.f32.begin() + end * src.dimension);
  } else {
    const int64_t row = RowBytes(src);  // Hamming bytes or packed codes.
    dst->u8.insert(dst->u8.end(), src.u8.begin() + begin * row, src.u8.begin() + end * row);
  }
}

namespace {
void CollectStrings(const nlohmann::json& j, std::set<std::string>* out) {
  if (j.is_string()) {
    out->insert(j.get<std::string>());
  } else if (j.is_array() || j.is_object()) {
    for (const auto& v : j) CollectStrings(v, out);
  }
}
}  // namespace

void KeepReferencedNetworks(const std::vector<const RouteMap*>& sources, RouteMap* out) {
  std::set<std::string> mentioned;
  for (const Channel& c : out->channels) CollectStrings(c.params, &mentioned);
  std::map<std::string, const EmbeddedNetwork*> kept;
  for (const RouteMap* m : sources) {
    for (const EmbeddedNetwork& n : m->networks) {
      if (mentioned.count(n.sha256) && !kept.count(n.sha256)) kept[n.sha256] = &n;
    }
  }
  std::vector<EmbeddedNetwork> networks;
  for (const auto& [sha, n] : kept) networks.push_back(*n);
  out->networks = std::move(networks);
}

void PruneMatcherWeights(RouteMap* map) {
  for (auto it = map->matcher.weights.begin(); it != map->matcher.weights.end();) {
    if (map->FindChannel(it->first) == nullptr) {
      it = map->matcher.weights.erase(it);
    } else {
      ++it;
    }
  }
}

}  // namespace internal

// ------------------------------------------------------------------------------------------
// Command-line value parsers

namespace {

std::string Strip(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

bool ParseInt64(const std::string& s, int64_t* out) {
  if (s.empty()) return false;
  const char* first = s.data();
  const char* last = s.data() + s.size();
  if (*first == '+') ++first;
  auto [ptr, ec] = std::from_chars(first, last, *out);
  return ec == std::errc() && ptr == last;
}

bool ParseDouble(const std::string& s, double* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  *out = StrtodC(s.c_str(), &end);
  return errno == 0 && end == s.c_str() + s.size() && std::isfinite(*out);
}

// Splits "A:B" into its two (stripped) sides; false unless exactly one ':'.
bool SplitRange(const std::string& text, std::string* a, std::string* b) {
  const size_t colon = text.find(':');
  if (colon == std::string::npos || text.find(':', colon + 1) != std::string::npos) return false;
  *a = Strip(text.substr(0, colon));
  *b = Strip(text.substr(colon + 1));
  return true;
}

}  // namespace

Result<FrameRange> ParseFrameRange(const std::string& text) {
  const std::string expect =
      "frame range '" + text + "': expected A:B, A: or :B with frame indices 0 <= A <= B";
  std::string a, b;
  if (!SplitRange(text, &a, &b)) return Status::InvalidArgument(expect);
  FrameRange r;
  int64_t v = 0;
  if (!a.empty()) {
    if (!ParseInt64(a, &v) || v < 0) return Status::InvalidArgument(expect + " ('" + a + "')");
    r.begin = v;
  }
  if (!b.empty()) {
    if (!ParseInt64(b, &v) || v < 0) return Status::InvalidArgument(expect + " ('" + b + "')");
    r.end = v;
  }
  if (r.begin && r.end && *r.begin > *r.end) {
    return Status::InvalidArgument(expect + " (A > B)");
  }
  return r;
}

Result<TimeRange> ParseTimeRange(const std::string& text) {
  const std::string expect =
      "time range '" + text + "': expected A:B, A: or :B with times in seconds, A <= B";
  std::string a, b;
  if (!SplitRange(text, &a, &b)) return Status::InvalidArgument(expect);
  TimeRange r;
  double v = 0;
  if (!a.empty()) {
    if (!ParseDouble(a, &v)) return Status::InvalidArgument(expect + " ('" + a + "')");
    r.begin_s = v;
  }
  if (!b.empty()) {
    if (!ParseDouble(b, &v)) return Status::InvalidArgument(expect + " ('" + b + "')");
    r.end_s = v;
  }
  if (r.begin_s && r.end_s && *r.begin_s > *r.end_s) {
    return Status::InvalidArgument(expect + " (A > B)");
  }
  return r;
}

Result<GeoBox> ParseGeoBox(const std::string& text) {
  const std::string expect = "bounding box '" + text + "': expected LAT0,LON0,LAT1,LON1 in degrees";
  std::vector<double> v;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    const std::string part =
        Strip(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    double d = 0;
    if (!ParseDouble(part, &d)) return Status::InvalidArgument(expect + " ('" + part + "')");
    v.push_back(d);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  if (v.size() != 4) {
    return Status::InvalidArgument(expect + " (got " + std::to_string(v.size()) + " numbers)");
  }
  GeoBox box;
  box.min_lat_deg = std::min(v[0], v[2]);
  box.max_lat_deg = std::max(v[0], v[2]);
  box.min_lon_deg = std::min(v[1], v[3]);
  box.max_lon_deg = std::max(v[1], v[3]);
  Status st = box.Validate();
  if (!st.ok()) return Status::InvalidArgument("bounding box '" + text + "': " + st.message());
  return box;
}

Result<std::vector<std::string>> ParseNameList(const std::string& text) {
  std::vector<std::string> out;
  std::set<std::string> seen;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    const std::string part =
        Strip(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (part.empty()) {
      return Status::InvalidArgument("name list '" + text +
                                     "': expected comma-separated non-empty names");
    }
    if (!seen.insert(part).second) {
      return Status::InvalidArgument("name list '" + text + "': '" + part + "' appears twice");
    }
    out.push_back(part);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace mpr::map
