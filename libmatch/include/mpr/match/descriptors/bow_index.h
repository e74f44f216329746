// Inverted index over a map's bag-of-words channel, for scoring a query BoW vector against many
// frames at once (Sivic & Zisserman, "Video Google", ICCV 2003; DBoW's inverted file).
//
// For L1-normalised vectors, ||a-b||_1 = 2 - sum_{w in both} (a_w + b_w - |a_w - b_w|), so the
// DBoW score 1 - 0.5 ||a-b||_1 = sum_{w in both} min(a_w, b_w) needs only the words a query
// shares with a frame: the index walks the postings of the query's words.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// Postings word -> (row, weight) of a BoW channel's CSR rows (map::Channel bow_indptr /
/// bow_word / bow_weight). Borrows the channel: it must outlive the index and stay unmodified
/// (the index keeps a pointer to it to score candidate rows directly; the postings are owned).
/// Immutable after Build(); all queries are const and thread-safe. Movable.
///
/// Every score equals BowSimilarity(query, row) (orb_bow.h) bit for bit: both add
/// min(query_w, row_w) over shared words in increasing word order, in double, clamped to
/// [0, 1]; 0 for an empty query or an empty row.
class BowInvertedIndex {
 public:
  /// Checks the CSR structure (indptr size rows+1, starting at 0, non-decreasing, ending at the
  /// entry count; words strictly increasing per row and < num_words; weights finite and > 0)
  /// and builds the postings. Errors name the channel and the row at fault. Rows must be fewer
  /// than 2^31.
  static Result<BowInvertedIndex> Build(const map::Channel& channel, int64_t num_words);

  int64_t num_rows() const { return num_rows_; }
  int64_t num_words() const { return num_words_; }

  /// Similarity of `query` to every row (size num_rows()). O(postings of the query's words +
  /// rows). Query words >= num_words() match nothing.
  std::vector<double> Scores(const BowVector& query) const;

  /// The row with the highest similarity and that similarity; ties to the lowest row.
  /// `candidates`: nullptr = all rows; otherwise sorted, unique row indices in [0, num_rows())
  /// (others are ignored) and only they are considered. For a candidate list the index picks
  /// the cheaper of (a) merging the query with each candidate's row, O(sum (|query| + |row|)),
  /// and (b) walking the query's postings with a binary search in the candidates,
  /// O(postings * log |candidates|) — neither touches all rows. Returns {-1, 0} if no row is
  /// considered (empty map or candidate list); a considered row scoring 0 can be returned.
  std::pair<int64_t, double> Best(const BowVector& query,
                                  const std::vector<int64_t>* candidates) const;

 private:
  BowInvertedIndex() = default;
  double ScoreRow(const BowVector& query, int64_t row) const;

  const map::Channel* channel_ = nullptr;
  int64_t num_rows_ = 0;
  int64_t num_words_ = 0;
  std::vector<int64_t> word_begin_;  ///< Size num_words+1: postings of w in [begin[w], begin[w+1]).
  std::vector<uint32_t> post_row_;   ///< Row of each posting (increasing within a word).
  std::vector<float> post_weight_;   ///< Weight of the word in that row.
};

}  // namespace mpr::match
