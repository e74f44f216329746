#include "mpr/map/import/import.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <locale>
#include <map>
#include <set>
#include <sstream>

#include "csv.h"
#include "import_common.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/import/derived_gnss.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

using internal::CsvQuote;
using internal::FormatDouble;

const char* const kColumns[] = {"frame_id", "timestamp_s", "color", "depth",     "infrared",
                                "lat_deg",  "lon_deg",     "alt_m", "accuracy_m"};
constexpr int kNumColumns = 9;
enum Column { kId, kTimestamp, kColor, kDepth, kInfrared, kLat, kLon, kAlt, kAccuracy };

std::string KnownColumns() {
  std::string s;
  for (int c = 0; c < kNumColumns; ++c) s += (c ? "," : "") + std::string(kColumns[c]);
  return s;
}

// Path as written in a manifest: relative when under `dir`, absolute otherwise.
std::string PathForManifest(const std::string& path, const std::string& dir) {
  if (path.empty()) return path;
  const std::string abs = internal::AbsolutePath(path, dir);
  const fs::path rel = fs::path(abs).lexically_relative(dir);
  const std::string r = rel.string();
  if (r.empty() || r == "." || r.compare(0, 2, "..") == 0) return abs;
  return r;
}

}  // namespace

Result<Traversal> ReadManifest(const std::string& path, const LoadOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  std::vector<std::string> comments;
  MPR_ASSIGN_OR_RETURN(std::vector<internal::CsvRecord> records,
                       internal::ReadCsvFile(path, ',', &comments));
  if (records.empty()) {
    return Status::ParseError(path +
                              ": empty manifest (expected a header line with at least "
                              "frame_id,color)");
  }
  // Header.
  const internal::CsvRecord& header = records[0];
  int col_of[kNumColumns];
  std::fill(col_of, col_of + kNumColumns, -1);
  for (size_t i = 0; i < header.fields.size(); ++i) {
    const std::string& h = header.fields[i];
    int c = 0;
    while (c < kNumColumns && h != kColumns[c]) ++c;
    if (c == kNumColumns) {
      return Status::ParseError(path + ":" + std::to_string(header.line) + ": unknown column '" +
                                h + "' (known columns: " + KnownColumns() + ")");
    }
    if (col_of[c] >= 0) {
      return Status::ParseError(path + ":" + std::to_string(header.line) + ": column '" + h +
                                "' appears twice");
    }
    col_of[c] = static_cast<int>(i);
  }
  for (int req : {kId, kColor}) {
    if (col_of[req] < 0) {
      return Status::ParseError(path + ":" + std::to_string(header.line) +
                                ": missing required column '" + kColumns[req] +
                                "' (a manifest header needs at least frame_id,color)");
    }
  }
  if ((col_of[kLat] < 0) != (col_of[kLon] < 0)) {
    return Status::ParseError(path + ":" + std::to_string(header.line) +
                              ": columns lat_deg and lon_deg must both be present or both absent");
  }
  Traversal t;
  t.name = internal::FileStem(path);
  t.source = internal::AbsolutePath(path, ".");
  for (const std::string& c : comments) {
    if (c.compare(0, 8, "derived:") == 0) t.source += "; " + c;
  }
  const std::string dir = internal::ParentDir(path);
  std::vector<std::string> where;
  for (size_t r = 1; r < records.size(); ++r) {
    const internal::CsvRecord& rec = records[r];
    const std::string w = path + ":" + std::to_string(rec.line);
    MPR_RETURN_IF_ERROR(internal::CheckFieldCount(path, rec, header));
    auto field = [&](int c) -> const std::string& {
      static const std::string kEmpty;
      return col_of[c] < 0 ? kEmpty : rec.fields[col_of[c]];
    };
    auto number = [&](int c, double* out) -> Status {
      const std::string& s = field(c);
      if (s.empty()) {
        *out = kNaN;
        return Status::Ok();
      }
      if (!internal::ParseDouble(s, out)) {
        return Status::ParseError(w + ": column " + kColumns[c] + ": '" + s +
                                  "' is not a finite number (leave the field empty for unknown)");
      }
      return Status::Ok();
    };
    TraversalFrame f;
    f.id = field(kId);
    MPR_RETURN_IF_ERROR(number(kTimestamp, &f.timestamp_s));
    if (field(kColor).empty()) return Status::ParseError(w + ": empty color path");
    f.color_path = internal::AbsolutePath(field(kColor), dir);
    if (!field(kDepth).empty()) f.depth_path = internal::AbsolutePath(field(kDepth), dir);
    if (!field(kInfrared).empty()) f.infrared_path = internal::AbsolutePath(field(kInfrared), dir);
    MPR_RETURN_IF_ERROR(number(kLat, &f.fix.lat_deg));
    MPR_RETURN_IF_ERROR(number(kLon, &f.fix.lon_deg));
    MPR_RETURN_IF_ERROR(number(kAlt, &f.fix.alt_m));
    MPR_RETURN_IF_ERROR(number(kAccuracy, &f.fix.accuracy_m));
    if (!f.fix.valid() && (!std::isnan(f.fix.alt_m) || !std::isnan(f.fix.accuracy_m)) &&
        std::isnan(f.fix.lat_deg) && std::isnan(f.fix.lon_deg)) {
      return Status::ParseError(w + ": alt_m/accuracy_m given without lat_deg/lon_deg");
    }
    t.frames.push_back(std::move(f));
    where.push_back(w);
  }
  MPR_RETURN_IF_ERROR(internal::CheckFramesAndWarn(path, where, &t));
  MPR_RETURN_IF_ERROR(internal::CheckTraversalImages(t, where, options));
  return t;
}

Status WriteManifest(const Traversal& t, const std::string& path) {
  if (t.frames.empty())
    return Status::InvalidArgument(path + ": refusing to write an empty traversal");
  {
    Traversal copy;
    copy.frames = t.frames;
    MPR_RETURN_IF_ERROR(internal::CheckFramesAndWarn(path, {}, &copy));
  }
  bool use[kNumColumns] = {true, true, true, false, false, false, false, false, false};
  for (const TraversalFrame& f : t.frames) {
    use[kDepth] |= !f.depth_path.empty();
    use[kInfrared] |= !f.infrared_path.empty();
    use[kLat] |= f.fix.valid();
    use[kAlt] |= f.fix.valid() && !std::isnan(f.fix.alt_m);
    use[kAccuracy] |= f.fix.valid() && !std::isnan(f.fix.accuracy_m);
  }
  use[kLon] = use[kLat];
  const std::string dir = internal::ParentDir(path);
  std::ostringstream os;
  os.imbue(std::locale::classic());  // No digit grouping from an app's global locale.
  os << "# mpr traversal manifest (schemas/traversal_manifest.md); " << t.frames.size()
     << " frames";
  if (!t.name.empty()) os << ", name " << t.name;
  os << "\n";
  for (const std::string& note : DerivedNotes(t)) os << "# " << note << "\n";
  bool first = true;
  for (int c = 0; c < kNumColumns; ++c) {
    if (!use[c]) continue;
    os << (first ? "" : ",") << kColumns[c];
    first = false;
  }
  os << "\n";
  for (const TraversalFrame& f : t.frames) {
    std::vector<std::string> cells;
    const bool fix = f.fix.valid();
    for (int c = 0; c < kNumColumns; ++c) {
      if (!use[c]) continue;
      switch (c) {
        case kId:
          cells.push_back(CsvQuote(f.id));
          break;
        case kTimestamp:
          cells.push_back(FormatDouble(f.timestamp_s));
          break;
        case kColor:
          cells.push_back(CsvQuote(PathForManifest(f.color_path, dir)));
          break;
        case kDepth:
          cells.push_back(CsvQuote(PathForManifest(f.depth_path, dir)));
          break;
        case kInfrared:
          cells.push_back(CsvQuote(PathForManifest(f.infrared_path, dir)));
          break;
        case kLat:
          cells.push_back(fix ? FormatDouble(f.fix.lat_deg) : "");
          break;
        case kLon:
          cells.push_back(fix ? FormatDouble(f.fix.lon_deg) : "");
          break;
        case kAlt:
          cells.push_back(fix ? FormatDouble(f.fix.alt_m) : "");
          break;
        case kAccuracy:
          cells.push_back(fix ? FormatDouble(f.fix.accuracy_m) : "");
          break;
      }
    }
    for (size_t i = 0; i < cells.size(); ++i) os << (i ? "," : "") << cells[i];
    os << "\n";
  }
  return WriteFileAtomically(path, os.str());
}

}  // namespace mpr::map
