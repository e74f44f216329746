#include "mpr/map/import/import.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>

#include "csv.h"
#include "import_common.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// First non-comment, non-blank line of a text file ("" if none or unreadable).
std::string FirstDataLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    // A byte-order mark (a manifest re-saved by an editor or a spreadsheet) is no data.
    if (first && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
    first = false;
    const size_t b = line.find_first_not_of(" \t");
    if (b == std::string::npos || line[b] == '#') continue;
    return line;
  }
  return "";
}

bool LooksLikeManifestHeader(const std::string& line) {
  Result<std::vector<internal::CsvRecord>> rec = internal::ParseCsv(line, "header");
  if (!rec.ok() || rec->empty()) return false;
  const std::vector<std::string>& f = (*rec)[0].fields;
  return std::find(f.begin(), f.end(), "frame_id") != f.end() &&
         std::find(f.begin(), f.end(), "color") != f.end();
}

}  // namespace

Result<Traversal> LoadTraversal(const std::string& path, const LoadOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  if (path.empty()) return Status::InvalidArgument("empty traversal path");
  if (!fs::exists(path, ec)) {
    return Status::NotFound(path +
                            ": no such file or folder (expected a traversal manifest "
                            ".csv, an OpenMPR folder, an image folder or an image list)");
  }
  if (fs::is_directory(path, ec)) {
    if (fs::is_regular_file(fs::path(path) / "of.txt", ec)) return ImportOpenMpr(path, options);
    Result<std::vector<std::string>> images = internal::ListImageFiles(path);
    if (images.ok() && !images->empty()) {
      ImageImportOptions o;
      o.images = path;
      o.load = options;
      return ImportImages(o);
    }
    return Status::InvalidArgument(
        path +
        ": folder is not a traversal: tried OpenMPR layout (no of.txt) and image folder "
        "(no .png/.jpg/... files)");
  }
  const std::string name = Lower(internal::BaseName(path));
  if (name == "of.txt") return ImportOpenMpr(internal::ParentDir(path), options);
  const std::string first = FirstDataLine(path);
  const bool is_csv = name.size() > 4 && name.compare(name.size() - 4, 4, ".csv") == 0;
  if (LooksLikeManifestHeader(first)) return ReadManifest(path, options);
  if (is_csv) {
    return Status::InvalidArgument(
        path + ": not a traversal manifest: its header '" + first +
        "' lacks frame_id and color (tried: manifest .csv). A GNSS CSV "
        "(frame_file,lat_deg,lon_deg) goes with an image list: mapimport --images LIST --gnss "
        "FILE");
  }
  ImageImportOptions o;
  o.images = path;
  o.load = options;
  Result<Traversal> t = ImportImages(o);
  if (!t.ok()) {
    return Status(t.status().code(),
                  t.status().message() +
                      " (read as an image list: the file is neither a manifest, whose first "
                      "line would be a frame_id,color header, nor an OpenMPR folder)");
  }
  return t;
}

}  // namespace mpr::map
