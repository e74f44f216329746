#include "mpr/match/eval/eval_datasets.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <type_traits>

#include "mpr/map/core/text_format.h"
#include "mpr/map/import/derived_gnss.h"
#include "mpr/match/descriptors/gist.h"
#include "mpr/match/descriptors/ldb.h"
#include "mpr/match/descriptors/orb_bow.h"

namespace mpr::match {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using map::FixedNum;

constexpr const char* kFormat = "mpr_eval_datasets";
constexpr int kVersion = 1;

// Reads the fields of one JSON object; every error names the file and the key's path.
class Fields {
 public:
  Fields(const json& object, std::string source, std::string where)
      : object_(object), source_(std::move(source)), where_(std::move(where)) {}

  // The object itself is an object and has no key outside `known` (and "comment").
  Status Check(const std::vector<std::string>& known) const {
    if (!object_.is_object()) return Error(where_, "must be a JSON object");
    for (auto it = object_.begin(); it != object_.end(); ++it) {
      if (it.key() == "comment") continue;
      if (std::find(known.begin(), known.end(), it.key()) == known.end()) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        return Error(Key(it.key()), "unknown key (known: " + list + ", comment)");
      }
    }
    return Status::Ok();
  }
  bool Has(const std::string& key) const { return object_.contains(key); }
  const json& at(const std::string& key) const { return object_.at(key); }
  std::string Key(const std::string& key) const {
    return where_.empty() ? key : where_ + "." + key;
  }
  Status Error(const std::string& key, const std::string& what) const {
    return Status::InvalidArgument(source_ + ": " + key + ": " + what);
  }

  Status String(const std::string& key, bool required, std::string* out) const {
    if (!Has(key)) return required ? Error(Key(key), "required") : Status::Ok();
    const json& v = object_.at(key);
    if (!v.is_string() || v.get<std::string>().empty()) {
      return Error(Key(key), "must be a non-empty string, got " + v.dump());
    }
    *out = v.get<std::string>();
    return Status::Ok();
  }
  Status Number(const std::string& key, double* out) const {
    if (!Has(key)) return Status::Ok();
    const json& v = object_.at(key);
    if (!v.is_number()) return Error(Key(key), "must be a number, got " + v.dump());
    *out = v.get<double>();
    return Status::Ok();
  }
  template <typename Int>
  Status Integer(const std::string& key, Int* out) const {
    if (!Has(key)) return Status::Ok();
    const json& v = object_.at(key);
    if (!v.is_number_integer()) return Error(Key(key), "must be an integer, got " + v.dump());
    // In range of the field's (signed) type: a wider value would wrap (4294967616 read as 320).
    static_assert(std::is_signed_v<Int> && sizeof(Int) <= sizeof(int64_t));
    constexpr int64_t kMin = std::numeric_limits<Int>::min();
    constexpr int64_t kMax = std::numeric_limits<Int>::max();
    const bool fits = v.is_number_unsigned() ? v.get<uint64_t>() <= static_cast<uint64_t>(kMax)
                                             : v.get<int64_t>() >= kMin && v.get<int64_t>() <= kMax;
    if (!fits) {
      return Error(Key(key), "must be an integer in " +
                                 std::to_string(std::numeric_limits<Int>::min()) + " .. " +
                                 std::to_string(std::numeric_limits<Int>::max()) + ", got " +
                                 v.dump());
    }
    *out = v.get<Int>();
    return Status::Ok();
  }
  Status Strings(const std::string& key, bool required, std::vector<std::string>* out) const {
    if (!Has(key)) return required ? Error(Key(key), "required") : Status::Ok();
    const json& v = object_.at(key);
    if (!v.is_array()) return Error(Key(key), "must be an array of strings, got " + v.dump());
    out->clear();
    for (size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_string()) {
        return Error(Key(key) + "[" + std::to_string(i) + "]",
                     "must be a string, got " + v[i].dump());
      }
      out->push_back(v[i].get<std::string>());
    }
    return Status::Ok();
  }
  // "seed_multiplier" * base + "seed_offset".
  Status Seed(uint64_t base, uint64_t* out) const {
    int64_t multiplier = 1, offset = 0;
    MPR_RETURN_IF_ERROR(Integer("seed_multiplier", &multiplier));
    MPR_RETURN_IF_ERROR(Integer("seed_offset", &offset));
    if (multiplier < 0 || offset < 0) {
      return Error(Key(multiplier < 0 ? "seed_multiplier" : "seed_offset"), "must be >= 0");
    }
    *out = static_cast<uint64_t>(multiplier) * base + static_cast<uint64_t>(offset);
    return Status::Ok();
  }
  const std::string& source() const { return source_; }
  const std::string& where() const { return where_; }

 private:
  const json& object_;
  std::string source_;
  std::string where_;
};

// The receiver summary (gnss_tracks/summary.json): entries with a name and a median
// cross-pass distance; read on first use.
class ReceiverSummary {
 public:
  ReceiverSummary(std::string path, std::string key)
      : path_(std::move(path)), key_(std::move(key)) {}

  // Median of `name`, or of the entry with the largest median when `name` is empty.
  Result<double> Median(const std::string& name, std::string* picked) {
    if (!loaded_) MPR_RETURN_IF_ERROR(Load());
    double best = -1;
    for (const auto& [n, d] : medians_) {
      if (name.empty() ? d > best : n == name) {
        best = d;
        *picked = n;
      }
    }
    if (best < 0) {
      return Status::NotFound(path_ + ": no entry '" + name + "' with median_cross_pass_dist_m");
    }
    return best;
  }

 private:
  Status Load() {
    if (path_.empty()) return Status::InvalidArgument(key_ + ": required when a side has noise");
    if (!fs::exists(path_)) return Status::NotFound(path_ + ": not found");
    std::ifstream in(path_);
    json summary = json::parse(in, nullptr, false);
    if (summary.is_discarded() || !summary.is_array()) {
      return Status::ParseError(path_ + ": not a JSON array");
    }
    for (const auto& e : summary) {
      if (!e.is_object() || !e.contains("name") || !e["name"].is_string() ||
          !e.contains("median_cross_pass_dist_m") || !e["median_cross_pass_dist_m"].is_number()) {
        continue;
      }
      medians_.emplace_back(e["name"].get<std::string>(),
                            e["median_cross_pass_dist_m"].get<double>());
    }
    loaded_ = true;
    return Status::Ok();
  }

  std::string path_, key_;
  bool loaded_ = false;
  std::vector<std::pair<std::string, double>> medians_;  // In file order.
};

// Values the notes' placeholders stand for, by placeholder name.
using NoteValues = std::map<std::string, std::string>;

std::string JoinPath(const std::string& dir, const std::string& rel) {
  return (fs::path(dir) / rel).string();
}

Status NeedFile(const std::string& path) {
  if (!fs::exists(path)) return Status::NotFound(path + ": not found");
  return Status::Ok();
}

Status ParseSide(const Fields& side, const EvalDatasetsOptions& options, ReceiverSummary* summary,
                 map::ImportJobOptions* job, NoteValues* notes) {
  MPR_RETURN_IF_ERROR(
      side.Check({"images", "gnss_csv", "frame_interval_s", "derive_track", "noise"}));
  const std::string& root = options.datasets_dir;
  std::string images, gnss;
  MPR_RETURN_IF_ERROR(side.String("images", true, &images));
  MPR_RETURN_IF_ERROR(side.String("gnss_csv", false, &gnss));
  job->images.images = JoinPath(root, images);
  MPR_RETURN_IF_ERROR(NeedFile(job->images.images));
  if (!gnss.empty()) {
    job->images.gnss_csv = JoinPath(root, gnss);
    MPR_RETURN_IF_ERROR(NeedFile(job->images.gnss_csv));
  }
  MPR_RETURN_IF_ERROR(side.Number("frame_interval_s", &job->images.frame_interval_s));

  if (side.Has("derive_track")) {
    const Fields d(side.at("derive_track"), side.source(), side.Key("derive_track"));
    MPR_RETURN_IF_ERROR(
        d.Check({"track", "speed_mps", "frame_interval_s", "seed_multiplier", "seed_offset"}));
    std::string track;
    MPR_RETURN_IF_ERROR(d.String("track", true, &track));
    job->derive_track = JoinPath(root, track);
    MPR_RETURN_IF_ERROR(NeedFile(job->derive_track));
    MPR_RETURN_IF_ERROR(d.Number("speed_mps", &job->derive.speed_mps));
    MPR_RETURN_IF_ERROR(d.Number("frame_interval_s", &job->derive.frame_interval_s));
    MPR_RETURN_IF_ERROR(d.Seed(options.seed, &job->derive.seed));
    if (!(*notes).count("track")) {
      (*notes)["track"] = track;
      (*notes)["speed_mps"] = FixedNum(job->derive.speed_mps, 1);
      (*notes)["frame_interval_s"] = FixedNum(job->derive.frame_interval_s, 1);
    }
  }

  if (side.Has("noise")) {
    const Fields n(side.at("noise"), side.source(), side.Key("noise"));
    MPR_RETURN_IF_ERROR(n.Check(
        {"receiver", "frame_interval_s", "correlation_time_s", "seed_multiplier", "seed_offset"}));
    std::string receiver, picked;
    MPR_RETURN_IF_ERROR(n.String("receiver", false, &receiver));
    auto median = summary->Median(receiver, &picked);
    if (!median.ok()) return median.status().WithContext(side.source() + ": " + n.Key("receiver"));
    job->add_noise = true;
    job->noise.sigma_m = map::SigmaFromCrossPassMedian(*median);
    MPR_RETURN_IF_ERROR(n.Number("frame_interval_s", &job->noise.frame_interval_s));
    MPR_RETURN_IF_ERROR(n.Number("correlation_time_s", &job->noise.correlation_time_s));
    MPR_RETURN_IF_ERROR(n.Seed(options.seed, &job->noise.seed));
    if (!(*notes).count("sigma_m")) {
      (*notes)["sigma_m"] = FixedNum(job->noise.sigma_m, 2);
      (*notes)["median_m"] = FixedNum(*median, 2);
      (*notes)["receiver"] = picked;
    }
  }
  MPR_RETURN_IF_ERROR(job->Validate().WithContext(side.source() + ": " + side.where()));
  return Status::Ok();
}

// `text` with every {name} replaced by its value; an unknown or unavailable name is an error.
Result<std::string> FillNote(const std::string& text, const NoteValues& values, const Fields& where,
                             const std::string& key) {
  std::string out;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t open = text.find('{', pos);
    if (open == std::string::npos) {
      out += text.substr(pos);
      break;
    }
    const size_t close = text.find('}', open);
    if (close == std::string::npos) return where.Error(key, "unclosed '{'");
    const std::string name = text.substr(open + 1, close - open - 1);
    auto it = values.find(name);
    if (it == values.end()) {
      return where.Error(key, "placeholder {" + name +
                                  "} is unknown or has no value for this dataset (e.g. "
                                  "{sigma_m} needs a side with noise)");
    }
    out += text.substr(pos, open - pos) + it->second;
    pos = close + 1;
  }
  return out;
}

Result<MatcherEvalDataset> ParseDataset(const Fields& f, const EvalDatasetsOptions& options,
                                        ReceiverSummary* summary) {
  MPR_RETURN_IF_ERROR(f.Check({"name", "channels", "ground_truth", "ground_truth_listed_within",
                               "image_width", "image_height", "gist", "ldb", "orb", "gnss_radius_m",
                               "database", "query", "notes"}));
  MatcherEvalDataset d;
  MPR_RETURN_IF_ERROR(f.String("name", true, &d.name));
  MPR_RETURN_IF_ERROR(f.Strings("channels", true, &d.channels));
  std::string gt;
  MPR_RETURN_IF_ERROR(f.String("ground_truth", true, &gt));
  int listed_within = 0;
  MPR_RETURN_IF_ERROR(f.Integer("ground_truth_listed_within", &listed_within));
  if (listed_within < 0) return f.Error(f.Key("ground_truth_listed_within"), "must be >= 0");
  MPR_RETURN_IF_ERROR(f.Integer("image_width", &d.image_width));
  MPR_RETURN_IF_ERROR(f.Integer("image_height", &d.image_height));
  MPR_RETURN_IF_ERROR(f.Number("gnss_radius_m", &d.gnss_radius_m));
  if (f.Has("gist")) {
    auto g = GistOptions::FromJson(f.at("gist"));
    if (!g.ok()) return g.status().WithContext(f.source() + ": " + f.Key("gist"));
    d.gist = *g;
  }
  if (f.Has("ldb")) {
    auto l = LdbOptions::FromJson(f.at("ldb"));
    if (!l.ok()) return l.status().WithContext(f.source() + ": " + f.Key("ldb"));
    d.ldb = *l;
  }
  if (f.Has("orb")) {
    auto o = OrbOptions::FromJson(f.at("orb"));
    if (!o.ok()) return o.status().WithContext(f.source() + ": " + f.Key("orb"));
    d.orb = *o;
  }
  d.tolerance = options.tolerance;
  d.max_frames = options.max_frames;

  NoteValues values;
  for (const char* side : {"database", "query"}) {
    if (!f.Has(side)) return f.Error(f.Key(side), "required");
    MPR_RETURN_IF_ERROR(ParseSide(Fields(f.at(side), f.source(), f.Key(side)), options, summary,
                                  side == std::string("database") ? &d.database : &d.query,
                                  &values));
  }
  d.ground_truth = JoinPath(options.datasets_dir, gt);
  MPR_RETURN_IF_ERROR(NeedFile(d.ground_truth));

  values["tolerance"] = std::to_string(options.tolerance);
  values["listed_within"] = std::to_string(listed_within);
  values["accepted_within"] = std::to_string(int64_t{options.tolerance} + listed_within);
  values["gnss_radius_m"] = FixedNum(d.gnss_radius_m, 0);
  std::vector<std::string> notes;
  MPR_RETURN_IF_ERROR(f.Strings("notes", false, &notes));
  for (size_t i = 0; i < notes.size(); ++i) {
    MPR_ASSIGN_OR_RETURN(std::string note,
                         FillNote(notes[i], values, f, f.Key("notes[" + std::to_string(i) + "]")));
    d.notes.push_back(std::move(note));
  }
  MPR_RETURN_IF_ERROR(d.Validate().WithContext(f.source()));
  return d;
}

}  // namespace

Status EvalDatasetsOptions::Validate() const {
  if (datasets_dir.empty()) return Status::InvalidArgument("datasets_dir is empty");
  if (tolerance < 0) return Status::InvalidArgument("tolerance is < 0");
  if (max_frames < 0) return Status::InvalidArgument("max_frames is < 0");
  return Status::Ok();
}

Result<std::vector<MatcherEvalDataset>> ParseEvalDatasets(const nlohmann::json& description,
                                                          const std::string& source,
                                                          const EvalDatasetsOptions& options) {
  try {
    MPR_RETURN_IF_ERROR(options.Validate());
    const Fields top(description, source, "");
    MPR_RETURN_IF_ERROR(top.Check({"format", "version", "receiver_summary", "datasets"}));
    std::string format, summary_rel;
    MPR_RETURN_IF_ERROR(top.String("format", true, &format));
    if (format != kFormat) {
      return top.Error("format", "'" + format + "' is not '" + std::string(kFormat) + "'");
    }
    int version = 0;
    if (!top.Has("version")) return top.Error("version", "required");
    MPR_RETURN_IF_ERROR(top.Integer("version", &version));
    if (version != kVersion) {
      return top.Error("version", std::to_string(version) + " is not supported (this build reads " +
                                      std::to_string(kVersion) + ")");
    }
    MPR_RETURN_IF_ERROR(top.String("receiver_summary", false, &summary_rel));
    ReceiverSummary summary(summary_rel.empty() ? "" : JoinPath(options.datasets_dir, summary_rel),
                            source + ": receiver_summary");
    if (!top.Has("datasets") || !top.at("datasets").is_array() || top.at("datasets").empty()) {
      return top.Error("datasets", "must be a non-empty array");
    }
    const json& list = top.at("datasets");
    std::vector<std::string> names;
    for (size_t i = 0; i < list.size(); ++i) {
      std::string name;
      const Fields f(list[i], source, "datasets[" + std::to_string(i) + "]");
      if (list[i].is_object()) MPR_RETURN_IF_ERROR(f.String("name", true, &name));
      if (std::find(names.begin(), names.end(), name) != names.end()) {
        return f.Error(f.Key("name"), "'" + name + "' appears twice");
      }
      names.push_back(name);
    }
    for (const std::string& o : options.only) {
      if (std::find(names.begin(), names.end(), o) == names.end()) {
        std::string known;
        for (const auto& n : names) known += (known.empty() ? "" : ", ") + n;
        return Status::InvalidArgument("only: unknown dataset '" + o + "' (" + source +
                                       " has: " + known + ")");
      }
    }
    std::vector<MatcherEvalDataset> out;
    for (size_t i = 0; i < list.size(); ++i) {
      if (!options.only.empty() &&
          std::find(options.only.begin(), options.only.end(), names[i]) == options.only.end()) {
        continue;
      }
      const Fields f(list[i], source, "datasets[" + std::to_string(i) + "]");
      MPR_ASSIGN_OR_RETURN(MatcherEvalDataset d, ParseDataset(f, options, &summary));
      out.push_back(std::move(d));
    }
    return out;
  } catch (const std::exception& e) {
    return Status::Internal(source + ": " + e.what());
  }
}

Result<std::vector<MatcherEvalDataset>> ReadEvalDatasets(const std::string& path,
                                                         const EvalDatasetsOptions& options) {
  std::ifstream in(path);
  if (!in) return Status::NotFound(path + ": cannot open");
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded()) return Status::ParseError(path + ": not valid JSON");
  return ParseEvalDatasets(j, path, options);
}

}  // namespace mpr::match
