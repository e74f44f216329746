// StripSourcePaths (map_ops.h): the rules are documented there.
#include <algorithm>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "mpr/map/ops/map_ops.h"

namespace mpr::map {
namespace {

std::string BaseName(const std::string& p) {
  std::string s = p;
  while (s.size() > 1 && (s.back() == '/' || s.back() == '\\')) s.pop_back();
  const size_t slash = s.find_last_of("/\\");
  return slash == std::string::npos ? s : s.substr(slash + 1);
}

// The folder prefix (ending in '/', or "") shared by every path.
std::string CommonFolder(const std::vector<const std::string*>& paths) {
  if (paths.empty()) return "";
  std::string prefix = *paths[0];
  const size_t slash = prefix.find_last_of('/');
  prefix = slash == std::string::npos ? "" : prefix.substr(0, slash + 1);
  for (const std::string* p : paths) {
    while (!prefix.empty() && p->compare(0, prefix.size(), prefix) != 0) {
      prefix.pop_back();
      const size_t s = prefix.find_last_of('/');
      prefix = s == std::string::npos ? "" : prefix.substr(0, s + 1);
    }
  }
  return prefix;
}

}  // namespace

bool IsAbsoluteSourcePath(const std::string& path) {
  if (path.empty()) return false;
  if (path[0] == '/' || path[0] == '~' || path[0] == '\\') return true;
  return path.size() >= 3 && std::isalpha(static_cast<unsigned char>(path[0])) && path[1] == ':' &&
         (path[2] == '/' || path[2] == '\\');
}

size_t FrameIdPathStart(const std::string& id) {
  // Candidates: the start, and just after each '/' or ':' (a segment prefix "seg/", a merge
  // prefix "stem:"). Just after a ':', a letter and ':' are one more merge prefix, not a drive
  // ("a:b:/x" is the prefix "a:b:" and the path "/x").
  for (size_t p = 0; p < id.size(); ++p) {
    if (p > 0 && id[p - 1] != '/' && id[p - 1] != ':') continue;
    if (p > 0 && id[p - 1] == ':' && p + 1 < id.size() && id[p + 1] == ':') continue;
    if (IsAbsoluteSourcePath(id.substr(p))) return p;
  }
  return std::string::npos;
}

namespace {

// Frame ids holding a path of the survey machine (FrameIdPathStart), rewritten as documented
// at StripSourcePaths. Returns how many changed; `kept` counts those left as they were.
int64_t StripFrameIds(RouteMap* map, int64_t* kept) {
  struct Held {
    size_t frame;
    size_t segment;
    std::string prefix, rel;
  };
  std::vector<Held> held;
  for (size_t s = 0; s < map->segments.size(); ++s) {
    const Segment& seg = map->segments[s];
    const int64_t end = std::min<int64_t>(seg.first_frame + seg.frame_count,
                                          static_cast<int64_t>(map->frames.size()));
    std::vector<Held> mine;
    for (int64_t i = seg.first_frame; i < end; ++i) {
      const std::string& id = map->frames[static_cast<size_t>(i)].id;
      const size_t start = FrameIdPathStart(id);
      if (start == std::string::npos) continue;
      mine.push_back({static_cast<size_t>(i), s, id.substr(0, start), id.substr(start)});
    }
    std::vector<const std::string*> paths;
    for (const Held& h : mine) paths.push_back(&h.rel);
    const std::string folder = CommonFolder(paths);
    for (Held& h : mine) {
      std::string rel = h.rel.substr(folder.size());
      if (rel.empty() || IsAbsoluteSourcePath(rel)) rel = BaseName(h.rel);
      h.rel = std::move(rel);
      held.push_back(std::move(h));
    }
  }
  // Stage 0: prefix + the path below the segment's folder. Stage 1: where a prefix-less id
  // of a segment coincides with another id, every prefix-less id of that segment gets the
  // segment's name. Stage 2 below.
  std::vector<std::string> id(map->frames.size());
  for (size_t i = 0; i < map->frames.size(); ++i) id[i] = map->frames[i].id;
  for (const Held& h : held) id[h.frame] = h.prefix + h.rel;
  auto count = [&]() {
    std::map<std::string, int> n;
    for (const std::string& x : id) ++n[x];
    return n;
  };
  auto n = count();
  std::set<size_t> clashing;  // Segments one of whose prefix-less ids coincides with another.
  for (const Held& h : held) {
    if (n[id[h.frame]] > 1 && h.prefix.empty()) clashing.insert(h.segment);
  }
  for (const Held& h : held) {  // All of such a segment's, so its ids keep one form.
    if (h.prefix.empty() && clashing.count(h.segment) > 0) {
      id[h.frame] = map->segments[h.segment].name + "/" + h.rel;
    }
  }
  // Stage 2: ids that still coincide take their frame index ("walk/0001.png#17"): unique
  // unless another id is spelt so already, in which case the id is kept.
  n = count();
  for (const Held& h : held) {
    if (n[id[h.frame]] > 1) id[h.frame] += "#" + std::to_string(h.frame);
  }
  n = count();
  int64_t changed = 0;
  for (const Held& h : held) {
    if (n[id[h.frame]] > 1) {
      ++*kept;
      continue;
    }
    map->frames[h.frame].id = id[h.frame];
    ++changed;
  }
  return changed;
}

}  // namespace

StripSummary StripSourcePaths(RouteMap* map) {
  StripSummary sum;
  sum.frame_ids = StripFrameIds(map, &sum.frame_ids_kept);
  // Frame image names, relative to their segment's common folder per modality.
  for (const Segment& seg : map->segments) {
    const int64_t end = std::min<int64_t>(seg.first_frame + seg.frame_count,
                                          static_cast<int64_t>(map->frames.size()));
    for (std::string MapFrame::*field :
         {&MapFrame::color_source, &MapFrame::depth_source, &MapFrame::infrared_source}) {
      std::vector<const std::string*> paths;
      for (int64_t i = seg.first_frame; i < end; ++i) {
        const std::string& p = map->frames[i].*field;
        if (!p.empty()) paths.push_back(&p);
      }
      const std::string prefix = CommonFolder(paths);
      for (int64_t i = seg.first_frame; i < end; ++i) {
        std::string& p = map->frames[i].*field;
        if (p.empty()) continue;
        std::string stripped = p.substr(prefix.size());
        if (IsAbsoluteSourcePath(stripped) || stripped.empty()) stripped = BaseName(p);
        if (stripped != p) {
          p = std::move(stripped);
          ++sum.frame_sources;
        }
      }
    }
  }
  // Paths named elsewhere: segment sources and provenance inputs become file names.
  std::set<std::string> known;
  for (Segment& seg : map->segments) {
    if (seg.source.empty()) continue;
    known.insert(seg.source);
    const std::string b = BaseName(seg.source);
    if (b != seg.source) {
      seg.source = b;
      ++sum.segment_sources;
    }
  }
  for (Provenance& p : map->provenance) {
    for (ProvenanceInput& in : p.inputs) {
      if (in.path.empty()) continue;
      known.insert(in.path);
      const std::string b = BaseName(in.path);
      if (b != in.path) {
        in.path = b;
        ++sum.provenance_paths;
      }
    }
  }
  auto strip = [&](std::string* s) {
    if (IsAbsoluteSourcePath(*s) || known.count(*s) > 0) {
      const std::string b = BaseName(*s);
      if (b != *s) {
        *s = b;
        ++sum.provenance_paths;
      }
    }
  };
  // Every string in a config (recursively): absolute paths and known paths.
  std::vector<nlohmann::json*> stack;
  for (Provenance& p : map->provenance) stack.push_back(&p.config);
  while (!stack.empty()) {
    nlohmann::json* j = stack.back();
    stack.pop_back();
    if (j->is_string()) {
      std::string s = j->get<std::string>();
      const std::string before = s;
      strip(&s);
      if (s != before) *j = s;
    } else if (j->is_structured()) {
      for (auto& child : *j) stack.push_back(&child);
    }
  }
  // Skipped-frame notes "<source>: <reason>".
  for (Provenance& p : map->provenance) {
    for (std::string& note : p.skipped_frames) {
      const size_t colon = note.find(": ");
      std::string head = colon == std::string::npos ? note : note.substr(0, colon);
      const std::string before = head;
      strip(&head);
      if (head != before) note = head + (colon == std::string::npos ? "" : note.substr(colon));
    }
  }
  return sum;
}

}  // namespace mpr::map
