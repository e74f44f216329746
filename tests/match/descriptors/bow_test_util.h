// Shared by the BoW tests: random sparse BoW vectors.
#pragma once

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include "mpr/match/descriptors/orb_bow.h"

namespace mpr::match::test {

// A random L1-normalised sparse vector with up to `max_words` distinct words of `vocab`; raw
// weights are `min_weight` plus 0..999 before normalisation.
inline BowVector RandomBow(std::mt19937_64& rng, int vocab, int max_words, double min_weight) {
  std::vector<uint32_t> words;
  const int n = static_cast<int>(rng() % (max_words + 1));
  for (int i = 0; i < n; ++i) words.push_back(static_cast<uint32_t>(rng() % vocab));
  std::sort(words.begin(), words.end());
  words.erase(std::unique(words.begin(), words.end()), words.end());
  std::vector<double> w(words.size());
  double sum = 0;
  for (double& x : w) sum += (x = min_weight + static_cast<double>(rng() % 1000));
  BowVector v;
  for (size_t i = 0; i < words.size(); ++i) {
    v.emplace_back(words[i], static_cast<float>(w[i] / sum));
  }
  return v;
}

}  // namespace mpr::match::test
