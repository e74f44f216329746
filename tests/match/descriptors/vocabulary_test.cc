#include "mpr/match/descriptors/vocabulary.h"

#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>
#include <set>
#include <vector>

#include <catch2/catch.hpp>

namespace mpr::match {
namespace {

constexpr int kBytes = 32;

int NaiveHamming(const uint8_t* a, const uint8_t* b, int bytes) {
  int d = 0;
  for (int i = 0; i < bytes; ++i) {
    for (int bit = 0; bit < 8; ++bit) d += ((a[i] >> bit) & 1) != ((b[i] >> bit) & 1);
  }
  return d;
}

std::vector<uint8_t> RandomDescriptor(std::mt19937_64& rng) {
  std::vector<uint8_t> d(kBytes);
  for (auto& b : d) b = static_cast<uint8_t>(rng() & 0xff);
  return d;
}

// `images` images, each with `per_image` descriptors that are noisy copies (`flips` random bit
// flips) of one of `prototypes` random prototypes; label[i][r] = prototype of row r.
struct Clustered {
  std::vector<std::vector<uint8_t>> prototypes;
  std::vector<cv::Mat> images;
  std::vector<std::vector<int>> label;
};

Clustered MakeClustered(int prototypes, int images, int per_image, int flips, uint64_t seed) {
  std::mt19937_64 rng(seed);
  Clustered c;
  for (int p = 0; p < prototypes; ++p) c.prototypes.push_back(RandomDescriptor(rng));
  for (int i = 0; i < images; ++i) {
    cv::Mat m(per_image, kBytes, CV_8UC1);
    std::vector<int> labels;
    for (int r = 0; r < per_image; ++r) {
      const int p = static_cast<int>(rng() % prototypes);
      labels.push_back(p);
      std::vector<uint8_t> d = c.prototypes[p];
      for (int f = 0; f < flips; ++f) {
        const int bit = static_cast<int>(rng() % (kBytes * 8));
        d[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
      }
      std::copy(d.begin(), d.end(), m.ptr<uint8_t>(r));
    }
    c.images.push_back(m);
    c.label.push_back(labels);
  }
  return c;
}

std::vector<cv::Mat> RandomImages(int images, int per_image, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<cv::Mat> out;
  for (int i = 0; i < images; ++i) {
    cv::Mat m(per_image, kBytes, CV_8UC1);
    for (int r = 0; r < per_image; ++r) {
      for (int b = 0; b < kBytes; ++b) m.at<uint8_t>(r, b) = static_cast<uint8_t>(rng() & 0xff);
    }
    out.push_back(m);
  }
  return out;
}

// A vocabulary of `branching` x `depth` trained on `images` with `seed` (other options default).
map::VocabularyData Trained(const std::vector<cv::Mat>& images, int branching, int depth,
                            uint64_t seed = VocabularyOptions().seed) {
  VocabularyOptions o;
  o.branching = branching;
  o.depth = depth;
  o.seed = seed;
  auto v = TrainVocabulary(images, o);
  REQUIRE(v.ok());
  return std::move(v).value();
}

// Reference descent: children found by scanning node_parent, nearest by a naive bit count, ties
// to the lowest node index.
uint32_t BruteForceQuantize(const map::VocabularyData& v, const uint8_t* d) {
  int32_t node = 0;
  while (true) {
    int32_t best = -1;
    int best_d = 1 << 30;
    for (int32_t c = 0; c < static_cast<int32_t>(v.node_parent.size()); ++c) {
      if (v.node_parent[c] != node) continue;
      const int dist = NaiveHamming(d, &v.node_descriptor[static_cast<size_t>(c) * kBytes], kBytes);
      if (dist < best_d) {
        best_d = dist;
        best = c;
      }
    }
    if (best < 0) return static_cast<uint32_t>(v.node_word[node]);
    node = best;
  }
}

bool SameContent(const map::VocabularyData& a, const map::VocabularyData& b) {
  return a.branching == b.branching && a.depth == b.depth &&
         a.descriptor_bytes == b.descriptor_bytes && a.node_parent == b.node_parent &&
         a.node_descriptor == b.node_descriptor && a.node_word == b.node_word &&
         a.word_idf == b.word_idf;
}

TEST_CASE("k-majority clustering separates well-separated Hamming clusters", "[vocabulary]") {
  const Clustered c = MakeClustered(/*prototypes=*/6, /*images=*/20, /*per_image=*/60,
                                    /*flips=*/12, /*seed=*/7);
  VocabularyOptions o;
  o.branching = 6;
  o.depth = 1;
  const int seed = GENERATE(range(0, 20));
  o.seed = static_cast<uint64_t>(seed);
  auto v = TrainVocabulary(c.images, o);
  REQUIRE(v.ok());
  REQUIRE(v->num_words() == 6);
  auto voc = Vocabulary::Create(&*v);
  REQUIRE(voc.ok());
  // Every prototype's copies fall into one word, and different prototypes into different words.
  std::vector<std::set<uint32_t>> words_of(6);
  for (size_t i = 0; i < c.images.size(); ++i) {
    for (int r = 0; r < c.images[i].rows; ++r) {
      words_of[c.label[i][r]].insert(voc->Quantize(c.images[i].ptr<uint8_t>(r)));
    }
  }
  std::set<uint32_t> all;
  for (const auto& w : words_of) {
    REQUIRE(w.size() == 1);
    all.insert(*w.begin());
  }
  CHECK(all.size() == 6);
  // Each centre is the bitwise majority of ~200 copies with 12 random flips: the prototype.
  for (int p = 0; p < 6; ++p) {
    const uint32_t w = *words_of[p].begin();
    int32_t node = -1;
    for (size_t n = 0; n < v->node_word.size(); ++n) {
      if (v->node_word[n] == static_cast<int32_t>(w)) node = static_cast<int32_t>(n);
    }
    REQUIRE(node > 0);
    CHECK(NaiveHamming(&v->node_descriptor[node * kBytes], c.prototypes[p].data(), kBytes) <= 1);
  }
  // All 6 prototypes appear in (nearly) all 20 images: IDF = log(20 / n_w) is small.
  for (float idf : v->word_idf) {
    CHECK(idf >= 0.0f);
    CHECK(idf < std::log(20.0f / 15.0f));
  }
}

TEST_CASE("vocabulary training is deterministic for a seed, whatever the thread count",
          "[vocabulary]") {
  // 12000 descriptors: the root (>= 8192 members) takes the multi-threaded path.
  const std::vector<cv::Mat> images = RandomImages(30, 400, 11);
  VocabularyOptions o;
  o.branching = 5;
  o.depth = 3;
  o.max_iterations = 4;
  o.seed = 42;
  auto a = TrainVocabulary(images, o);
  REQUIRE(a.ok());
  std::vector<std::pair<size_t, size_t>> calls;
  auto b = TrainVocabulary(images, o,
                           [&](size_t done, size_t total) { calls.emplace_back(done, total); });
  REQUIRE(b.ok());
  REQUIRE(!calls.empty());
  CHECK(calls.back() == std::make_pair(size_t{4}, size_t{4}));  // depth 3 + IDF.
  for (size_t i = 1; i < calls.size(); ++i) CHECK(calls[i].first > calls[i - 1].first);
  o.threads = 2;
  auto c = TrainVocabulary(images, o);
  REQUIRE(c.ok());
  o.threads = 3;
  auto d = TrainVocabulary(images, o);
  REQUIRE(d.ok());
  CHECK(SameContent(*a, *b));
  CHECK(SameContent(*a, *c));
  CHECK(SameContent(*a, *d));
  CHECK(a->fingerprint == c->fingerprint);
  CHECK(a->fingerprint == VocabularyFingerprint(*a));
  CHECK(a->fingerprint.size() == 64);
  CHECK(a->num_words() > 25);
  CHECK(a->num_words() <= 125);
  CHECK(a->params["training"]["seed"] == 42);
  CHECK(a->params["num_descriptors"] == 12000);

  SECTION("another seed gives another vocabulary") {
    o.seed = 43;
    auto e = TrainVocabulary(images, o);
    REQUIRE(e.ok());
    CHECK(e->fingerprint != a->fingerprint);
  }
  SECTION("a seeded subsample is deterministic too") {
    o.max_descriptors = 3000;
    o.threads = 1;
    auto s1 = TrainVocabulary(images, o);
    o.threads = 2;
    auto s2 = TrainVocabulary(images, o);
    REQUIRE(s1.ok());
    REQUIRE(s2.ok());
    CHECK(SameContent(*s1, *s2));
    CHECK(s1->params["num_clustered"] == 3000);
    CHECK(s1->fingerprint != a->fingerprint);
    CHECK(Vocabulary::Create(&*s1).ok());
  }
}

TEST_CASE("the fingerprint changes when the vocabulary does", "[vocabulary]") {
  const map::VocabularyData v = Trained(RandomImages(6, 100, 5), 4, 2);
  const std::string fp = VocabularyFingerprint(v);
  CHECK(fp == v.fingerprint);

  map::VocabularyData x = v;
  x.params["note"] = "params are not content";
  x.fingerprint = "stale";
  CHECK(VocabularyFingerprint(x) == fp);

  x = v;
  x.node_descriptor[kBytes + 3] ^= 0x10;  // One centre bit.
  CHECK(VocabularyFingerprint(x) != fp);
  x = v;
  x.word_idf[0] = std::nextafter(x.word_idf[0], 100.0f);  // One IDF ulp.
  CHECK(VocabularyFingerprint(x) != fp);
  x = v;
  x.branching += 1;
  CHECK(VocabularyFingerprint(x) != fp);
  x = v;
  std::swap(x.node_word[x.node_word.size() - 1], x.node_word[x.node_word.size() - 2]);
  CHECK(VocabularyFingerprint(x) != fp);
}

TEST_CASE("Quantize equals a brute-force descent", "[vocabulary]") {
  const std::vector<cv::Mat> images = RandomImages(10, 300, 9);
  const map::VocabularyData v = Trained(images, 6, 3, /*seed=*/1);
  auto voc = Vocabulary::Create(&v);
  REQUIRE(voc.ok());
  std::mt19937_64 rng(123);
  for (int t = 0; t < 2000; ++t) {
    const std::vector<uint8_t> d = RandomDescriptor(rng);
    REQUIRE(voc->Quantize(d.data()) == BruteForceQuantize(v, d.data()));
  }
  // Training descriptors too (they have exact or near ties with centres).
  for (int r = 0; r < images[0].rows; ++r) {
    REQUIRE(voc->Quantize(images[0].ptr<uint8_t>(r)) ==
            BruteForceQuantize(v, images[0].ptr<uint8_t>(r)));
  }
  // Ties go to the lowest child: a descriptor equidistant from all root children.
  map::VocabularyData tie;
  tie.branching = 2;
  tie.depth = 1;
  tie.node_parent = {-1, 0, 0};
  tie.node_descriptor.assign(3 * kBytes, 0);
  tie.node_descriptor[kBytes] = 0x01;      // Child 1: bit 0 set.
  tie.node_descriptor[2 * kBytes] = 0x02;  // Child 2: bit 1 set.
  tie.node_word = {-1, 0, 1};
  tie.word_idf = {1.0f, 1.0f};
  auto tv = Vocabulary::Create(&tie);
  REQUIRE(tv.ok());
  const std::vector<uint8_t> zero(kBytes, 0);
  CHECK(tv->Quantize(zero.data()) == 0);
}

TEST_CASE("IDF is log(N / images containing the word) and Transform weights tf-idf",
          "[vocabulary]") {
  const Clustered c = MakeClustered(4, 8, 30, 6, 21);
  // Make prototype 3 appear only in image 0 and 1: replace its rows elsewhere with prototype 0.
  std::vector<cv::Mat> images;
  for (size_t i = 0; i < c.images.size(); ++i) {
    cv::Mat m = c.images[i].clone();
    for (int r = 0; r < m.rows; ++r) {
      if (c.label[i][r] == 3 && i >= 2) {
        std::copy(c.prototypes[0].begin(), c.prototypes[0].end(), m.ptr<uint8_t>(r));
      }
    }
    images.push_back(m);
  }
  const map::VocabularyData v = Trained(images, 4, 1);
  auto voc = Vocabulary::Create(&v);
  REQUIRE(voc.ok());
  // Reference document frequencies by quantising every image.
  std::vector<int> df(v.num_words(), 0);
  for (const cv::Mat& m : images) {
    std::set<uint32_t> seen;
    for (int r = 0; r < m.rows; ++r) seen.insert(voc->Quantize(m.ptr<uint8_t>(r)));
    for (uint32_t w : seen) ++df[w];
  }
  for (int64_t w = 0; w < v.num_words(); ++w) {
    REQUIRE(df[w] > 0);
    CHECK(v.word_idf[w] == Approx(std::log(8.0 / df[w])).margin(1e-6));
  }
  const uint32_t rare = voc->Quantize(c.prototypes[3].data());
  CHECK(df[rare] == 2);

  // Transform of image 0: tf * idf, L1-normalised, sorted, zero weights dropped.
  const BowVector bow = voc->Transform(images[0]);
  REQUIRE(!bow.empty());
  double sum = 0;
  for (size_t i = 0; i < bow.size(); ++i) {
    if (i > 0) CHECK(bow[i].first > bow[i - 1].first);
    CHECK(bow[i].second > 0);
    sum += bow[i].second;
  }
  CHECK(sum == Approx(1.0).margin(1e-6));
  std::vector<double> expect(v.num_words(), 0.0);
  for (int r = 0; r < images[0].rows; ++r) {
    expect[voc->Quantize(images[0].ptr<uint8_t>(r))] += 1.0 / images[0].rows;
  }
  double norm = 0;
  for (int64_t w = 0; w < v.num_words(); ++w) {
    expect[w] *= v.word_idf[w];
    norm += expect[w];
  }
  for (const auto& [w, x] : bow) CHECK(x == Approx(expect[w] / norm).margin(1e-6));

  CHECK(voc->Transform(cv::Mat()).empty());
  CHECK(voc->Transform(cv::Mat(3, 16, CV_8UC1, cv::Scalar(0))).empty());
  CHECK(!voc->CheckDescriptors(cv::Mat(3, 16, CV_8UC1, cv::Scalar(0))).ok());
  CHECK(voc->CheckDescriptors(images[0]).ok());
}

TEST_CASE("degenerate training input", "[vocabulary]") {
  VocabularyOptions o;  // k = 10, depth 5.
  SECTION("fewer descriptors than k become leaves") {
    std::vector<cv::Mat> images = RandomImages(3, 2, 4);
    images.push_back(images[0].clone());  // Duplicates of image 0's two descriptors.
    images.push_back(cv::Mat());          // An image without descriptors still counts in N.
    auto v = TrainVocabulary(images, o);
    REQUIRE(v.ok());
    CHECK(v->num_words() == 6);  // 6 distinct descriptors, one leaf each under the root.
    CHECK(v->num_nodes() == 7);
    auto voc = Vocabulary::Create(&*v);
    REQUIRE(voc.ok());
    for (int i = 0; i < 3; ++i) {
      for (int r = 0; r < 2; ++r) {
        const uint32_t w = voc->Quantize(images[i].ptr<uint8_t>(r));
        const int32_t node = static_cast<int32_t>(
            std::find(v->node_word.begin(), v->node_word.end(), static_cast<int32_t>(w)) -
            v->node_word.begin());
        CHECK(std::equal(images[i].ptr<uint8_t>(r), images[i].ptr<uint8_t>(r) + kBytes,
                         &v->node_descriptor[node * kBytes]));
      }
    }
    // Image 0's words are in images 0 and 3 of 5: idf = log(5/2); the others log(5/1).
    const uint32_t w0 = voc->Quantize(images[0].ptr<uint8_t>(0));
    const uint32_t w1 = voc->Quantize(images[1].ptr<uint8_t>(0));
    CHECK(v->word_idf[w0] == Approx(std::log(2.5)));
    CHECK(v->word_idf[w1] == Approx(std::log(5.0)));
  }
  SECTION("all descriptors equal: one word") {
    cv::Mat same(50, kBytes, CV_8UC1, cv::Scalar(0x5a));
    auto v = TrainVocabulary({same, same}, o);
    REQUIRE(v.ok());
    CHECK(v->num_words() == 1);
    CHECK(Vocabulary::Create(&*v).ok());
    CHECK(v->word_idf[0] == 0.0f);
    // Every weight 0: the BoW vector is empty (it would match nothing).
    CHECK(Vocabulary::Create(&*v)->Transform(same).empty());
  }
  SECTION("small clusters deep in the tree stop early") {
    const map::VocabularyData v = Trained(RandomImages(4, 30, 8), 3, 6);
    REQUIRE(Vocabulary::Create(&v).ok());
    // 120 distinct descriptors: at most one leaf per distinct descriptor.
    CHECK(v.num_words() <= 120);
    CHECK(v.num_words() >= 27);
  }
  SECTION("errors") {
    auto none = TrainVocabulary({}, o);
    REQUIRE(!none.ok());
    CHECK_THAT(none.status().message(), Catch::Contains("no images"));
    auto one = TrainVocabulary(RandomImages(1, 10, 1), o);
    REQUIRE(!one.ok());
    CHECK_THAT(one.status().message(), Catch::Contains("at least 2 images"));
    auto empty = TrainVocabulary({cv::Mat(), cv::Mat()}, o);
    REQUIRE(!empty.ok());
    CHECK_THAT(empty.status().message(), Catch::Contains("no descriptors"));
    std::vector<cv::Mat> mixed = RandomImages(2, 10, 1);
    mixed.push_back(cv::Mat(4, 16, CV_8UC1, cv::Scalar(1)));
    auto m = TrainVocabulary(mixed, o);
    REQUIRE(!m.ok());
    CHECK_THAT(m.status().message(), Catch::Contains("image 2"));
    std::vector<cv::Mat> typed = RandomImages(2, 10, 1);
    typed[1] = cv::Mat(4, 32, CV_32FC1, cv::Scalar(1));
    auto t = TrainVocabulary(typed, o);
    REQUIRE(!t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("image 1"));
    // Rows of zero bytes (a matrix OpenCV calls empty, with a row count): refused, not read.
    std::vector<cv::Mat> hollow = RandomImages(2, 10, 1);
    hollow.push_back(cv::Mat(5, 0, CV_8UC1));
    auto h = TrainVocabulary(hollow, o);
    REQUIRE(!h.ok());
    CHECK_THAT(h.status().message(), Catch::Contains("image 2 are 5 rows of 0 bytes"));
    // No rows at all is an image without descriptors, as cv::Mat() is.
    std::vector<cv::Mat> none_rows = RandomImages(2, 10, 1);
    none_rows.push_back(cv::Mat(0, 32, CV_8UC1));
    CHECK(TrainVocabulary(none_rows, o).ok());
    o.branching = 1;
    auto b = TrainVocabulary(RandomImages(2, 10, 1), o);
    REQUIRE(!b.ok());
    CHECK_THAT(b.status().message(), Catch::Contains("branching"));
  }
}

TEST_CASE("VocabularyOptions::Validate names the field", "[vocabulary]") {
  VocabularyOptions o;
  CHECK(o.Validate().ok());
  o.depth = 0;
  CHECK_THAT(o.Validate().message(), Catch::Contains("depth"));
  o = {};
  o.max_iterations = 0;
  CHECK_THAT(o.Validate().message(), Catch::Contains("max_iterations"));
  o = {};
  o.threads = 0;
  CHECK_THAT(o.Validate().message(), Catch::Contains("threads"));
  o = {};
  CHECK(o.ToJson()["branching"] == 10);
  CHECK(o.ToJson()["depth"] == 5);
}

TEST_CASE("Vocabulary::Create refuses broken structure, naming the node", "[vocabulary]") {
  const map::VocabularyData v = Trained(RandomImages(4, 60, 2), 3, 2);
  REQUIRE(Vocabulary::Create(&v).ok());
  CHECK(!Vocabulary::Create(nullptr).ok());

  map::VocabularyData x = v;
  x.node_parent[2] = 5;  // Parent after child.
  auto r = Vocabulary::Create(&x);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("node 2"));

  x = v;
  x.node_descriptor.pop_back();
  CHECK(!Vocabulary::Create(&x).ok());

  x = v;
  x.node_word[0] = 0;  // Root with a word.
  r = Vocabulary::Create(&x);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("inner node 0"));

  x = v;
  x.word_idf.push_back(1.0f);  // A word without a leaf.
  r = Vocabulary::Create(&x);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("no leaf"));

  x = v;
  x.word_idf[1] = -1.0f;
  r = Vocabulary::Create(&x);
  REQUIRE(!r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("word 1"));

  x = v;
  x.depth = 1;
  CHECK(!Vocabulary::Create(&x).ok());
}

}  // namespace
}  // namespace mpr::match
