#include "mpr/match/eval/query_stream.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

const char* const kColumns[] = {"frame_id", "timestamp_s", "color", "depth",     "infrared",
                                "lat_deg",  "lon_deg",     "alt_m", "accuracy_m"};

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

bool IsSkippable(const std::string& line) {
  const std::string t = Trim(line);
  return t.empty() || t[0] == '#';
}

// Empty -> NaN; otherwise a finite number or an error.
Status ParseNumber(const std::string& text, const std::string& where, double* out) {
  if (text.empty()) {
    *out = map::kNaN;
    return Status::Ok();
  }
  errno = 0;
  char* end = nullptr;
  const double v = map::StrtodC(text.c_str(), &end);
  if (end != text.c_str() + text.size() || errno == ERANGE || !std::isfinite(v)) {
    return Status::ParseError(where + ": '" + text + "' is not a finite number");
  }
  *out = v;
  return Status::Ok();
}

}  // namespace

Result<std::vector<std::string>> SplitCsvLine(const std::string& raw) {
  std::string line = raw;
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n')) line.pop_back();
  std::vector<std::string> fields;
  size_t i = 0;
  while (true) {
    std::string field;
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i < line.size() && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < line.size()) {
        if (line[i] == '"') {
          if (i + 1 < line.size() && line[i + 1] == '"') {
            field += '"';
            i += 2;
          } else {
            ++i;
            closed = true;
            break;
          }
        } else {
          field += line[i++];
        }
      }
      if (!closed) return Status::ParseError("unterminated quoted field");
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      if (i < line.size() && line[i] != ',') {
        return Status::ParseError("text after a closing quote");
      }
    } else {
      const size_t start = i;
      while (i < line.size() && line[i] != ',') ++i;
      field = Trim(line.substr(start, i - start));
    }
    fields.push_back(field);
    if (i >= line.size()) break;
    ++i;  // The comma.
  }
  return fields;
}

Result<ManifestRowParser> ManifestRowParser::Create(const std::string& header_line,
                                                    int64_t line_number,
                                                    const std::string& base_dir,
                                                    const std::string& source) {
  const std::string where = source + ":" + std::to_string(line_number);
  std::string header = header_line;
  if (header.rfind("\xEF\xBB\xBF", 0) == 0) header = header.substr(3);  // UTF-8 BOM.
  auto fields = SplitCsvLine(header);
  if (!fields.ok()) return Status::ParseError(where + ": header: " + fields.status().message());
  ManifestRowParser p;
  p.base_dir_ = base_dir;
  p.source_ = source;
  for (const std::string& f : *fields) {
    if (std::find(std::begin(kColumns), std::end(kColumns), f) == std::end(kColumns)) {
      return Status::ParseError(where + ": unknown column '" + f +
                                "' (see schemas/traversal_manifest.md)");
    }
    if (std::find(p.columns_.begin(), p.columns_.end(), f) != p.columns_.end()) {
      return Status::ParseError(where + ": duplicate column '" + f + "'");
    }
    p.columns_.push_back(f);
  }
  for (const char* req : {"frame_id", "color"}) {
    if (std::find(p.columns_.begin(), p.columns_.end(), req) == p.columns_.end()) {
      return Status::ParseError(where + ": missing required column '" + std::string(req) + "'");
    }
  }
  const bool has_lat =
      std::find(p.columns_.begin(), p.columns_.end(), "lat_deg") != p.columns_.end();
  const bool has_lon =
      std::find(p.columns_.begin(), p.columns_.end(), "lon_deg") != p.columns_.end();
  if (has_lat != has_lon) {
    return Status::ParseError(where + ": lat_deg and lon_deg must both be columns or neither");
  }
  return p;
}

Result<std::optional<map::TraversalFrame>> ManifestRowParser::ParseRow(const std::string& line,
                                                                       int64_t line_number) {
  if (IsSkippable(line)) return std::optional<map::TraversalFrame>();
  const std::string where = source_ + ":" + std::to_string(line_number);
  auto fields = SplitCsvLine(line);
  if (!fields.ok()) return Status::ParseError(where + ": " + fields.status().message());
  if (fields->size() != columns_.size()) {
    return Status::ParseError(where + ": " + std::to_string(fields->size()) +
                              " fields, the header has " + std::to_string(columns_.size()));
  }
  map::TraversalFrame f;
  std::string lat_text, lon_text;
  auto path = [&](const std::string& p) {
    if (p.empty() || p[0] == '/') return p;
    return base_dir_ + "/" + p;
  };
  for (size_t c = 0; c < columns_.size(); ++c) {
    const std::string& col = columns_[c];
    const std::string& v = (*fields)[c];
    const std::string at = where + ": " + col;
    if (col == "frame_id") {
      f.id = v;
    } else if (col == "timestamp_s") {
      MPR_RETURN_IF_ERROR(ParseNumber(v, at, &f.timestamp_s));
    } else if (col == "color") {
      f.color_path = path(v);
    } else if (col == "depth") {
      f.depth_path = path(v);
    } else if (col == "infrared") {
      f.infrared_path = path(v);
    } else if (col == "lat_deg") {
      lat_text = v;
      MPR_RETURN_IF_ERROR(ParseNumber(v, at, &f.fix.lat_deg));
    } else if (col == "lon_deg") {
      lon_text = v;
      MPR_RETURN_IF_ERROR(ParseNumber(v, at, &f.fix.lon_deg));
    } else if (col == "alt_m") {
      MPR_RETURN_IF_ERROR(ParseNumber(v, at, &f.fix.alt_m));
    } else if (col == "accuracy_m") {
      MPR_RETURN_IF_ERROR(ParseNumber(v, at, &f.fix.accuracy_m));
    }
  }
  if (f.id.empty()) return Status::ParseError(where + ": frame_id is empty");
  if (f.color_path.empty()) return Status::ParseError(where + ": color is empty");
  if (lat_text.empty() != lon_text.empty()) {
    return Status::ParseError(where + ": lat_deg and lon_deg must both be filled or both empty");
  }
  if (lat_text.empty() && (std::isfinite(f.fix.alt_m) || std::isfinite(f.fix.accuracy_m))) {
    return Status::ParseError(where + ": alt_m / accuracy_m given without a position");
  }
  MPR_RETURN_IF_ERROR(map::CheckFix(f.fix, where));
  if (!seen_ids_.insert(f.id).second) {
    return Status::ParseError(where + ": duplicate frame_id '" + f.id + "'");
  }
  return std::optional<map::TraversalFrame>(std::move(f));
}

Result<QueryFrame> LoadQueryFrame(const map::TraversalFrame& frame,
                                  const std::vector<Modality>& needed) {
  QueryFrame q;
  q.id = frame.id;
  q.fix = frame.fix;
  for (Modality m : needed) {
    const std::string& p = m == Modality::kColor   ? frame.color_path
                           : m == Modality::kDepth ? frame.depth_path
                                                   : frame.infrared_path;
    if (p.empty()) {
      return Status::InvalidArgument("frame '" + frame.id + "' has no " + ModalityName(m) +
                                     " image, needed by the enabled channels");
    }
    auto img = LoadImage(p, m);
    if (!img.ok()) return img.status().WithContext("frame '" + frame.id + "'");
    (m == Modality::kColor ? q.color : m == Modality::kDepth ? q.depth : q.infrared) = *img;
  }
  return q;
}

std::vector<Modality> NeededModalities(const Matcher& matcher) {
  std::vector<Modality> out;
  for (const std::string& c : matcher.channels()) {
    if (!(matcher.options().weights.at(c) > 0)) continue;
    const ChannelView* cv = matcher.view().FindChannel(c);
    if (cv && std::find(out.begin(), out.end(), cv->modality()) == out.end()) {
      out.push_back(cv->modality());
    }
  }
  return out;
}

std::vector<MatchResult> MatchTraversal(Matcher& matcher, const map::Traversal& traversal,
                                        const std::function<void(size_t, size_t)>& progress) {
  std::vector<MatchResult> results;
  results.reserve(traversal.frames.size());
  const std::vector<Modality> needed = NeededModalities(matcher);
  for (size_t i = 0; i < traversal.frames.size(); ++i) {
    try {
      auto q = LoadQueryFrame(traversal.frames[i], needed);
      if (q.ok()) {
        results.push_back(matcher.Push(*q));
      } else {
        MatchResult r;
        r.status = MatchStatus::kError;
        r.error = q.status();
        r.query_id = traversal.frames[i].id;
        results.push_back(std::move(r));
      }
    } catch (const std::exception& e) {
      MatchResult r;
      r.status = MatchStatus::kError;
      r.error = Status::Internal(std::string("unexpected exception: ") + e.what());
      r.query_id = traversal.frames[i].id;
      results.push_back(std::move(r));
    }
    if (progress) progress(i + 1, traversal.frames.size());
  }
  return results;
}

}  // namespace mpr::match
