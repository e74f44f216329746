#include "mpr/map/import/ground_truth.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <locale>
#include <map>
#include <sstream>

#include "csv.h"
#include "import_common.h"
#include "mpr/map/core/file_util.h"
#include "openmpr_layout.h"

namespace mpr::map {

bool GroundTruth::Accepts(size_t query, int64_t db, int tolerance) const {
  const int64_t d = Distance(query, db);
  return d >= 0 && d <= tolerance;
}

int64_t GroundTruth::Distance(size_t query, int64_t db) const {
  if (query >= true_db.size() || true_db[query].empty()) return -1;
  const std::vector<int64_t>& v = true_db[query];
  auto it = std::lower_bound(v.begin(), v.end(), db);
  int64_t best = -1;
  if (it != v.end()) best = *it - db;
  if (it != v.begin()) {
    const int64_t d = db - *(it - 1);
    if (best < 0 || d < best) best = d;
  }
  return best;
}

namespace {

Result<GroundTruth> FromOfTxt(const std::string& path, size_t num_queries, size_t num_db) {
  MPR_ASSIGN_OR_RETURN(std::vector<internal::OfTxtRow> rows, internal::ReadOfTxt(path));
  if (rows.empty()) return Status::ParseError(path + ": of.txt has no rows");
  if (num_queries != 0 && rows.size() != num_queries) {
    return Status::Mismatch(path + ": " + std::to_string(rows.size()) +
                            " rows, but the query "
                            "traversal has " +
                            std::to_string(num_queries) + " frames");
  }
  GroundTruth gt;
  for (const internal::OfTxtRow& row : rows) {
    const std::string w = path + ":" + std::to_string(row.line);
    if (!row.has_gt) {
      return Status::ParseError(w +
                                ": no ground-truth column (a query of.txt needs the 1-based "
                                "database index in column 7, or a 'gt' header column)");
    }
    std::vector<int64_t> set;
    if (row.gt_one_based != -1) {
      const int64_t db = row.gt_one_based - 1;
      if (num_db != 0 && db >= static_cast<int64_t>(num_db)) {
        return Status::InvalidArgument(
            w + ": ground-truth index " + std::to_string(row.gt_one_based) +
            " (1-based) exceeds the database's " + std::to_string(num_db) + " frames");
      }
      set.push_back(db);
    }
    gt.true_db.push_back(std::move(set));
  }
  return gt;
}

Result<GroundTruth> FromCsv(const std::string& path, const std::string& text, size_t num_queries,
                            size_t num_db) {
  std::map<int64_t, std::pair<int, std::vector<int64_t>>> rows;  // query -> (line, set)
  std::istringstream in(text);
  std::string line;
  int ln = 0;
  bool seen_data = false;
  while (std::getline(in, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (ln == 1 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line = line.substr(3);
    const size_t b = line.find_first_not_of(" \t");
    if (b == std::string::npos || line[b] == '#') continue;
    const std::string w = path + ":" + std::to_string(ln);
    if (!seen_data && !std::isdigit(static_cast<unsigned char>(line[b])) && line[b] != '-' &&
        line[b] != '+') {
      seen_data = true;  // A header line such as "query_index,db_index".
      continue;
    }
    seen_data = true;
    std::vector<std::string> tokens;
    std::string tok;
    for (char c : line) {
      if (c == ',' || c == ' ' || c == '\t' || c == ';') {
        if (!tok.empty()) tokens.push_back(tok);
        tok.clear();
      } else {
        tok += c;
      }
    }
    if (!tok.empty()) tokens.push_back(tok);
    std::vector<int64_t> values;
    for (const std::string& t : tokens) {
      int64_t v = 0;
      if (!internal::ParseInt64(t, &v)) {
        return Status::ParseError(w + ": '" + t + "' is not an integer index");
      }
      values.push_back(v);
    }
    if (values.empty()) {
      return Status::ParseError(w + ": no query index (the line holds only separators)");
    }
    const int64_t q = values[0];
    if (q < 0) return Status::ParseError(w + ": negative query index " + std::to_string(q));
    if (num_queries != 0 && q >= static_cast<int64_t>(num_queries)) {
      return Status::InvalidArgument(w + ": query index " + std::to_string(q) +
                                     " is outside the query traversal's " +
                                     std::to_string(num_queries) + " frames");
    }
    std::vector<int64_t> set(values.begin() + 1, values.end());
    if (set.size() == 1 && set[0] == -1) set.clear();  // "not in map"
    for (int64_t d : set) {
      if (d < 0) {
        return Status::ParseError(w + ": negative database index " + std::to_string(d) +
                                  " (use a lone -1, or no index, for 'not in map')");
      }
      if (num_db != 0 && d >= static_cast<int64_t>(num_db)) {
        return Status::InvalidArgument(w + ": database index " + std::to_string(d) +
                                       " is outside the database's " + std::to_string(num_db) +
                                       " frames");
      }
    }
    std::sort(set.begin(), set.end());
    set.erase(std::unique(set.begin(), set.end()), set.end());
    auto [it, inserted] = rows.emplace(q, std::make_pair(ln, std::move(set)));
    if (!inserted) {
      return Status::ParseError(w + ": query " + std::to_string(q) +
                                " listed again (first at line " + std::to_string(it->second.first) +
                                ")");
    }
  }
  if (rows.empty()) return Status::ParseError(path + ": ground-truth file has no rows");
  const size_t n = num_queries != 0 ? num_queries : static_cast<size_t>(rows.rbegin()->first) + 1;
  // Every query 0..n-1 has its row before any is stored: a lone large index is an error
  // naming the first missing query, not an allocation of that many.
  size_t expect = 0;
  for (const auto& [q, entry] : rows) {
    if (static_cast<size_t>(q) != expect) {
      return Status::ParseError(path + ": no row for query " + std::to_string(expect) +
                                " (every query 0.." + std::to_string(n - 1) +
                                " needs a line; a line with only the query index means "
                                "'not in map')");
    }
    ++expect;
  }
  if (expect != n) {
    return Status::ParseError(path + ": no row for query " + std::to_string(expect) +
                              " (the query traversal has " + std::to_string(n) + " frames)");
  }
  GroundTruth gt;
  gt.true_db.resize(n);
  for (auto& [q, entry] : rows) gt.true_db[static_cast<size_t>(q)] = std::move(entry.second);
  return gt;
}

}  // namespace

Result<GroundTruth> ReadGroundTruth(const std::string& path, size_t num_queries, size_t num_db) {
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  bool of_txt = internal::BaseName(path) == "of.txt";
  if (!of_txt) {
    // A tab-separated file whose first data row has >= 3 tab fields is the of.txt layout.
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      const size_t b = line.find_first_not_of(" \t\r");
      if (b == std::string::npos || line[b] == '#') continue;
      of_txt =
          std::count(line.begin(), line.end(), '\t') >= 2 && line.find(',') == std::string::npos;
      break;
    }
  }
  if (of_txt) return FromOfTxt(path, num_queries, num_db);
  return FromCsv(path, text, num_queries, num_db);
}

Status WriteGroundTruth(const GroundTruth& gt, const std::string& path) {
  std::ostringstream os;
  os.imbue(std::locale::classic());  // No digit grouping from an app's global locale.
  os << "# query_index,db_index... (0-based; a query with no db index is not in the map)\n";
  for (size_t q = 0; q < gt.true_db.size(); ++q) {
    os << q;
    for (size_t i = 0; i < gt.true_db[q].size(); ++i) os << (i ? " " : ",") << gt.true_db[q][i];
    os << "\n";
  }
  return WriteFileAtomically(path, os.str());
}

}  // namespace mpr::map
