#include "synthetic_map.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <catch2/catch.hpp>

#include "common/test_channels.h"
#include "mpr/map/core/geodesy.h"

namespace mpr::match::testing {

map::RouteMap SyntheticMap(std::mt19937_64& rng, const SyntheticMapOptions& options) {
  map::RouteMap m;
  const map::GnssFix origin{-27.4773, 153.0283, map::kNaN, map::kNaN};
  if (options.offset_m) {
    m.utm_zone = map::UtmZoneFor(origin.lat_deg, origin.lon_deg);
    m.utm_north = false;
  }
  int64_t n = 0;
  for (size_t s = 0; s < options.segment_sizes.size(); ++s) {
    map::Segment seg;
    seg.name = options.segment_prefix + std::to_string(s);
    seg.first_frame = n;
    seg.frame_count = options.segment_sizes[s];
    m.segments.push_back(seg);
    for (int64_t k = 0; k < options.segment_sizes[s]; ++k, ++n) {
      map::MapFrame f;
      f.id = "f" + std::to_string(n);
      f.segment = static_cast<int32_t>(s);
      if (options.offset_m) {
        const auto [east, north] = options.offset_m(static_cast<int>(s), k, n);
        f.fix = map::OffsetByMetres(origin, east, north);
        auto p = map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, m.utm_zone, m.utm_north);
        REQUIRE(p.ok());
        f.easting_m = p->easting_m;
        f.northing_m = p->northing_m;
      }
      m.frames.push_back(f);
    }
  }
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int> byte(0, 255), word(0, options.words - 1),
      len(options.min_words, options.max_words);
  map::Channel l2 = mpr::test::ChannelHeader("gist", "color", "l2", map::ElementType::kFloat32,
                                             options.l2_dimension);
  for (int64_t i = 0; i < n * l2.dimension; ++i) l2.f32.push_back(g(rng));
  map::Channel ham = mpr::test::ChannelHeader("ldb", "color", "hamming", map::ElementType::kUint8,
                                              options.hamming_bytes);
  for (int64_t i = 0; i < n * ham.dimension; ++i) ham.u8.push_back(static_cast<uint8_t>(byte(rng)));
  map::Channel bow =
      mpr::test::ChannelHeader("bow", "color", "bow_l1", map::ElementType::kFloat32, options.words);
  bow.bow_indptr.push_back(0);
  for (int64_t j = 0; j < n; ++j) {
    std::vector<uint32_t> words;
    const int count = len(rng);
    for (int e = 0; e < count; ++e) words.push_back(static_cast<uint32_t>(word(rng)));
    std::sort(words.begin(), words.end());
    words.erase(std::unique(words.begin(), words.end()), words.end());
    std::vector<float> w(words.size());
    float sum = 0;
    for (float& x : w) sum += (x = 0.1f + std::abs(g(rng)));
    for (size_t e = 0; e < words.size(); ++e) {
      bow.bow_word.push_back(words[e]);
      bow.bow_weight.push_back(w[e] / sum);
    }
    bow.bow_indptr.push_back(static_cast<int64_t>(bow.bow_word.size()));
  }
  m.channels = {l2, ham, bow};
  m.matcher.weights = options.weights;
  return m;
}

SyntheticMapOptions SmallMapOptions(std::vector<int64_t> segments) {
  SyntheticMapOptions o;
  o.segment_sizes = std::move(segments);
  o.l2_dimension = 16;
  o.hamming_bytes = 8;
  o.words = 60;
  o.min_words = 3;
  return o;
}

std::map<std::string, Descriptor> DescriptorsOf(const map::RouteMap& m, int64_t j) {
  std::map<std::string, Descriptor> out;
  for (const map::Channel& c : m.channels) {
    Descriptor d;
    if (c.metric == "l2") {
      d.f32.assign(c.f32.begin() + j * c.dimension, c.f32.begin() + (j + 1) * c.dimension);
    } else if (c.metric == "hamming") {
      d.u8.assign(c.u8.begin() + j * c.dimension, c.u8.begin() + (j + 1) * c.dimension);
    } else {
      for (int64_t e = c.bow_indptr[j]; e < c.bow_indptr[j + 1]; ++e) {
        d.bow.emplace_back(c.bow_word[e], c.bow_weight[e]);
      }
    }
    out[c.name] = d;
  }
  return out;
}

}  // namespace mpr::match::testing
