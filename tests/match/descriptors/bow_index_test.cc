#include "mpr/match/descriptors/bow_index.h"

#include <algorithm>
#include <random>
#include <vector>

#include <catch2/catch.hpp>

#include "match/descriptors/bow_test_util.h"
#include "mpr/match/descriptors/orb_bow.h"

namespace mpr::match {
namespace {

BowVector RandomBow(std::mt19937_64& rng, int vocab, int max_words) {
  return test::RandomBow(rng, vocab, max_words, /*min_weight=*/1.0);
}

map::Channel MakeChannel(const std::vector<BowVector>& rows) {
  map::Channel c;
  c.name = "bow/color";
  c.kind = "bow";
  c.bow_indptr.push_back(0);
  for (const BowVector& r : rows) {
    for (const auto& [w, x] : r) {
      c.bow_word.push_back(w);
      c.bow_weight.push_back(x);
    }
    c.bow_indptr.push_back(static_cast<int64_t>(c.bow_word.size()));
  }
  return c;
}

std::pair<int64_t, double> BruteBest(const std::vector<BowVector>& rows, const BowVector& q,
                                     const std::vector<int64_t>& candidates) {
  int64_t best = -1;
  double score = 0;
  for (int64_t r : candidates) {
    if (r < 0 || r >= static_cast<int64_t>(rows.size())) continue;
    const double s = BowSimilarity(q, rows[r]);
    if (best < 0 || s > score || (s == score && r < best)) {
      best = r;
      score = s;
    }
  }
  return {best, score};
}

TEST_CASE("inverted index scores equal a brute-force scan", "[bow_index]") {
  std::mt19937_64 rng(17);
  const int vocab = 400;
  std::vector<BowVector> rows;
  for (int i = 0; i < 300; ++i) rows.push_back(RandomBow(rng, vocab, i % 17 == 0 ? 0 : 40));
  // Duplicate rows to create exact ties.
  rows[200] = rows[100];
  rows[250] = rows[100];
  const map::Channel channel = MakeChannel(rows);
  auto index = BowInvertedIndex::Build(channel, vocab);
  REQUIRE(index.ok());
  CHECK(index->num_rows() == 300);
  CHECK(index->num_words() == vocab);

  std::vector<int64_t> all(rows.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int64_t>(i);
  for (int t = 0; t < 200; ++t) {
    const BowVector q = t == 0 ? rows[100] : RandomBow(rng, vocab, t % 2 ? 40 : 200);
    const std::vector<double> scores = index->Scores(q);
    REQUIRE(scores.size() == rows.size());
    for (size_t r = 0; r < rows.size(); ++r) REQUIRE(scores[r] == BowSimilarity(q, rows[r]));

    const auto best = index->Best(q, nullptr);
    REQUIRE(best == BruteBest(rows, q, all));

    // Candidate lists of every size exercise both strategies (merge per row, postings walk).
    for (int size : {0, 1, 3, 20, 150, 300}) {
      std::vector<int64_t> cand = all;
      std::shuffle(cand.begin(), cand.end(), rng);
      cand.resize(size);
      std::sort(cand.begin(), cand.end());
      const auto got = index->Best(q, &cand);
      REQUIRE(got == BruteBest(rows, q, cand));
      if (size == 0) CHECK(got.first == -1);
    }
  }
  // Ties go to the lowest row: rows 100, 200 and 250 are identical.
  const auto tie = index->Best(rows[100], nullptr);
  CHECK(tie.first == 100);
  CHECK(tie.second == Approx(1.0).margin(1e-6));
  const std::vector<int64_t> late = {150, 200, 250};
  CHECK(index->Best(rows[100], &late).first == 200);
}

TEST_CASE("inverted index candidate edge cases", "[bow_index]") {
  std::mt19937_64 rng(3);
  std::vector<BowVector> rows;
  for (int i = 0; i < 50; ++i) rows.push_back(RandomBow(rng, 100, 20));
  const map::Channel channel = MakeChannel(rows);
  auto index = BowInvertedIndex::Build(channel, 100);
  REQUIRE(index.ok());
  const BowVector q = RandomBow(rng, 100, 20);

  // Unsorted candidates and rows out of range are handled (the latter ignored).
  const std::vector<int64_t> unsorted = {40, 3, 17, 3, 99, -2};
  CHECK(index->Best(q, &unsorted) == BruteBest(rows, q, unsorted));
  const std::vector<int64_t> outside = {-1, 50, 1000};
  CHECK(index->Best(q, &outside).first == -1);

  // Empty query: every row scores 0; the lowest considered row is returned.
  CHECK(index->Best({}, nullptr) == std::make_pair(int64_t{0}, 0.0));
  const std::vector<int64_t> some = {7, 9};
  CHECK(index->Best({}, &some) == std::make_pair(int64_t{7}, 0.0));
  // Query words beyond the vocabulary match nothing.
  const BowVector beyond = {{5000, 1.0f}};
  for (double s : index->Scores(beyond)) CHECK(s == 0.0);

  // An empty map.
  const map::Channel empty = MakeChannel({});
  auto e = BowInvertedIndex::Build(empty, 100);
  REQUIRE(e.ok());
  CHECK(e->num_rows() == 0);
  CHECK(e->Best(q, nullptr).first == -1);
  CHECK(e->Scores(q).empty());
}

TEST_CASE("inverted index refuses a malformed CSR channel, naming the row", "[bow_index]") {
  const std::vector<BowVector> rows = {
      {{1, 0.5f}, {3, 0.5f}}, {{2, 1.0f}}, {{0, 0.25f}, {4, 0.75f}}};
  map::Channel c = MakeChannel(rows);
  REQUIRE(BowInvertedIndex::Build(c, 5).ok());

  auto r = BowInvertedIndex::Build(c, 4);  // Word 4 out of range.
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("row 2"));
  CHECK_THAT(r.status().message(), Catch::Contains("bow/color"));

  map::Channel x = c;
  std::swap(x.bow_word[0], x.bow_word[1]);  // Not increasing in row 0.
  r = BowInvertedIndex::Build(x, 5);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("row 0"));

  x = c;
  x.bow_weight[2] = 0.0f;
  r = BowInvertedIndex::Build(x, 5);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("row 1"));

  x = c;
  x.bow_indptr.back() = 4;
  CHECK(!BowInvertedIndex::Build(x, 5).ok());
  x = c;
  x.bow_indptr.clear();
  CHECK(!BowInvertedIndex::Build(x, 5).ok());
  x = c;
  x.bow_weight.pop_back();
  CHECK(!BowInvertedIndex::Build(x, 5).ok());
  x = c;
  x.bow_indptr[1] = 3;
  x.bow_indptr[2] = 2;
  CHECK(!BowInvertedIndex::Build(x, 5).ok());
  // Ends right, but row 0 points past the entries (5): refused before row 0 is read.
  x = c;
  x.bow_indptr[1] = 10;
  r = BowInvertedIndex::Build(x, 5);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("bow_indptr[1] = 10 exceeds the 5 entries"));
}

}  // namespace
}  // namespace mpr::match
