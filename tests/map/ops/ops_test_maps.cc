#include "map/ops/ops_test_maps.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <stdexcept>

#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::test {
namespace {
// Throws (the Catch2 tests report it; the helper program exits with the message).
void Check(bool ok, const std::string& what) {
  if (!ok) throw std::runtime_error("ops_test_maps: " + what);
}
}  // namespace

using map::Channel;
using map::ElementType;
using map::GnssFix;
using map::Result;
using map::RouteMap;
using map::Status;

Result<std::vector<GnssFix>> ReadGpsCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("cannot open " + path);
  std::string line;
  std::getline(in, line);  // header
  std::vector<GnssFix> out;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    std::stringstream ss(line);
    std::string file, lat, lon;
    if (!std::getline(ss, file, ',') || !std::getline(ss, lat, ',') || !std::getline(ss, lon)) {
      return Status::ParseError(path + ":" + std::to_string(line_no) + ": expected 3 fields");
    }
    GnssFix f;
    f.lat_deg = std::stod(lat);
    f.lon_deg = std::stod(lon);
    f.accuracy_m = 5.0;
    out.push_back(f);
  }
  return out;
}

map::VocabularyData MakeTestVocabulary(uint32_t seed, int32_t branching) {
  std::mt19937 rng(seed);
  map::VocabularyData v;
  v.branching = branching;
  v.depth = 2;
  v.descriptor_bytes = 32;
  // BFS: root, `branching` inner nodes, then branching^2 leaves.
  v.node_parent.push_back(-1);
  v.node_word.push_back(-1);
  for (int32_t i = 0; i < branching; ++i) {
    v.node_parent.push_back(0);
    v.node_word.push_back(-1);
  }
  int32_t word = 0;
  for (int32_t i = 0; i < branching; ++i) {
    for (int32_t j = 0; j < branching; ++j) {
      v.node_parent.push_back(1 + i);
      v.node_word.push_back(word++);
    }
  }
  v.node_descriptor.assign(v.node_parent.size() * 32, 0);
  for (size_t b = 32; b < v.node_descriptor.size(); ++b) {
    v.node_descriptor[b] = static_cast<uint8_t>(rng() & 0xff);
  }
  std::uniform_real_distribution<float> idf(0.1f, 3.0f);
  for (int32_t w = 0; w < word; ++w) v.word_idf.push_back(idf(rng));
  v.params = {{"seed", seed}, {"trained_by", "ops_test_maps"}};
  v.fingerprint = map::ComputeVocabularyFingerprint(v);
  return v;
}

namespace {

Channel MakeChannelHeader(const std::string& name, const TestMapSpec& spec, int64_t words) {
  Channel c;
  c.name = name;
  const size_t slash = name.find('/');
  c.kind = name.substr(0, slash);
  c.modality = name.substr(slash + 1);
  if (c.kind == "gist") {
    c.metric = "l2";
    c.element_type = ElementType::kFloat32;
    c.dimension = c.modality == "color" ? 1152 : 384;
    c.params = spec.gist_params;
  } else if (c.kind == "ldb") {
    c.metric = "hamming";
    c.element_type = ElementType::kUint8;
    c.dimension = 174;
    c.params = {{"grids", {2, 3, 4, 5}}, {"alpha", 0.47}};
  } else {
    c.metric = "bow_l1";
    c.element_type = ElementType::kFloat32;
    c.dimension = words;
    c.params = {{"nfeatures", 1000}, {"scale_factor", 1.2}, {"nlevels", 8}};
    c.bow_indptr.push_back(0);
  }
  return c;
}

// Appends frame i's row to c; the row depends only on (seed, channel name, i).
void AppendRow(Channel* c, uint32_t seed, int64_t i) {
  std::seed_seq seq{seed, static_cast<uint32_t>(i),
                    static_cast<uint32_t>(std::hash<std::string>()(c->name))};
  std::mt19937 rng(seq);
  if (c->sparse()) {
    std::vector<uint32_t> words;
    const int count = 3 + static_cast<int>(rng() % 10);
    for (int k = 0; k < count; ++k) words.push_back(rng() % static_cast<uint32_t>(c->dimension));
    std::sort(words.begin(), words.end());
    words.erase(std::unique(words.begin(), words.end()), words.end());
    std::vector<double> w(words.size());
    double sum = 0;
    for (double& x : w) sum += (x = 0.05 + (rng() % 1000) / 1000.0);
    for (size_t k = 0; k < words.size(); ++k) {
      c->bow_word.push_back(words[k]);
      c->bow_weight.push_back(static_cast<float>(w[k] / sum));
    }
    c->bow_indptr.push_back(static_cast<int64_t>(c->bow_word.size()));
  } else if (c->element_type == ElementType::kFloat32) {
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int64_t d = 0; d < c->dimension; ++d) c->f32.push_back(u(rng));
  } else {
    for (int64_t d = 0; d < c->dimension; ++d) c->u8.push_back(static_cast<uint8_t>(rng() & 0xff));
  }
}

// Projects every fix of `m` into one zone chosen over them and rebuilds the grid.
void PositionAndIndex(RouteMap* m, double cell_size_m) {
  std::vector<GnssFix> fixes;
  for (const map::MapFrame& f : m->frames) fixes.push_back(f.fix);
  std::vector<double> e(fixes.size(), map::kNaN), n(fixes.size(), map::kNaN);
  m->utm_zone = 0;
  m->utm_north = true;
  auto zone = map::ChooseMapZone(fixes);
  if (zone.ok()) {
    m->utm_zone = zone->first;
    m->utm_north = zone->second;
    Status st = map::ProjectFixes(fixes, zone->first, zone->second, &e, &n);
    Check(st.ok(), st.message());
  }
  for (size_t i = 0; i < m->frames.size(); ++i) {
    m->frames[i].easting_m = e[i];
    m->frames[i].northing_m = n[i];
  }
  auto grid = map::GridIndex::Build(e, n, cell_size_m);
  Check(grid.ok(), grid.status().message());
  m->grid = std::move(grid).value();
}

}  // namespace

RouteMap MakeTestMap(const TestMapSpec& spec) {
  RouteMap m;
  m.image_width = spec.image_width;
  m.image_height = spec.image_height;
  std::vector<int64_t> sizes = spec.segment_frames;
  if (sizes.empty()) sizes.push_back(spec.frames);
  int64_t total = 0;
  for (int64_t s : sizes) total += s;
  Check(total == spec.frames, "segment_frames do not sum to frames");
  nlohmann::json sources = nlohmann::json::array();
  for (size_t s = 0; s < sizes.size(); ++s) {
    map::Segment seg;
    seg.name = sizes.size() > 1 ? spec.name + "-" + std::to_string(s) : spec.name;
    seg.source = sizes.size() > 1 ? spec.source + "#" + std::to_string(s) : spec.source;
    seg.first_frame = s == 0 ? 0 : m.segments.back().first_frame + m.segments.back().frame_count;
    seg.frame_count = sizes[s];
    sources.push_back(seg.source);
    m.segments.push_back(seg);
  }
  for (int64_t i = 0, s = 0; i < spec.frames; ++i) {
    while (i >= m.segments[s].first_frame + m.segments[s].frame_count) ++s;
    map::MapFrame f;
    char id[32];
    std::snprintf(id, sizeof id, "%06lld", static_cast<long long>(i));
    f.id = spec.id_prefix + id;
    f.timestamp_s = spec.t0_s + 10.0 * static_cast<double>(i);
    f.color_source = "color/" + f.id + ".png";
    f.segment = static_cast<int32_t>(s);
    const bool no_fix = spec.every_nth_without_fix > 0 &&
                        i % spec.every_nth_without_fix == spec.every_nth_without_fix - 1;
    if (!spec.track.empty() && !no_fix) {
      const size_t t = static_cast<size_t>(spec.track_offset + i * spec.track_stride);
      Check(t < spec.track.size(), "track too short");
      f.fix = spec.track[t];
    }
    m.frames.push_back(f);
  }
  bool need_vocab = false;
  for (const std::string& name : spec.channels)
    need_vocab = need_vocab || name.rfind("bow/", 0) == 0;
  if (need_vocab) m.vocabulary = MakeTestVocabulary(spec.vocabulary_seed);
  for (const std::string& name : spec.channels) {
    Channel c = MakeChannelHeader(name, spec, m.vocabulary.num_words());
    for (int64_t i = 0; i < spec.frames; ++i) AppendRow(&c, spec.seed, i);
    m.matcher.weights[name] = 1.0 + 0.1 * static_cast<double>(m.channels.size());
    m.channels.push_back(std::move(c));
  }
  m.matcher.gnss_radius_m = 400.0;
  PositionAndIndex(&m, spec.cell_size_m);
  map::Provenance p;
  p.tool = "mapbuild";
  p.tool_version = "test";
  p.created_utc = "2026-12-13T00:00:00Z";
  p.config = {{"traversals", sources},
              {"shard",
               {{"index", 0},
                {"count", 1},
                {"first_frame", 0},
                {"end_frame", spec.frames},
                {"total_frames", spec.frames}}}};
  p.inputs.push_back({"traversal", spec.source, ""});
  m.provenance.push_back(p);
  return m;
}

RouteMap MakeShard(const RouteMap& full, int k, int n) {
  const int64_t total = static_cast<int64_t>(full.frames.size());
  const int64_t first = total * k / n, end = total * (k + 1) / n;
  RouteMap m;
  m.image_width = full.image_width;
  m.image_height = full.image_height;
  for (int64_t i = first; i < end; ++i) {
    map::MapFrame f = full.frames[i];
    const map::Segment& seg = full.segments[f.segment];
    if (m.segments.empty() || m.segments.back().source != seg.source) {
      map::Segment ns = seg;
      ns.first_frame = static_cast<int64_t>(m.frames.size());
      ns.frame_count = 0;
      m.segments.push_back(ns);
    }
    ++m.segments.back().frame_count;
    f.segment = static_cast<int32_t>(m.segments.size() - 1);
    m.frames.push_back(f);
  }
  for (const Channel& src : full.channels) {
    Channel c = src;
    if (c.sparse()) {
      c.bow_indptr.assign(src.bow_indptr.begin() + first, src.bow_indptr.begin() + end + 1);
      const int64_t lo = c.bow_indptr.front();
      for (int64_t& p : c.bow_indptr) p -= lo;
      c.bow_word.assign(src.bow_word.begin() + lo, src.bow_word.begin() + src.bow_indptr[end]);
      c.bow_weight.assign(src.bow_weight.begin() + lo,
                          src.bow_weight.begin() + src.bow_indptr[end]);
    } else if (c.element_type == ElementType::kFloat32) {
      c.f32.assign(src.f32.begin() + first * c.dimension, src.f32.begin() + end * c.dimension);
    } else {
      c.u8.assign(src.u8.begin() + first * c.dimension, src.u8.begin() + end * c.dimension);
    }
    m.channels.push_back(std::move(c));
  }
  m.vocabulary = full.vocabulary;
  m.matcher = full.matcher;
  PositionAndIndex(&m, full.grid.cell_size_m);
  map::Provenance p = full.provenance.front();
  p.config["shard"] = {{"index", k},
                       {"count", n},
                       {"first_frame", first},
                       {"end_frame", end},
                       {"total_frames", total}};
  m.provenance = {p};
  return m;
}

namespace {

template <typename T>
std::string VecDiff(const char* what, const std::vector<T>& a, const std::vector<T>& b) {
  if (a.size() != b.size()) {
    return std::string(what) + ": size " + std::to_string(a.size()) + " vs " +
           std::to_string(b.size());
  }
  for (size_t i = 0; i < a.size(); ++i) {
    if (!(a[i] == b[i])) return std::string(what) + ": element " + std::to_string(i) + " differs";
  }
  return "";
}

bool SameDouble(double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; }

}  // namespace

std::string ContentDifference(const RouteMap& a, const RouteMap& b) {
  if (a.image_width != b.image_width || a.image_height != b.image_height) return "image size";
  if (a.utm_zone != b.utm_zone || a.utm_north != b.utm_north) {
    return "utm zone " + std::to_string(a.utm_zone) + " vs " + std::to_string(b.utm_zone);
  }
  if (a.frames.size() != b.frames.size()) {
    return "frame count " + std::to_string(a.frames.size()) + " vs " +
           std::to_string(b.frames.size());
  }
  for (size_t i = 0; i < a.frames.size(); ++i) {
    const map::MapFrame &x = a.frames[i], &y = b.frames[i];
    const bool same =
        x.id == y.id && SameDouble(x.timestamp_s, y.timestamp_s) &&
        x.color_source == y.color_source && x.depth_source == y.depth_source &&
        x.infrared_source == y.infrared_source && SameDouble(x.fix.lat_deg, y.fix.lat_deg) &&
        SameDouble(x.fix.lon_deg, y.fix.lon_deg) && SameDouble(x.fix.alt_m, y.fix.alt_m) &&
        SameDouble(x.fix.accuracy_m, y.fix.accuracy_m) && SameDouble(x.easting_m, y.easting_m) &&
        SameDouble(x.northing_m, y.northing_m) && x.segment == y.segment;
    if (!same) return "frames[" + std::to_string(i) + "] ('" + x.id + "' vs '" + y.id + "')";
  }
  if (a.segments.size() != b.segments.size()) {
    return "segment count " + std::to_string(a.segments.size()) + " vs " +
           std::to_string(b.segments.size());
  }
  for (size_t s = 0; s < a.segments.size(); ++s) {
    const map::Segment &x = a.segments[s], &y = b.segments[s];
    if (x.name != y.name || x.source != y.source || x.first_frame != y.first_frame ||
        x.frame_count != y.frame_count) {
      return "segments[" + std::to_string(s) + "]";
    }
  }
  if (a.channels.size() != b.channels.size()) return "channel count";
  for (size_t c = 0; c < a.channels.size(); ++c) {
    const Channel &x = a.channels[c], &y = b.channels[c];
    if (x.name != y.name || x.kind != y.kind || x.modality != y.modality || x.metric != y.metric ||
        x.element_type != y.element_type || x.dimension != y.dimension || x.params != y.params) {
      return "channel header " + x.name + " vs " + y.name;
    }
    std::string d = VecDiff("f32", x.f32, y.f32);
    if (d.empty()) d = VecDiff("u8", x.u8, y.u8);
    if (d.empty()) d = VecDiff("bow_indptr", x.bow_indptr, y.bow_indptr);
    if (d.empty()) d = VecDiff("bow_word", x.bow_word, y.bow_word);
    if (d.empty()) d = VecDiff("bow_weight", x.bow_weight, y.bow_weight);
    if (!d.empty()) return x.name + ": " + d;
  }
  const map::VocabularyData &va = a.vocabulary, &vb = b.vocabulary;
  if (va.fingerprint != vb.fingerprint || va.branching != vb.branching || va.depth != vb.depth ||
      va.descriptor_bytes != vb.descriptor_bytes || va.node_parent != vb.node_parent ||
      va.node_descriptor != vb.node_descriptor || va.node_word != vb.node_word ||
      va.word_idf != vb.word_idf || va.params != vb.params) {
    return "vocabulary";
  }
  const map::MatcherParams &ma = a.matcher, &mb = b.matcher;
  if (ma.weights != mb.weights || ma.n_q != mb.n_q || ma.v_min != mb.v_min ||
      ma.v_max != mb.v_max || ma.threshold != mb.threshold ||
      ma.gnss_radius_m != mb.gnss_radius_m) {
    return "matcher params";
  }
  const map::GridIndex &ga = a.grid, &gb = b.grid;
  if (ga.cell_size_m != gb.cell_size_m || ga.cell_x != gb.cell_x || ga.cell_y != gb.cell_y ||
      ga.cell_offset != gb.cell_offset || ga.frame_index != gb.frame_index) {
    return "grid index";
  }
  return "";
}

}  // namespace mpr::test
