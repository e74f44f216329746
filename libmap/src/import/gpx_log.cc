// GPX through pugixml, and every other format through the gpsbabel program (converted to GPX).
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include <pugixml.hpp>

#include "csv.h"
#include "gnss_log_internal.h"
#include "import_common.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/gnss_log.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

// Element name without a namespace prefix ("gpx:trkpt" -> "trkpt").
std::string LocalName(const pugi::xml_node& n) {
  const std::string name = n.name();
  const size_t colon = name.find(':');
  return colon == std::string::npos ? name : name.substr(colon + 1);
}

pugi::xml_node Child(const pugi::xml_node& n, const char* local) {
  for (pugi::xml_node c = n.first_child(); c; c = c.next_sibling()) {
    if (c.type() == pugi::node_element && LocalName(c) == local) return c;
  }
  return pugi::xml_node();
}

std::string Trimmed(const char* s) {
  std::string t = s;
  const size_t b = t.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const size_t e = t.find_last_not_of(" \t\r\n");
  return t.substr(b, e - b + 1);
}

// 1-based line of a byte offset into `text`, 0 when unknown.
int LineOf(const std::string& text, ptrdiff_t offset) {
  if (offset < 0 || static_cast<size_t>(offset) > text.size()) return 0;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + offset, '\n'));
}

// Finds `name` as a path or in PATH; empty when absent.
std::string FindProgram(const std::string& name) {
  auto executable = [](const std::string& p) {
    struct stat st {};
    return stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && access(p.c_str(), X_OK) == 0;
  };
  if (name.find('/') != std::string::npos) return executable(name) ? name : "";
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    const std::string dir = end > start ? dirs.substr(start, end - start) : ".";
    const std::string candidate = dir + "/" + name;
    if (executable(candidate)) return candidate;
    start = end + 1;
  }
  return "";
}

// Removes a folder tree on destruction.
class TempFolder {
 public:
  TempFolder() {
    std::error_code ec;  // A bad TMPDIR: /tmp, and mkdtemp says whether it works.
    fs::path base = fs::temp_directory_path(ec);
    if (ec) base = "/tmp";
    std::string tmpl = (base / "mpr-gpsbabel-XXXXXX").string();
    if (mkdtemp(tmpl.data()) != nullptr) path_ = tmpl;
  }
  ~TempFolder() {
    std::error_code ec;
    if (!path_.empty()) fs::remove_all(path_, ec);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Puts the segments (their points begin at `starts`, in document order) in the order of their
// first times, keeping each segment's points as they are: a device that lists its newest track
// first gives the same log as one that lists the oldest first. Ties keep the document order.
void SortSegmentsByTime(const std::vector<size_t>& starts, GnssLog* log) {
  std::vector<std::pair<size_t, size_t>> segments;  // [begin, end) of non-empty segments
  for (size_t k = 0; k < starts.size(); ++k) {
    const size_t end = k + 1 < starts.size() ? starts[k + 1] : log->points.size();
    if (end > starts[k]) segments.emplace_back(starts[k], end);
  }
  auto first_time = [&](const std::pair<size_t, size_t>& seg) {
    return log->points[seg.first].utc_unix_s;
  };
  const bool ordered = std::is_sorted(segments.begin(), segments.end(), [&](auto& a, auto& b) {
    return first_time(a) < first_time(b);
  });
  if (ordered) return;
  std::stable_sort(segments.begin(), segments.end(),
                   [&](auto& a, auto& b) { return first_time(a) < first_time(b); });
  std::vector<GnssLogPoint> points;
  points.reserve(log->points.size());
  for (const auto& [b, e] : segments) {
    points.insert(points.end(), log->points.begin() + static_cast<std::ptrdiff_t>(b),
                  log->points.begin() + static_cast<std::ptrdiff_t>(e));
  }
  log->points = std::move(points);
  log->warnings.push_back(log->source +
                          ": the track segments are not listed in time order; read in the "
                          "order of their first times");
}

// `path` names the file in messages; `source` is GnssLog::source.
Result<GnssLog> ParseGpxText(const std::string& text, const std::string& path,
                             const std::string& source, const GnssLogOptions& options) {
  pugi::xml_document doc;
  const pugi::xml_parse_result parsed = doc.load_buffer(text.data(), text.size());
  if (!parsed) {
    return Status::ParseError(path + ":" + std::to_string(LineOf(text, parsed.offset)) +
                              ": not well-formed XML: " + parsed.description());
  }
  pugi::xml_node gpx;
  for (pugi::xml_node c = doc.first_child(); c; c = c.next_sibling()) {
    if (c.type() == pugi::node_element && LocalName(c) == "gpx") gpx = c;
  }
  if (!gpx) {
    return Status::ParseError(path + ": not a GPX file: the root element is " +
                              Quote(doc.document_element().name()) + ", not <gpx>");
  }
  GnssLog log;
  log.source = source;
  log.format = "gpx";
  int64_t trkpt = 0, no_time = 0, no_fix = 0, rtept = 0, wpt = 0;
  int trk_i = 0;
  std::vector<size_t> segment_starts;  // index in log.points of each segment's first point
  for (pugi::xml_node trk = gpx.first_child(); trk; trk = trk.next_sibling()) {
    if (trk.type() != pugi::node_element) continue;
    const std::string tn = LocalName(trk);
    if (tn == "wpt") ++wpt;
    if (tn == "rte") {
      for (pugi::xml_node r = trk.first_child(); r; r = r.next_sibling()) {
        rtept += LocalName(r) == "rtept";
      }
    }
    if (tn != "trk") continue;
    ++trk_i;
    int seg_i = 0;
    for (pugi::xml_node seg = trk.first_child(); seg; seg = seg.next_sibling()) {
      if (seg.type() != pugi::node_element || LocalName(seg) != "trkseg") continue;
      ++seg_i;
      segment_starts.push_back(log.points.size());
      int pt_i = 0;
      for (pugi::xml_node pt = seg.first_child(); pt; pt = pt.next_sibling()) {
        if (pt.type() != pugi::node_element || LocalName(pt) != "trkpt") continue;
        ++pt_i;
        ++trkpt;
        const std::string xpath = "trk[" + std::to_string(trk_i) + "]/trkseg[" +
                                  std::to_string(seg_i) + "]/trkpt[" + std::to_string(pt_i) + "]";
        // A location names the line of the element at fault (a child's own line for its value).
        auto at = [&](const pugi::xml_node& n, const std::string& child) {
          const int line = LineOf(text, n.offset_debug());
          return path + (line > 0 ? ":" + std::to_string(line) : "") + ": " + xpath +
                 (child.empty() ? "" : "/" + child);
        };
        const std::string where = at(pt, "");
        GnssLogPoint p;
        for (const char* attr : {"lat", "lon"}) {
          const pugi::xml_attribute a = pt.attribute(attr);
          double v = 0;
          if (!a) return Status::ParseError(where + ": no " + attr + " attribute");
          if (!internal::ParseDouble(Trimmed(a.value()), &v)) {
            return Status::ParseError(where + ": " + attr + " " + Quote(a.value()) +
                                      " is not a number");
          }
          (std::strcmp(attr, "lat") == 0 ? p.fix.lat_deg : p.fix.lon_deg) = v;
        }
        MPR_RETURN_IF_ERROR(CheckFix(p.fix, where));
        auto number = [&](const char* child, double* v) -> Status {
          const pugi::xml_node c = Child(pt, child);
          if (!c) return Status::Ok();
          const std::string s = Trimmed(c.child_value());
          if (!internal::ParseDouble(s, v)) {
            return Status::ParseError(at(c, child) + ": " + Quote(s) + " is not a number");
          }
          return Status::Ok();
        };
        double geoid = kNaN;
        MPR_RETURN_IF_ERROR(number("ele", &p.fix.alt_m));
        MPR_RETURN_IF_ERROR(number("geoidheight", &geoid));
        MPR_RETURN_IF_ERROR(number("hdop", &p.hdop));
        if (std::isfinite(p.fix.alt_m) && std::isfinite(geoid)) p.fix.alt_m += geoid;
        if (const pugi::xml_node f = Child(pt, "fix")) {
          const std::string s = Trimmed(f.child_value());
          if (s == "none") {
            ++no_fix;
            continue;
          }
          if (s == "2d" || s == "3d")
            p.fix_quality = 1;
          else if (s == "dgps")
            p.fix_quality = 2;
          else if (s == "pps")
            p.fix_quality = 3;
          else {
            return Status::ParseError(at(f, "fix") + ": " + Quote(s) +
                                      " is not one of none, 2d, 3d, dgps, pps");
          }
        }
        const pugi::xml_node t = Child(pt, "time");
        if (!t) {
          ++no_time;
          continue;
        }
        const std::string ts = Trimmed(t.child_value());
        if (!ParseIso8601Utc(ts, &p.utc_unix_s)) {
          return Status::ParseError(at(t, "time") + ": " + Quote(ts) + " is not an ISO 8601 time");
        }
        if (std::isfinite(p.hdop) && p.hdop > 0) p.fix.accuracy_m = p.hdop * options.uere_m;
        log.points.push_back(p);
      }
    }
  }
  if (trkpt == 0) {
    return Status::InvalidArgument(
        path + ": GPX has no track points (<trk>/<trkseg>/<trkpt>)" +
        (rtept + wpt > 0
             ? "; it has " + std::to_string(rtept) + " route point(s) and " + std::to_string(wpt) +
                   " waypoint(s), which are planned positions, not a recording"
             : ""));
  }
  SortSegmentsByTime(segment_starts, &log);
  log.skipped = no_time + no_fix;
  if (log.skipped > 0) {
    log.details = std::to_string(trkpt) + " track points; skipped: " + std::to_string(no_time) +
                  " without <time>, " + std::to_string(no_fix) + " with <fix>none</fix>";
  }
  MPR_RETURN_IF_ERROR(internal::FinishLog(&log, options));
  return log;
}

}  // namespace

Result<GnssLog> ReadGpxLog(const std::string& path, const GnssLogOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseGpxText(text, path, internal::AbsolutePath(path, "."), options);
}

Result<GnssLog> ReadGpsbabelLog(const std::string& path, const std::string& gpsbabel_format,
                                const GnssLogOptions& options) {
  GnssLogOptions o = options;
  o.format = GnssLogFormat::kGpsbabel;
  o.gpsbabel_format = gpsbabel_format;
  MPR_RETURN_IF_ERROR(o.Validate());
  std::error_code ec;  // (The throwing form would escape on EACCES or a long name.)
  if (!fs::exists(path, ec)) {
    return Status::NotFound(path + ": no such file" + (ec ? " (" + ec.message() + ")" : ""));
  }
  const std::string program = FindProgram(options.gpsbabel_program);
  if (program.empty()) {
    return Status::NotFound(path + ": reading format " + Quote(gpsbabel_format) +
                            " needs the gpsbabel program, which was not found (" +
                            Quote(options.gpsbabel_program) +
                            "; install the Debian package gpsbabel)");
  }
  TempFolder tmp;
  if (tmp.path().empty()) {
    return Status::IoError("cannot create a temporary folder for gpsbabel: " +
                           std::string(std::strerror(errno)));
  }
  const std::string gpx = tmp.path() + "/log.gpx", err = tmp.path() + "/stderr.txt";
  const std::string input = internal::AbsolutePath(path, ".");
  std::vector<std::string> args = {
      program, "-i", gpsbabel_format, "-f", input, "-o", "gpx,gpxver=1.1", "-F", gpx};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0)
    return Status::IoError("cannot start gpsbabel: " + std::string(std::strerror(errno)));
  if (pid == 0) {
    // Child: stdout and stderr to a file, then exec. Only async-signal-safe calls here.
    const int fd = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  int wstatus = 0;
  while (waitpid(pid, &wstatus, 0) < 0) {
    if (errno != EINTR) return Status::IoError("waiting for gpsbabel failed");
  }
  if (!WIFEXITED(wstatus) || WEXITSTATUS(wstatus) != 0) {
    Result<std::string> msg = ReadFileToString(err);
    std::string m = msg.ok() ? *msg : "";
    while (!m.empty() && (m.back() == '\n' || m.back() == '\r')) m.pop_back();
    if (m.size() > 600) m = m.substr(0, 600) + "...";
    return Status::InvalidArgument(path + ": gpsbabel -i " + gpsbabel_format + " failed (" +
                                   (WIFEXITED(wstatus)
                                        ? "exit " + std::to_string(WEXITSTATUS(wstatus))
                                        : std::string("killed by a signal")) +
                                   ")" + (m.empty() ? "" : ": " + m));
  }
  Result<std::string> text = ReadFileToString(gpx);
  if (!text.ok()) return Status::IoError(path + ": gpsbabel wrote no GPX output");
  // Messages should name the user's file, not our temporary one.
  Result<GnssLog> log =
      ParseGpxText(*text, path + " (via gpsbabel " + gpsbabel_format + ")", input, o);
  if (!log.ok()) return log.status();
  log->format = "gpsbabel:" + gpsbabel_format;
  return log;
}

}  // namespace mpr::map
