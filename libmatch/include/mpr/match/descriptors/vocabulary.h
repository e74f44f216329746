// A hierarchical vocabulary of binary words (DBoW-style; Galvez-Lopez & Tardos, IEEE T-RO
// 28(5), 2012; Nister & Stewenius, "Scalable recognition with a vocabulary tree", CVPR 2006):
// training from per-image binary descriptors, the content fingerprint, and a read-only
// quantiser. Storage is map::VocabularyData (route_map.h); reading/writing it is libmap's job.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// Vocabulary training parameters.
struct VocabularyOptions {
  int branching = 10;          ///< k, children per inner node, in [2, 64].
  int depth = 5;               ///< Levels below the root, in [1, 10]; at most k^depth words.
  int max_iterations = 10;     ///< k-majority iterations per node, in [1, 1000].
  uint64_t seed = 0;           ///< Seed of the initialisation and of the subsample.
  size_t max_descriptors = 0;  ///< Descriptors used for clustering: 0 = all; otherwise a
                               ///< seeded uniform subsample of this many (IDF always uses all).
  int threads = 1;             ///< Worker threads, in [1, 256]; the result does not depend on it.

  /// OK, or an invalid-argument error naming the bad field.
  Status Validate() const;
  /// All fields, as stored in VocabularyData::params["training"].
  nlohmann::json ToJson() const;
};

/// Trains a vocabulary from `per_image_descriptors` (one N_i x descriptor_bytes CV_8U matrix per
/// training image; all with the same number of columns; N_i may be 0).
///
/// Clustering: starting at the root with all (or the subsampled) descriptors, each node's
/// descriptors are split by k-majority clustering (k-medians in Hamming space: assign to the
/// nearest centre, ties to the lowest index; a centre is the bitwise majority of its members,
/// a tie giving 0), for at most max_iterations or until the assignment is stable. Seeding is
/// greedy k-means++ (Arthur & Vassilvitskii 2007): first centre uniform, then of 2 + floor(ln k)
/// candidates drawn with probability proportional to the squared Hamming distance to the nearest
/// chosen centre, the one lowering the potential most; the random stream is seeded by (seed,
/// node index). A cluster left empty restarts at the member farthest from its centre; one still
/// empty at the end is dropped. A node with at most k distinct descriptors gets one leaf child
/// per distinct descriptor; a node at `depth`, or holding a single distinct descriptor, is a
/// leaf. Nodes are numbered breadth-first (children of a node are consecutive, in cluster
/// order); words are the leaves in node order.
///
/// Weights: idf(w) = log(N / n_w), N = number of images given (including ones with no
/// descriptors), n_w = images with at least one descriptor quantised (Vocabulary::Quantize) to
/// w; a word no training image reaches (possible with a subsample) gets log(N).
///
/// Deterministic: the same inputs, seed and options give byte-identical output for any
/// `threads`. params holds {"training": options.ToJson(), "num_images", "num_descriptors",
/// "num_clustered"}; the caller may add more (ORB parameters, sources). fingerprint is set.
/// Errors: no images, fewer than 2 images, no descriptors at all, mismatched column counts or
/// type (naming the image index), invalid options.
/// `progress` (optional) is called from the calling thread after each tree level and after the
/// IDF pass, with done in [1, total], total = depth + 1.
Result<map::VocabularyData> TrainVocabulary(
    const std::vector<cv::Mat>& per_image_descriptors, const VocabularyOptions& options,
    const std::function<void(size_t done, size_t total)>& progress = {});

/// Lowercase hex SHA-256 of the canonical serialisation of a vocabulary's content (not params,
/// not the stored fingerprint). Serialisation, all integers little-endian:
///   "mpr-vocabulary-v1\0" (18 bytes), int32 branching, int32 depth, int32 descriptor_bytes,
///   uint64 num_nodes, num_nodes x int32 node_parent, num_nodes*descriptor_bytes bytes
///   node_descriptor, num_nodes x int32 node_word, uint64 num_words, num_words x IEEE-754
///   binary32 word_idf (bit pattern).
/// Any change of structure, a centre bit or an IDF bit changes it.
std::string VocabularyFingerprint(const map::VocabularyData& vocabulary);

/// Read-only quantiser over a VocabularyData. Borrows the data (it must outlive this object and
/// stay unmodified); keeps only a child table. Copyable. Thread-safe: all methods are const and
/// share no mutable state.
class Vocabulary {
 public:
  /// Checks structure: sizes agree, node 0 is the only root, parents precede children (BFS
  /// order), depth within `depth`, inner nodes have 1..branching children and no word, every
  /// leaf has a distinct word id in [0, num_words), every word has a leaf, IDF finite and >= 0.
  /// Errors name the node or word at fault. `data` may not be null.
  static Result<Vocabulary> Create(const map::VocabularyData* data);

  /// Word of one descriptor (descriptor_bytes bytes): descends from the root choosing the child
  /// whose centre has the smallest Hamming distance, ties to the lowest node index, to a leaf.
  uint32_t Quantize(const uint8_t* descriptor) const;

  /// BoW vector of an image's descriptors (N x descriptor_bytes CV_8U; N may be 0): for each word
  /// weight = (count / N) * idf, words with weight 0 dropped, L1-normalised (in double, stored as
  /// float), sorted by word. Empty if N == 0 or every weight is 0. A matrix with another column
  /// count or type gives an empty vector; callers check with CheckDescriptors() first.
  BowVector Transform(const cv::Mat& descriptors) const;

  /// OK if `descriptors` is empty or an N x descriptor_bytes CV_8UC1 matrix.
  Status CheckDescriptors(const cv::Mat& descriptors) const;

  int64_t num_words() const { return static_cast<int64_t>(data_->word_idf.size()); }
  int64_t num_nodes() const { return data_->num_nodes(); }
  int descriptor_bytes() const { return data_->descriptor_bytes; }
  const map::VocabularyData& data() const { return *data_; }

 private:
  explicit Vocabulary(const map::VocabularyData* data) : data_(data) {}

  const map::VocabularyData* data_;
  std::vector<int32_t> child_begin_;  ///< Per node: first child (children are consecutive).
  std::vector<int32_t> child_count_;  ///< Per node: number of children (0 for leaves).
};

}  // namespace mpr::match
