#include "map/reader/map_test_util.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "common/test_channels.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/grid_index.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::test {

using namespace mpr::map;

VocabularyData MakeRandomVocabulary(std::mt19937* rng, int branching, int depth,
                                    int descriptor_bytes) {
  VocabularyData v;
  v.branching = branching;
  v.depth = depth;
  v.descriptor_bytes = descriptor_bytes;
  std::uniform_int_distribution<int> kids(2, branching);
  std::uniform_int_distribution<int> byte(0, 255);
  std::bernoulli_distribution early_leaf(0.2);
  // Breadth-first: a queue of (node, level).
  v.node_parent.push_back(-1);
  std::vector<int> level = {0};
  for (size_t i = 0; i < v.node_parent.size(); ++i) {
    const bool expand = level[i] < depth && (level[i] == 0 || !early_leaf(*rng));
    if (!expand) continue;
    const int n = kids(*rng);
    for (int c = 0; c < n; ++c) {
      v.node_parent.push_back(static_cast<int32_t>(i));
      level.push_back(level[i] + 1);
    }
  }
  const size_t nodes = v.node_parent.size();
  std::vector<int> children(nodes, 0);
  for (size_t i = 1; i < nodes; ++i) ++children[v.node_parent[i]];
  v.node_descriptor.assign(nodes * descriptor_bytes, 0);
  for (size_t i = descriptor_bytes; i < v.node_descriptor.size(); ++i) {
    v.node_descriptor[i] = static_cast<uint8_t>(byte(*rng));
  }
  std::uniform_real_distribution<float> idf(0.0f, 5.0f);
  v.node_word.assign(nodes, -1);
  for (size_t i = 1; i < nodes; ++i) {
    if (children[i] == 0) {
      v.node_word[i] = static_cast<int32_t>(v.word_idf.size());
      v.word_idf.push_back(idf(*rng));
    }
  }
  v.params = {{"seed", static_cast<int>((*rng)() % 1000)}, {"orb", {{"features", 500}}}};
  v.fingerprint = ComputeVocabularyFingerprint(v);
  return v;
}

RouteMap MakeRandomMap(uint32_t seed, const RandomMapOptions& o) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  RouteMap map;
  map.image_width = 64 + static_cast<int>(rng() % 600);
  map.image_height = 48 + static_cast<int>(rng() % 400);

  const GnssFix starts[] = {{59.91, 10.75, 12.0, 3.0},
                            {-33.87, 151.21, 40.0, 5.0},
                            {47.0, 5.995, 300.0, 2.0},
                            {0.0003, 30.0, 1000.0, 4.0}};
  const GnssFix origin = starts[o.start % 4];
  int64_t next = 0;
  for (int s = 0; s < o.segments; ++s) {
    const int n = o.min_frames + static_cast<int>(rng() % (o.max_frames - o.min_frames + 1));
    Segment seg;
    seg.name = "traversal_" + std::to_string(s);
    seg.source = "/data/route/" + seg.name + ".csv";
    seg.first_frame = next;
    seg.frame_count = n;
    map.segments.push_back(seg);
    GnssFix pos = OffsetByMetres(origin, 20 * (unit(rng) - 0.5), 20 * (unit(rng) - 0.5));
    double heading = unit(rng) * 2 * M_PI;
    const double t0 = 1.6e9 + s * 3600.0;
    for (int i = 0; i < n; ++i) {
      heading += 0.3 * (unit(rng) - 0.5);
      const double step = 1.0 + 7.0 * unit(rng);
      // Head east at the zone boundary, south at the equator, so the routes cross them.
      const double east = o.start == 2 ? step : step * std::sin(heading);
      const double north = o.start == 3 ? -step : step * std::cos(heading);
      pos = OffsetByMetres(pos, east, north);
      MapFrame f;
      f.id = "s" + std::to_string(s) + "_f" + std::to_string(i) + (i % 7 == 3 ? "_\xc3\xb8" : "");
      f.timestamp_s = i % 11 == 5 ? kNaN : t0 + 0.1 * i;
      f.color_source = "color/" + std::to_string(i) + ".png";
      f.depth_source = i % 2 ? "depth/" + std::to_string(i) + ".png" : "";
      f.infrared_source = i % 3 ? "ir/" + std::to_string(i) + ".png" : "";
      if (unit(rng) < o.fix_fraction) {
        f.fix = pos;
        if (i % 4 == 1) f.fix.alt_m = kNaN;
        if (i % 5 == 2) f.fix.accuracy_m = kNaN;
      }
      f.segment = s;
      map.frames.push_back(f);
    }
    next += n;
  }
  std::vector<GnssFix> fixes;
  for (const MapFrame& f : map.frames) fixes.push_back(f.fix);
  Result<std::pair<int, bool>> zone = ChooseMapZone(fixes);
  if (zone.ok()) {
    map.utm_zone = zone->first;
    map.utm_north = zone->second;
  }
  std::vector<double> east(map.frames.size(), kNaN), north(map.frames.size(), kNaN);
  if (zone.ok()) {
    Status st = ProjectFixes(fixes, map.utm_zone, map.utm_north, &east, &north);
    if (!st.ok()) throw std::runtime_error(st.ToString());
  }
  for (size_t i = 0; i < map.frames.size(); ++i) {
    map.frames[i].easting_m = east[i];
    map.frames[i].northing_m = north[i];
  }
  Result<GridIndex> grid = GridIndex::Build(east, north, 5.0 + 25.0 * unit(rng));
  if (!grid.ok()) throw std::runtime_error(grid.status().ToString());
  map.grid = std::move(grid).value();

  const size_t n = map.frames.size();
  if (o.dense_f32) {
    Channel c = ChannelHeader("gist", "color", "l2", ElementType::kFloat32, 8 + rng() % 57);
    c.params = {{"orientations", 8}, {"scales", {1, 2.5, 4}}, {"name", "gist \xe2\x9c\x93"}};
    if (o.gist_storage == Quantization::kNone) {
      c.f32.resize(n * c.dimension);
      for (float& x : c.f32) x = normal(rng);
    } else {
      c.element_type = ElementType::kUint8;
      c.quantization = o.gist_storage;
      for (int64_t d = 0; d < c.dimension; ++d) {
        c.quant_offset.push_back(normal(rng));
        c.quant_scale.push_back(d % 7 == 3 ? 0.0f : 0.01f + 0.1f * static_cast<float>(unit(rng)));
      }
      const bool q4 = o.gist_storage == Quantization::kQ4;
      const size_t row = q4 ? (c.dimension + 1) / 2 : c.dimension;
      c.u8.resize(n * row);
      for (size_t j = 0; j < n; ++j) {
        for (size_t k = 0; k < row; ++k) {
          uint8_t b = static_cast<uint8_t>(rng());
          // An odd dimension leaves the last high nibble of a q4 row unused (0).
          if (q4 && c.dimension % 2 == 1 && k + 1 == row) b &= 0x0F;
          c.u8[j * row + k] = b;
        }
      }
    }
    map.channels.push_back(c);
  }
  if (o.dense_u8) {
    Channel c = ChannelHeader("ldb", "infrared", "hamming", ElementType::kUint8, 32);
    c.params = {{"patch", 64}, {"levels", 3}};
    c.u8.resize(n * c.dimension);
    for (uint8_t& x : c.u8) x = static_cast<uint8_t>(rng());
    map.channels.push_back(c);
  }
  if (o.bow) {
    map.vocabulary = MakeRandomVocabulary(&rng, 3 + rng() % 3, 2 + rng() % 2, 32);
    Channel c =
        ChannelHeader("bow", "color", "bow_l1", ElementType::kFloat32, map.vocabulary.num_words());
    c.params = nlohmann::json::object();
    c.bow_indptr.push_back(0);
    for (size_t r = 0; r < n; ++r) {
      // Some rows empty (frames without features).
      const int entries =
          r % 9 == 4 ? 0 : static_cast<int>(rng() % std::min<int64_t>(12, c.dimension)) + 1;
      std::set<uint32_t> words;
      while (static_cast<int>(words.size()) < entries) words.insert(rng() % c.dimension);
      std::vector<double> w;
      double sum = 0;
      for (size_t k = 0; k < words.size(); ++k) {
        w.push_back(0.05 + unit(rng));
        sum += w.back();
      }
      size_t k = 0;
      for (uint32_t word : words) {
        c.bow_word.push_back(word);
        c.bow_weight.push_back(static_cast<float>(w[k++] / sum));
      }
      c.bow_indptr.push_back(static_cast<int64_t>(c.bow_word.size()));
    }
    map.channels.push_back(c);
  }
  for (const Channel& c : map.channels) map.matcher.weights[c.name] = 2.0 * unit(rng);
  map.matcher.n_q = 1 + rng() % 20;
  map.matcher.v_min = 0.3 + 0.2 * unit(rng);
  map.matcher.v_max = 2.0 + unit(rng);
  map.matcher.threshold = 0.9 * unit(rng);
  map.matcher.gnss_radius_m = 5.0 + 25.0 * unit(rng);
  // A calibrated threshold (maptune --write) in two of three maps, with its decision's revision
  // in one of those.
  if (rng() % 3 != 0) {
    map.matcher.confidence_threshold = 0.99 * unit(rng);
    if (rng() % 2 == 0) map.matcher.decision_revision = 1 + static_cast<int32_t>(rng() % 20);
  }
  if (o.networks > 0) {
    Channel c = ChannelHeader("cnn", "color", "l2", ElementType::kFloat32, 16);
    c.params = {{"model_path", "/models/net0.onnx"}, {"other_sha256", nlohmann::json::array()}};
    for (int k = 0; k < o.networks; ++k) {
      EmbeddedNetwork e;
      e.file_name = "net" + std::to_string(k) + ".onnx";
      e.bytes.resize(1 + rng() % 5000);
      for (uint8_t& b : e.bytes) b = static_cast<uint8_t>(rng());
      e.sha256 = Sha256Hex(e.bytes.data(), e.bytes.size());
      if (k == 0) {
        c.params["model_sha256"] = e.sha256;
      } else {
        c.params["other_sha256"].push_back(e.sha256);
      }
      map.networks.push_back(std::move(e));
    }
    std::sort(
        map.networks.begin(), map.networks.end(),
        [](const EmbeddedNetwork& a, const EmbeddedNetwork& b) { return a.sha256 < b.sha256; });
    c.f32.resize(n * c.dimension);
    for (float& x : c.f32) x = normal(rng);
    map.channels.push_back(c);
  }
  if (o.provenance) {
    for (int p = 0; p < 2; ++p) {
      Provenance prov;
      prov.tool = p == 0 ? "mapbuild" : "mapmerge";
      prov.tool_version = "0.1." + std::to_string(p);
      prov.created_utc = "2026-12-13T22:58:5" + std::to_string(p) + "Z";
      prov.config = {{"gnss_radius_m", 15.0},
                     {"channels", {"gist/color", "bow/color"}},
                     {"nested", {{"x", nullptr}, {"y", true}}}};
      for (int k = 0; k < 1 + p; ++k) {
        const std::string payload = "input" + std::to_string(rng());
        prov.inputs.push_back({"traversal", "/data/t" + std::to_string(k) + ".csv",
                               k == 0 ? Sha256Hex(payload.data(), payload.size()) : ""});
      }
      if (p == 1) prov.skipped_frames = {"img_7.png: unreadable image", "img_9.png: no fix"};
      map.provenance.push_back(prov);
    }
  }
  if (o.calibration && !map.frames.empty()) {
    map::CalibrationData& c = map.calibration;
    c.walk_length = 4;
    c.exclusion_radius_frames = 3;
    c.rival_radius_frames = 2;
    c.max_pseudo_queries = 50;
    c.same_place_radius_m = 12.5;
    const int64_t n = static_cast<int64_t>(map.frames.size());
    for (int64_t j = 0; j < std::min<int64_t>(n, 12); ++j) {
      c.frame.push_back(j);
      c.walk_start.push_back(j % 4 == 0 ? 1 : 0);
    }
    for (const map::Channel& ch : map.channels) {
      map::CalibrationChannelData cc;
      cc.channel = ch.name;
      for (size_t k = 0; k < c.frame.size(); ++k) {
        cc.best.push_back(k % 5 == 0 ? -1 : static_cast<int64_t>(rng() % n));
        cc.ratio.push_back(static_cast<float>(rng() % 1001) / 1000.0f);
      }
      c.channels.push_back(std::move(cc));
    }
  }
  if (o.ann && !map.frames.empty()) {
    // Random links in the stored layout (route_map.h); not a searched graph, only valid.
    const int64_t n = static_cast<int64_t>(map.frames.size());
    for (const map::Channel& ch : map.channels) {
      if (ch.sparse()) continue;
      map::AnnIndexData a;
      a.channel = ch.name;
      a.m = 2 + static_cast<int32_t>(rng() % 4);
      a.ef_construction = 10 + static_cast<int32_t>(rng() % 50);
      a.offsets.push_back(0);
      for (int64_t j = 0; j < n; ++j) {
        const int32_t levels = rng() % 4 == 0 ? 1 + static_cast<int32_t>(rng() % 3) : 1;
        a.levels.push_back(levels);
        a.offsets.push_back(a.offsets.back() + 2 * a.m + (levels - 1) * a.m);
      }
      a.max_level = *std::max_element(a.levels.begin(), a.levels.end()) - 1;
      for (int64_t j = 0; j < n; ++j) {
        if (a.levels[static_cast<size_t>(j)] == a.max_level + 1)
          a.entry_point = static_cast<int32_t>(j);
      }
      for (int64_t k = 0; k < a.offsets.back(); ++k) {
        a.neighbors.push_back(rng() % 5 == 0 ? -1 : static_cast<int32_t>(rng() % n));
      }
      map.ann.push_back(std::move(a));
    }
  }
  return map;
}

}  // namespace mpr::test
