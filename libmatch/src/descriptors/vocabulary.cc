#include "mpr/match/descriptors/vocabulary.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "mpr/map/core/file_util.h"

namespace mpr::match {
namespace {

// splitmix64 (Steele, Lea & Flood, OOPSLA 2014): a tiny fully specified generator, so the
// vocabulary is identical on every platform (std:: distributions are implementation-defined).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, n), n > 0, without modulo bias.
  uint64_t Below(uint64_t n) {
    const uint64_t limit =
        std::numeric_limits<uint64_t>::max() - std::numeric_limits<uint64_t>::max() % n;
    uint64_t r;
    do r = Next();
    while (r >= limit);
    return r % n;
  }

 private:
  uint64_t state_;
};

uint64_t StreamSeed(uint64_t seed, uint64_t stream) {
  Rng rng(seed ^ (0xd1b54a32d192ed03ULL * (stream + 1)));
  rng.Next();
  return rng.Next();
}

// The hot loops are built twice, with and without the popcnt instruction; the loader picks
// (GCC function multi-versioning), so no global -mpopcnt flag is needed. Not in sanitizer
// builds (the ifunc resolvers run before the sanitizer runtime; see distance.cc).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && \
    !defined(__SANITIZE_THREAD__) && !defined(__SANITIZE_ADDRESS__)
#define MPR_POPCNT_CLONES __attribute__((target_clones("popcnt", "default")))
#else
#define MPR_POPCNT_CLONES
#endif

inline int Hamming(const uint8_t* a, const uint8_t* b, int bytes) {
  int d = 0;
  int i = 0;
  for (; i + 8 <= bytes; i += 8) {
    uint64_t x, y;
    std::memcpy(&x, a + i, 8);
    std::memcpy(&y, b + i, 8);
    d += __builtin_popcountll(x ^ y);
  }
  for (; i < bytes; ++i) d += __builtin_popcount(static_cast<unsigned>(a[i] ^ b[i]));
  return d;
}

// Nearest of `count` consecutive centres (ties to the lowest); its distance in *dist.
MPR_POPCNT_CLONES
int NearestCenter(const uint8_t* x, const uint8_t* centers, int count, int bytes, int* dist) {
  int best = 0;
  int best_d = std::numeric_limits<int>::max();
  if (bytes == 32) {  // ORB: four 64-bit words, unrolled.
    uint64_t q[4];
    std::memcpy(q, x, 32);
    for (int c = 0; c < count; ++c) {
      uint64_t w[4];
      std::memcpy(w, centers + static_cast<size_t>(c) * 32, 32);
      const int d = __builtin_popcountll(q[0] ^ w[0]) + __builtin_popcountll(q[1] ^ w[1]) +
                    __builtin_popcountll(q[2] ^ w[2]) + __builtin_popcountll(q[3] ^ w[3]);
      if (d < best_d) {
        best_d = d;
        best = c;
      }
    }
  } else {
    for (int c = 0; c < count; ++c) {
      const int d = Hamming(x, centers + static_cast<size_t>(c) * bytes, bytes);
      if (d < best_d) {
        best_d = d;
        best = c;
      }
    }
  }
  *dist = best_d;
  return best;
}

// out[i] = squared distance of descriptor members[i] to `center`, for i in [begin, end); with
// `keep_min`, out[i] = min(out[i], that). Returns the sum of the resulting out[i].
MPR_POPCNT_CLONES
uint64_t SquaredDistances(const uint8_t* data, const uint32_t* members, size_t begin, size_t end,
                          const uint8_t* center, int bytes, bool keep_min, uint64_t* out) {
  uint64_t sum = 0;
  for (size_t i = begin; i < end; ++i) {
    const uint64_t d = Hamming(data + static_cast<size_t>(members[i]) * bytes, center, bytes);
    const uint64_t d2 = d * d;
    out[i] = keep_min ? std::min(out[i], d2) : d2;
    sum += out[i];
  }
  return sum;
}

// Sum over i of min(current[i], squared distance to `center`): the k-means++ potential.
MPR_POPCNT_CLONES
uint64_t Potential(const uint8_t* data, const uint32_t* members, size_t begin, size_t end,
                   const uint8_t* center, int bytes, const uint64_t* current) {
  uint64_t sum = 0;
  for (size_t i = begin; i < end; ++i) {
    const uint64_t d = Hamming(data + static_cast<size_t>(members[i]) * bytes, center, bytes);
    sum += std::min(current[i], d * d);
  }
  return sum;
}

// kSpread[b] has byte i = bit i of b: adding it to a 64-bit word counts 8 bits in 8 byte lanes.
struct SpreadTable {
  uint64_t v[256];
  SpreadTable() {
    for (int b = 0; b < 256; ++b) {
      v[b] = 0;
      for (int i = 0; i < 8; ++i) v[b] |= static_cast<uint64_t>((b >> i) & 1) << (8 * i);
    }
  }
};
const SpreadTable kSpread;

// Runs fn(begin, end) over [0, n) split into at most `threads` contiguous ranges. Only used for
// loops whose results do not depend on the split (per-element outputs, integer sums).
template <typename Fn>
void ParallelRanges(int threads, size_t n, Fn&& fn) {
  const size_t parts = std::min<size_t>(static_cast<size_t>(std::max(threads, 1)), n);
  if (parts <= 1) {
    fn(size_t{0}, n);
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(parts - 1);
  for (size_t p = 1; p < parts; ++p) {
    pool.emplace_back([&, p] { fn(n * p / parts, n * (p + 1) / parts); });
  }
  fn(size_t{0}, n / parts);
  for (auto& t : pool) t.join();
}

// Below this many members a node is clustered by one thread (thread start-up would dominate).
constexpr size_t kParallelNodeMembers = 8192;

struct NodeResult {
  bool leaf = false;                           // The node gets no children.
  std::vector<uint8_t> centers;                // children x bytes.
  std::vector<std::vector<uint32_t>> members;  // Per child.
};

class Trainer {
 public:
  Trainer(const std::vector<uint8_t>& data, int bytes, const VocabularyOptions& options)
      : data_(data), bytes_(bytes), options_(options) {}

  const uint8_t* Desc(uint32_t i) const { return data_.data() + static_cast<size_t>(i) * bytes_; }

  // Splits one node's members. `threads` > 1 only for big nodes.
  NodeResult Split(bool is_root, uint64_t node, const std::vector<uint32_t>& members,
                   int threads) const {
    NodeResult out;
    const size_t k = static_cast<size_t>(options_.branching);
    // Distinct descriptors, up to k + 1 of them.
    std::vector<uint32_t> distinct;
    for (uint32_t m : members) {
      bool seen = false;
      for (uint32_t d : distinct) {
        if (std::memcmp(Desc(m), Desc(d), bytes_) == 0) {
          seen = true;
          break;
        }
      }
      if (!seen) {
        distinct.push_back(m);
        if (distinct.size() > k) break;
      }
    }
    if (distinct.size() == 1 && !is_root) {
      out.leaf = true;
      return out;
    }
    if (distinct.size() <= k) {
      // One leaf per distinct descriptor, in order of first appearance.
      out.members.resize(distinct.size());
      for (uint32_t d : distinct) out.centers.insert(out.centers.end(), Desc(d), Desc(d) + bytes_);
      for (uint32_t m : members) {
        for (size_t c = 0; c < distinct.size(); ++c) {
          if (std::memcmp(Desc(m), Desc(distinct[c]), bytes_) == 0) {
            out.members[c].push_back(m);
            break;
          }
        }
      }
      return out;
    }

    const size_t n = members.size();
    std::vector<uint8_t> centers(k * bytes_);
    // k-means++-style seeding with squared Hamming distances.
    Rng rng(StreamSeed(options_.seed, node));
    std::vector<uint64_t> d2(n);
    std::memcpy(centers.data(), Desc(members[rng.Below(n)]), bytes_);
    ParallelRanges(threads, n, [&](size_t b, size_t e) {
      SquaredDistances(data_.data(), members.data(), b, e, centers.data(), bytes_, false,
                       d2.data());
    });
    // Greedy k-means++ (Arthur & Vassilvitskii 2007, section 6): of `trials` D^2-sampled
    // candidates take the one that lowers the potential most (first drawn on ties). Plain
    // k-means++ often seeds two centres in one cluster, a local minimum k-majority never leaves.
    const int trials = 2 + static_cast<int>(std::log(static_cast<double>(k)));
    for (size_t c = 1; c < k; ++c) {
      uint64_t total = 0;
      for (uint64_t v : d2) total += v;
      // total > 0 because there are more than k distinct descriptors.
      size_t best_pick = 0;
      uint64_t best_potential = std::numeric_limits<uint64_t>::max();
      for (int t = 0; t < trials; ++t) {
        uint64_t r = rng.Below(total);
        size_t pick = 0;
        for (; pick + 1 < n; ++pick) {
          if (r < d2[pick]) break;
          r -= d2[pick];
        }
        const uint8_t* cand = Desc(members[pick]);
        std::atomic<uint64_t> potential{0};
        ParallelRanges(threads, n, [&](size_t b, size_t e) {
          // Integer sums: the same for any split.
          potential += Potential(data_.data(), members.data(), b, e, cand, bytes_, d2.data());
        });
        if (potential < best_potential) {
          best_potential = potential;
          best_pick = pick;
        }
      }
      uint8_t* center = centers.data() + c * bytes_;
      std::memcpy(center, Desc(members[best_pick]), bytes_);
      ParallelRanges(threads, n, [&](size_t b, size_t e) {
        SquaredDistances(data_.data(), members.data(), b, e, center, bytes_, true, d2.data());
      });
    }

    // k-majority iterations.
    std::vector<uint32_t> assign(n, std::numeric_limits<uint32_t>::max());
    std::vector<int> dist(n, 0);  // Distance of each member to its centre.
    const size_t bits = static_cast<size_t>(bytes_) * 8;
    for (int it = 0; it < options_.max_iterations; ++it) {
      std::atomic<bool> changed{false};
      ParallelRanges(threads, n, [&](size_t b, size_t e) {
        bool local_changed = false;
        for (size_t i = b; i < e; ++i) {
          int best_d = 0;
          const uint32_t best = static_cast<uint32_t>(NearestCenter(
              Desc(members[i]), centers.data(), static_cast<int>(k), bytes_, &best_d));
          dist[i] = best_d;
          if (assign[i] != best) {
            assign[i] = best;
            local_changed = true;
          }
        }
        if (local_changed) changed = true;
      });
      // Stop with an assignment that is consistent with the centres (nearest, ties low), so the
      // training descriptors descend to the leaves they were clustered into.
      if (!changed || it + 1 == options_.max_iterations) break;
      // Bitwise majority of each cluster (integer counts: any split gives the same sums).
      std::vector<uint32_t> ones(k * bits, 0), sizes(k, 0);
      std::vector<std::vector<uint32_t>> part_ones(std::max(threads, 1));
      std::vector<std::vector<uint32_t>> part_sizes(std::max(threads, 1));
      const size_t parts = std::min<size_t>(static_cast<size_t>(std::max(threads, 1)), n);
      std::atomic<size_t> next_part{0};
      ParallelRanges(threads, n, [&](size_t b, size_t e) {
        const size_t p = next_part++;
        auto& po = part_ones[p];
        auto& ps = part_sizes[p];
        po.assign(k * bits, 0);
        ps.assign(k, 0);
        // Byte-lane counters (at most 255 adds before a flush into the 32-bit counts).
        std::vector<uint64_t> lanes(k * bytes_, 0);
        std::vector<uint32_t> pending(k, 0);
        auto flush = [&](size_t c) {
          uint32_t* row = po.data() + c * bits;
          uint64_t* lane = lanes.data() + c * bytes_;
          for (int byte = 0; byte < bytes_; ++byte) {
            for (int bit = 0; bit < 8; ++bit)
              row[byte * 8 + bit] += (lane[byte] >> (8 * bit)) & 0xff;
            lane[byte] = 0;
          }
          pending[c] = 0;
        };
        for (size_t i = b; i < e; ++i) {
          const uint8_t* x = Desc(members[i]);
          const uint32_t c = assign[i];
          ++ps[c];
          uint64_t* lane = lanes.data() + static_cast<size_t>(c) * bytes_;
          for (int byte = 0; byte < bytes_; ++byte) lane[byte] += kSpread.v[x[byte]];
          if (++pending[c] == 255) flush(c);
        }
        for (size_t c = 0; c < k; ++c) {
          if (pending[c] > 0) flush(c);
        }
      });
      for (size_t p = 0; p < parts; ++p) {
        for (size_t j = 0; j < k * bits; ++j) ones[j] += part_ones[p][j];
        for (size_t c = 0; c < k; ++c) sizes[c] += part_sizes[p][c];
      }
      for (size_t c = 0; c < k; ++c) {
        if (sizes[c] == 0) {
          // An empty cluster restarts at the member farthest from its centre (ties to the
          // lowest position), the usual remedy for a centre lost to a neighbour; a cluster still
          // empty after the last iteration is dropped.
          size_t far = 0;
          for (size_t i = 1; i < n; ++i) {
            if (dist[i] > dist[far]) far = i;
          }
          if (dist[far] == 0) continue;
          std::memcpy(centers.data() + c * bytes_, Desc(members[far]), bytes_);
          dist[far] = 0;
          continue;
        }
        uint8_t* center = centers.data() + c * bytes_;
        for (int byte = 0; byte < bytes_; ++byte) {
          uint8_t v = 0;
          for (int bit = 0; bit < 8; ++bit) {
            if (2 * ones[c * bits + byte * 8 + bit] > sizes[c])
              v |= static_cast<uint8_t>(1u << bit);
          }
          center[byte] = v;
        }
      }
    }

    std::vector<std::vector<uint32_t>> clusters(k);
    for (size_t i = 0; i < n; ++i) clusters[assign[i]].push_back(members[i]);
    for (size_t c = 0; c < k; ++c) {
      if (clusters[c].empty()) continue;
      out.centers.insert(out.centers.end(), centers.data() + c * bytes_,
                         centers.data() + (c + 1) * bytes_);
      out.members.push_back(std::move(clusters[c]));
    }
    return out;
  }

 private:
  const std::vector<uint8_t>& data_;
  int bytes_;
  const VocabularyOptions& options_;
};

void AppendLe(std::string* out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

}  // namespace

Status VocabularyOptions::Validate() const {
  if (branching < 2 || branching > 64) {
    return Status::InvalidArgument("vocabulary option branching = " + std::to_string(branching) +
                                   " is outside [2, 64]");
  }
  if (depth < 1 || depth > 10) {
    return Status::InvalidArgument("vocabulary option depth = " + std::to_string(depth) +
                                   " is outside [1, 10]");
  }
  if (max_iterations < 1 || max_iterations > 1000) {
    return Status::InvalidArgument("vocabulary option max_iterations = " +
                                   std::to_string(max_iterations) + " is outside [1, 1000]");
  }
  if (threads < 1 || threads > 256) {
    return Status::InvalidArgument("vocabulary option threads = " + std::to_string(threads) +
                                   " is outside [1, 256]");
  }
  return Status::Ok();
}

nlohmann::json VocabularyOptions::ToJson() const {
  return {{"branching", branching},
          {"depth", depth},
          {"max_iterations", max_iterations},
          {"seed", seed},
          {"max_descriptors", max_descriptors},
          {"threads", threads}};
}

Result<map::VocabularyData> TrainVocabulary(
    const std::vector<cv::Mat>& per_image_descriptors, const VocabularyOptions& options,
    const std::function<void(size_t done, size_t total)>& progress) {
  const size_t progress_total = static_cast<size_t>(options.depth) + 1;
  MPR_RETURN_IF_ERROR(options.Validate());
  if (per_image_descriptors.empty()) {
    return Status::InvalidArgument("vocabulary training: no images given");
  }
  if (per_image_descriptors.size() < 2) {
    return Status::InvalidArgument(
        "vocabulary training: needs at least 2 images (IDF = log(N / n_w) is 0 for every word "
        "with a single image)");
  }
  int bytes = 0;
  size_t total = 0;
  for (size_t i = 0; i < per_image_descriptors.size(); ++i) {
    const cv::Mat& m = per_image_descriptors[i];
    // An image without descriptors has none to give; rows of zero bytes are no descriptors
    // (OpenCV calls such a matrix empty, yet it keeps its row count).
    if (m.empty() && (m.rows == 0 || m.dims != 2)) continue;
    if (m.cols == 0) {
      return Status::InvalidArgument("vocabulary training: descriptors of image " +
                                     std::to_string(i) + " are " + std::to_string(m.rows) +
                                     " rows of 0 bytes");
    }
    if (m.type() != CV_8UC1 || m.dims != 2) {
      return Status::InvalidArgument("vocabulary training: descriptors of image " +
                                     std::to_string(i) + " are not a 2-D CV_8UC1 matrix");
    }
    if (bytes == 0) bytes = m.cols;
    if (m.cols != bytes) {
      return Status::InvalidArgument("vocabulary training: descriptors of image " +
                                     std::to_string(i) + " have " + std::to_string(m.cols) +
                                     " bytes, earlier images " + std::to_string(bytes));
    }
    total += static_cast<size_t>(m.rows);
  }
  if (total == 0)
    return Status::InvalidArgument("vocabulary training: no descriptors in any image");
  if (total > std::numeric_limits<uint32_t>::max()) {
    return Status::InvalidArgument(
        "vocabulary training: more than 2^32-1 descriptors in all (each is indexed with 32 "
        "bits before max_descriptors subsamples them): give fewer images");
  }

  // All descriptors, contiguous, with their image.
  std::vector<uint8_t> data(total * bytes);
  std::vector<uint32_t> image_of(total);
  {
    size_t row = 0;
    for (size_t i = 0; i < per_image_descriptors.size(); ++i) {
      const cv::Mat& m = per_image_descriptors[i];
      if (m.empty()) continue;  // Checked above: no descriptors.
      for (int r = 0; r < m.rows; ++r, ++row) {
        std::memcpy(data.data() + row * bytes, m.ptr<uint8_t>(r), bytes);
        image_of[row] = static_cast<uint32_t>(i);
      }
    }
  }

  // The clustered set: all, or a seeded uniform subsample (partial Fisher-Yates), kept sorted so
  // the order does not depend on the draw order.
  std::vector<uint32_t> root_members(total);
  for (size_t i = 0; i < total; ++i) root_members[i] = static_cast<uint32_t>(i);
  if (options.max_descriptors > 0 && options.max_descriptors < total) {
    Rng rng(StreamSeed(options.seed, std::numeric_limits<uint64_t>::max()));
    for (size_t i = 0; i < options.max_descriptors; ++i) {
      const size_t j = i + rng.Below(total - i);
      std::swap(root_members[i], root_members[j]);
    }
    root_members.resize(options.max_descriptors);
    std::sort(root_members.begin(), root_members.end());
  }
  const size_t clustered = root_members.size();

  map::VocabularyData v;
  v.branching = options.branching;
  v.depth = options.depth;
  v.descriptor_bytes = bytes;
  v.node_parent.push_back(-1);
  v.node_descriptor.assign(bytes, 0);
  std::vector<char> has_children(1, 0);

  Trainer trainer(data, bytes, options);
  // Breadth-first, one level at a time: nodes of a level are split independently (in parallel),
  // then their children are numbered in node order, so numbering never depends on scheduling.
  std::vector<int32_t> level_nodes{0};
  std::vector<std::vector<uint32_t>> level_members;
  level_members.push_back(std::move(root_members));
  for (int level = 0; level < options.depth && !level_nodes.empty(); ++level) {
    const size_t count = level_nodes.size();
    std::vector<NodeResult> results(count);
    // Big nodes one at a time with all threads inside; small ones spread over the threads.
    std::vector<size_t> small;
    for (size_t i = 0; i < count; ++i) {
      if (level_members[i].size() >= kParallelNodeMembers && options.threads > 1) {
        results[i] =
            trainer.Split(level_nodes[i] == 0, level_nodes[i], level_members[i], options.threads);
      } else {
        small.push_back(i);
      }
    }
    std::atomic<size_t> next{0};
    auto worker = [&] {
      for (size_t s; (s = next++) < small.size();) {
        const size_t i = small[s];
        results[i] = trainer.Split(level_nodes[i] == 0, level_nodes[i], level_members[i], 1);
      }
    };
    {
      std::vector<std::thread> pool;
      const int extra = std::min<int>(options.threads, static_cast<int>(small.size())) - 1;
      for (int t = 0; t < extra; ++t) pool.emplace_back(worker);
      worker();
      for (auto& t : pool) t.join();
    }
    std::vector<int32_t> next_nodes;
    std::vector<std::vector<uint32_t>> next_members;
    for (size_t i = 0; i < count; ++i) {
      NodeResult& r = results[i];
      if (r.leaf) continue;
      has_children[level_nodes[i]] = 1;
      for (size_t c = 0; c < r.members.size(); ++c) {
        const int32_t id = static_cast<int32_t>(v.node_parent.size());
        v.node_parent.push_back(level_nodes[i]);
        v.node_descriptor.insert(v.node_descriptor.end(), r.centers.begin() + c * bytes,
                                 r.centers.begin() + (c + 1) * bytes);
        has_children.push_back(0);
        next_nodes.push_back(id);
        next_members.push_back(std::move(r.members[c]));
      }
    }
    // Children of a distinct split hold one distinct descriptor: the next level finds that and
    // makes them leaves.
    level_nodes = std::move(next_nodes);
    level_members = std::move(next_members);
    if (progress) progress(static_cast<size_t>(level) + 1, progress_total);
  }

  // Words: leaves in node order.
  v.node_word.assign(v.node_parent.size(), -1);
  int32_t words = 0;
  for (size_t n = 0; n < v.node_parent.size(); ++n) {
    if (!has_children[n]) v.node_word[n] = words++;
  }

  // IDF from every descriptor of every image.
  // (Placeholder IDF of 0 while the tree is checked and used to quantise.)
  v.word_idf.assign(words, 0.0f);
  {
    auto voc = Vocabulary::Create(&v);
    if (!voc.ok()) return voc.status().WithContext("vocabulary training produced a bad tree");
    const size_t images = per_image_descriptors.size();
    std::vector<std::vector<uint32_t>> image_words(images);
    std::atomic<size_t> next{0};
    auto worker = [&] {
      for (size_t i; (i = next++) < images;) {
        const cv::Mat& m = per_image_descriptors[i];
        auto& w = image_words[i];
        if (m.empty()) continue;  // No descriptors: no words.
        for (int r = 0; r < m.rows; ++r) w.push_back(voc->Quantize(m.ptr<uint8_t>(r)));
        std::sort(w.begin(), w.end());
        w.erase(std::unique(w.begin(), w.end()), w.end());
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < std::min<int>(options.threads, static_cast<int>(images)); ++t) {
      pool.emplace_back(worker);
    }
    worker();
    for (auto& t : pool) t.join();
    std::vector<uint32_t> df(words, 0);
    for (const auto& w : image_words) {
      for (uint32_t x : w) ++df[x];
    }
    const double n_images = static_cast<double>(images);
    for (int32_t w = 0; w < words; ++w) {
      v.word_idf[w] = static_cast<float>(std::log(n_images / std::max<uint32_t>(df[w], 1)));
    }
  }

  if (progress) progress(progress_total, progress_total);
  v.params = {{"training", options.ToJson()},
              {"num_images", per_image_descriptors.size()},
              {"num_descriptors", total},
              {"num_clustered", clustered}};
  v.fingerprint = VocabularyFingerprint(v);
  return v;
}

std::string VocabularyFingerprint(const map::VocabularyData& v) {
  std::string s("mpr-vocabulary-v1", 17);
  s.push_back('\0');
  AppendLe(&s, static_cast<uint32_t>(v.branching), 4);
  AppendLe(&s, static_cast<uint32_t>(v.depth), 4);
  AppendLe(&s, static_cast<uint32_t>(v.descriptor_bytes), 4);
  AppendLe(&s, v.node_parent.size(), 8);
  for (int32_t p : v.node_parent) AppendLe(&s, static_cast<uint32_t>(p), 4);
  s.append(reinterpret_cast<const char*>(v.node_descriptor.data()), v.node_descriptor.size());
  for (int32_t w : v.node_word) AppendLe(&s, static_cast<uint32_t>(w), 4);
  AppendLe(&s, v.word_idf.size(), 8);
  for (float f : v.word_idf) {
    uint32_t b;
    std::memcpy(&b, &f, 4);
    AppendLe(&s, b, 4);
  }
  return map::Sha256Hex(s.data(), s.size());
}

Result<Vocabulary> Vocabulary::Create(const map::VocabularyData* data) {
  if (data == nullptr) return Status::InvalidArgument("vocabulary: null data");
  const map::VocabularyData& v = *data;
  auto bad = [](const std::string& m) { return Status::Corrupt("vocabulary: " + m); };
  const int64_t n = v.num_nodes();
  if (n < 2) return bad("needs a root and at least one word (has " + std::to_string(n) + " nodes)");
  if (n > std::numeric_limits<int32_t>::max()) return bad("too many nodes");
  if (v.branching < 1) return bad("branching = " + std::to_string(v.branching) + " < 1");
  if (v.depth < 1) return bad("depth = " + std::to_string(v.depth) + " < 1");
  if (v.descriptor_bytes < 1) return bad("descriptor_bytes < 1");
  if (static_cast<int64_t>(v.node_descriptor.size()) != n * v.descriptor_bytes) {
    return bad(
        "node_descriptor has " + std::to_string(v.node_descriptor.size()) +
        " bytes, expected nodes x descriptor_bytes = " + std::to_string(n * v.descriptor_bytes));
  }
  if (static_cast<int64_t>(v.node_word.size()) != n) {
    return bad("node_word has " + std::to_string(v.node_word.size()) + " entries for " +
               std::to_string(n) + " nodes");
  }
  if (v.node_parent[0] != -1) return bad("node 0 (root) has a parent");
  Vocabulary voc(data);
  voc.child_begin_.assign(n, -1);
  voc.child_count_.assign(n, 0);
  std::vector<int32_t> level(n, 0);
  for (int64_t i = 1; i < n; ++i) {
    const int32_t p = v.node_parent[i];
    if (p < 0 || p >= i) {
      return bad("node " + std::to_string(i) + " has parent " + std::to_string(p) +
                 " (must be an earlier node)");
    }
    if (voc.child_count_[p] == 0) {
      voc.child_begin_[p] = static_cast<int32_t>(i);
    } else if (voc.child_begin_[p] + voc.child_count_[p] != i) {
      return bad("children of node " + std::to_string(p) + " are not consecutive (node " +
                 std::to_string(i) + ")");
    }
    if (++voc.child_count_[p] > v.branching) {
      return bad("node " + std::to_string(p) +
                 " has more than branching = " + std::to_string(v.branching) + " children");
    }
    level[i] = level[p] + 1;
    if (level[i] > v.depth) {
      return bad("node " + std::to_string(i) +
                 " is deeper than depth = " + std::to_string(v.depth));
    }
  }
  if (voc.child_count_[0] == 0) return bad("the root has no children");
  const int64_t words = v.num_words();
  std::vector<char> word_seen(words, 0);
  for (int64_t i = 0; i < n; ++i) {
    const int32_t w = v.node_word[i];
    if (voc.child_count_[i] > 0) {
      if (w != -1) {
        return bad("inner node " + std::to_string(i) + " has word " + std::to_string(w));
      }
      continue;
    }
    if (w < 0 || w >= words) {
      return bad("leaf node " + std::to_string(i) + " has word " + std::to_string(w) +
                 " outside [0, " + std::to_string(words) + ")");
    }
    if (word_seen[w]) return bad("word " + std::to_string(w) + " belongs to two leaves");
    word_seen[w] = 1;
  }
  for (int64_t w = 0; w < words; ++w) {
    if (!word_seen[w]) return bad("word " + std::to_string(w) + " has no leaf");
    const float idf = v.word_idf[w];
    if (!std::isfinite(idf) || idf < 0) {
      return bad("word " + std::to_string(w) + " has IDF " + std::to_string(idf));
    }
  }
  return voc;
}

uint32_t Vocabulary::Quantize(const uint8_t* descriptor) const {
  const int bytes = data_->descriptor_bytes;
  const uint8_t* centers = data_->node_descriptor.data();
  int32_t node = 0;
  while (child_count_[node] > 0) {
    const int32_t begin = child_begin_[node];
    const int32_t end = begin + child_count_[node];
    int dist = 0;
    node = begin + NearestCenter(descriptor, centers + static_cast<size_t>(begin) * bytes,
                                 end - begin, bytes, &dist);
  }
  return static_cast<uint32_t>(data_->node_word[node]);
}

Status Vocabulary::CheckDescriptors(const cv::Mat& descriptors) const {
  if (descriptors.empty()) return Status::Ok();
  if (descriptors.type() != CV_8UC1 || descriptors.dims != 2 ||
      descriptors.cols != data_->descriptor_bytes) {
    return Status::InvalidArgument(
        "descriptors must be an N x " + std::to_string(data_->descriptor_bytes) +
        " CV_8UC1 matrix for this vocabulary (got " + std::to_string(descriptors.rows) + " x " +
        std::to_string(descriptors.cols) + ", type " + std::to_string(descriptors.type()) + ")");
  }
  return Status::Ok();
}

BowVector Vocabulary::Transform(const cv::Mat& descriptors) const {
  BowVector out;
  if (descriptors.empty() || !CheckDescriptors(descriptors).ok()) return out;
  std::vector<uint32_t> words(descriptors.rows);
  for (int r = 0; r < descriptors.rows; ++r) words[r] = Quantize(descriptors.ptr<uint8_t>(r));
  std::sort(words.begin(), words.end());
  const double n = descriptors.rows;
  std::vector<std::pair<uint32_t, double>> weights;
  double sum = 0;
  for (size_t i = 0; i < words.size();) {
    size_t j = i;
    while (j < words.size() && words[j] == words[i]) ++j;
    const double w = (static_cast<double>(j - i) / n) * data_->word_idf[words[i]];
    if (w > 0) {
      weights.emplace_back(words[i], w);
      sum += w;
    }
    i = j;
  }
  if (!(sum > 0)) return out;
  out.reserve(weights.size());
  for (const auto& [word, w] : weights) {
    const float f = static_cast<float>(w / sum);
    if (f > 0) out.emplace_back(word, f);
  }
  return out;
}

}  // namespace mpr::match
