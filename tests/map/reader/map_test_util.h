// Random, valid route maps for the map I/O tests (and the make_test_map helper program).
#pragma once

#include <cstdint>
#include <random>
#include <string>

#include "mpr/map/core/route_map.h"

namespace mpr::test {

/// What MakeRandomMap generates.
struct RandomMapOptions {
  int segments = 3;    ///< Number of segments (0 => no frames at all).
  int min_frames = 1;  ///< Frames per segment, uniform in [min_frames, max_frames].
  int max_frames = 40;
  double fix_fraction = 0.8;  ///< Probability that a frame has a GNSS fix (0 => no fixes).
  bool dense_f32 = true;      ///< Add gist/color (l2, float32).
  bool dense_u8 = true;       ///< Add ldb/infrared (hamming, uint8).
  bool bow = true;            ///< Add bow/color (sparse) and a vocabulary.
  bool provenance = true;     ///< Add provenance entries.
  bool calibration = false;   ///< Add a (random but valid) calibration null sample.
  /// Storage of gist/color: kNone float32 rows, or random q8/q4 codes with random per-dimension
  /// offsets and scales (some scales 0).
  mpr::map::Quantization gist_storage = mpr::map::Quantization::kNone;
  bool ann = false;  ///< Add a random graph of valid layout to each dense channel.
  int networks = 0;  ///< Embedded network files (random bytes), each referred to by
                     ///< the params (model_sha256) of one added cnn/color channel.
  int start = 0;     ///< Start position: 0 Oslo (32N), 1 Sydney (56S), 2 astride the
                     ///< zone 31/32 boundary near 6 E, 3 near the equator.
};

/// A random map satisfying every invariant (ValidateRouteMap passes).
mpr::map::RouteMap MakeRandomMap(uint32_t seed, const RandomMapOptions& options = {});

/// A random valid vocabulary tree (fingerprint set).
mpr::map::VocabularyData MakeRandomVocabulary(std::mt19937* rng, int branching, int depth,
                                              int descriptor_bytes);

/// Field-by-field comparison (NaN == NaN, floats bit-exact); REQUIREs with messages.
void RequireMapsEqual(const mpr::map::RouteMap& a, const mpr::map::RouteMap& b);
/// The same for one channel (header, rows and quantisation).
void RequireChannelsEqual(const mpr::map::Channel& a, const mpr::map::Channel& b);
void RequireVocabulariesEqual(const mpr::map::VocabularyData& a, const mpr::map::VocabularyData& b);

}  // namespace mpr::test
