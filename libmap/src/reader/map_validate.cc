// Every invariant of schemas/route_map_v1.md ("Invariants"), checked on the in-memory map.
#include "mpr/map/reader/map_reader.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <unordered_set>

#include "h5/h5.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/rows_digest.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

// UTM coordinates stored in a map must agree with a fresh projection of lat/lon to this
// tolerance (the same GeographicLib code computed them; 1 cm allows for other writers).
constexpr double kUtmToleranceM = 0.01;
// BoW rows must sum to 1 to this tolerance (float32 weights).
constexpr double kL1Tolerance = 1e-4;

bool IsLowerHex64(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

std::string FrameName(const RouteMap& map, size_t i) {
  return "frames[" + std::to_string(i) + "] (id '" + map.frames[i].id + "')";
}

Status ValidateSegmentsAndFrames(const RouteMap& map) {
  const int64_t n = static_cast<int64_t>(map.frames.size());
  if (n > 0 && map.segments.empty()) return Status::Corrupt("map has frames but no segments");
  int64_t next = 0;
  for (size_t s = 0; s < map.segments.size(); ++s) {
    const Segment& seg = map.segments[s];
    if (seg.first_frame != next) {
      return Status::Corrupt("segments[" + std::to_string(s) +
                             "].first_frame = " + std::to_string(seg.first_frame) + ", expected " +
                             std::to_string(next) + " (segments must cover the frames in order)");
    }
    if (seg.frame_count < 1) {
      return Status::Corrupt("segments[" + std::to_string(s) + "].frame_count = " +
                             std::to_string(seg.frame_count) + " must be >= 1");
    }
    if (seg.frame_count > n - next) {
      return Status::Corrupt("segments[" + std::to_string(s) + "] ends at frame " +
                             std::to_string(next + seg.frame_count) + " beyond the " +
                             std::to_string(n) + " frames");
    }
    for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
      if (map.frames[i].segment != static_cast<int32_t>(s)) {
        return Status::Corrupt(FrameName(map, i) +
                               ".segment = " + std::to_string(map.frames[i].segment) +
                               " but it lies in segment " + std::to_string(s));
      }
    }
    next += seg.frame_count;
  }
  if (next != n) {
    return Status::Corrupt("segments cover " + std::to_string(next) + " of " + std::to_string(n) +
                           " frames");
  }

  std::unordered_set<std::string> ids;
  bool any_fix = false;
  for (size_t i = 0; i < map.frames.size(); ++i) {
    const MapFrame& f = map.frames[i];
    if (f.id.empty()) return Status::Corrupt("frames[" + std::to_string(i) + "].id is empty");
    if (!IsValidUtf8(f.id)) {
      return Status::Corrupt("frames[" + std::to_string(i) + "].id is not UTF-8 text");
    }
    if (!ids.insert(f.id).second) {
      return Status::Corrupt(FrameName(map, i) + ": duplicate frame id");
    }
    if (!std::isnan(f.timestamp_s) && !std::isfinite(f.timestamp_s)) {
      return Status::Corrupt(FrameName(map, i) + ".timestamp_s is infinite");
    }
    if (Status fix = CheckFix(f.fix, FrameName(map, i)); !fix.ok()) {
      return Status::Corrupt(fix.message());
    }
    if (f.gnss_valid()) {
      any_fix = true;
      if (!std::isfinite(f.easting_m) || !std::isfinite(f.northing_m)) {
        return Status::Corrupt(FrameName(map, i) + " has a fix but no finite UTM easting/northing");
      }
    } else if (!std::isnan(f.easting_m) || !std::isnan(f.northing_m)) {
      return Status::Corrupt(FrameName(map, i) +
                             " has no fix but UTM easting/northing are not NaN");
    }
  }
  if (any_fix && (map.utm_zone < 1 || map.utm_zone > 60)) {
    return Status::Corrupt("utm_zone = " + std::to_string(map.utm_zone) +
                           " must be in 1..60 when frames have fixes");
  }
  if (map.utm_zone < 0 || map.utm_zone > 60) {
    return Status::Corrupt("utm_zone = " + std::to_string(map.utm_zone) + " is outside 0..60");
  }
  if (any_fix) {
    for (size_t i = 0; i < map.frames.size(); ++i) {
      const MapFrame& f = map.frames[i];
      if (!f.gnss_valid()) continue;
      Result<UtmPoint> p = ToUtm(f.fix.lat_deg, f.fix.lon_deg, map.utm_zone, map.utm_north);
      if (!p.ok()) {
        return Status::Corrupt(FrameName(map, i) + ": cannot project onto UTM zone " +
                               std::to_string(map.utm_zone) + ": " + p.status().message());
      }
      const double d = std::hypot(p->easting_m - f.easting_m, p->northing_m - f.northing_m);
      if (!(d <= kUtmToleranceM)) {
        return Status::Corrupt(FrameName(map, i) + ": UTM (" + Num(f.easting_m, 10) + ", " +
                               Num(f.northing_m, 10) + ") is " + Num(d, 10) +
                               " m from the projection of its lat/lon in zone " +
                               std::to_string(map.utm_zone) + (map.utm_north ? "N" : "S") + " (" +
                               Num(p->easting_m, 10) + ", " + Num(p->northing_m, 10) + ")");
      }
    }
  }
  return Status::Ok();
}

Status ValidateChannel(const RouteMap& map, const Channel& c, size_t index,
                       std::set<std::string>* names) {
  const std::string where = "channels[" + std::to_string(index) + "] ('" + c.name + "')";
  if (c.kind.empty() || c.modality.empty() || c.name != c.kind + "/" + c.modality) {
    return Status::Corrupt(where + ": name must be '<kind>/<modality>' (kind '" + c.kind +
                           "', modality '" + c.modality + "')");
  }
  for (const std::string* part : {&c.kind, &c.modality}) {
    for (char ch : *part) {
      if (!((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '-')) {
        return Status::Corrupt(where + ": kind and modality may only contain [a-z0-9_-]");
      }
    }
  }
  if (!names->insert(c.name).second) return Status::Corrupt(where + ": duplicate channel name");
  if (c.modality != "color" && c.modality != "depth" && c.modality != "infrared") {
    return Status::Corrupt(where + ": modality '" + c.modality +
                           "' is not color, depth or infrared");
  }
  if (c.dimension < 1) {
    return Status::Corrupt(where + ": dimension " + std::to_string(c.dimension) + " must be >= 1");
  }
  const size_t n = map.frames.size();
  const size_t dim = static_cast<size_t>(c.dimension);
  if (c.sparse()) {
    if (c.quantized() || !c.quant_offset.empty() || !c.quant_scale.empty()) {
      return Status::Corrupt(where + ": a bow channel cannot be quantised");
    }
    if (c.metric != "bow_l1") {
      return Status::Corrupt(where + ": a bow channel must have metric bow_l1, not '" + c.metric +
                             "'");
    }
    if (!c.f32.empty() || !c.u8.empty()) {
      return Status::Corrupt(where + ": a bow channel must not hold dense rows");
    }
    if (c.bow_indptr.size() != n + 1) {
      return Status::Corrupt(where + ": bow_indptr has " + std::to_string(c.bow_indptr.size()) +
                             " entries, expected frames + 1 = " + std::to_string(n + 1));
    }
    if (c.bow_word.size() != c.bow_weight.size()) {
      return Status::Corrupt(where + ": bow_word and bow_weight differ in length");
    }
    if (c.bow_indptr[0] != 0 || c.bow_indptr[n] != static_cast<int64_t>(c.bow_word.size())) {
      return Status::Corrupt(where + ": bow_indptr must run from 0 to the entry count " +
                             std::to_string(c.bow_word.size()));
    }
    if (map.vocabulary.empty()) {
      return Status::Corrupt(where + ": a bow channel needs the map's vocabulary, which is empty");
    }
    if (c.dimension != map.vocabulary.num_words()) {
      return Status::Corrupt(where + ": dimension " + std::to_string(c.dimension) +
                             " != vocabulary words " + std::to_string(map.vocabulary.num_words()));
    }
    for (size_t r = 0; r < n; ++r) {
      const int64_t b = c.bow_indptr[r];
      const int64_t e = c.bow_indptr[r + 1];
      if (e < b)
        return Status::Corrupt(where + ": bow_indptr decreases at row " + std::to_string(r));
      // From 0, non-decreasing: this bounds every entry the row reads.
      if (e > static_cast<int64_t>(c.bow_word.size())) {
        return Status::Corrupt(where + ": bow_indptr[" + std::to_string(r + 1) +
                               "] = " + std::to_string(e) + " exceeds the entry count " +
                               std::to_string(c.bow_word.size()));
      }
      double sum = 0;
      for (int64_t k = b; k < e; ++k) {
        if (c.bow_word[k] >= dim) {
          return Status::Corrupt(where + ": row " + std::to_string(r) + " word " +
                                 std::to_string(c.bow_word[k]) + " >= " + std::to_string(dim));
        }
        if (k > b && c.bow_word[k] <= c.bow_word[k - 1]) {
          return Status::Corrupt(where + ": row " + std::to_string(r) +
                                 " words are not strictly increasing");
        }
        const float w = c.bow_weight[k];
        if (!(w > 0) || !std::isfinite(w)) {
          return Status::Corrupt(where + ": row " + std::to_string(r) + " weight " + Num(w, 10) +
                                 " must be finite and > 0");
        }
        sum += w;
      }
      if (e > b && std::fabs(sum - 1.0) > kL1Tolerance) {
        return Status::Corrupt(where + ": row " + std::to_string(r) +
                               " is not L1-normalised (sum " + Num(sum, 10) + ")");
      }
    }
    return Status::Ok();
  }
  if (!c.bow_indptr.empty() || !c.bow_word.empty() || !c.bow_weight.empty()) {
    return Status::Corrupt(where + ": a dense channel must not hold sparse rows");
  }
  if (c.metric == "l2") {
    if (c.element_type != (c.quantized() ? ElementType::kUint8 : ElementType::kFloat32)) {
      return Status::Corrupt(where + ": metric l2 needs element type " +
                             (c.quantized() ? "uint8 (quantised codes)" : "float32"));
    }
  } else if (c.metric == "hamming") {
    if (c.element_type != ElementType::kUint8) {
      return Status::Corrupt(where + ": metric hamming needs element type uint8");
    }
  } else {
    return Status::Corrupt(where + ": metric '" + c.metric + "' is not l2 or hamming");
  }
  if (c.quantized()) {
    if (c.metric != "l2") {
      return Status::Corrupt(where + ": quantization " + QuantizationName(c.quantization) +
                             " needs metric l2, not " + c.metric);
    }
    for (const auto& [field, values] : {std::make_pair("quant_offset", &c.quant_offset),
                                        std::make_pair("quant_scale", &c.quant_scale)}) {
      if (values->size() != dim) {
        return Status::Corrupt(where + ": " + field + " has " + std::to_string(values->size()) +
                               " values, expected dimension = " + std::to_string(dim));
      }
      const bool scale = std::strcmp(field, "quant_scale") == 0;
      for (size_t d = 0; d < dim; ++d) {
        const float v = (*values)[d];
        if (!std::isfinite(v) || (scale && v < 0)) {
          return Status::Corrupt(where + ": " + field + "[" + std::to_string(d) +
                                 "] = " + Num(v, 9) +
                                 (scale ? " must be finite and >= 0" : " must be finite"));
        }
      }
    }
  } else if (!c.quant_offset.empty() || !c.quant_scale.empty()) {
    return Status::Corrupt(where +
                           ": quant_offset/quant_scale given but the channel is not "
                           "quantised");
  }
  const bool f32 = c.element_type == ElementType::kFloat32;
  const size_t held = f32 ? c.f32.size() : c.u8.size();
  if ((f32 ? !c.u8.empty() : !c.f32.empty())) {
    return Status::Corrupt(where + ": holds rows of the wrong element type");
  }
  const size_t row = f32 ? dim : static_cast<size_t>(RowBytes(c));
  if (held != n * row) {
    return Status::Corrupt(where + ": holds " + std::to_string(held) +
                           " elements, expected frames x " +
                           (c.quantized() ? "code bytes" : "dimension") + " = " +
                           std::to_string(n) + " x " + std::to_string(row));
  }
  if (c.quantization == Quantization::kQ4 && dim % 2 == 1) {
    // The unused high nibble of each row's last byte is 0, so a map has one encoding.
    for (size_t j = 0; j < n; ++j) {
      if (c.u8[j * row + row - 1] >> 4) {
        return Status::Corrupt(where + ": row " + std::to_string(j) +
                               " has a non-zero unused code nibble (odd dimension)");
      }
    }
  }
  if (f32) {
    for (size_t k = 0; k < c.f32.size(); ++k) {
      if (!std::isfinite(c.f32[k])) {
        return Status::Corrupt(where + ": row " + std::to_string(k / dim) + " element " +
                               std::to_string(k % dim) + " is not finite");
      }
    }
  }
  return Status::Ok();
}

Status ValidateMatcher(const RouteMap& map) {
  const MatcherParams& m = map.matcher;
  if (m.n_q < 1 || m.n_q > kMaxWindowQueries) {
    return Status::Corrupt("matcher.n_q = " + std::to_string(m.n_q) + " must be in [1, " +
                           std::to_string(kMaxWindowQueries) + "]");
  }
  if (!(m.v_min > 0) || !std::isfinite(m.v_min)) {
    return Status::Corrupt("matcher.v_min = " + Num(m.v_min, 10) + " must be finite and > 0");
  }
  if (!(m.v_max >= m.v_min) || !std::isfinite(m.v_max)) {
    return Status::Corrupt("matcher.v_max = " + Num(m.v_max, 10) +
                           " must be finite and >= v_min = " + Num(m.v_min, 10));
  }
  if (!(m.threshold >= 0 && m.threshold < 1)) {
    return Status::Corrupt("matcher.threshold = " + Num(m.threshold, 10) + " must be in [0, 1)");
  }
  if (m.confidence_threshold && !(*m.confidence_threshold >= 0 && *m.confidence_threshold < 1)) {
    return Status::Corrupt("matcher.confidence_threshold = " + Num(*m.confidence_threshold, 10) +
                           " must be in [0, 1)");
  }
  if (m.decision_revision && !(*m.decision_revision >= 1 && m.confidence_threshold)) {
    return Status::Corrupt(
        "matcher.decision_revision = " + std::to_string(*m.decision_revision) +
        (*m.decision_revision >= 1 ? " without a confidence_threshold" : " must be >= 1"));
  }
  if (!(m.gnss_radius_m > 0) || !std::isfinite(m.gnss_radius_m)) {
    return Status::Corrupt("matcher.gnss_radius_m = " + Num(m.gnss_radius_m, 10) +
                           " must be finite and > 0");
  }
  for (const auto& [name, w] : m.weights) {
    if (map.FindChannel(name) == nullptr) {
      return Status::Corrupt("matcher.weights names channel '" + name +
                             "', which is not in the map");
    }
    if (!(w >= 0) || !std::isfinite(w)) {
      return Status::Corrupt("matcher.weights['" + name + "'] = " + Num(w, 10) +
                             " must be finite and >= 0");
    }
  }
  return Status::Ok();
}

Status ValidateProvenance(const RouteMap& map) {
  for (size_t i = 0; i < map.provenance.size(); ++i) {
    const Provenance& p = map.provenance[i];
    if (p.tool.empty())
      return Status::Corrupt("provenance[" + std::to_string(i) + "].tool is empty");
    for (size_t k = 0; k < p.inputs.size(); ++k) {
      const std::string& sha = p.inputs[k].sha256;
      if (!sha.empty() && !IsLowerHex64(sha)) {
        return Status::Corrupt("provenance[" + std::to_string(i) + "].inputs[" + std::to_string(k) +
                               "].sha256 '" + sha + "' is not 64 lowercase hex digits");
      }
    }
  }
  return Status::Ok();
}

Status ValidateNetworks(const RouteMap& map) {
  for (size_t i = 0; i < map.networks.size(); ++i) {
    const EmbeddedNetwork& n = map.networks[i];
    const std::string where = "networks[" + std::to_string(i) + "]";
    if (!IsLowerHex64(n.sha256)) {
      return Status::Corrupt(where + ".sha256 '" + n.sha256 + "' is not 64 lowercase hex digits");
    }
    if (i > 0 && !(map.networks[i - 1].sha256 < n.sha256)) {
      return Status::Corrupt(where + ": networks are not sorted by sha256 without duplicates");
    }
    if (n.bytes.empty()) return Status::Corrupt(where + " (" + n.sha256 + ") has no bytes");
    if (n.file_name.find('\0') != std::string::npos) {
      return Status::Corrupt(where + ".file_name contains a NUL character");
    }
    const std::string hash = Sha256Hex(n.bytes.data(), n.bytes.size());
    if (hash != n.sha256) {
      return Status::Corrupt(where + ": bytes have SHA-256 " + hash + ", not " + n.sha256);
    }
  }
  return Status::Ok();
}

void AppendLe32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void AppendLe64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

}  // namespace

// The canonical serialisation documented at match::VocabularyFingerprint (libmatch's
// vocabulary.h), recomputed here because libmap must not depend on libmatch; a test checks
// that both agree.
std::string ComputeVocabularyFingerprint(const VocabularyData& v) {
  std::string bytes("mpr-vocabulary-v1", 17);
  bytes.push_back('\0');
  AppendLe32(&bytes, static_cast<uint32_t>(v.branching));
  AppendLe32(&bytes, static_cast<uint32_t>(v.depth));
  AppendLe32(&bytes, static_cast<uint32_t>(v.descriptor_bytes));
  AppendLe64(&bytes, static_cast<uint64_t>(v.node_parent.size()));
  for (int32_t p : v.node_parent) AppendLe32(&bytes, static_cast<uint32_t>(p));
  bytes.append(reinterpret_cast<const char*>(v.node_descriptor.data()), v.node_descriptor.size());
  for (int32_t w : v.node_word) AppendLe32(&bytes, static_cast<uint32_t>(w));
  AppendLe64(&bytes, static_cast<uint64_t>(v.word_idf.size()));
  for (float f : v.word_idf) {
    uint32_t bits = 0;
    std::memcpy(&bits, &f, sizeof(bits));
    AppendLe32(&bytes, bits);
  }
  return Sha256Hex(bytes.data(), bytes.size());
}

Status ValidateVocabulary(const VocabularyData& v) {
  if (v.empty()) {
    if (!v.word_idf.empty() || !v.node_word.empty() || !v.node_descriptor.empty() ||
        !v.fingerprint.empty()) {
      return Status::Corrupt(
          "vocabulary has no nodes but holds words, descriptors or a fingerprint");
    }
    return Status::Ok();
  }
  const int64_t nodes = v.num_nodes();
  const int64_t words = v.num_words();
  if (v.branching < 2) {
    return Status::Corrupt("vocabulary.branching = " + std::to_string(v.branching) +
                           " must be >= 2");
  }
  if (v.depth < 1)
    return Status::Corrupt("vocabulary.depth = " + std::to_string(v.depth) + " must be >= 1");
  if (v.descriptor_bytes < 1) {
    return Status::Corrupt("vocabulary.descriptor_bytes = " + std::to_string(v.descriptor_bytes) +
                           " must be >= 1");
  }
  if (static_cast<int64_t>(v.node_word.size()) != nodes) {
    return Status::Corrupt("vocabulary.node_word has " + std::to_string(v.node_word.size()) +
                           " entries, expected nodes = " + std::to_string(nodes));
  }
  if (static_cast<int64_t>(v.node_descriptor.size()) != nodes * v.descriptor_bytes) {
    return Status::Corrupt("vocabulary.node_descriptor has " +
                           std::to_string(v.node_descriptor.size()) + " bytes, expected nodes x " +
                           "descriptor_bytes = " + std::to_string(nodes * v.descriptor_bytes));
  }
  if (v.node_parent[0] != -1)
    return Status::Corrupt("vocabulary node 0 (root) must have parent -1");
  std::vector<int32_t> children(nodes, 0);
  std::vector<int32_t> level(nodes, 0);
  for (int64_t i = 1; i < nodes; ++i) {
    const int32_t p = v.node_parent[i];
    if (p < 0 || p >= i) {
      return Status::Corrupt("vocabulary node " + std::to_string(i) + " has parent " +
                             std::to_string(p) + " (parents must precede children, BFS order)");
    }
    if (++children[p] > v.branching) {
      return Status::Corrupt("vocabulary node " + std::to_string(p) +
                             " has more than branching = " + std::to_string(v.branching) +
                             " children");
    }
    level[i] = level[p] + 1;
    if (level[i] > v.depth) {
      return Status::Corrupt("vocabulary node " + std::to_string(i) + " is at level " +
                             std::to_string(level[i]) + " > depth = " + std::to_string(v.depth));
    }
  }
  std::vector<char> seen(words > 0 ? words : 0, 0);
  for (int64_t i = 0; i < nodes; ++i) {
    const int32_t w = v.node_word[i];
    const bool leaf = i > 0 && children[i] == 0;
    if (leaf != (w >= 0)) {
      return Status::Corrupt("vocabulary node " + std::to_string(i) +
                             (leaf ? " is a leaf without a word"
                                   : " is an inner node with word " + std::to_string(w)));
    }
    if (w >= 0) {
      if (w >= words) {
        return Status::Corrupt("vocabulary node " + std::to_string(i) + " has word " +
                               std::to_string(w) + " >= words = " + std::to_string(words));
      }
      if (seen[w])
        return Status::Corrupt("vocabulary word " + std::to_string(w) + " is used by two leaves");
      seen[w] = 1;
    }
  }
  for (int64_t w = 0; w < words; ++w) {
    if (!seen[w]) return Status::Corrupt("vocabulary word " + std::to_string(w) + " has no leaf");
    if (!(v.word_idf[w] >= 0) || !std::isfinite(v.word_idf[w])) {
      return Status::Corrupt("vocabulary.word_idf[" + std::to_string(w) +
                             "] = " + Num(v.word_idf[w], 10) + " must be finite and >= 0");
    }
  }
  if (!IsLowerHex64(v.fingerprint)) {
    return Status::Corrupt("vocabulary.fingerprint '" + v.fingerprint +
                           "' is not 64 lowercase hex digits (SHA-256)");
  }
  const std::string expected = ComputeVocabularyFingerprint(v);
  if (v.fingerprint != expected) {
    return Status::Corrupt("vocabulary.fingerprint " + v.fingerprint +
                           " does not match its content (" + expected + ")");
  }
  return Status::Ok();
}

namespace {

// Everything of a non-empty sample but whether its channels are in the map.
Status ValidateCalibrationCore(const CalibrationData& c, int64_t frames) {
  if (c.exclusion != "frame" && c.exclusion != "walk") {
    return Status::Corrupt("calibration: exclusion " + Quote(c.exclusion) +
                           " is neither \"frame\" nor \"walk\"");
  }
  if (c.same_place_radius_m.has_value()) {
    if (c.exclusion != "frame") {
      return Status::Corrupt(
          "calibration: same_place_radius_m is given with exclusion \"walk\" (only per-frame "
          "samples know the same-place rule)");
    }
    if (!(std::isfinite(*c.same_place_radius_m) && *c.same_place_radius_m >= 0)) {
      return Status::Corrupt("calibration: same_place_radius_m " + Num(*c.same_place_radius_m) +
                             " must be finite and >= 0");
    }
  }
  if (c.same_place_loops && !c.same_place_radius_m.has_value()) {
    return Status::Corrupt(
        "calibration: same_place_loops is given without same_place_radius_m (revisits within a "
        "segment are part of the same-place rule)");
  }
  if (c.walk_length < 1 || c.walk_length > kMaxCalibrationFrames || c.exclusion_radius_frames < 0 ||
      c.exclusion_radius_frames > kMaxCalibrationFrames || c.rival_radius_frames < 0 ||
      c.rival_radius_frames > kMaxCalibrationFrames || c.max_pseudo_queries < 1) {
    return Status::Corrupt("calibration: walk_length " + std::to_string(c.walk_length) +
                           ", exclusion_radius_frames " +
                           std::to_string(c.exclusion_radius_frames) + ", rival_radius_frames " +
                           std::to_string(c.rival_radius_frames) + ", max_pseudo_queries " +
                           std::to_string(c.max_pseudo_queries) + ": out of range");
  }
  if (c.walk_start.size() != c.frame.size() || c.walk_start[0] != 1) {
    return Status::Corrupt(
        "calibration: walk_start must have one entry per pseudo-query and "
        "start with 1");
  }
  for (size_t i = 0; i < c.frame.size(); ++i) {
    if (c.frame[i] < 0 || c.frame[i] >= frames) {
      return Status::Corrupt("calibration.frame[" + std::to_string(i) +
                             "] = " + std::to_string(c.frame[i]) + " is not a frame index");
    }
    if (c.walk_start[i] > 1) {
      return Status::Corrupt("calibration.walk_start[" + std::to_string(i) + "] is not 0 or 1");
    }
  }
  for (const CalibrationChannelData& cc : c.channels) {
    if (cc.best.size() != c.frame.size() || cc.ratio.size() != c.frame.size()) {
      return Status::Corrupt("calibration: channel '" + cc.channel +
                             "' does not have one best match and ratio per pseudo-query");
    }
    for (size_t i = 0; i < cc.best.size(); ++i) {
      if (cc.best[i] < -1 || cc.best[i] >= frames || !(cc.ratio[i] >= 0 && cc.ratio[i] <= 1)) {
        return Status::Corrupt("calibration: channel '" + cc.channel + "' entry " +
                               std::to_string(i) + " is out of range");
      }
    }
  }
  return Status::Ok();
}

}  // namespace

Status ValidateCalibrationData(const CalibrationData& c, int64_t frames) {
  if (c.empty()) {
    if (!c.channels.empty()) return Status::Corrupt("calibration: channels without pseudo-queries");
    return Status::Ok();
  }
  return ValidateCalibrationCore(c, frames);
}

namespace {

Status ValidateCalibration(const RouteMap& map) {
  const CalibrationData& c = map.calibration;
  MPR_RETURN_IF_ERROR(ValidateCalibrationData(c, static_cast<int64_t>(map.frames.size())));
  for (const CalibrationChannelData& cc : c.channels) {
    if (map.FindChannel(cc.channel) == nullptr) {
      return Status::Corrupt("calibration: channel '" + cc.channel + "' is not in the map");
    }
  }
  return Status::Ok();
}

}  // namespace

Status ValidateAnnIndex(const AnnIndexData& a, const Channel& c, int64_t n) {
  const std::string where = "ann '" + a.channel + "': ";
  if (c.sparse() || (c.metric != "l2" && c.metric != "hamming")) {
    return Status::Corrupt(where + "the channel's metric " + c.metric +
                           " is not l2 or hamming (only dense channels are indexed)");
  }
  if (a.method != "hnsw") return Status::Corrupt(where + "method '" + a.method + "' is not hnsw");
  // A graph bound to other rows than the channel's (grafted from another map of as many
  // frames, or left over after the rows changed) would lead its searches astray.
  if (!a.rows_sha256.empty() && !c.rows_sha256.empty() && a.rows_sha256 != c.rows_sha256) {
    return Status::Corrupt(where + "built over other rows (rows_sha256 " + a.rows_sha256 +
                           ") than the channel holds (" + c.rows_sha256 +
                           "): mapindex MAP --channels " + a.channel +
                           " builds it again, mapindex MAP --remove drops every graph");
  }
  if (a.m < 2 || a.m > 256) {
    return Status::Corrupt(where + "m = " + std::to_string(a.m) + " is outside 2..256");
  }
  if (a.ef_construction < 1) {
    return Status::Corrupt(where + "ef_construction = " + std::to_string(a.ef_construction) +
                           " must be >= 1");
  }
  if (n < 1 || n > std::numeric_limits<int32_t>::max()) {
    return Status::Corrupt(where + std::to_string(n) + " frames cannot be indexed");
  }
  if (a.num_frames() != n) {
    return Status::Corrupt(where + "levels has " + std::to_string(a.num_frames()) +
                           " entries for " + std::to_string(n) + " frames");
  }
  if (static_cast<int64_t>(a.offsets.size()) != n + 1) {
    return Status::Corrupt(where + "offsets has " + std::to_string(a.offsets.size()) +
                           " entries, expected frames + 1 = " + std::to_string(n + 1));
  }
  if (a.offsets[0] != 0) return Status::Corrupt(where + "offsets[0] must be 0");
  int32_t top = 0;
  const int64_t m = a.m;
  for (int64_t i = 0; i < n; ++i) {
    const int32_t l = a.levels[static_cast<size_t>(i)];
    if (l < 1 || l > 64) {
      return Status::Corrupt(where + "levels[" + std::to_string(i) + "] = " + std::to_string(l) +
                             " is outside 1..64");
    }
    top = std::max(top, l);
    const int64_t step = 2 * m + (l - 1) * m;
    const int64_t lo = a.offsets[static_cast<size_t>(i)],
                  hi = a.offsets[static_cast<size_t>(i) + 1];
    if (hi - lo != step || hi < lo) {
      return Status::Corrupt(where + "offsets[" + std::to_string(i + 1) + "] - offsets[" +
                             std::to_string(i) + "] = " + std::to_string(hi - lo) +
                             ", expected 2*m + (levels-1)*m = " + std::to_string(step));
    }
  }
  if (a.max_level != top - 1) {
    return Status::Corrupt(where + "max_level = " + std::to_string(a.max_level) +
                           ", but the highest frame is on layer " + std::to_string(top - 1));
  }
  if (a.entry_point < 0 || a.entry_point >= n ||
      a.levels[static_cast<size_t>(a.entry_point)] != top) {
    return Status::Corrupt(where + "entry_point = " + std::to_string(a.entry_point) +
                           " is not a frame on the top layer");
  }
  if (static_cast<int64_t>(a.neighbors.size()) != a.offsets.back()) {
    return Status::Corrupt(where + "neighbors has " + std::to_string(a.neighbors.size()) +
                           " slots, offsets[frames] = " + std::to_string(a.offsets.back()));
  }
  for (size_t k = 0; k < a.neighbors.size(); ++k) {
    if (a.neighbors[k] < -1 || a.neighbors[k] >= n) {
      return Status::Corrupt(where + "neighbors[" + std::to_string(k) + "] = " +
                             std::to_string(a.neighbors[k]) + " is not a frame index or -1");
    }
  }
  return Status::Ok();
}

Status ValidateRouteMap(const RouteMap& map) {
  if (map.image_width < 1 || map.image_height < 1 || map.image_width > 65535 ||
      map.image_height > 65535) {
    return Status::Corrupt("image size " + std::to_string(map.image_width) + "x" +
                           std::to_string(map.image_height) + " must be in 1..65535 px");
  }
  MPR_RETURN_IF_ERROR(ValidateSegmentsAndFrames(map));
  MPR_RETURN_IF_ERROR(ValidateVocabulary(map.vocabulary));
  std::set<std::string> names;
  for (size_t i = 0; i < map.channels.size(); ++i) {
    MPR_RETURN_IF_ERROR(ValidateChannel(map, map.channels[i], i, &names));
  }
  // Group paths /channels/<kind>/<modality> must not collide with each other's prefixes, which
  // the [a-z0-9_-] rule plus unique names already guarantees.
  if (!(map.grid.cell_size_m > 0) || !std::isfinite(map.grid.cell_size_m)) {
    return Status::Corrupt("grid.cell_size_m = " + Num(map.grid.cell_size_m, 10) +
                           " must be finite and > 0");
  }
  std::vector<double> east(map.frames.size()), north(map.frames.size());
  for (size_t i = 0; i < map.frames.size(); ++i) {
    east[i] = map.frames[i].easting_m;
    north[i] = map.frames[i].northing_m;
  }
  MPR_RETURN_IF_ERROR(map.grid.Validate(east, north).WithContext("grid index"));
  MPR_RETURN_IF_ERROR(ValidateMatcher(map));
  MPR_RETURN_IF_ERROR(ValidateCalibration(map));
  std::set<std::string> indexed;
  for (const AnnIndexData& a : map.ann) {
    const Channel* c = map.FindChannel(a.channel);
    if (c == nullptr)
      return Status::Corrupt("ann '" + a.channel + "': the map has no such channel");
    MPR_RETURN_IF_ERROR(ValidateAnnIndex(a, *c, static_cast<int64_t>(map.frames.size())));
    if (!indexed.insert(a.channel).second) {
      return Status::Corrupt("ann '" + a.channel + "': the channel has two indices");
    }
  }
  MPR_RETURN_IF_ERROR(ValidateProvenance(map));
  MPR_RETURN_IF_ERROR(ValidateNetworks(map));
  return Status::Ok();
}

Status ValidateMapFile(const std::string& path) {
  ReadOptions options;
  options.load_descriptors = true;
  options.verify_checksums = true;
  MPR_ASSIGN_OR_RETURN(RouteMap map, ReadRouteMap(path, options));
  MPR_RETURN_IF_ERROR(ValidateRouteMap(map).WithContext(path));
  return CheckRowDigests(map).WithContext(path);
}

Status CheckRowDigests(const RouteMap& map) {
  for (const Channel& c : map.channels) {
    if (c.rows_sha256.empty()) continue;  // Written before schema 1.6, or made in memory.
    const std::string actual = ChannelRowsSha256(c);
    if (actual.empty()) return Status::Internal("SHA-256 is not available (OpenSSL)");
    if (actual != c.rows_sha256) {
      return Status::Corrupt("channel '" + c.name + "': rows_sha256 " + c.rows_sha256 +
                             " does not match its rows (" + actual + ")");
    }
  }
  return Status::Ok();
}

}  // namespace mpr::map
