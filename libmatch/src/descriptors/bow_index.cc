#include "mpr/match/descriptors/bow_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace mpr::match {

Result<BowInvertedIndex> BowInvertedIndex::Build(const map::Channel& channel, int64_t num_words) {
  const std::string name = "channel " + channel.name;
  auto bad = [&](const std::string& m) { return Status::Corrupt(name + ": " + m); };
  if (num_words < 0 || num_words > std::numeric_limits<uint32_t>::max()) {
    return Status::InvalidArgument(name + ": bad vocabulary size " + std::to_string(num_words));
  }
  const auto& indptr = channel.bow_indptr;
  if (indptr.empty()) return bad("bow_indptr is empty (needs rows + 1 entries)");
  const int64_t rows = static_cast<int64_t>(indptr.size()) - 1;
  if (rows > std::numeric_limits<int32_t>::max()) return bad("too many rows");
  const int64_t entries = static_cast<int64_t>(channel.bow_word.size());
  if (channel.bow_weight.size() != channel.bow_word.size()) {
    return bad("bow_word has " + std::to_string(entries) + " entries, bow_weight " +
               std::to_string(channel.bow_weight.size()));
  }
  if (indptr[0] != 0) return bad("bow_indptr[0] = " + std::to_string(indptr[0]) + ", expected 0");
  if (indptr[rows] != entries) {
    return bad("bow_indptr ends at " + std::to_string(indptr[rows]) + " but there are " +
               std::to_string(entries) + " entries");
  }
  BowInvertedIndex index;
  index.channel_ = &channel;
  index.num_rows_ = rows;
  index.num_words_ = num_words;
  index.word_begin_.assign(num_words + 1, 0);
  for (int64_t r = 0; r < rows; ++r) {
    if (indptr[r + 1] < indptr[r]) return bad("bow_indptr decreases at row " + std::to_string(r));
    // indptr[0] = 0 and non-decreasing, so this bounds every entry the row reads.
    if (indptr[r + 1] > entries) {
      return bad("bow_indptr[" + std::to_string(r + 1) + "] = " + std::to_string(indptr[r + 1]) +
                 " exceeds the " + std::to_string(entries) + " entries");
    }
    for (int64_t e = indptr[r]; e < indptr[r + 1]; ++e) {
      const uint32_t w = channel.bow_word[e];
      const float x = channel.bow_weight[e];
      if (w >= num_words) {
        return bad("row " + std::to_string(r) + " has word " + std::to_string(w) +
                   " >= vocabulary size " + std::to_string(num_words));
      }
      if (e > indptr[r] && channel.bow_word[e - 1] >= w) {
        return bad("row " + std::to_string(r) + ": words are not strictly increasing");
      }
      if (!std::isfinite(x) || !(x > 0)) {
        return bad("row " + std::to_string(r) + " has weight " + std::to_string(x) + " for word " +
                   std::to_string(w) + " (must be finite and > 0)");
      }
      ++index.word_begin_[w + 1];
    }
  }
  for (int64_t w = 0; w < num_words; ++w) index.word_begin_[w + 1] += index.word_begin_[w];
  index.post_row_.resize(entries);
  index.post_weight_.resize(entries);
  std::vector<int64_t> fill(index.word_begin_.begin(), index.word_begin_.end() - 1);
  // Rows in increasing order, so each posting list is sorted by row.
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t e = indptr[r]; e < indptr[r + 1]; ++e) {
      const int64_t at = fill[channel.bow_word[e]]++;
      index.post_row_[at] = static_cast<uint32_t>(r);
      index.post_weight_[at] = channel.bow_weight[e];
    }
  }
  return index;
}

std::vector<double> BowInvertedIndex::Scores(const BowVector& query) const {
  std::vector<double> scores(num_rows_, 0.0);
  // Query words in increasing order: each row's sum is accumulated in the same order as
  // BowSimilarity's merge, so the results are identical.
  for (const auto& [word, q] : query) {
    if (word >= num_words_) continue;
    for (int64_t p = word_begin_[word]; p < word_begin_[word + 1]; ++p) {
      scores[post_row_[p]] += static_cast<double>(std::min(q, post_weight_[p]));
    }
  }
  for (double& s : scores) s = std::clamp(s, 0.0, 1.0);
  return scores;
}

double BowInvertedIndex::ScoreRow(const BowVector& query, int64_t row) const {
  const int64_t begin = channel_->bow_indptr[row];
  const int64_t end = channel_->bow_indptr[row + 1];
  const uint32_t* words = channel_->bow_word.data();
  const float* weights = channel_->bow_weight.data();
  double s = 0;
  size_t i = 0;
  int64_t j = begin;
  while (i < query.size() && j < end) {
    if (query[i].first < words[j]) {
      ++i;
    } else if (words[j] < query[i].first) {
      ++j;
    } else {
      s += static_cast<double>(std::min(query[i].second, weights[j]));
      ++i;
      ++j;
    }
  }
  return std::clamp(s, 0.0, 1.0);
}

std::pair<int64_t, double> BowInvertedIndex::Best(const BowVector& query,
                                                  const std::vector<int64_t>* candidates) const {
  int64_t best_row = -1;
  double best = 0;
  auto consider = [&](int64_t row, double s) {
    if (best_row < 0 || s > best || (s == best && row < best_row)) {
      best_row = row;
      best = s;
    }
  };
  if (candidates == nullptr) {
    const std::vector<double> scores = Scores(query);
    for (int64_t r = 0; r < num_rows_; ++r) consider(r, scores[r]);
    return {best_row, best};
  }
  const std::vector<int64_t>& cand = *candidates;
  bool sorted = true;
  uint64_t direct_cost = 0;
  for (size_t c = 0; c < cand.size(); ++c) {
    if (c > 0 && cand[c] <= cand[c - 1]) sorted = false;
    if (cand[c] >= 0 && cand[c] < num_rows_) {
      direct_cost += query.size() + static_cast<uint64_t>(channel_->bow_indptr[cand[c] + 1] -
                                                          channel_->bow_indptr[cand[c]]);
    }
  }
  uint64_t postings = 0;
  for (const auto& [word, q] : query) {
    if (word < num_words_) postings += word_begin_[word + 1] - word_begin_[word];
  }
  uint64_t log_c = 1;
  while ((uint64_t{1} << log_c) < cand.size() + 1) ++log_c;

  if (!sorted || direct_cost <= postings * log_c) {
    // (a) Merge the query with each candidate's row.
    for (int64_t row : cand) {
      if (row >= 0 && row < num_rows_) consider(row, ScoreRow(query, row));
    }
    return {best_row, best};
  }
  // (b) Walk the query's postings, locating each row in the sorted candidates.
  std::vector<double> acc(cand.size(), 0.0);
  for (const auto& [word, q] : query) {
    if (word >= num_words_) continue;
    const int64_t end = word_begin_[word + 1];
    auto lo = cand.begin();
    for (int64_t p = word_begin_[word]; p < end; ++p) {
      // Postings are sorted by row, so the search range only shrinks from the left.
      lo = std::lower_bound(lo, cand.end(), static_cast<int64_t>(post_row_[p]));
      if (lo == cand.end()) break;
      if (*lo == post_row_[p]) {
        acc[lo - cand.begin()] += static_cast<double>(std::min(q, post_weight_[p]));
      }
    }
  }
  for (size_t c = 0; c < cand.size(); ++c) {
    if (cand[c] >= 0 && cand[c] < num_rows_) consider(cand[c], std::clamp(acc[c], 0.0, 1.0));
  }
  return {best_row, best};
}

}  // namespace mpr::match
