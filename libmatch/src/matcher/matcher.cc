#include "mpr/match/matcher/matcher.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <locale>
#include <optional>
#include <sstream>
#include <utility>

#include "mpr/map/core/enum_names.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

using map::CsvField;
using map::CsvNum;
using map::Num;
using map::NumOrNull;
using map::Quote;

double MicrosSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
}

MatchResult ErrorResult(Status status, const std::string& id) {
  MatchResult r;
  r.status = MatchStatus::kError;
  r.error = std::move(status);
  r.query_id = id;
  return r;
}

const cv::Mat& ImageOf(const QueryFrame& f, Modality m) {
  switch (m) {
    case Modality::kColor:
      return f.color;
    case Modality::kDepth:
      return f.depth;
    case Modality::kInfrared:
      return f.infrared;
  }
  return f.color;
}

}  // namespace

namespace {

constexpr map::EnumName<MatchStatus> kMatchStatusNames[] = {
    {MatchStatus::kMatched, "matched"},
    {MatchStatus::kNotInMap, "not_in_map"},
    {MatchStatus::kNoCandidates, "no_candidates"},
    {MatchStatus::kError, "error"}};
constexpr map::EnumName<DecisionRule> kDecisionRuleNames[] = {
    {DecisionRule::kCalibrated, "calibrated"}, {DecisionRule::kPaper, "paper"}};
constexpr map::EnumName<SearchMode> kSearchModeNames[] = {
    {SearchMode::kAuto, "auto"}, {SearchMode::kExact, "exact"}, {SearchMode::kAnn, "ann"}};
constexpr map::EnumName<SearchPath> kSearchPathNames[] = {
    {SearchPath::kGated, "gated"}, {SearchPath::kExact, "exact"}, {SearchPath::kAnn, "ann"}};

}  // namespace

const char* MatchStatusName(MatchStatus status) {
  return map::NameOf(kMatchStatusNames, status, "error");
}

const char* DecisionRuleName(DecisionRule rule) {
  return map::NameOf(kDecisionRuleNames, rule, "calibrated");
}

Result<DecisionRule> ParseDecisionRule(const std::string& name) {
  Result<DecisionRule> rule = map::ParseName(kDecisionRuleNames, name, "decision");
  if (rule.ok()) return rule;
  return Status::InvalidArgument("decision " + Quote(name) + " is not one of: calibrated, paper");
}

const char* SearchModeName(SearchMode mode) { return map::NameOf(kSearchModeNames, mode, "auto"); }

Result<SearchMode> ParseSearchMode(const std::string& name) {
  Result<SearchMode> mode = map::ParseName(kSearchModeNames, name, "search");
  if (mode.ok()) return mode;
  return Status::InvalidArgument("search " + Quote(name) + " is not one of: auto, exact, ann");
}

const char* SearchPathName(SearchPath path) { return map::NameOf(kSearchPathNames, path, "exact"); }

MatchStatus DecideOutcome(bool empty_gate, int64_t best_frame, double decision_value,
                          double threshold) {
  if (empty_gate) return MatchStatus::kNoCandidates;
  if (best_frame == kNoMatch || !(decision_value > threshold)) return MatchStatus::kNotInMap;
  return MatchStatus::kMatched;
}

// ---------------------------------------------------------------------------------------------
// Options

Result<MatcherOptions> MatcherOptions::Resolve(const MapView& view) const {
  MatcherOptions r = *this;
  const std::vector<std::string> have = view.ChannelNames();
  auto list_have = [&]() {
    std::string s;
    for (const std::string& h : have) s += (s.empty() ? "" : ", ") + h;
    return s.empty() ? std::string("none") : s;
  };
  // Channels, canonical, in map order.
  std::vector<std::string> wanted;
  for (size_t i = 0; i < channels.size(); ++i) {
    auto c = CanonicalChannelName(channels[i]);
    if (!c.ok()) {
      return Status::InvalidArgument("channels[" + std::to_string(i) + "] = " + Quote(channels[i]) +
                                     ": " + c.status().message());
    }
    if (std::find(have.begin(), have.end(), *c) == have.end()) {
      return Status::InvalidArgument("channels: unknown channel " + Quote(*c) + " (the map view " +
                                     view.source() + " has: " + list_have() + ")");
    }
    if (std::find(wanted.begin(), wanted.end(), *c) != wanted.end()) {
      return Status::InvalidArgument("channels: " + Quote(*c) + " is listed twice");
    }
    wanted.push_back(*c);
  }
  r.channels.clear();
  for (const std::string& h : have) {
    if (wanted.empty() || std::find(wanted.begin(), wanted.end(), h) != wanted.end()) {
      r.channels.push_back(h);
    }
  }
  if (r.channels.empty()) {
    return Status::InvalidArgument("channels: the map view " + view.source() +
                                   " has no descriptor channel to match with");
  }
  // Weights: explicit, else stored, else paper, else 1.
  std::map<std::string, double> explicit_w;
  for (const auto& [name, w] : weights) {
    auto c = CanonicalChannelName(name);
    if (!c.ok()) {
      return Status::InvalidArgument("weights[" + Quote(name) + "]: " + c.status().message());
    }
    if (std::find(r.channels.begin(), r.channels.end(), *c) == r.channels.end()) {
      return Status::InvalidArgument("weights[" + Quote(name) +
                                     "]: the channel is not enabled (enabled: " +
                                     [&] {
                                       std::string s;
                                       for (const auto& e : r.channels)
                                         s += (s.empty() ? "" : ", ") + e;
                                       return s;
                                     }() +
                                     ")");
    }
    if (!(std::isfinite(w) && w >= 0)) {
      return Status::InvalidArgument("weights[" + Quote(name) + "] = " + Num(w) +
                                     " must be finite and >= 0");
    }
    explicit_w[*c] = w;
  }
  std::map<std::string, double> stored_w;
  for (const auto& [name, w] : view.stored_params().weights) {
    auto c = CanonicalChannelName(name);
    if (c.ok()) stored_w[*c] = w;
  }
  r.weights.clear();
  double sum = 0;
  for (const std::string& c : r.channels) {
    double w;
    if (auto e = explicit_w.find(c); e != explicit_w.end()) {
      w = e->second;
    } else if (auto s = stored_w.find(c); s != stored_w.end()) {
      w = s->second;
      if (!(std::isfinite(w) && w >= 0)) {
        return Status::InvalidArgument("weights[" + Quote(c) + "] = " + Num(w) +
                                       " (stored in the map) must be finite and >= 0");
      }
    } else {
      w = PaperWeight(c) > 0 ? PaperWeight(c) : 1.0;
    }
    r.weights[c] = w;
    sum += w;
  }
  if (!(sum > 0)) {
    return Status::InvalidArgument("weights: the weights of the enabled channels sum to 0");
  }
  const map::MatcherParams& p = view.stored_params();
  auto origin = [](bool given) {
    return given ? std::string() : std::string(" (stored in the map)");
  };
  const bool nq_given = n_q.has_value(), vmin_given = v_min.has_value(),
             vmax_given = v_max.has_value(), t_given = threshold.has_value(),
             g_given = gnss_radius_m.has_value();
  r.n_q = n_q.value_or(p.n_q);
  r.v_min = v_min.value_or(p.v_min);
  r.v_max = v_max.value_or(p.v_max);
  r.threshold = threshold.value_or(p.threshold);
  r.gnss_radius_m = gnss_radius_m.value_or(p.gnss_radius_m);
  if (*r.n_q < 1 || *r.n_q > map::kMaxWindowQueries) {
    return Status::InvalidArgument("n_q = " + std::to_string(*r.n_q) + origin(nq_given) +
                                   " must be in [1, " + std::to_string(map::kMaxWindowQueries) +
                                   "]");
  }
  if (!(std::isfinite(*r.v_min) && *r.v_min >= 0)) {
    return Status::InvalidArgument("v_min = " + Num(*r.v_min) + origin(vmin_given) +
                                   " must be finite and >= 0");
  }
  if (!std::isfinite(*r.v_max) || *r.v_max < *r.v_min) {
    return Status::InvalidArgument("v_max = " + Num(*r.v_max) + origin(vmax_given) +
                                   " must be finite and >= v_min = " + Num(*r.v_min));
  }
  if (!(std::isfinite(*r.threshold) && *r.threshold >= 0 && *r.threshold < 1)) {
    return Status::InvalidArgument("threshold = " + Num(*r.threshold) + origin(t_given) +
                                   " must be in [0, 1)");
  }
  if (!(std::isfinite(*r.gnss_radius_m) && *r.gnss_radius_m > 0)) {
    return Status::InvalidArgument("gnss_radius_m = " + Num(*r.gnss_radius_m) + origin(g_given) +
                                   " must be finite and > 0");
  }
  if (!(std::isfinite(gnss_accuracy_sigma) && gnss_accuracy_sigma >= 0)) {
    return Status::InvalidArgument("gnss_accuracy_sigma = " + Num(gnss_accuracy_sigma) +
                                   " must be finite and >= 0");
  }
  if (!(stationary_fraction >= 0 && stationary_fraction < 1)) {
    return Status::InvalidArgument("stationary_fraction = " + Num(stationary_fraction) +
                                   " must be in [0, 1)");
  }
  r.confidence_threshold =
      confidence_threshold.value_or(p.confidence_threshold.value_or(kDefaultConfidenceThreshold));
  if (!(std::isfinite(*r.confidence_threshold) && *r.confidence_threshold >= 0 &&
        *r.confidence_threshold < 1)) {
    return Status::InvalidArgument("confidence_threshold = " + Num(*r.confidence_threshold) +
                                   " must be in [0, 1)");
  }
  if (Status s = calibration.Validate(); !s.ok()) return s;
  if (top_k < 0 || top_k > 100000) {
    return Status::InvalidArgument("top_k = " + std::to_string(top_k) + " must be in [0, 100000]");
  }
  if (margin_radius_frames < 0 || margin_radius_frames > map::kMaxCalibrationFrames) {
    return Status::InvalidArgument(
        "margin_radius_frames = " + std::to_string(margin_radius_frames) + " must be in [0, " +
        std::to_string(map::kMaxCalibrationFrames) + "]");
  }
  if (ann_min_frames < 0) {
    return Status::InvalidArgument("ann_min_frames = " + std::to_string(ann_min_frames) +
                                   " must be >= 0");
  }
  if (ann_ef_search < 1 || ann_ef_search > 4096) {
    return Status::InvalidArgument("ann_ef_search = " + std::to_string(ann_ef_search) +
                                   " must be in 1..4096");
  }
  if (search == SearchMode::kAnn) {
    for (const std::string& c : r.channels) {
      const ChannelView* cv = view.FindChannel(c);
      if (cv != nullptr && cv->metric() != Metric::kBowL1 && r.weights.at(c) > 0 &&
          cv->ann() == nullptr) {
        return Status::InvalidArgument("search = ann: channel " + Quote(c) + " of " +
                                       view.source() +
                                       " has no ungated-search index (mapindex adds one)");
      }
    }
  }
  return r;
}

Status MatcherOptions::Validate(const MapView& view) const {
  auto r = Resolve(view);
  return r.ok() ? Status::Ok() : r.status();
}

// ---------------------------------------------------------------------------------------------
// Serialisation

namespace {

// Whether the calibrated decision's window tests (current support, direction) were made: not
// under the paper's rule, for an error or for an empty gate (JSON null, empty CSV field).
bool WindowTestsMade(const MatchResult& r) {
  return r.decision == DecisionRule::kCalibrated && r.status != MatchStatus::kError &&
         r.status != MatchStatus::kNoCandidates;
}

const char* Flag01(bool made, bool value) { return !made ? "" : value ? "1" : "0"; }

}  // namespace

nlohmann::json MatchResultToJson(const MatchResult& r) {
  nlohmann::json j;
  j["query_index"] = r.query_index;
  j["query_id"] = r.query_id;
  j["status"] = MatchStatusName(r.status);
  if (r.status == MatchStatus::kError) j["error"] = r.error.message();
  j["frame_index"] = r.frame_index;
  j["best_frame"] = r.best_frame;
  j["window_winner"] = r.window_winner;
  j["frame_id"] = r.frame_id;
  j["segment"] = r.segment;
  j["segment_name"] = r.segment_name;
  j["score"] = r.score;
  j["runner_up_score"] = r.runner_up_score;
  j["margin"] = r.margin;
  j["consensus"] = NumOrNull(r.consensus);
  j["confidence"] = NumOrNull(r.confidence);
  j["window_confidence"] = NumOrNull(r.window_confidence);
  j["null_gate_frames"] = r.null_gate_frames;
  j["stationary"] = r.stationary;
  const bool tested = WindowTestsMade(r);
  j["current_support"] = tested ? nlohmann::json(r.current_support) : nlohmann::json(nullptr);
  j["support_weight"] = tested ? nlohmann::json(r.support_weight) : nlohmann::json(nullptr);
  j["against_direction"] = tested ? nlohmann::json(r.against_direction) : nlohmann::json(nullptr);
  j["continues_track"] = tested ? nlohmann::json(r.continues_track) : nlohmann::json(nullptr);
  j["lost"] = tested ? nlohmann::json(r.lost) : nlohmann::json(nullptr);
  j["since_lost"] = tested ? nlohmann::json(r.since_lost) : nlohmann::json(nullptr);
  // An error row was decided by no rule and took no search path.
  const bool error = r.status == MatchStatus::kError;
  j["decision"] = error ? nlohmann::json(nullptr) : nlohmann::json(DecisionRuleName(r.decision));
  nlohmann::json top = nlohmann::json::array();
  for (const ScoredFrame& f : r.top) top.push_back({{"frame", f.frame}, {"score", f.score}});
  j["top"] = top;
  nlohmann::json ch = nlohmann::json::array();
  for (const ChannelMatch& c : r.channels) {
    ch.push_back({{"channel", c.channel},
                  {"weight", c.weight},
                  {"frame", c.frame},
                  {"distance", NumOrNull(c.distance)},
                  {"ratio", NumOrNull(c.ratio)},
                  {"vote_weight", c.vote_weight}});
  }
  j["channels"] = ch;
  j["has_fix"] = r.has_fix;
  j["gated"] = r.gated;
  j["search"] = error ? nlohmann::json(nullptr) : nlohmann::json(SearchPathName(r.search));
  j["num_candidates"] = r.num_candidates;
  j["lat_deg"] = NumOrNull(r.lat_deg);
  j["lon_deg"] = NumOrNull(r.lon_deg);
  j["easting_m"] = NumOrNull(r.easting_m);
  j["northing_m"] = NumOrNull(r.northing_m);
  j["utm_zone"] = r.utm_zone;
  j["utm_north"] = r.utm_north;
  j["extraction_us"] = r.extraction_us;
  j["matching_us"] = r.matching_us;
  return j;
}

std::string MatchResultCsvHeader() {
  return "query_index,query_id,status,frame_index,best_frame,frame_id,segment,segment_name,"
         "score,runner_up_score,margin,consensus,confidence,window_confidence,null_gate_frames,"
         "current_support,"
         "against_direction,continues_track,stationary,decision,has_fix,"
         "gated,num_candidates,search,lat_deg,lon_deg,easting_m,northing_m,utm_zone,"
         "extraction_us,matching_us,top_frames,channel_frames,channel_ratios,"
         "channel_vote_weights,error,support_weight,lost,since_lost,window_winner";
}

std::string MatchResultToCsvRow(const MatchResult& r) {
  std::string top, ch, ratios, votes;
  for (const ScoredFrame& f : r.top) top += (top.empty() ? "" : ";") + std::to_string(f.frame);
  for (const ChannelMatch& c : r.channels) {
    const std::string sep = ch.empty() ? "" : ";";
    ch += sep + c.channel + "=" + std::to_string(c.frame);
    // The calibrated decision's evidence per channel (an empty value, "gist/color=", when it
    // has none: the paper's rule, a channel without a match).
    ratios += sep + c.channel + "=" + CsvNum(c.ratio);
    votes += sep + c.channel + "=" + CsvNum(c.vote_weight);
  }
  const bool error = r.status == MatchStatus::kError;  // Decided by no rule, no search path.
  std::ostringstream os;
  os.imbue(std::locale::classic());  // No digit grouping from an app's global locale.
  os << r.query_index << ',' << CsvField(r.query_id) << ',' << MatchStatusName(r.status) << ','
     << r.frame_index << ',' << r.best_frame << ',' << CsvField(r.frame_id) << ',' << r.segment
     << ',' << CsvField(r.segment_name) << ',' << Num(r.score) << ',' << Num(r.runner_up_score)
     << ',' << Num(r.margin) << ',' << CsvNum(r.consensus) << ',' << CsvNum(r.confidence) << ','
     << CsvNum(r.window_confidence) << ',' << r.null_gate_frames << ','
     << Flag01(WindowTestsMade(r), r.current_support) << ','
     << Flag01(WindowTestsMade(r), r.against_direction) << ','
     << Flag01(WindowTestsMade(r), r.continues_track) << ',' << (r.stationary ? 1 : 0) << ','
     << (error ? "" : DecisionRuleName(r.decision)) << ',' << (r.has_fix ? 1 : 0) << ','
     << (r.gated ? 1 : 0) << ',' << r.num_candidates << ','
     << (error ? "" : SearchPathName(r.search)) << ',' << CsvNum(r.lat_deg) << ','
     << CsvNum(r.lon_deg) << ',' << CsvNum(r.easting_m) << ',' << CsvNum(r.northing_m) << ','
     << r.utm_zone << ',' << Num(r.extraction_us) << ',' << Num(r.matching_us) << ',' << top << ','
     << CsvField(ch) << ',' << CsvField(ratios) << ',' << CsvField(votes) << ','
     << CsvField(r.status == MatchStatus::kError ? r.error.message() : "")
     << ','
     // Added after the first columns, at the end (readers by position keep their columns).
     << (WindowTestsMade(r) ? CsvNum(r.support_weight) : std::string()) << ','
     << Flag01(WindowTestsMade(r), r.lost) << ','
     << (WindowTestsMade(r) ? std::to_string(r.since_lost) : std::string()) << ','
     << r.window_winner;
  return os.str();
}

// ---------------------------------------------------------------------------------------------
// Matcher

struct Matcher::Impl {
  std::shared_ptr<const MapView> view;
  MatcherOptions options;  // Resolved.
  std::vector<std::string> channels;
  std::vector<const ChannelView*> channel_views;
  std::vector<double> weights;
  std::vector<std::unique_ptr<Extractor>> extractors;  // Parallel to channels; null if weight 0.
  ConeScorer scorer;
  // Calibrated decision: the map's null sample (parallel to channels; null for weight 0), the
  // same for each gate null (gate_nulls[g][c]) and the sorted null consensus scores.
  std::shared_ptr<const Calibration> calibration;
  std::vector<const ChannelCalibration*> channel_nulls;
  std::vector<std::vector<const ChannelCalibration*>> gate_nulls;
  NullTables null_scores;
  // Ungated search through the graphs: per channel whether it does (parallel to channels),
  // and the visited marks of this matcher's searches (sized when any channel does).
  std::vector<bool> use_ann;
  std::unique_ptr<HnswScratch> ann_scratch;
  std::vector<int64_t> ann_candidates;
  // Stationary queries (MatcherOptions::stationary_fraction): per channel the map's typical
  // step (0 = the channel does not count: BoW, weight 0, no consecutive frames), and the
  // descriptors and fix of the last query that entered the window (none after Reset).
  std::vector<double> step;
  std::vector<Descriptor> last_entered;
  map::GnssFix last_entered_fix;
  bool has_last_entered = false;
  // Calibrated decision: the track a query may continue (the previous query's winner and
  // confidence, and the chain's source: TrackConfidence): set by an ungated query with a
  // winner, cleared by a gated one, an empty gate, a query without a winner and Reset, left as
  // it is by a stationary query (no new evidence either way, gated or not) and by a query that
  // fails (it changes no state, the window included).
  Track track = {};
  // Calibrated decision: the window of the queries since the walker was last lost
  // (SinceLost; fed the window's votes, told each decision); made with the matcher.
  std::optional<SinceLost> since_lost = std::nullopt;
  int64_t queries = 0;  // Matched queries since Reset (MatchResult::query_index).

  // The steps of one query (file comment of matcher.h).
  Status CheckInputs(const std::map<std::string, Descriptor>& descriptors,
                     std::vector<const Descriptor*>* q) const;
  Status Gate(const map::GnssFix& fix, MatchResult* r, std::vector<int64_t>* gate) const;
  // The gate radius of a fix, metres: gnss_radius_m, widened to gnss_accuracy_sigma x its
  // accuracy for a poor fix; never wider than the Earth (a receiver's absurd accuracy figure,
  // or an overflow of sigma x accuracy, gates onto the whole map rather than failing).
  double GateRadius(const map::GnssFix& fix) const {
    double radius = *options.gnss_radius_m;
    if (options.gnss_accuracy_sigma > 0 && std::isfinite(fix.accuracy_m) && fix.accuracy_m > 0) {
      radius = std::max(radius, options.gnss_accuracy_sigma * fix.accuracy_m);
    }
    return std::min(radius, 2.0e7);
  }
  // gate_null: the query's gate null (Calibration::GateNullFor), -1 for the whole-map null.
  int GateNull(const MatchResult& r) const;
  Status BestPerChannel(const std::vector<const Descriptor*>& q, const std::vector<int64_t>* gate,
                        bool empty_gate, int gate_null, MatchResult* r, std::vector<int64_t>* best,
                        std::vector<double>* vote_weight);
  // Fills the decision fields of `r`; `*next` becomes the track an ungated calibrated query
  // with a winner passes on (TrackConfidence), unchanged otherwise.
  void Decide(bool empty_gate, int gate_null, MatchResult* r, Track* next) const;
  void DescribeBestFrame(MatchResult* r) const;
  // The typical step of each channel that counts for stationarity.
  void ComputeSteps();
  // Keeps the descriptors of the channels that count, and the fix, of a query entering.
  void Enter(const std::vector<const Descriptor*>& q, const map::GnssFix& fix,
             std::vector<Descriptor>* last, map::GnssFix* last_fix) const {
    last->assign(q.size(), Descriptor{});
    for (size_t c = 0; c < q.size(); ++c) {
      if (q[c] != nullptr && step[c] > 0) (*last)[c] = *q[c];
    }
    *last_fix = fix;
  }
  // Whether query q (fix) shows what `last` (last_fix) showed in the channels `counted` (null:
  // every channel with a step); false without a last query.
  bool Stationary(const std::vector<const Descriptor*>& q, const map::GnssFix& fix,
                  const std::vector<Descriptor>* last, const map::GnssFix& last_fix,
                  const std::vector<bool>* counted = nullptr) const;
  // The null sample of the searched channels (the view's stored one, else computed from the
  // map's own descriptors) and the null fused scores for these exact cone options.
  Status PrepareCalibration(const ConeOptions& cone);

  MatchResult Match(const std::map<std::string, Descriptor>& descriptors, const map::GnssFix& fix,
                    const std::string& id, double extraction_us);
};

Matcher::Matcher(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Matcher::Matcher(Matcher&&) noexcept = default;
Matcher& Matcher::operator=(Matcher&&) noexcept = default;
Matcher::~Matcher() = default;

Result<Matcher> Matcher::Create(std::shared_ptr<const MapView> view,
                                const MatcherOptions& options) {
  try {
    if (!view) return Status::InvalidArgument("matcher: no map view given");
    auto resolved = options.Resolve(*view);
    if (!resolved.ok()) return resolved.status();
    ConeOptions cone;
    cone.n_q = *resolved->n_q;
    cone.v_min = *resolved->v_min;
    cone.v_max = *resolved->v_max;
    cone.segment_starts = view->segment_starts();
    cone.num_frames = view->num_frames();
    std::vector<const ChannelView*> cvs;
    std::vector<std::unique_ptr<Extractor>> extractors;
    for (const std::string& c : resolved->channels) {
      const ChannelView* cv = view->FindChannel(c);
      if (cv == nullptr) return Status::Internal("matcher: resolved channel " + c + " vanished");
      cvs.push_back(cv);
      const double w = resolved->weights.at(c);
      cone.weights.push_back(w);
      std::unique_ptr<Extractor> ex;
      if (resolved->create_extractors && w > 0) {
        ExtractorContext ctx;
        ctx.image_width = view->image_width();
        ctx.image_height = view->image_height();
        ctx.vocabulary = &view->vocabulary();
        ctx.networks = &view->route_map().networks;  // Loaded only if trusted (cnn.h).
        ctx.trusted_network_sha256 = options.trusted_network_sha256;
        auto e = CreateExtractor(c, cv->params(), ctx);
        if (!e.ok()) {
          return e.status().WithContext(
              "matcher: cannot rebuild the extractor of channel " + c + " from " + view->source() +
              " (create_extractors = false allows descriptor input only)");
        }
        if ((*e)->dimension() != cv->dimension()) {
          return Status::Mismatch("matcher: the extractor of channel " + c + " gives " +
                                  std::to_string((*e)->dimension()) + " elements but " +
                                  view->source() + " stores " + std::to_string(cv->dimension()));
        }
        ex = std::move(e).value();
      }
      extractors.push_back(std::move(ex));
    }
    auto scorer = ConeScorer::Create(cone);
    if (!scorer.ok()) return scorer.status().WithContext("matcher");
    std::vector<bool> use_ann(cvs.size(), false);
    const bool ann_mode =
        resolved->search == SearchMode::kAnn ||
        (resolved->search == SearchMode::kAuto && view->num_frames() >= resolved->ann_min_frames);
    bool any_ann = false;
    for (size_t c = 0; c < cvs.size(); ++c) {
      use_ann[c] = ann_mode && cone.weights[c] > 0 && cvs[c]->ann() != nullptr;
      any_ann = any_ann || use_ann[c];
    }
    const int64_t num_frames = view->num_frames();
    auto impl = std::unique_ptr<Impl>(new Impl{std::move(view),
                                               *resolved,
                                               resolved->channels,
                                               std::move(cvs),
                                               cone.weights,
                                               std::move(extractors),
                                               std::move(scorer).value(),
                                               nullptr,
                                               {},
                                               {},
                                               {},
                                               std::move(use_ann),
                                               nullptr,
                                               {},
                                               {},
                                               {},
                                               {}});
    if (any_ann) impl->ann_scratch = std::make_unique<HnswScratch>(num_frames);
    impl->since_lost.emplace(impl->scorer);
    if (resolved->decision == DecisionRule::kCalibrated) {
      MPR_RETURN_IF_ERROR(impl->PrepareCalibration(cone));
      impl->ComputeSteps();
    }
    return Matcher(std::move(impl));
  } catch (const std::exception& e) {
    return Status::Internal(std::string("matcher: unexpected exception: ") + e.what());
  } catch (...) {
    return Status::Internal("matcher: unexpected exception");
  }
}

Status Matcher::ComputeDescriptors(const QueryFrame& frame,
                                   std::map<std::string, Descriptor>* descriptors) const {
  try {
    descriptors->clear();
    const Impl& m = *impl_;
    if (!m.options.create_extractors) {
      return Status::InvalidArgument(
          "matcher: created with create_extractors = false; push descriptors instead");
    }
    std::map<Modality, cv::Mat> prepared;
    for (size_t c = 0; c < m.channels.size(); ++c) {
      if (!m.extractors[c]) continue;  // Weight 0.
      const Modality mod = m.channel_views[c]->modality();
      auto it = prepared.find(mod);
      if (it == prepared.end()) {
        const cv::Mat& img = ImageOf(frame, mod);
        if (img.empty()) {
          return Status::InvalidArgument("query frame " + Quote(frame.id) + " has no " +
                                         ModalityName(mod) + " image, needed by channel " +
                                         m.channels[c]);
        }
        auto p = Preprocess(img, mod, m.view->image_width(), m.view->image_height());
        if (!p.ok()) {
          return p.status().WithContext("query frame " + Quote(frame.id) + ", " +
                                        ModalityName(mod) + " image");
        }
        it = prepared.emplace(mod, std::move(p).value()).first;
      }
      Descriptor d;
      Status s = m.extractors[c]->Extract(it->second, &d);
      if (!s.ok()) return s.WithContext("query frame " + Quote(frame.id) + ", " + m.channels[c]);
      (*descriptors)[m.channels[c]] = std::move(d);
    }
    return Status::Ok();
  } catch (const std::exception& e) {
    return Status::Internal(std::string("matcher: unexpected exception while extracting: ") +
                            e.what());
  } catch (...) {
    return Status::Internal("matcher: unexpected exception while extracting");
  }
}

MatchResult Matcher::Push(const QueryFrame& frame) {
  try {
    const auto t0 = std::chrono::steady_clock::now();
    std::map<std::string, Descriptor> descriptors;
    Status s = ComputeDescriptors(frame, &descriptors);
    if (!s.ok()) return ErrorResult(s, frame.id);
    return impl_->Match(descriptors, frame.fix, frame.id, MicrosSince(t0));
  } catch (const std::exception& e) {
    return ErrorResult(Status::Internal(std::string("matcher: unexpected exception: ") + e.what()),
                       frame.id);
  } catch (...) {
    return ErrorResult(Status::Internal("matcher: unexpected exception"), frame.id);
  }
}

MatchResult Matcher::PushDescriptors(const std::map<std::string, Descriptor>& descriptors,
                                     const map::GnssFix& fix) {
  try {
    // Accept aliases ("ldb/ir") as keys too.
    bool canonical = true;
    for (const auto& kv : descriptors) {
      if (std::find(impl_->channels.begin(), impl_->channels.end(), kv.first) ==
          impl_->channels.end()) {
        canonical = false;
      }
    }
    if (canonical) return impl_->Match(descriptors, fix, "", 0.0);
    std::map<std::string, Descriptor> renamed;
    for (const auto& [name, d] : descriptors) {
      auto c = CanonicalChannelName(name);
      const std::string key = c.ok() ? *c : name;
      if (renamed.count(key)) {
        return ErrorResult(Status::InvalidArgument("descriptors: channel " + key +
                                                   " given twice (as " + Quote(name) + ")"),
                           "");
      }
      renamed[key] = d;
    }
    return impl_->Match(renamed, fix, "", 0.0);
  } catch (const std::exception& e) {
    return ErrorResult(Status::Internal(std::string("matcher: unexpected exception: ") + e.what()),
                       "");
  } catch (...) {
    return ErrorResult(Status::Internal("matcher: unexpected exception"), "");
  }
}

Status Matcher::Impl::PrepareCalibration(const ConeOptions& cone) {
  std::vector<std::string> searched;
  for (size_t c = 0; c < channels.size(); ++c) {
    if (weights[c] > 0) searched.push_back(channels[c]);
  }
  auto resolved = ResolveCalibration(*view, searched, options.calibration, cone.n_q);
  if (!resolved.ok()) return resolved.status().WithContext("matcher: calibration");
  calibration = std::move(resolved).value();
  channel_nulls.assign(channels.size(), nullptr);
  gate_nulls.assign(calibration->gate_nulls.size(),
                    std::vector<const ChannelCalibration*>(channels.size(), nullptr));
  for (size_t c = 0; c < channels.size(); ++c) {
    if (!(weights[c] > 0)) continue;
    channel_nulls[c] = calibration->Find(channels[c]);
    for (size_t g = 0; g < gate_nulls.size(); ++g)
      gate_nulls[g][c] = calibration->gate_nulls[g].Find(channels[c]);
  }
  auto null = ComputeNullTables(*calibration, channels, cone);
  if (!null.ok()) return null.status().WithContext("matcher: calibration");
  null_scores = std::move(null).value();
  return Status::Ok();
}

Status Matcher::Impl::CheckInputs(const std::map<std::string, Descriptor>& descriptors,
                                  std::vector<const Descriptor*>* q) const {
  // A key that names no channel at all is a mistake (a misspelt name), not a channel the
  // match leaves out (those are ignored). The canonical spelling is required, as in the map.
  for (const auto& [name, d] : descriptors) {
    auto canonical = CanonicalChannelName(name);
    if (!canonical.ok() || *canonical != name) {
      std::string loaded;
      for (const std::string& c : view->ChannelNames()) loaded += (loaded.empty() ? "" : ", ") + c;
      return Status::InvalidArgument(
          "descriptors: " + Quote(name) + " is not a channel name" +
          (canonical.ok() ? " as the map spells it (" + *canonical + ")" : "") +
          " (loaded channels: " + loaded + ")");
    }
  }
  // Every searched channel needs its descriptor, of the right shape.
  q->assign(channels.size(), nullptr);
  for (size_t c = 0; c < channels.size(); ++c) {
    if (!(weights[c] > 0)) continue;
    auto it = descriptors.find(channels[c]);
    if (it == descriptors.end()) {
      return Status::InvalidArgument("descriptors: channel " + channels[c] +
                                     " is enabled but has no descriptor");
    }
    MPR_RETURN_IF_ERROR(channel_views[c]->CheckDescriptor(it->second));
    (*q)[c] = &it->second;
  }
  return Status::Ok();
}

Status Matcher::Impl::Gate(const map::GnssFix& fix, MatchResult* r,
                           std::vector<int64_t>* gate) const {
  r->has_fix = fix.valid();
  r->gated = r->has_fix && options.gnss_gating && view->num_positioned_frames() > 0;
  r->search = r->gated ? SearchPath::kGated : SearchPath::kExact;  // BestPerChannel: kAnn.
  if (!r->gated) {
    r->num_candidates = view->num_frames();
    return Status::Ok();
  }
  auto g = view->FramesNear(fix, GateRadius(fix));
  if (!g.ok()) return g.status().WithContext("query " + Quote(r->query_id));
  *gate = std::move(g).value();
  r->num_candidates = static_cast<int64_t>(gate->size());
  return Status::Ok();
}

int Matcher::Impl::GateNull(const MatchResult& r) const {
  if (options.decision != DecisionRule::kCalibrated || !r.gated) return -1;
  return calibration->GateNullFor(r.gate_frames, view->segment_starts(), view->num_frames());
}

Status Matcher::Impl::BestPerChannel(const std::vector<const Descriptor*>& q,
                                     const std::vector<int64_t>* gate, bool empty_gate,
                                     int gate_null, MatchResult* r, std::vector<int64_t>* best,
                                     std::vector<double>* vote_weight) {
  const size_t nc = channels.size();
  best->assign(nc, kNoMatch);
  vote_weight->assign(nc, 1.0);
  r->channels.resize(nc);
  const bool calibrated = options.decision == DecisionRule::kCalibrated;
  for (size_t c = 0; c < nc; ++c) {
    ChannelMatch& cm = r->channels[c];
    cm.channel = channels[c];
    cm.weight = weights[c];
    if (q[c] == nullptr || empty_gate) continue;  // Weight 0, or every channel abstains.
    // Ungated through the graph: the rival is sought among the same candidates (the nearest
    // ones found, so the best of them outside the winner's neighbourhood is the rival). On a
    // map of one survey ef > 2 * rival radius + 1 candidates always leave one; where other
    // surveys show the place too, their frames of it may use them all up, and then
    // DistinctivenessRatio widens to every frame (exact, at the cost of a full search).
    const bool ann = gate == nullptr && use_ann[c];
    const std::vector<int64_t>* searched = gate;
    BestMatch b;
    if (ann) {
      MPR_ASSIGN_OR_RETURN(b, channel_views[c]->FindBestApprox(*q[c], options.ann_ef_search,
                                                               ann_scratch.get(), &ann_candidates));
      searched = &ann_candidates;
      r->search = SearchPath::kAnn;
    } else {
      MPR_ASSIGN_OR_RETURN(b, channel_views[c]->FindBest(*q[c], gate));
    }
    cm.frame = b.frame;
    cm.distance = b.distance;
    (*best)[c] = b.frame;
    if (calibrated && b.frame != kNoMatch) {
      const int64_t radius = calibration->options.rival_radius_frames;
      if (gate_null >= 0) {
        const std::vector<int64_t> band =
            BandFrames(*view, b.frame, radius, calibration->options.gate_band_frames);
        MPR_ASSIGN_OR_RETURN(cm.ratio, BandContrast(*channel_views[c], *q[c], b, band));
        cm.vote_weight =
            ChannelConfidence(*gate_nulls[static_cast<size_t>(gate_null)][c], cm.ratio);
      } else {
        // Against the whole-map null: an ungated query's rival among its candidates (every
        // frame, or the graph's), a gated one's in the whole map. A rival sought among a
        // gate's few frames outside the neighbourhood would be the best of a handful, not of
        // the map, and make the whole-map null lenient (a gate straddling two segments).
        const std::vector<int64_t>* rivals = gate != nullptr ? nullptr : searched;
        MPR_ASSIGN_OR_RETURN(
            cm.ratio, DistinctivenessRatio(*view, *channel_views[c], *q[c], b, rivals, radius, true,
                                           calibration->options.same_place_radius_m));
        cm.vote_weight = ChannelConfidence(*channel_nulls[c], cm.ratio);
      }
      (*vote_weight)[c] = cm.vote_weight;
    }
  }
  return Status::Ok();
}

void Matcher::Impl::Decide(bool empty_gate, int gate_null, MatchResult* r, Track* next) const {
  r->decision = options.decision;
  if (empty_gate) {
    r->status = DecideOutcome(true, kNoMatch, 0.0, 0.0);
    return;
  }
  // A gated query's answer lies in its gate, whatever earlier votes in the window say.
  const ConeDecision d =
      r->gated
          ? ConeScorer::DecideFromRuns(ConeScorer::RestrictRuns(scorer.ScoreRuns(), r->gate_frames),
                                       options.top_k, options.margin_radius_frames)
          : scorer.Decide(options.top_k, options.margin_radius_frames);
  r->window_winner = d.best_frame;
  r->best_frame = d.best_frame;
  r->score = d.best_score;
  r->runner_up_score = d.runner_up_score;
  r->margin = d.best_score - d.runner_up_score;
  r->top = d.top;
  if (options.decision == DecisionRule::kCalibrated) {
    const int64_t w = scorer.window_length();
    r->consensus = scorer.ConsensusScore(d.best_frame);
    r->confidence = ScoreConfidence(null_scores.For(gate_null, w), r->consensus);
    const int64_t radius = calibration->options.rival_radius_frames;
    if (d.best_frame != kNoMatch && calibration->places_shown_twice) {
      // The query may see j*'s place in another survey of it (or another pass of the walk).
      const double same_place = calibration->options.same_place_radius_m;
      r->support_weight =
          scorer.SupportWeight(d.best_frame, radius, [&](int64_t b, int64_t lo, int64_t hi) {
            return AnyIn(SamePlaceFrames(*view, view->SegmentOf(b), b, b, same_place), lo, hi);
          });
    } else {
      r->support_weight = scorer.SupportWeight(d.best_frame, radius);
    }
    r->current_support = r->support_weight >= kMinSupportVoteWeight;
    // A window that lines up better against the map's direction than along it: the walker may
    // be going the route's way back, where the forward cone's winner lies behind them.
    r->against_direction = AgainstDirection(
        d.best_score, scorer.ReverseBestNear(d.best_frame, r->gated ? &r->gate_frames : nullptr));
    // No new evidence (a stationary query), none for j* from the query itself, or a walk the
    // forward cone does not describe: no report.
    if (!r->current_support || r->stationary || r->against_direction) r->confidence = 0.0;
    // A walker lost a few queries ago is found again only from what they saw since.
    r->since_lost = since_lost->queries();
    r->confidence = CapSinceLost(*since_lost, null_scores, gate_null, d.best_frame, r->confidence);
    r->window_confidence = r->confidence;
    // An ungated query that goes on from the previous query's place, with most of its own
    // channels matching there, keeps that query's confidence (a gate puts every match near
    // the fix, so there the agreement is no visual evidence).
    if (!r->gated) {
      r->confidence = TrackConfidence(scorer, track, d.best_frame, r->confidence, radius, next,
                                      &r->continues_track);
    }
    if (gate_null >= 0) {
      r->null_gate_frames = calibration->gate_nulls[static_cast<size_t>(gate_null)].gate_frames;
    }
    r->status = DecideOutcome(false, d.best_frame, r->confidence, *options.confidence_threshold);
    // The place told: one frame behind the window's winner where most of the query's own
    // channels see it (the cone's winner leans ahead of them).
    r->best_frame =
        scorer.ReportedPlace(d.best_frame, radius, r->gated ? &r->gate_frames : nullptr);
  } else {
    r->status = DecideOutcome(false, d.best_frame, d.best_score, *options.threshold);
  }
  if (r->status == MatchStatus::kMatched) r->frame_index = r->best_frame;
}

void Matcher::Impl::DescribeBestFrame(MatchResult* r) const {
  if (r->best_frame == kNoMatch) return;
  const ViewFrame f = view->frame(r->best_frame);
  r->frame_id = std::string(f.id);
  r->segment = f.segment;
  r->segment_name = view->segments()[f.segment].name;
  if (f.gnss_valid()) {
    r->lat_deg = f.lat_deg;
    r->lon_deg = f.lon_deg;
    r->easting_m = view->easting_m()[r->best_frame];
    r->northing_m = view->northing_m()[r->best_frame];
    r->utm_zone = view->utm_zone();
    r->utm_north = view->utm_north();
  }
}

MatchResult Matcher::Impl::Match(const std::map<std::string, Descriptor>& descriptors,
                                 const map::GnssFix& fix, const std::string& id,
                                 double extraction_us) {
  const auto t0 = std::chrono::steady_clock::now();
  MatchResult r;
  r.query_id = id;
  r.extraction_us = extraction_us;
  std::vector<const Descriptor*> q;
  if (Status s = CheckInputs(descriptors, &q); !s.ok()) return ErrorResult(s, id);
  std::vector<int64_t> gate;
  if (Status s = Gate(fix, &r, &gate); !s.ok()) return ErrorResult(s, id);
  const bool empty_gate = r.gated && gate.empty();
  r.gate_frames = std::move(gate);    // Decide restricts a gated query's answer to it.
  const int gate_null = GateNull(r);  // Once per query, for the votes and the decision.
  std::vector<int64_t> best;
  std::vector<double> vote_weight;
  if (Status s = BestPerChannel(q, r.gated ? &r.gate_frames : nullptr, empty_gate, gate_null, &r,
                                &best, &vote_weight);
      !s.ok()) {
    return ErrorResult(s, id);
  }
  // The window records abstentions too (an empty gate leaves "undefined" for later queries).
  // A stationary query's picture is already in it.
  const bool calibrated = options.decision == DecisionRule::kCalibrated;
  r.stationary = Stationary(q, fix, has_last_entered ? &last_entered : nullptr, last_entered_fix);
  if (!r.stationary) {
    if (Status s = scorer.Push(best, calibrated ? &vote_weight : nullptr); !s.ok()) {
      return ErrorResult(s, id);
    }
    if (calibrated) Enter(q, fix, &last_entered, &last_entered_fix);
    has_last_entered = calibrated;
    if (calibrated) {
      // Cannot fail after the window's Push of the same votes (SinceLost::Push); if it ever
      // did, the window would already hold this query.
      if (Status s = since_lost->Push(best, &vote_weight); !s.ok()) return ErrorResult(s, id);
    }
  }
  r.query_index = queries++;
  // Decide fills `next` only for an ungated calibrated query; any other query passes on no
  // track (nor does one without a winner: next.frame is kNoMatch).
  Track next;
  Decide(empty_gate, gate_null, &r, &next);
  if (!r.stationary) track = next;
  // A query that entered the window with a winner tells whether the walker is lost.
  if (calibrated && !r.stationary && !empty_gate && r.window_winner != kNoMatch) {
    r.lost = since_lost->Record(r.current_support);
    if (r.lost) track = Track{};
  }
  DescribeBestFrame(&r);
  r.matching_us = MicrosSince(t0);
  return r;
}

namespace {

// Distance between two descriptors of one dense channel, in the channel's units (L2 not
// squared, Hamming bits); NaN when they do not compare (sizes differ).
double DenseDistance(Metric metric, const Descriptor& a, const Descriptor& b) {
  if (metric == Metric::kL2) {
    if (a.f32.size() != b.f32.size()) return map::kNaN;
    return L2Distance(a.f32.data(), b.f32.data(), a.f32.size());
  }
  if (a.u8.size() != b.u8.size()) return map::kNaN;
  return HammingDistance(a.u8.data(), b.u8.data(), a.u8.size());
}

}  // namespace

void Matcher::Impl::ComputeSteps() {
  step.assign(channels.size(), 0.0);
  if (!(options.stationary_fraction > 0)) return;
  // Consecutive frame pairs of one segment, at most 1000 spread evenly over the map.
  std::vector<int64_t> firsts;
  const int64_t n = view->num_frames();
  for (int64_t j = 0; j + 1 < n; ++j) {
    if (view->SegmentOf(j) == view->SegmentOf(j + 1)) firsts.push_back(j);
  }
  if (firsts.empty()) return;
  const size_t pairs = std::min<size_t>(firsts.size(), 1000);
  for (size_t c = 0; c < channels.size(); ++c) {
    const ChannelView& cv = *channel_views[c];
    if (!(weights[c] > 0) || cv.metric() == Metric::kBowL1) continue;
    std::vector<double> d;
    d.reserve(pairs);
    for (size_t p = 0; p < pairs; ++p) {
      const int64_t j = firsts[p * firsts.size() / pairs];
      const double x = DenseDistance(cv.metric(), cv.Row(j), cv.Row(j + 1));
      if (std::isfinite(x)) d.push_back(x);
    }
    if (d.empty()) continue;
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    step[c] = d[d.size() / 2];
  }
}

bool Matcher::Impl::Stationary(const std::vector<const Descriptor*>& q, const map::GnssFix& fix,
                               const std::vector<Descriptor>* last,
                               const map::GnssFix& last_entered_fix,
                               const std::vector<bool>* counted) const {
  if (last == nullptr || options.decision != DecisionRule::kCalibrated ||
      !(options.stationary_fraction > 0)) {
    return false;
  }
  if (options.gnss_gating && fix.valid() && last_entered_fix.valid()) {
    // Moved farther than the gate of either fix reaches (a poor fix widens its gate).
    const double moved = map::GeodesicDistanceM(fix.lat_deg, fix.lon_deg, last_entered_fix.lat_deg,
                                                last_entered_fix.lon_deg);
    if (moved > std::max(GateRadius(fix), GateRadius(last_entered_fix))) return false;
  }
  bool any = false;
  for (size_t c = 0; c < q.size(); ++c) {
    if (!(step[c] > 0) || q[c] == nullptr || (counted != nullptr && !(*counted)[c])) continue;
    const double d = DenseDistance(channel_views[c]->metric(), *q[c], (*last)[c]);
    if (!(d <= options.stationary_fraction * step[c])) return false;
    any = true;
  }
  return any;
}

Result<std::vector<uint8_t>> Matcher::StationaryFlags(
    const std::vector<std::map<std::string, Descriptor>>& walk,
    const std::vector<map::GnssFix>& fixes, const std::vector<bool>* counted) const {
  try {
    if (counted != nullptr && counted->size() != impl_->channels.size()) {
      return Status::InvalidArgument("stationary flags: " + std::to_string(counted->size()) +
                                     " channel marks for " +
                                     std::to_string(impl_->channels.size()) + " channels");
    }
    if (fixes.size() != walk.size()) {
      return Status::InvalidArgument("stationary flags: " + std::to_string(walk.size()) +
                                     " queries but " + std::to_string(fixes.size()) + " fixes");
    }
    std::vector<uint8_t> out(walk.size(), 0);
    std::vector<Descriptor> last;
    map::GnssFix last_fix;
    bool has_last = false;
    for (size_t i = 0; i < walk.size(); ++i) {
      std::vector<const Descriptor*> q;
      MPR_RETURN_IF_ERROR(
          impl_->CheckInputs(walk[i], &q).WithContext("query " + std::to_string(i)));
      out[i] =
          impl_->Stationary(q, fixes[i], has_last ? &last : nullptr, last_fix, counted) ? 1 : 0;
      if (out[i] == 0 && impl_->options.decision == DecisionRule::kCalibrated) {
        impl_->Enter(q, fixes[i], &last, &last_fix);
        has_last = true;
      }
    }
    return out;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("matcher: unexpected exception: ") + e.what());
  }
}

void Matcher::Reset() {
  impl_->scorer.Reset();
  impl_->has_last_entered = false;
  impl_->last_entered.clear();
  impl_->last_entered_fix = map::GnssFix{};
  impl_->queries = 0;
  impl_->track = Track{};
  impl_->since_lost->Reset();
}
const MatcherOptions& Matcher::options() const { return impl_->options; }
const std::vector<std::string>& Matcher::channels() const { return impl_->channels; }
std::vector<bool> Matcher::stationary_channels() const {
  std::vector<bool> out(impl_->channels.size(), false);
  for (size_t c = 0; c < out.size() && c < impl_->step.size(); ++c) out[c] = impl_->step[c] > 0;
  return out;
}
const MapView& Matcher::view() const { return *impl_->view; }
int64_t Matcher::queries_since_reset() const { return impl_->queries; }
const std::vector<double>& Matcher::ungated_null_scores(int64_t w) const {
  return impl_->null_scores.For(-1, w);
}

double Matcher::max_full_window_confidence() const {
  if (impl_->options.decision != DecisionRule::kCalibrated) return map::kNaN;
  // The rank of a score above every null window.
  return ScoreConfidence(impl_->null_scores.For(-1, *impl_->options.n_q),
                         std::numeric_limits<double>::infinity());
}

}  // namespace mpr::match
