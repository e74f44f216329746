#include "mpr/map/import/import.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <regex>

#include "csv.h"
#include "import_common.h"
#include "mpr/map/core/geodesy.h"
#include "openmpr_layout.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace internal {
namespace {

// Accepted header names (lower-case) per role.
int RoleOfHeader(const std::string& h) {
  std::string s;
  for (char c : h) s += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (s == "index" || s == "id" || s == "frame" || s == "frame_id" || s == "no") return 0;
  if (s == "lat" || s == "latitude" || s == "lat_nmea") return 1;
  if (s == "lon" || s == "lng" || s == "longitude" || s == "lon_nmea") return 2;
  if (s == "key" || s == "key_position" || s == "keyposition" || s == "key_flag") return 5;
  if (s == "gt" || s == "ground_truth" || s == "groundtruth" || s == "gt_index") return 6;
  return -1;
}

}  // namespace

Result<std::vector<OfTxtRow>> ReadOfTxt(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(std::vector<CsvRecord> records, ReadCsvFile(path, '\t'));
  std::vector<OfTxtRow> rows;
  if (records.empty()) return rows;
  // Column -> role: 0 index, 1 lat, 2 lon, 5 key, 6 gt, -1 ignored.
  std::vector<int> roles;
  size_t first = 0;
  // A header is a first row naming a known column (a data row never does).
  bool has_header = false;
  for (const std::string& h : records[0].fields) has_header |= RoleOfHeader(h) > 0;
  if (has_header) {
    first = 1;
    bool lat = false, lon = false;
    for (const std::string& h : records[0].fields) {
      const int role = RoleOfHeader(h);
      if (role > 0 && std::count(roles.begin(), roles.end(), role) > 0) {
        return Status::ParseError(path + ":" + std::to_string(records[0].line) + ": column '" + h +
                                  "' given twice");
      }
      roles.push_back(role);
      lat |= role == 1;
      lon |= role == 2;
    }
    if (!lat || !lon) {
      return Status::ParseError(path + ":" + std::to_string(records[0].line) +
                                ": header names no latitude and longitude columns (accepted "
                                "names: lat/latitude, lon/longitude; see "
                                "schemas/traversal_manifest.md)");
    }
  }
  for (size_t r = first; r < records.size(); ++r) {
    const CsvRecord& rec = records[r];
    const std::string w = path + ":" + std::to_string(rec.line);
    const size_t n = rec.fields.size();
    std::vector<int> row_roles = roles;
    if (!has_header) {
      // Positional layout: 0 index, 1 lat, 2 lon; with exactly 4 columns, 3 = ground truth or
      // key flag; otherwise 3-4 ignored, 5 key flag, 6 ground truth, more ignored.
      row_roles.assign(n, -1);
      if (n < 3) {
        return Status::ParseError(w + ": " + std::to_string(n) +
                                  " tab-separated fields; expected at least 3 (index, latitude "
                                  "ddmm.mmmm, longitude dddmm.mmmm)");
      }
      row_roles[0] = 0;
      row_roles[1] = 1;
      row_roles[2] = 2;
      if (n == 4) row_roles[3] = 4;  // Ambiguous gt-or-key column, resolved below.
      if (n >= 6) row_roles[5] = 5;
      if (n >= 7) row_roles[6] = 6;
    } else if (n != roles.size()) {
      return Status::ParseError(w + ": " + std::to_string(n) + " fields, but the header has " +
                                std::to_string(roles.size()));
    }
    OfTxtRow row;
    row.line = rec.line;
    std::string lat_s, lon_s;
    for (size_t c = 0; c < n; ++c) {
      const std::string& s = rec.fields[c];
      switch (row_roles[c]) {
        case 0:
          if (s.empty()) return Status::ParseError(w + ": empty index column");
          break;
        case 1:
          lat_s = s;
          break;
        case 2:
          lon_s = s;
          break;
        case 4:
        case 5:
        case 6: {
          int64_t v = 0;
          if (!ParseInt64(s, &v)) {
            return Status::ParseError(w + ": column " + std::to_string(c + 1) + ": '" + s +
                                      "' is not an integer (key flag or ground-truth index)");
          }
          if (row_roles[c] == 5 || row_roles[c] == 4) {
            row.has_key = (v == 0 || v == 1);
            row.key = static_cast<int>(v);
            if (row_roles[c] == 5 && !row.has_key) {
              return Status::ParseError(w + ": key-position flag '" + s + "' must be 0 or 1");
            }
          }
          if (row_roles[c] == 6 || row_roles[c] == 4) {
            row.has_gt = (v == -1 || v >= 1);
            row.gt_one_based = v;
            if (row_roles[c] == 6 && !row.has_gt) {
              return Status::ParseError(w + ": ground-truth index '" + s +
                                        "' must be a 1-based database index or -1 (not in map)");
            }
          }
          if (row_roles[c] == 4 && !row.has_key && !row.has_gt) {
            return Status::ParseError(w + ": column 4 '" + s +
                                      "' is neither a ground-truth index (1-based or -1) nor a "
                                      "key flag (0/1)");
          }
          break;
        }
        default:
          break;
      }
    }
    if (lat_s.empty() != lon_s.empty()) {
      return Status::ParseError(w + ": latitude and longitude must both be given or both empty");
    }
    if (!lat_s.empty()) {
      double lat_v = 0, lon_v = 0;
      if (!ParseDouble(lat_s, &lat_v)) {
        return Status::ParseError(w + ": latitude '" + lat_s + "' is not a number (ddmm.mmmm)");
      }
      if (!ParseDouble(lon_s, &lon_v)) {
        return Status::ParseError(w + ": longitude '" + lon_s + "' is not a number (dddmm.mmmm)");
      }
      MPR_ASSIGN_OR_RETURN(row.fix.lat_deg, ParseNmeaCoordinate(lat_v, 90.0, w + ": latitude"));
      MPR_ASSIGN_OR_RETURN(row.fix.lon_deg, ParseNmeaCoordinate(lon_v, 180.0, w + ": longitude"));
    }
    rows.push_back(row);
  }
  return rows;
}

}  // namespace internal

namespace {
// A prefix with leading zeros of its digit runs removed: "01" and "1" get the same key.
std::string NumericKey(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size();) {
    if (std::isdigit(static_cast<unsigned char>(s[i]))) {
      size_t e = i;
      while (e < s.size() && std::isdigit(static_cast<unsigned char>(s[e]))) ++e;
      size_t b = i;
      while (b + 1 < e && s[b] == '0') ++b;
      out.append(s, b, e - b);
      i = e;
    } else {
      out += s[i++];
    }
  }
  return out;
}
}  // namespace

Result<Traversal> ImportOpenMpr(const std::string& dir_in, const LoadOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  if (!fs::is_directory(dir_in, ec)) {
    return Status::NotFound(dir_in + ": not a folder (expected an OpenMPR traversal folder)");
  }
  const std::string dir = internal::AbsolutePath(dir_in, ".");
  const std::string of_txt = dir + "/of.txt";
  if (!fs::is_regular_file(of_txt, ec)) {
    return Status::NotFound(dir +
                            ": no of.txt (an OpenMPR folder has <prefix>color.png, "
                            "<prefix>depth.png, <prefix>rightIR.png and of.txt)");
  }
  // Group files by prefix.
  static const std::regex kName(R"(^(.*)(color|depth|rightIR)\.(png|jpg|jpeg)$)",
                                std::regex::icase);
  struct Files {
    std::string color, depth, ir;
  };
  std::map<std::string, Files> by_prefix;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, kName)) continue;
    std::string kind = m[2].str();
    std::transform(kind.begin(), kind.end(), kind.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    Files& f = by_prefix[m[1].str()];
    std::string* slot = kind == "color" ? &f.color : kind == "depth" ? &f.depth : &f.ir;
    if (!slot->empty()) {
      return Status::InvalidArgument(dir + ": two " + kind + " images for prefix '" + m[1].str() +
                                     "': " + *slot + " and " + name);
    }
    *slot = name;
  }
  if (ec) return Status::IoError(dir + ": cannot list folder: " + ec.message());
  if (by_prefix.empty()) {
    return Status::InvalidArgument(dir + ": no <prefix>color.png files (OpenMPR layout)");
  }
  std::vector<std::string> prefixes;
  bool any_depth = false, any_ir = false;
  for (const auto& [prefix, files] : by_prefix) {
    prefixes.push_back(prefix);
    any_depth |= !files.depth.empty();
    any_ir |= !files.ir.empty();
  }
  std::sort(prefixes.begin(), prefixes.end(), internal::NaturalLess);
  Traversal t;
  t.name = internal::BaseName(dir);
  t.source = dir;
  for (size_t k = 0; k < prefixes.size(); ++k) {
    const std::string& p = prefixes[k];
    const Files& files = by_prefix[p];
    if (files.color.empty()) {
      return Status::InvalidArgument(dir + ": prefix '" + p + "' has " +
                                     (files.depth.empty() ? files.ir : files.depth) + " but no " +
                                     p + "color.png");
    }
    if (any_depth && files.depth.empty()) {
      return Status::InvalidArgument(dir + ": " + files.color + " has no matching " + p +
                                     "depth.png (other frames have depth)");
    }
    if (any_ir && files.ir.empty()) {
      return Status::InvalidArgument(dir + ": " + files.color + " has no matching " + p +
                                     "rightIR.png (other frames have infrared)");
    }
    if (k > 0 && NumericKey(prefixes[k - 1]) == NumericKey(p)) {
      return Status::InvalidArgument(dir + ": prefixes '" + prefixes[k - 1] + "' and '" + p +
                                     "' have the same numeric order (ambiguous frame order)");
    }
    TraversalFrame f;
    f.id = files.color;
    f.timestamp_s = static_cast<double>(k);
    f.color_path = dir + "/" + files.color;
    if (!files.depth.empty()) f.depth_path = dir + "/" + files.depth;
    if (!files.ir.empty()) f.infrared_path = dir + "/" + files.ir;
    t.frames.push_back(std::move(f));
  }
  MPR_ASSIGN_OR_RETURN(std::vector<internal::OfTxtRow> rows, internal::ReadOfTxt(of_txt));
  if (rows.size() != t.frames.size()) {
    return Status::Mismatch(of_txt + ": " + std::to_string(rows.size()) + " rows, but " + dir +
                            " has " + std::to_string(t.frames.size()) +
                            " frames (<prefix>color.png files); row k must describe frame k");
  }
  std::vector<std::string> where;
  for (size_t k = 0; k < rows.size(); ++k) {
    where.push_back(of_txt + ":" + std::to_string(rows[k].line) + " (" + t.frames[k].id + ")");
    t.frames[k].fix = rows[k].fix;
    // A logger without a fix writes zeros; (0, 0) in the Gulf of Guinea is never a walker's
    // position, and taking it literally would put one frame thousands of km off the route.
    if (rows[k].fix.valid() && rows[k].fix.lat_deg == 0 && rows[k].fix.lon_deg == 0) {
      t.frames[k].fix = GnssFix{};
      t.warnings.push_back(where.back() +
                           ": latitude and longitude are both 0 (receiver without a fix); "
                           "treated as no fix");
    }
  }
  MPR_RETURN_IF_ERROR(internal::CheckFramesAndWarn(dir, where, &t));
  MPR_RETURN_IF_ERROR(internal::CheckTraversalImages(t, where, options));
  return t;
}

}  // namespace mpr::map
