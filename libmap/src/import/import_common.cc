#include "import_common.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <system_error>

#include <opencv2/imgcodecs.hpp>

#include "csv.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"

namespace fs = std::filesystem;

namespace mpr::map::internal {

std::string AbsolutePath(const std::string& p, const std::string& base_dir) {
  fs::path path(p);
  if (path.is_relative()) path = fs::path(base_dir) / path;
  if (path.is_relative()) {
    std::error_code ec;
    path = fs::absolute(path, ec);
  }
  std::string s = path.lexically_normal().string();
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return s;
}

std::string ParentDir(const std::string& path) {
  std::error_code ec;
  fs::path abs = fs::absolute(fs::path(path), ec).lexically_normal();
  std::string s = abs.string();
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return fs::path(s).parent_path().string();
}

std::string FileStem(const std::string& path) { return fs::path(BaseName(path)).stem().string(); }

std::string BaseName(const std::string& path) {
  std::string s = path;
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return fs::path(s).filename().string();
}

bool NaturalLess(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const bool da = std::isdigit(static_cast<unsigned char>(a[i]));
    const bool db = std::isdigit(static_cast<unsigned char>(b[j]));
    if (da && db) {
      size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      // Compare values: strip leading zeros, then by length, then lexically.
      size_t is = i, js = j;
      while (is + 1 < ie && a[is] == '0') ++is;
      while (js + 1 < je && b[js] == '0') ++js;
      const size_t la = ie - is, lb = je - js;
      if (la != lb) return la < lb;
      const int c = a.compare(is, la, b, js, lb);
      if (c != 0) return c < 0;
      // Equal values: fewer leading zeros first.
      if (ie - i != je - j) return ie - i < je - j;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

bool HasImageExtension(const std::string& name) {
  std::string ext = fs::path(name).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const char* kExt[] = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm",
                               ".pgm", ".pnm", ".webp", ".jp2", ".exr", ".hdr"};
  for (const char* e : kExt) {
    if (ext == e) return true;
  }
  return false;
}

Result<std::vector<std::string>> ListImageFiles(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Status::NotFound(dir + ": not a folder");
  std::vector<std::string> names;
  fs::directory_iterator it(dir, ec), end;
  if (ec) return Status::IoError(dir + ": cannot list folder: " + ec.message());
  for (; it != end; it.increment(ec)) {
    if (ec) return Status::IoError(dir + ": cannot list folder: " + ec.message());
    const std::string name = it->path().filename().string();
    if (!HasImageExtension(name)) continue;
    std::error_code ec2;
    if (!fs::is_regular_file(it->path(), ec2)) continue;
    names.push_back(name);
  }
  std::sort(names.begin(), names.end(), NaturalLess);
  return names;
}

Result<std::vector<ListEntry>> ReadImageListOrFolder(const std::string& path) {
  std::error_code ec;
  std::vector<ListEntry> entries;
  if (fs::is_directory(path, ec)) {
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> names, ListImageFiles(path));
    const std::string dir = AbsolutePath(path, ".");
    for (const std::string& name : names) {
      entries.push_back({0, name, AbsolutePath(name, dir)});
    }
    if (entries.empty()) {
      return Status::InvalidArgument(path + ": folder contains no image files (.png, .jpg, ...)");
    }
    return entries;
  }
  if (!fs::exists(path, ec)) return Status::NotFound(path + ": no such file or folder");
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  if (text.find('\0') != std::string::npos) {
    return Status::ParseError(path + ": is a binary file, not an image list (one path per line)");
  }
  const std::string dir = ParentDir(path);
  size_t pos = 0;
  int line = 0;
  while (pos <= text.size()) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    ++line;
    std::string s = text.substr(pos, eol - pos);
    pos = eol + 1;
    if (line == 1 && s.size() >= 3 && s.compare(0, 3, "\xEF\xBB\xBF") == 0) s = s.substr(3);
    while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.pop_back();
    size_t b = s.find_first_not_of(" \t");
    if (b == std::string::npos) continue;
    s = s.substr(b);
    if (s[0] == '#') continue;
    entries.push_back({line, s, AbsolutePath(s, dir)});
    if (eol == text.size()) break;
  }
  if (entries.empty()) return Status::InvalidArgument(path + ": image list has no entries");
  return entries;
}

Result<cv::Mat> ReadImageChecked(const std::string& path, int flags) {
  MPR_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  MPR_RETURN_IF_ERROR(CheckImageBytes("'" + path + "'", bytes.data(), bytes.size()));
  if (bytes.empty()) return cv::Mat();
  try {
    return cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, bytes.data()), flags);
  } catch (const cv::Exception& e) {
    return Status::InvalidArgument("'" + path + "' cannot be decoded: " + e.what());
  }
}

Status CheckImage(const std::string& path, const std::string& kind, const std::string& where,
                  const LoadOptions& options) {
  if (!options.check_exists && !options.check_images && !options.decode_images) {
    return Status::Ok();
  }
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (!fs::exists(st)) {
    return Status::NotFound(where + ": " + kind + " image '" + path + "' does not exist");
  }
  if (!fs::is_regular_file(st)) {
    return Status::InvalidArgument(where + ": " + kind + " image '" + path +
                                   "' is not a regular file");
  }
  if (!options.check_images && !options.decode_images) return Status::Ok();
  bool readable = false;
  try {
    readable = cv::haveImageReader(path);
  } catch (const cv::Exception&) {
    readable = false;
  }
  if (!readable) {
    return Status::InvalidArgument(where + ": " + kind + " image '" + path +
                                   "' cannot be read: no image decoder recognises its content");
  }
  if (kind != "depth") {
    // A 16-bit PNG among color or infrared images is a depth image (an RGB-D folder imported
    // as a list of photos): its header says so, without decoding it.
    unsigned char head[26] = {};
    std::ifstream in(path, std::ios::binary);
    in.read(reinterpret_cast<char*>(head), sizeof head);
    static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
    if (in.gcount() == static_cast<std::streamsize>(sizeof head) &&
        std::memcmp(head, kPng, 8) == 0 && std::memcmp(head + 12, "IHDR", 4) == 0 &&
        head[24] == 16) {
      return Status::InvalidArgument(where + ": " + kind + " image '" + path +
                                     "' is a 16-bit PNG (a depth image?); " + kind +
                                     " images must be 8-bit");
    }
  }
  if (options.decode_images) {
    auto read = ReadImageChecked(
        path, kind == "depth" ? cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR : cv::IMREAD_COLOR);
    if (!read.ok()) {
      const StatusCode c = read.status().code();
      if (c == StatusCode::kNotFound || c == StatusCode::kIoError) {
        return read.status().WithContext(where);
      }
      return Status::InvalidArgument(where + ": " + kind + " image " + read.status().message());
    }
    const cv::Mat& img = *read;
    if (img.empty()) {
      return Status::InvalidArgument(where + ": " + kind + " image '" + path +
                                     "' cannot be decoded (truncated or corrupt)");
    }
    if (kind == "depth" &&
        !(img.channels() == 1 && (img.depth() == CV_8U || img.depth() == CV_16U))) {
      return Status::InvalidArgument(where + ": depth image '" + path + "' has " +
                                     std::to_string(img.channels()) + " channel(s) of depth code " +
                                     std::to_string(img.depth()) +
                                     "; expected one 8- or 16-bit channel");
    }
  }
  return Status::Ok();
}

Status CheckTraversalImages(const Traversal& t, const std::vector<std::string>& where,
                            const LoadOptions& options) {
  for (size_t k = 0; k < t.frames.size(); ++k) {
    const TraversalFrame& f = t.frames[k];
    const std::string w = k < where.size() && !where[k].empty() ? where[k] : "frame " + f.id;
    MPR_RETURN_IF_ERROR(CheckImage(f.color_path, "color", w, options));
    if (!f.depth_path.empty()) MPR_RETURN_IF_ERROR(CheckImage(f.depth_path, "depth", w, options));
    if (!f.infrared_path.empty()) {
      MPR_RETURN_IF_ERROR(CheckImage(f.infrared_path, "infrared", w, options));
    }
  }
  return Status::Ok();
}

Status CheckFramesAndWarn(const std::string& name, const std::vector<std::string>& where,
                          Traversal* t) {
  if (t->frames.empty()) return Status::InvalidArgument(name + ": traversal has no frames");
  std::map<std::string, size_t> first;
  double last_ts = kNaN;
  size_t last_ts_frame = 0;
  for (size_t k = 0; k < t->frames.size(); ++k) {
    const TraversalFrame& f = t->frames[k];
    const std::string w = k < where.size() && !where[k].empty() ? where[k] : "frame " + f.id;
    if (f.id.empty()) return Status::InvalidArgument(w + ": empty frame id");
    // The map stores text as UTF-8 (and every JSON report repeats it): a Latin-1 name would be
    // refused only later, by the device that matches against the map.
    for (const auto& [what, text] : {std::pair<const char*, const std::string*>{"frame id", &f.id},
                                     {"color image path", &f.color_path},
                                     {"depth image path", &f.depth_path},
                                     {"infrared image path", &f.infrared_path}}) {
      if (!IsValidUtf8(*text)) {
        return Status::InvalidArgument(w + ": the " + what +
                                       " is not UTF-8 text (a file name in another encoding, "
                                       "e.g. Latin-1?): the map stores names as UTF-8; rename "
                                       "the file (or its folder), e.g. convmv -f latin1 -t utf8");
      }
    }
    auto [it, inserted] = first.emplace(f.id, k);
    if (!inserted) {
      const size_t j = it->second;
      const std::string wj =
          j < where.size() && !where[j].empty() ? where[j] : "frame " + std::to_string(j);
      return Status::InvalidArgument(w + ": duplicate frame id '" + f.id + "' (first at " + wj +
                                     ")");
    }
    if (f.color_path.empty()) return Status::InvalidArgument(w + ": empty color image path");
    MPR_RETURN_IF_ERROR(CheckFix(f.fix, w));
    if (!std::isnan(f.timestamp_s)) {
      if (!std::isfinite(f.timestamp_s)) {
        return Status::InvalidArgument(w + ": timestamp is not finite");
      }
      if (!std::isnan(last_ts) && f.timestamp_s < last_ts) {
        t->warnings.push_back(w + ": timestamp " + FormatDouble(f.timestamp_s) +
                              " s is earlier than frame " + std::to_string(last_ts_frame) + "'s " +
                              FormatDouble(last_ts) + " s (non-monotonic timestamps)");
      }
      last_ts = f.timestamp_s;
      last_ts_frame = k;
    }
  }
  return Status::Ok();
}

}  // namespace mpr::map::internal
