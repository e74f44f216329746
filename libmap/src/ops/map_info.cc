// Map summaries (mapinfo) and GeoJSON export.
#include "mpr/map/ops/map_info.h"

#include "mpr/map/ops/map_ops.h"
#include "mpr/map/sign/map_signature.h"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <locale>
#include <sstream>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::map {
namespace {

std::string Bytes(int64_t b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(b);
  int u = 0;
  while (v >= 1024 && u < 4) {
    v /= 1024;
    ++u;
  }
  return u == 0 ? std::to_string(b) + " B" : FixedNum(v, 1) + " " + units[u];
}

nlohmann::json ProvenanceJson(const Provenance& p) {
  nlohmann::json inputs = nlohmann::json::array();
  for (const ProvenanceInput& in : p.inputs) {
    inputs.push_back({{"role", in.role}, {"path", in.path}, {"sha256", in.sha256}});
  }
  return {{"tool", p.tool},
          {"tool_version", p.tool_version},
          {"created_utc", p.created_utc},
          {"config", p.config},
          {"inputs", inputs},
          {"skipped_frames", p.skipped_frames}};
}

}  // namespace

MapSummary SummarizeMap(const RouteMap& map) {
  MapSummary s;
  s.schema_major = map.schema_major;
  s.schema_minor = map.schema_minor;
  s.image_width = map.image_width;
  s.image_height = map.image_height;
  s.frames = static_cast<int64_t>(map.frames.size());
  s.utm_zone = map.utm_zone;
  s.utm_north = map.utm_north;
  s.segments = map.segments;
  for (const MapFrame& f : map.frames) {
    if (!f.gnss_valid()) continue;
    ++s.frames_with_fix;
    if (!s.has_bbox) {
      s.has_bbox = true;
      s.min_lat_deg = s.max_lat_deg = f.fix.lat_deg;
      s.min_lon_deg = s.max_lon_deg = f.fix.lon_deg;
    } else {
      s.min_lat_deg = std::min(s.min_lat_deg, f.fix.lat_deg);
      s.max_lat_deg = std::max(s.max_lat_deg, f.fix.lat_deg);
      s.min_lon_deg = std::min(s.min_lon_deg, f.fix.lon_deg);
      s.max_lon_deg = std::max(s.max_lon_deg, f.fix.lon_deg);
    }
  }
  // Route length: consecutive fixes within each segment, in the map's UTM plane.
  for (const Segment& seg : map.segments) {
    const MapFrame* prev = nullptr;
    for (int64_t i = seg.first_frame;
         i < seg.first_frame + seg.frame_count && i < static_cast<int64_t>(map.frames.size());
         ++i) {
      const MapFrame& f = map.frames[i];
      if (!f.gnss_valid() || !std::isfinite(f.easting_m) || !std::isfinite(f.northing_m)) continue;
      if (prev != nullptr) {
        s.route_length_m +=
            std::hypot(f.easting_m - prev->easting_m, f.northing_m - prev->northing_m);
      }
      prev = &f;
    }
  }
  for (const Channel& c : map.channels) {
    ChannelSummary cs;
    cs.name = c.name;
    cs.kind = c.kind;
    cs.modality = c.modality;
    cs.metric = c.metric;
    cs.element_type = c.element_type == ElementType::kFloat32 ? "float32" : "uint8";
    cs.storage = StorageName(c);
    cs.dimension = c.dimension;
    cs.rows = c.num_rows();
    cs.params = c.params;
    if (c.sparse()) {
      cs.nonzeros = static_cast<int64_t>(c.bow_word.size());
      cs.bytes = static_cast<int64_t>(c.bow_indptr.size() * sizeof(int64_t) +
                                      c.bow_word.size() * sizeof(uint32_t) +
                                      c.bow_weight.size() * sizeof(float));
    } else {
      cs.nonzeros = cs.rows * c.dimension;
      cs.bytes =
          static_cast<int64_t>(c.f32.size() * sizeof(float) + c.u8.size() +
                               (c.quant_offset.size() + c.quant_scale.size()) * sizeof(float));
    }
    cs.bytes_per_frame = cs.rows > 0 ? static_cast<double>(cs.bytes) / cs.rows : 0.0;
    s.channels.push_back(std::move(cs));
  }
  s.vocabulary_fingerprint = map.vocabulary.fingerprint;
  s.vocabulary_words = map.vocabulary.num_words();
  s.vocabulary_nodes = map.vocabulary.num_nodes();
  s.vocabulary_branching = map.vocabulary.branching;
  s.vocabulary_depth = map.vocabulary.depth;
  s.calibration_pseudo_queries = static_cast<int64_t>(map.calibration.frame.size());
  s.calibration_channels = static_cast<int64_t>(map.calibration.channels.size());
  s.calibration_walk_length = map.calibration.walk_length;
  s.calibration_exclusion = map.calibration.exclusion;
  s.calibration_same_place_radius_m = map.calibration.same_place_radius_m.value_or(kNaN);
  {
    int32_t last = -1;  // Frames are stored segment by segment.
    for (const MapFrame& f : map.frames) {
      if (f.gnss_valid() && f.segment != last) {
        ++s.positioned_segments;
        last = f.segment;
      }
    }
    std::vector<double> e, n;
    std::vector<int32_t> seg;
    e.reserve(map.frames.size());
    n.reserve(map.frames.size());
    seg.reserve(map.frames.size());
    for (const MapFrame& f : map.frames) {
      e.push_back(f.easting_m);
      n.push_back(f.northing_m);
      seg.push_back(f.segment);
    }
    const double radius =
        map.calibration.empty() ? kSamePlaceRadiusM : SampleRevisitRadiusM(map.calibration);
    s.revisited_frames = FindSegmentRevisits(e, n, seg, radius).num_revisited_frames();
    s.calibration_same_place_loops = map.calibration.same_place_loops;
    s.calibration_current =
        CalibrationIsCurrent(map.calibration, s.positioned_segments, s.revisited_frames > 0);
  }
  {
    const CalibrationData& c = map.calibration;
    const int64_t n_q = map.matcher.n_q;
    // The matcher's rule (libmatch MaxWindow): the sample serves windows up to exclusion -
    // rival radius and the walk length; for a longer stored n_q it draws its own.
    s.calibration_serves_n_q = n_q >= 1 &&
                               n_q <= c.exclusion_radius_frames - c.rival_radius_frames &&
                               n_q <= c.walk_length;
    int64_t run = 0;  // Consecutive pseudo-queries with a candidate, in the current walk.
    for (size_t k = 0; k < c.frame.size(); ++k) {
      bool has = false;
      for (const CalibrationChannelData& ch : c.channels) {
        // A channel stored at weight 0 is not searched: its matches cast no vote.
        const auto w = map.matcher.weights.find(ch.channel);
        if (w != map.matcher.weights.end() && !(w->second > 0)) continue;
        has = has || (k < ch.best.size() && ch.best[k] >= 0);
      }
      if (k < c.walk_start.size() && c.walk_start[k]) run = 0;
      run = has ? run + 1 : 0;
      s.calibration_with_candidates += has;
      s.calibration_full_windows += s.calibration_serves_n_q && run >= n_q;
    }
    s.calibration_max_confidence =
        static_cast<double>(s.calibration_full_windows) / (s.calibration_full_windows + 1);
  }
  for (const AnnIndexData& a : map.ann) {
    s.ann.push_back({a.channel, a.method, a.m, a.ef_construction, a.max_level + 1,
                     static_cast<int64_t>(a.levels.size() * sizeof(int32_t) +
                                          a.offsets.size() * sizeof(int64_t) +
                                          a.neighbors.size() * sizeof(int32_t)),
                     !a.rows_sha256.empty()});
  }
  for (const EmbeddedNetwork& n : map.networks) {
    s.networks.push_back({n.sha256, n.file_name, static_cast<int64_t>(n.bytes.size())});
  }
  s.matcher = map.matcher;
  s.grid_cell_size_m = map.grid.cell_size_m;
  s.grid_cells = static_cast<int64_t>(map.grid.num_cells());
  s.provenance = map.provenance;
  for (const MapFrame& f : map.frames) {
    s.frames_with_source_names +=
        !f.color_source.empty() || !f.depth_source.empty() || !f.infrared_source.empty();
    s.absolute_source_paths +=
        IsAbsoluteSourcePath(f.color_source) + IsAbsoluteSourcePath(f.depth_source) +
        IsAbsoluteSourcePath(f.infrared_source) + (FrameIdPathStart(f.id) != std::string::npos);
  }
  for (const Segment& seg : map.segments) {
    s.absolute_source_paths += IsAbsoluteSourcePath(seg.source);
  }
  for (const Provenance& p : map.provenance) {
    for (const ProvenanceInput& in : p.inputs) {
      s.absolute_source_paths += IsAbsoluteSourcePath(in.path);
    }
  }
  return s;
}

namespace {

Result<MapSummary> SummarizeReadMap(const RouteMap& map, const std::string& path) {
  MapSummary s = SummarizeMap(map);
  s.path = path;
  struct stat st;
  if (stat(path.c_str(), &st) == 0) s.file_size_bytes = static_cast<int64_t>(st.st_size);
  // The version the file was written with (an older one was upgraded while reading).
  MPR_ASSIGN_OR_RETURN(auto version, ReadMapSchemaVersion(path));
  s.schema_major = version.first;
  s.schema_minor = version.second;
  auto sig = ReadMapSignature(path);
  if (!sig.ok()) {
    s.signature_present = true;
    s.signature_error = sig.status().message();
  } else if (sig->has_value()) {
    s.signature_present = true;
    s.signature_key_id = (*sig)->key_id;
    TrustedKeys own;
    own.keys.push_back((*sig)->public_key);
    const Status v = VerifyMapFile(path, own);
    s.signature_valid = v.ok();
    s.signature_error = v.ok() ? "" : v.message();
  }
  return s;
}

}  // namespace

Result<MapSummary> SummarizeMapFile(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(RouteMap map, ReadRouteMap(path));
  return SummarizeReadMap(map, path);
}

Status MapInfoOptions::Validate() const {
  if (map_path.empty()) return Status::InvalidArgument("map_path: no map file given");
  if (!geojson_path.empty() && SameFile(geojson_path, map_path)) {
    return Status::InvalidArgument("geojson_path: " + geojson_path + " is the map file itself");
  }
  return Status::Ok();
}

Result<MapInfoResult> RunMapInfo(const MapInfoOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_ASSIGN_OR_RETURN(RouteMap map, ReadRouteMap(options.map_path));
  MapInfoResult result;
  MPR_ASSIGN_OR_RETURN(result.summary, SummarizeReadMap(map, options.map_path));
  if (options.validate) {
    result.validated = true;
    result.validation = ValidateRouteMap(map).WithContext(options.map_path);
    if (result.validation.ok()) {
      result.validation = CheckRowDigests(map).WithContext(options.map_path);
    }
    if (result.validation.ok() && result.summary.signature_present &&
        !result.summary.signature_valid) {
      result.validation = Status::Corrupt("signature: " + result.summary.signature_error);
    }
  }
  if (!options.geojson_path.empty() && result.validation.ok()) {
    MPR_RETURN_IF_ERROR(WriteRouteGeoJson(map, options.geojson_path));
    result.geojson_written = true;
  }
  return result;
}

nlohmann::json MapSummary::ToJson() const {
  nlohmann::json j;
  j["path"] = path;
  j["file_size_bytes"] = file_size_bytes;
  j["schema_version"] = {{"major", schema_major}, {"minor", schema_minor}};
  j["image_size"] = {{"width", image_width}, {"height", image_height}};
  j["frames"] = frames;
  j["frames_with_fix"] = frames_with_fix;
  j["route_length_m"] = route_length_m;
  if (has_bbox) {
    j["bbox"] = {{"min_lat_deg", min_lat_deg},
                 {"max_lat_deg", max_lat_deg},
                 {"min_lon_deg", min_lon_deg},
                 {"max_lon_deg", max_lon_deg}};
  } else {
    j["bbox"] = nullptr;
  }
  j["utm"] = {{"zone", utm_zone}, {"north", utm_north}};
  nlohmann::json segs = nlohmann::json::array();
  for (const Segment& seg : segments) {
    segs.push_back({{"name", seg.name},
                    {"first_frame", seg.first_frame},
                    {"frame_count", seg.frame_count},
                    {"source", seg.source}});
  }
  j["segments"] = segs;
  j["revisited_frames"] = revisited_frames;
  nlohmann::json chans = nlohmann::json::array();
  for (const ChannelSummary& c : channels) {
    chans.push_back({{"name", c.name},
                     {"kind", c.kind},
                     {"modality", c.modality},
                     {"metric", c.metric},
                     {"element_type", c.element_type},
                     {"storage", c.storage},
                     {"dimension", c.dimension},
                     {"rows", c.rows},
                     {"nonzeros", c.nonzeros},
                     {"bytes", c.bytes},
                     {"bytes_per_frame", c.bytes_per_frame},
                     {"params", c.params}});
  }
  j["channels"] = chans;
  if (vocabulary_nodes > 0) {
    j["vocabulary"] = {{"fingerprint", vocabulary_fingerprint},
                       {"words", vocabulary_words},
                       {"nodes", vocabulary_nodes},
                       {"branching", vocabulary_branching},
                       {"depth", vocabulary_depth}};
  } else {
    j["vocabulary"] = nullptr;
  }
  if (calibration_pseudo_queries > 0) {
    j["calibration"] = {{"pseudo_queries", calibration_pseudo_queries},
                        {"channels", calibration_channels},
                        {"walk_length", calibration_walk_length},
                        {"exclusion", calibration_exclusion},
                        {"current", calibration_current},
                        {"same_place_radius_m", NumOrNull(calibration_same_place_radius_m)},
                        {"same_place_loops", calibration_same_place_loops},
                        {"with_candidates", calibration_with_candidates},
                        {"serves_stored_n_q", calibration_serves_n_q},
                        {"full_windows", calibration_full_windows},
                        {"max_confidence", calibration_max_confidence}};
  } else {
    j["calibration"] = nullptr;
  }
  j["ann"] = nlohmann::json::array();
  for (const Ann& a : ann) {
    j["ann"].push_back({{"channel", a.channel},
                        {"method", a.method},
                        {"m", a.m},
                        {"ef_construction", a.ef_construction},
                        {"layers", a.layers},
                        {"bytes", a.bytes},
                        {"bound_to_rows", a.bound}});
  }
  j["networks"] = nlohmann::json::array();
  for (const Network& n : networks) {
    j["networks"].push_back({{"sha256", n.sha256}, {"file_name", n.file_name}, {"bytes", n.bytes}});
  }
  nlohmann::json weights = nlohmann::json::object();
  for (const auto& [name, w] : matcher.weights) weights[name] = w;
  j["matcher"] = {{"weights", weights},
                  {"n_q", matcher.n_q},
                  {"v_min", matcher.v_min},
                  {"v_max", matcher.v_max},
                  {"threshold", matcher.threshold},
                  {"gnss_radius_m", matcher.gnss_radius_m}};
  if (matcher.confidence_threshold) {
    j["matcher"]["confidence_threshold"] = *matcher.confidence_threshold;
  }
  if (matcher.decision_revision) j["matcher"]["decision_revision"] = *matcher.decision_revision;
  j["grid"] = {{"cell_size_m", grid_cell_size_m}, {"cells", grid_cells}};
  nlohmann::json prov = nlohmann::json::array();
  for (const Provenance& p : provenance) prov.push_back(ProvenanceJson(p));
  j["provenance"] = prov;
  j["sources"] = {{"frames_with_names", frames_with_source_names},
                  {"absolute_paths", absolute_source_paths}};
  j["signature"] = signature_present ? nlohmann::json{{"key_id", signature_key_id},
                                                      {"valid", signature_valid},
                                                      {"error", signature_error}}
                                     : nlohmann::json(nullptr);
  return j;
}

std::string MapSummary::ToText() const {
  std::ostringstream o;
  o.imbue(std::locale::classic());  // No digit grouping from an app's global locale.
  if (!path.empty()) o << "map:            " << path << "\n";
  if (file_size_bytes >= 0) {
    o << "file size:      " << Bytes(file_size_bytes) << " (" << file_size_bytes << " bytes)\n";
  }
  o << "schema version: " << schema_major << "." << schema_minor << "\n";
  o << "image size:     " << image_width << "x" << image_height << " px\n";
  o << "frames:         " << frames << " (" << frames_with_fix << " with a GNSS fix)\n";
  o << "route length:   " << FixedNum(route_length_m, 1) << " m\n";
  if (has_bbox) {
    o << "bounding box:   lat " << FixedNum(min_lat_deg, 7) << " .. " << FixedNum(max_lat_deg, 7)
      << ", lon " << FixedNum(min_lon_deg, 7) << " .. " << FixedNum(max_lon_deg, 7) << " deg\n";
    o << "UTM zone:       " << utm_zone << (utm_north ? "N" : "S") << "\n";
  } else {
    o << "bounding box:   none (no GNSS fixes)\n";
    o << "UTM zone:       none\n";
  }
  o << "segments:       " << segments.size() << "\n";
  if (revisited_frames > 0) {
    o << "revisits:       " << revisited_frames
      << " frames whose place their own segment shows again (a loop or an out-and-back walk, "
         "by GNSS position: one place to the calibrated decision)\n";
  }
  for (size_t i = 0; i < segments.size(); ++i) {
    const Segment& s = segments[i];
    o << "  [" << i << "] " << s.name << ": frames " << s.first_frame << ".."
      << (s.first_frame + s.frame_count - 1) << " (" << s.frame_count << ")";
    if (!s.source.empty()) o << ", from " << s.source;
    o << "\n";
  }
  o << "channels:       " << channels.size() << "\n";
  for (const ChannelSummary& c : channels) {
    o << "  " << c.name << ": " << c.metric << ", " << c.element_type << " x " << c.dimension;
    if (c.kind == "bow") o << " words, " << c.nonzeros << " entries";
    if (c.storage == "q8" || c.storage == "q4") o << ", storage " << c.storage;
    o << ", " << c.rows << " rows, " << Bytes(c.bytes);
    if (c.rows > 0) o << " (" << FixedNum(c.bytes_per_frame, 1) << " bytes/frame)";
    o << "\n";
  }
  if (vocabulary_nodes > 0) {
    o << "vocabulary:     " << vocabulary_words << " words, " << vocabulary_nodes
      << " nodes (k=" << vocabulary_branching << ", L=" << vocabulary_depth << "), fingerprint "
      << vocabulary_fingerprint << "\n";
  } else {
    o << "vocabulary:     none\n";
  }
  if (calibration_pseudo_queries > 0) {
    o << "calibration:    " << calibration_pseudo_queries << " pseudo-queries, "
      << calibration_channels << " channel(s), walks of " << calibration_walk_length << " frames"
      << (std::isfinite(calibration_same_place_radius_m)
              ? ", same-place radius " + Num(calibration_same_place_radius_m) + " m" +
                    (calibration_same_place_radius_m != 0 || positioned_segments < 2
                         ? ""
                         : " (0 on a map of several positioned segments: a place shown by two "
                           "of them is its own rival; mapcalibrate --same-place-radius-m)")
              : "")
      << (calibration_current ? ""
          : calibration_exclusion == "frame"
              ? (revisited_frames > 0
                     ? " (drawn without joining the places this map's segments show twice "
                       "within themselves: not used by the matcher, run mapcalibrate)"
                     : " (drawn without the same-place rule on a map whose segments may show "
                       "one place twice: not used by the matcher, run mapcalibrate)")
              : " (outdated sampling, not used by the matcher: run mapcalibrate)")
      << "\n";
    o << "                " << calibration_with_candidates << " with candidates, ";
    if (calibration_serves_n_q) {
      o << calibration_full_windows << " full windows of n_q = " << matcher.n_q
        << ": highest confidence of an ungated query " << FixedNum(calibration_max_confidence, 3)
        << (calibration_full_windows == 0
                ? " (the map is too short to certify a place: every query gets confidence 0)"
                : "");
    } else {
      o << "too narrow for n_q = " << matcher.n_q
        << " (the matcher draws a wider sample at start-up; mapcalibrate --exclusion-frames, "
           "--walk-length store one)";
    }
    o << "\n";
  } else {
    o << "calibration:    none (the matcher draws it at start-up; mapcalibrate stores it)\n";
  }
  if (ann.empty()) {
    o << "ann index:      none (ungated queries search every frame; mapindex adds one)\n";
  }
  for (const Ann& a : ann) {
    o << "ann index:      " << a.channel << ": " << a.method << " m=" << a.m
      << " ef_construction=" << a.ef_construction << ", " << a.layers << " layers, "
      << Bytes(a.bytes)
      << (a.bound ? "" : ", not bound to the rows (built before schema 1.6; mapindex rebuilds it)")
      << "\n";
  }
  for (const Network& n : networks) {
    o << "network:        " << n.file_name << ", " << n.bytes << " bytes, SHA-256 " << n.sha256
      << " (embedded)\n";
  }
  o << "matcher:        n_q=" << matcher.n_q << " v=[" << matcher.v_min << ", " << matcher.v_max
    << "] threshold=" << matcher.threshold << " gnss_radius=" << matcher.gnss_radius_m << " m";
  if (matcher.confidence_threshold) o << " confidence_threshold=" << *matcher.confidence_threshold;
  if (matcher.decision_revision) o << " (decision revision " << *matcher.decision_revision << ")";
  o << "\n";
  if (!matcher.weights.empty()) {
    o << "  weights:";
    for (const auto& [name, w] : matcher.weights) o << " " << name << "=" << w;
    o << "\n";
  }
  o << "grid index:     " << grid_cells << " cells of " << grid_cell_size_m << " m\n";
  o << "source names:   " << frames_with_source_names << " frames name their images; "
    << absolute_source_paths << " absolute paths of the survey machine"
    << (absolute_source_paths > 0 ? " (maptrim --drop-sources removes them)" : "") << "\n";
  if (!signature_present) {
    if (!path.empty()) o << "signature:      none (mapsign)\n";
  } else if (signature_valid) {
    o << "signature:      Ed25519 by key " << signature_key_id << ", valid for this file\n";
  } else {
    o << "signature:      INVALID: " << signature_error << "\n";
  }
  o << "provenance:     " << provenance.size() << (provenance.size() == 1 ? " entry" : " entries")
    << "\n";
  for (size_t i = 0; i < provenance.size(); ++i) {
    const Provenance& p = provenance[i];
    o << "  [" << i << "] " << p.tool << " " << p.tool_version;
    if (!p.created_utc.empty()) o << " at " << p.created_utc;
    o << ", " << p.inputs.size() << " inputs";
    if (!p.skipped_frames.empty()) o << ", " << p.skipped_frames.size() << " skipped frames";
    o << "\n";
    for (const ProvenanceInput& in : p.inputs) {
      o << "      " << in.role << ": " << in.path;
      if (!in.sha256.empty()) o << " (sha256 " << in.sha256.substr(0, 16) << "...)";
      o << "\n";
    }
  }
  return o.str();
}

nlohmann::json RouteGeoJson(const RouteMap& map) {
  nlohmann::json features = nlohmann::json::array();
  for (size_t s = 0; s < map.segments.size(); ++s) {
    const Segment& seg = map.segments[s];
    nlohmann::json coords = nlohmann::json::array();
    for (int64_t i = seg.first_frame;
         i < seg.first_frame + seg.frame_count && i < static_cast<int64_t>(map.frames.size());
         ++i) {
      const MapFrame& f = map.frames[i];
      if (f.gnss_valid()) coords.push_back({f.fix.lon_deg, f.fix.lat_deg});
    }
    if (coords.size() < 2) continue;  // RFC 7946: a LineString has >= 2 positions
    const int64_t fixes = static_cast<int64_t>(coords.size());
    features.push_back({{"type", "Feature"},
                        {"geometry", {{"type", "LineString"}, {"coordinates", coords}}},
                        {"properties",
                         {{"type", "segment"},
                          {"segment", s},
                          {"name", seg.name},
                          {"source", seg.source},
                          {"frames", seg.frame_count},
                          {"frames_with_fix", fixes}}}});
  }
  for (size_t i = 0; i < map.frames.size(); ++i) {
    const MapFrame& f = map.frames[i];
    if (!f.gnss_valid()) continue;
    features.push_back(
        {{"type", "Feature"},
         {"geometry", {{"type", "Point"}, {"coordinates", {f.fix.lon_deg, f.fix.lat_deg}}}},
         {"properties",
          {{"type", "frame"},
           {"id", f.id},
           {"index", i},
           {"segment", f.segment},
           {"timestamp_s", NumOrNull(f.timestamp_s)},
           {"alt_m", NumOrNull(f.fix.alt_m)},
           {"accuracy_m", NumOrNull(f.fix.accuracy_m)}}}});
  }
  return {{"type", "FeatureCollection"}, {"features", features}};
}

Status WriteRouteGeoJson(const RouteMap& map, const std::string& path) {
  std::string text;
  try {
    text = RouteGeoJson(map).dump(1) + "\n";
  } catch (const std::exception& e) {
    return Status::InvalidArgument(path + ": cannot serialise the route as GeoJSON: " + e.what());
  }
  return WriteFileAtomically(path, text);
}

}  // namespace mpr::map
