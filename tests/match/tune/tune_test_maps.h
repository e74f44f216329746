// Small hand-made maps shared by the tuner's tests (tuning_test, tune_eval_consistency_test).
#pragma once

#include <cstdint>
#include <random>

#include <catch2/catch.hpp>

#include "common/test_channels.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/route_map.h"

namespace mpr::match::testing {

/// Gives `m`, whose frames are already there, two equally weighted dense color channels of
/// random rows drawn from `rng`: gist/color (8 standard-normal floats per frame), then
/// ldb/color (4 random bytes per frame). No BoW, so the map needs no vocabulary.
inline void AddRandomDenseChannels(std::mt19937_64* rng, map::RouteMap* m) {
  const int64_t n = static_cast<int64_t>(m->frames.size());
  std::normal_distribution<float> g(0, 1);
  map::Channel a = mpr::test::ChannelHeader("gist", "color", "l2", map::ElementType::kFloat32, 8);
  for (int64_t k = 0; k < n * a.dimension; ++k) a.f32.push_back(g(*rng));
  map::Channel b = mpr::test::ChannelHeader("ldb", "color", "hamming", map::ElementType::kUint8, 4);
  for (int64_t k = 0; k < n * b.dimension; ++k) b.u8.push_back(static_cast<uint8_t>((*rng)()));
  m->channels = {a, b};
  m->matcher.weights = {{"gist/color", 1.0}, {"ldb/color", 1.0}};
}

/// Puts frame j of `m` at 59.9 + j * 1e-4 degrees north, 10.75 east (about 11 m apart along a
/// meridian) with its UTM coordinates, and sets the map's zone (32 north).
inline void PlaceAlongMeridian(map::RouteMap* m) {
  m->utm_zone = 32;
  m->utm_north = true;
  for (size_t j = 0; j < m->frames.size(); ++j) {
    map::MapFrame& f = m->frames[j];
    f.fix.lat_deg = 59.9 + static_cast<double>(j) * 1e-4;
    f.fix.lon_deg = 10.75;
    auto u = map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, 32, true);
    REQUIRE(u.ok());
    f.easting_m = u->easting_m;
    f.northing_m = u->northing_m;
  }
}

}  // namespace mpr::match::testing
