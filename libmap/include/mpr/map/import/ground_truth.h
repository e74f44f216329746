// Ground truth of a query traversal against a database traversal (algorithm.md section 4).
//
// Two file formats (schemas/ground_truth.md): the `query_index,db_index...` CSV of
// /work/shared/datasets (0-based) and the OpenMPR `of.txt` ground-truth column (1-based,
// -1 = not in the map). Plain data; const methods are thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map {

struct GroundTruth {
  /// Per query (0-based): the accepted database indices (0-based) as given by the file, sorted
  /// ascending and unique. Empty = the query's place is not in the map.
  std::vector<std::vector<int64_t>> true_db;

  size_t num_queries() const { return true_db.size(); }
  /// True if query `query` has a non-empty set.
  bool InMap(size_t query) const { return query < true_db.size() && !true_db[query].empty(); }
  /// True if `db` is within `tolerance` (>= 0) frames of any index listed for `query`
  /// (algorithm.md section 4: true index +- tolerance). False for an empty set or a query out
  /// of range.
  bool Accepts(size_t query, int64_t db, int tolerance) const;
  /// Smallest |db - listed| over the listed indices of `query`; -1 when the set is empty.
  int64_t Distance(size_t query, int64_t db) const;
};

/// Reads ground truth for `num_queries` queries (0 = take the count from the file: the largest
/// query index + 1 for CSV, the row count for of.txt).
///  - CSV: lines `query_index,db_index...` (indices separated by commas and/or spaces, a line
///    with only the query index = not in map, `#` comments and blank lines skipped, an optional
///    header line starting with a non-digit such as "query_index,db_index"). Every query
///    0..num_queries-1 must appear exactly once; a missing query is an error naming the first
///    missing index, an index >= num_queries is an error naming its line. Negative db indices
///    are errors, except a single -1 meaning "not in map".
///  - of.txt (file name of.txt, or a tab-separated file whose rows have the OpenMPR layout):
///    the ground-truth column, converted from 1-based to 0-based; -1 = not in map. The row
///    count must equal num_queries.
/// Errors name file:line.
/// `num_db` > 0 additionally refuses database indices >= num_db (naming the line).
Result<GroundTruth> ReadGroundTruth(const std::string& path, size_t num_queries = 0,
                                    size_t num_db = 0);

/// Writes the CSV form (with a comment header), atomically.
Status WriteGroundTruth(const GroundTruth& gt, const std::string& path);

}  // namespace mpr::map
