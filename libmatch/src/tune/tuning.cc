#include "mpr/match/tune/tuning.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <locale>
#include <optional>
#include <sstream>
#include <utility>

#include "mpr/map/core/enum_names.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/eval/metrics.h"

namespace mpr::match {
namespace {

std::string Num(double v) {
  std::ostringstream s;
  s.imbue(std::locale::classic());  // A decimal point whatever an app's global locale.
  s.precision(10);
  s << v;
  return s.str();
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Every rate of `m` from its counts (metrics.h: the evaluation's rates and 0/0 rule).
void FillRates(int64_t num_in_map, int64_t num_not_in_map, int64_t reported_in_map,
               int64_t error_sum, ThresholdMetrics* m) {
  m->fn = num_in_map - reported_in_map;
  m->false_alarms = num_not_in_map - m->tn;
  m->precision = PrecisionOf(m->tp, m->fp);
  m->recall = RecallOf(m->tp, m->fn, num_in_map);
  m->f1 = F1Of(m->precision, m->recall);
  m->mean_localization_error_frames =
      reported_in_map > 0 ? static_cast<double>(error_sum) / reported_in_map : map::kNaN;
  m->false_alarm_rate = RatioOrNaN(m->false_alarms, num_not_in_map);
  m->inmap_precision = RatioOrNaN(m->tp, reported_in_map);
  m->inmap_recall = RatioOrNaN(m->tp, num_in_map);
}

TuneOutcome MakeOutcome(const map::GroundTruth& gt, size_t query, int64_t frame, double score,
                        double fused_score, int tolerance) {
  TuneOutcome o;
  o.in_map = gt.InMap(query);
  if (frame == kNoMatch) return o;
  o.has_votes = true;
  o.score = score;
  o.fused_score = fused_score;
  o.accepted = gt.Accepts(query, frame, tolerance);
  if (o.in_map) o.error_frames = gt.Distance(query, frame);
  return o;
}

// Reusable buffers for the curve of one candidate (fitness calls are hot in the GA).
struct CurveScratch {
  std::vector<SweepQuery> queries;
  std::vector<uint32_t> order;
  std::vector<SweepStep> steps;
  std::vector<ThresholdMetrics> curve;
};

void BuildCurve(const std::vector<TuneOutcome>& outcomes, CurveScratch* s) {
  s->queries.resize(outcomes.size());
  int64_t in_map = 0;
  for (size_t q = 0; q < outcomes.size(); ++q) {
    const TuneOutcome& o = outcomes[q];
    SweepQuery& sq = s->queries[q];
    sq.score = o.score;
    sq.has_best = o.has_votes;
    sq.accepted = o.accepted;
    sq.in_map = o.in_map;
    sq.error_frames = o.error_frames;
    in_map += o.in_map ? 1 : 0;
  }
  SweepThreshold(s->queries, &s->order, &s->steps);
  s->curve.clear();
  const int64_t not_in_map = static_cast<int64_t>(outcomes.size()) - in_map;
  // The "report nothing" point at the highest score, then one point per step, its threshold
  // halfway to the next lower score (so the chosen t does not sit on a training score).
  ThresholdMetrics m;
  m.threshold = s->steps.empty() ? 0.0 : s->steps.front().min_score;
  m.tn = not_in_map;
  FillRates(in_map, not_in_map, 0, 0, &m);
  s->curve.push_back(m);
  for (const SweepStep& st : s->steps) {
    m.threshold = SeparatingThreshold(st);
    m.tp = st.tp;
    m.fp = st.fp;
    m.tn = not_in_map - st.false_alarms;
    FillRates(in_map, not_in_map, st.reported_in_map, st.error_sum, &m);
    s->curve.push_back(m);
  }
}

// A point within the false-alarm limit of the in-map objectives (no not-in-map query: NaN
// rate, no limit).
bool WithinFalseAlarms(const ThresholdMetrics& p, double max_false_alarm_rate) {
  return !std::isfinite(p.false_alarm_rate) || p.false_alarm_rate <= max_false_alarm_rate;
}

// `curve` is BuildCurve's of `steady` (SteadyStateOutcomes of `all`). The operating point is
// chosen on the steady state, among thresholds that report some steady-state query; the
// fitness is the metric over every query at that threshold, so every n_q of a sweep is
// judged on the same queries (a sweep over the steady state alone would drop more of each
// walk's start, the longer the window).
double FitnessFromCurve(const std::vector<ThresholdMetrics>& curve,
                        const std::vector<TuneOutcome>& steady, const std::vector<TuneOutcome>& all,
                        FitnessMetric metric, double target, double fixed_threshold,
                        double max_false_alarm_rate) {
  if (metric == FitnessMetric::kF1AtThreshold) {
    return EvaluateAtThreshold(all, fixed_threshold).f1;
  }
  if (metric == FitnessMetric::kAveragePrecision) return AveragePrecision(curve);
  const ThresholdMetrics* best = nullptr;
  for (const auto& p : curve) {
    if (p.tp + p.fp == 0) continue;  // Reports nothing past the walks' starts.
    switch (metric) {
      case FitnessMetric::kF1:
        if (best == nullptr || p.f1 > best->f1) best = &p;
        break;
      case FitnessMetric::kRecallAtPrecision:
        if (p.precision >= target && (best == nullptr || p.recall > best->recall)) best = &p;
        break;
      case FitnessMetric::kPrecisionAtRecall:
        if (p.recall >= target && (best == nullptr || p.precision > best->precision)) best = &p;
        break;
      case FitnessMetric::kInmapRecallAtPrecision:
        if (p.precision >= target && std::isfinite(p.inmap_recall) &&
            WithinFalseAlarms(p, max_false_alarm_rate) &&
            (best == nullptr || p.inmap_recall > best->inmap_recall)) {
          best = &p;
        }
        break;
      default:
        break;
    }
  }
  if (best == nullptr) return 0.0;
  const ThresholdMetrics m = &steady == &all ? *best : EvaluateAtThreshold(all, best->threshold);
  switch (metric) {
    case FitnessMetric::kF1:
      return m.f1;
    case FitnessMetric::kRecallAtPrecision:
      return m.recall;
    case FitnessMetric::kPrecisionAtRecall:
      return m.precision;
    case FitnessMetric::kInmapRecallAtPrecision:
      return std::isfinite(m.inmap_recall) ? m.inmap_recall : 0.0;
    default:
      return 0.0;
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------

Status TuningProblem::Validate() const {
  if (channels.empty()) return Status::InvalidArgument("tuning problem: no channels");
  if (num_frames < 1) {
    return Status::InvalidArgument("tuning problem: num_frames = " + std::to_string(num_frames) +
                                   " must be >= 1");
  }
  if (segment_starts.empty() || segment_starts[0] != 0) {
    return Status::InvalidArgument("tuning problem: segment_starts must start with 0");
  }
  if (!(stationary_fraction >= 0 && stationary_fraction < 1)) {
    return Status::InvalidArgument(
        "tuning problem: stationary_fraction = " + Num(stationary_fraction) + " must be in [0, 1)");
  }
  for (size_t s = 1; s < segment_starts.size(); ++s) {
    if (segment_starts[s] <= segment_starts[s - 1] || segment_starts[s] >= num_frames) {
      return Status::InvalidArgument("tuning problem: segment_starts[" + std::to_string(s) +
                                     "] = " + std::to_string(segment_starts[s]) +
                                     " is not increasing within [0, num_frames)");
    }
  }
  const size_t c = channels.size();
  for (const auto& q : queries) {
    if (q.ground_truth.num_queries() != q.best.size()) {
      return Status::InvalidArgument(
          "tuning problem: traversal '" + q.name + "' has " + std::to_string(q.best.size()) +
          " queries but ground truth for " + std::to_string(q.ground_truth.num_queries()));
    }
    for (size_t i = 0; i < q.best.size(); ++i) {
      for (int64_t f : q.best[i]) {
        if (f < -1 || f >= num_frames) {
          return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                         std::to_string(i) + ": best match " + std::to_string(f) +
                                         " is neither -1 (none) nor a frame of the map's " +
                                         std::to_string(num_frames));
        }
      }
    }
    for (size_t i = 0; i < q.ground_truth.true_db.size(); ++i) {
      for (int64_t f : q.ground_truth.true_db[i]) {
        if (f < 0 || f >= num_frames) {
          return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                         std::to_string(i) + ": ground-truth frame " +
                                         std::to_string(f) + " is not a frame of the map's " +
                                         std::to_string(num_frames));
        }
      }
    }
    if (!q.empty_gate.empty() && q.empty_gate.size() != q.best.size()) {
      return Status::InvalidArgument(
          "tuning problem: traversal '" + q.name + "' has " + std::to_string(q.empty_gate.size()) +
          " empty-gate flags for " + std::to_string(q.best.size()) + " queries");
    }
    for (const auto& [mask, flags] : q.stationary) {
      if (mask == 0 || (c < 32 && (mask >> c) != 0) || flags.size() != q.best.size()) {
        return Status::InvalidArgument(
            "tuning problem: traversal '" + q.name + "' has stationary flags for channel set " +
            std::to_string(mask) + " (" + std::to_string(flags.size()) + " for " +
            std::to_string(q.best.size()) + " queries of " + std::to_string(c) + " channels)");
      }
    }
    if (!q.gate.empty() && q.gate.size() != q.best.size()) {
      return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' has " +
                                     std::to_string(q.gate.size()) + " gates for " +
                                     std::to_string(q.best.size()) + " queries");
    }
    for (size_t i = 0; i < q.gate.size(); ++i) {
      for (size_t k = 0; k < q.gate[i].size(); ++k) {
        const int64_t f = q.gate[i][k];
        if (f < 0 || f >= num_frames || (k > 0 && f <= q.gate[i][k - 1])) {
          return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                         std::to_string(i) +
                                         ": gate frames must be increasing frame indices");
        }
      }
    }
    if (!q.vote_weight.empty() && q.vote_weight.size() != q.best.size()) {
      return Status::InvalidArgument(
          "tuning problem: traversal '" + q.name + "' has " + std::to_string(q.vote_weight.size()) +
          " rows of vote weights for " + std::to_string(q.best.size()) + " queries");
    }
    for (size_t i = 0; i < q.vote_weight.size(); ++i) {
      if (q.vote_weight[i].size() != c) {
        return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                       std::to_string(i) + " has " +
                                       std::to_string(q.vote_weight[i].size()) +
                                       " vote weights for " + std::to_string(c) + " channels");
      }
      for (double v : q.vote_weight[i]) {
        if (!(v >= 0 && v <= 1)) {
          return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                         std::to_string(i) + ": vote weight " + Num(v) +
                                         " is outside [0, 1]");
        }
      }
    }
    for (size_t i = 0; i < q.best.size(); ++i) {
      if (q.best[i].size() != c) {
        return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                       std::to_string(i) + " has " +
                                       std::to_string(q.best[i].size()) + " best matches for " +
                                       std::to_string(c) + " channels");
      }
      for (int64_t b : q.best[i]) {
        if (b != kNoMatch && (b < 0 || b >= num_frames)) {
          return Status::InvalidArgument("tuning problem: traversal '" + q.name + "' query " +
                                         std::to_string(i) + ": best match " + std::to_string(b) +
                                         " is outside [0, " + std::to_string(num_frames) + ")");
        }
      }
    }
  }
  return Status::Ok();
}

int64_t TuningProblem::num_queries() const {
  int64_t n = 0;
  for (const auto& q : queries) n += static_cast<int64_t>(q.best.size());
  return n;
}

Result<TuningProblem> MakeTuningProblem(const MapView& view, const MatcherOptions& options) {
  MPR_ASSIGN_OR_RETURN(MatcherOptions resolved, options.Resolve(view));
  TuningProblem p;
  p.channels = resolved.channels;
  p.segment_starts = view.segment_starts();
  p.num_frames = view.num_frames();
  p.gnss_radius_m = *resolved.gnss_radius_m;
  p.stationary_fraction = resolved.stationary_fraction;
  {
    // Frame ids, positions and segment names: two maps of as many frames whose ids repeat
    // (bare file names numbered alike) still differ in where their frames are or in their
    // segments' names.
    // Positions as printf's %.9g in the "C" locale, whatever locale an embedding app has set
    // (map::Num): a comma would make every map look like another.
    std::string text;
    for (int64_t j = 0; j < view.num_frames(); ++j) {
      const ViewFrame f = view.frame(j);
      text += f.id;
      text += " " + map::Num(f.lat_deg, 9) + " " + map::Num(f.lon_deg, 9) + " " +
              std::to_string(f.segment) + "\n";
    }
    for (const map::Segment& seg : view.segments()) text += seg.name + "\n";
    p.map_fingerprint = map::Sha256Hex(text.data(), text.size());
  }
  if (resolved.decision == DecisionRule::kCalibrated) {
    // The matcher's own choice (Matcher::Create): the stored sample if it covers every
    // channel, else one drawn from the map's descriptors.
    SampleChoice choice;
    auto c = ResolveCalibration(view, p.channels, resolved.calibration, *resolved.n_q, &choice);
    if (!c.ok()) return c.status().WithContext("tuning: calibration");
    p.calibration = std::move(c).value();
    p.calibration_n_q_min = choice.n_q_min;
    p.calibration_n_q_max = choice.n_q_max;
    p.calibration_id = choice.Id();
  }
  return p;
}

void AttachSamePlace(const MapView& view, TuningProblem* problem) {
  problem->same_place = nullptr;
  if (problem->calibration == nullptr || !problem->calibration->places_shown_twice) return;
  std::vector<int64_t> votes;
  for (const QueryMatches& q : problem->queries) {
    for (const std::vector<int64_t>& row : q.best)
      votes.insert(votes.end(), row.begin(), row.end());
  }
  problem->same_place = std::make_shared<const SamePlaceTable>(SamePlaceTable::Build(
      view, problem->calibration->options.same_place_radius_m, std::move(votes)));
}

Result<QueryMatches> ComputeQueryMatches(std::shared_ptr<const MapView> view,
                                         const map::Traversal& traversal,
                                         const MatcherOptions& options, int threads,
                                         const TuneProgress& progress) {
  if (!view) return Status::InvalidArgument("ComputeQueryMatches: no map view");
  const int64_t n = static_cast<int64_t>(traversal.frames.size());
  if (n == 0) return Status::InvalidArgument("traversal '" + traversal.source + "' has no frames");
  MatcherOptions opts = options;
  opts.create_extractors = true;
  // The per-channel best matches and the gate are recorded, and under the calibrated decision
  // each match's vote weight (it depends on the map's null sample only, not on the fusion).
  const bool calibrated = opts.decision == DecisionRule::kCalibrated;
  // Every channel is searched, whatever weight the map stores: a channel whose stored weight
  // is 0 (a genetic search can produce 0) would otherwise never get best matches, and no later
  // re-tune could bring it back.
  {
    MPR_ASSIGN_OR_RETURN(MatcherOptions resolved, opts.Resolve(*view));
    opts.channels = resolved.channels;
    opts.weights.clear();
    for (const std::string& c : resolved.channels) opts.weights[c] = 1.0;
  }
  const int workers = static_cast<int>(std::min<int64_t>(ResolveThreadCount(threads), n));
  std::vector<Matcher> matchers;
  for (int w = 0; w < workers; ++w) {
    auto m = Matcher::Create(view, opts);
    if (!m.ok()) return m.status();
    matchers.push_back(std::move(m).value());
  }
  const std::vector<std::string>& channels = matchers[0].channels();
  bool need[3] = {false, false, false};
  for (const auto& c : channels) need[static_cast<int>(view->FindChannel(c)->modality())] = true;

  QueryMatches out;
  out.name = traversal.source.empty() ? traversal.name : traversal.source;
  out.best.assign(n, std::vector<int64_t>(channels.size(), kNoMatch));
  out.empty_gate.assign(n, 0);
  out.gate.assign(n, {});
  if (calibrated) out.vote_weight.assign(n, std::vector<double>(channels.size(), 1.0));
  // Under the calibrated decision the descriptors are kept for the stationary flags, which
  // depend on the order of the walk (Matcher::StationaryFlags).
  std::vector<std::map<std::string, Descriptor>> walk_descriptors(calibrated ? n : 0);
  std::atomic<bool> cancel{false};
  ParallelForOptions each;
  each.threads = workers;
  if (progress) {
    // Callbacks stay on the calling thread; a false answer cancels the remaining frames.
    each.progress = [&](size_t done, size_t total) {
      if (!cancel.load() && !progress("descriptors", done, total)) cancel.store(true);
    };
  }
  MPR_RETURN_IF_ERROR(ParallelFor(static_cast<size_t>(n), each, [&](size_t i, int w) -> Status {
    if (cancel.load()) return Status::Cancelled("descriptor extraction cancelled");
    Matcher& matcher = matchers[w];
    const map::TraversalFrame& f = traversal.frames[i];
    QueryFrame q;
    q.id = f.id;
    q.fix = f.fix;
    Status st;
    auto load = [&](bool needed, const std::string& path, Modality m, cv::Mat* image) {
      if (!needed || !st.ok()) return;
      if (path.empty()) {
        st = Status::NotFound(std::string("no ") + ModalityName(m) + " image");
        return;
      }
      auto img = LoadImage(path, m);
      if (!img.ok()) {
        st = img.status();
      } else {
        *image = std::move(img).value();
      }
    };
    load(need[static_cast<int>(Modality::kColor)], f.color_path, Modality::kColor, &q.color);
    load(need[static_cast<int>(Modality::kDepth)], f.depth_path, Modality::kDepth, &q.depth);
    load(need[static_cast<int>(Modality::kInfrared)], f.infrared_path, Modality::kInfrared,
         &q.infrared);
    std::map<std::string, Descriptor> descriptors;
    if (st.ok()) st = matcher.ComputeDescriptors(q, &descriptors);
    if (st.ok()) {
      matcher.Reset();  // Only the best matches matter; keep the window trivially small.
      const MatchResult r = matcher.PushDescriptors(descriptors, q.fix);
      if (calibrated) walk_descriptors[i] = std::move(descriptors);
      if (r.status == MatchStatus::kError) {
        st = r.error;
      } else {
        for (size_t c = 0; c < r.channels.size(); ++c) {
          out.best[i][c] = r.channels[c].frame;
          if (calibrated) out.vote_weight[i][c] = r.channels[c].vote_weight;
        }
        out.empty_gate[i] = r.status == MatchStatus::kNoCandidates ? 1 : 0;
        out.gate[i] = r.gate_frames;
      }
    }
    if (!st.ok()) {
      return st.WithContext(out.name + ": frame " + std::to_string(i) + " ('" + f.id + "')");
    }
    return Status::Ok();
  }));
  if (calibrated) {
    // One entry per non-empty subset of the channels that can count (every channel is
    // recorded at weight 1; a tuned weight of 0 leaves a channel out, as in the matcher).
    std::vector<map::GnssFix> fixes;
    fixes.reserve(static_cast<size_t>(n));
    for (const auto& f : traversal.frames) fixes.push_back(f.fix);
    const std::vector<bool> can = matchers[0].stationary_channels();
    std::vector<size_t> dense;
    for (size_t c = 0; c < can.size(); ++c) {
      if (can[c]) dense.push_back(c);
    }
    if (dense.size() > 10 || channels.size() > 32) {
      return Status::InvalidArgument("tuning: more than 10 dense channels (" +
                                     std::to_string(dense.size()) + ")");
    }
    for (uint32_t sub = 1; sub < (1u << dense.size()); ++sub) {
      std::vector<bool> counted(can.size(), false);
      uint32_t mask = 0;
      for (size_t k = 0; k < dense.size(); ++k) {
        if ((sub >> k) & 1u) {
          counted[dense[k]] = true;
          mask |= 1u << dense[k];
        }
      }
      MPR_ASSIGN_OR_RETURN(out.stationary[mask],
                           matchers[0].StationaryFlags(walk_descriptors, fixes, &counted));
    }
  }
  return out;
}

Status WriteTuningProblem(const TuningProblem& problem, const std::string& path) {
  MPR_RETURN_IF_ERROR(problem.Validate());
  nlohmann::json j;
  j["format"] = "mpr-tuning-matches";
  j["version"] = 6;
  if (!problem.calibration_id.empty()) {
    j["null_sample"] = {{"id", problem.calibration_id},
                        {"n_q_min", problem.calibration_n_q_min},
                        {"n_q_max", problem.calibration_n_q_max}};
  }
  if (!problem.map_fingerprint.empty()) j["map_fingerprint"] = problem.map_fingerprint;
  j["channels"] = problem.channels;
  j["segment_starts"] = problem.segment_starts;
  j["num_frames"] = problem.num_frames;
  j["gnss_radius_m"] = problem.gnss_radius_m;
  j["stationary_fraction"] = problem.stationary_fraction;
  j["queries"] = nlohmann::json::array();
  for (const auto& q : problem.queries) {
    nlohmann::json walk = {{"name", q.name},
                           {"best", q.best},
                           {"empty_gate", q.empty_gate},
                           {"gate", q.gate},
                           {"ground_truth", q.ground_truth.true_db}};
    if (!q.vote_weight.empty()) walk["vote_weight"] = q.vote_weight;
    if (!q.stationary.empty()) {
      nlohmann::json st = nlohmann::json::object();
      for (const auto& [mask, flags] : q.stationary) st[std::to_string(mask)] = flags;
      walk["stationary"] = std::move(st);
    }
    j["queries"].push_back(std::move(walk));
  }
  return map::WriteFileAtomically(path, j.dump() + "\n");
}

Result<TuningProblem> ReadTuningProblem(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(std::string text, map::ReadFileToString(path));
  TuningProblem p;
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    if (j.value("format", "") != "mpr-tuning-matches") {
      return Status::ParseError(path + ": \"format\" is not \"mpr-tuning-matches\"");
    }
    const int version = j.at("version").get<int>();
    // Version 1 has no vote weights, 2 no GNSS gates (which the scorers need to decide gated
    // queries as the matcher does), 3 weighs small-gate votes against the whole map instead of
    // the gate null, 4 does not name the null sample its vote weights were weighed against
    // (and counted pseudo-queries without candidates in it), 5 does not say which queries were
    // stationary (MatcherOptions::stationary_fraction): all are refused rather than scored
    // differently from the matcher.
    if (version != 6) {
      return Status::UnsupportedVersion(path + ": version " + j.at("version").dump() +
                                        " (this build reads version 6; record the matches "
                                        "again with this build)");
    }
    if (j.contains("null_sample")) {
      const nlohmann::json& ns = j.at("null_sample");
      p.calibration_id = ns.at("id").get<std::string>();
      p.calibration_n_q_min = ns.at("n_q_min").get<int64_t>();
      p.calibration_n_q_max = ns.at("n_q_max").get<int64_t>();
    }
    if (j.contains("map_fingerprint"))
      p.map_fingerprint = j.at("map_fingerprint").get<std::string>();
    p.channels = j.at("channels").get<std::vector<std::string>>();
    p.segment_starts = j.at("segment_starts").get<std::vector<int64_t>>();
    p.num_frames = j.at("num_frames").get<int64_t>();
    p.gnss_radius_m = j.at("gnss_radius_m").get<double>();
    // Before the fraction was recorded it could not be set: every flag used 0.25.
    p.stationary_fraction = j.value("stationary_fraction", 0.25);
    // Integers read as written: nlohmann's get<> would truncate 1.5 to 1 and wrap 300 in a
    // uint8_t; an error names the field.
    auto integer = [](const nlohmann::json& v, int64_t lo, int64_t hi, const std::string& what) {
      if (!v.is_number_integer() || v.get<int64_t>() < lo ||
          (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(hi)) ||
          v.get<int64_t>() > hi) {
        throw std::invalid_argument(what + ": " + v.dump() + " is not an integer in [" +
                                    std::to_string(lo) + ", " + std::to_string(hi) + "]");
      }
      return v.get<int64_t>();
    };
    auto rows = [&](const nlohmann::json& v, int64_t lo, const std::string& what) {
      if (!v.is_array()) throw std::invalid_argument(what + ": expected a list of lists");
      std::vector<std::vector<int64_t>> out;
      for (size_t i = 0; i < v.size(); ++i) {
        if (!v[i].is_array())
          throw std::invalid_argument(what + "[" + std::to_string(i) + "]: expected a list");
        std::vector<int64_t> row;
        for (size_t k = 0; k < v[i].size(); ++k) {
          row.push_back(integer(v[i][k], lo, std::numeric_limits<int64_t>::max(),
                                what + "[" + std::to_string(i) + "][" + std::to_string(k) + "]"));
        }
        out.push_back(std::move(row));
      }
      return out;
    };
    auto flags = [&](const nlohmann::json& v, const std::string& what) {
      if (!v.is_array()) throw std::invalid_argument(what + ": expected a list of 0 / 1");
      std::vector<uint8_t> out;
      for (size_t i = 0; i < v.size(); ++i) {
        out.push_back(
            static_cast<uint8_t>(integer(v[i], 0, 1, what + "[" + std::to_string(i) + "]")));
      }
      return out;
    };
    if (!j.at("queries").is_array()) throw std::invalid_argument("queries: expected a list");
    for (const auto& q : j.at("queries")) {
      QueryMatches m;
      m.name = q.at("name").get<std::string>();
      const std::string where = "queries['" + m.name + "']";
      m.best = rows(q.at("best"), -1, where + ".best");
      if (q.contains("empty_gate")) m.empty_gate = flags(q.at("empty_gate"), where + ".empty_gate");
      if (q.contains("gate")) m.gate = rows(q.at("gate"), 0, where + ".gate");
      if (q.contains("vote_weight")) {
        m.vote_weight = q.at("vote_weight").get<std::vector<std::vector<double>>>();
      }
      if (q.contains("stationary")) {
        for (const auto& [key, stationary] : q.at("stationary").items()) {
          const bool digits = !key.empty() && key.size() <= 10 &&
                              key.find_first_not_of("0123456789") == std::string::npos;
          const unsigned long long mask = digits ? std::stoull(key) : 0;
          if (mask == 0 || mask > 0xffffffffULL) {
            throw std::invalid_argument(where + ".stationary: key '" + key +
                                        "' is not a channel mask in [1, 2^32 - 1]");
          }
          m.stationary[static_cast<uint32_t>(mask)] =
              flags(stationary, where + ".stationary['" + key + "']");
        }
      }
      m.ground_truth.true_db = rows(q.at("ground_truth"), 0, where + ".ground_truth");
      p.queries.push_back(std::move(m));
    }
  } catch (const std::exception& e) {
    return Status::ParseError(path + ": " + e.what());
  }
  Status st = p.Validate();
  if (!st.ok()) return st.WithContext(path);
  return p;
}

// ---------------------------------------------------------------------------------------------

std::vector<TuneOutcome> SteadyStateOutcomes(const std::vector<TuneOutcome>& outcomes) {
  std::vector<TuneOutcome> steady;
  for (const TuneOutcome& o : outcomes) {
    if (o.full_window) steady.push_back(o);
  }
  return steady.empty() ? outcomes : steady;
}

namespace {

// The steady-state outcomes without a copy when every window is full (the weight search at
// n_q = 1, a hot path).
const std::vector<TuneOutcome>& Steady(const std::vector<TuneOutcome>& outcomes,
                                       std::vector<TuneOutcome>* storage) {
  if (std::all_of(outcomes.begin(), outcomes.end(),
                  [](const TuneOutcome& o) { return o.full_window; })) {
    return outcomes;
  }
  *storage = SteadyStateOutcomes(outcomes);
  return *storage;
}

}  // namespace

ThresholdMetrics EvaluateAtThreshold(const std::vector<TuneOutcome>& outcomes, double threshold) {
  ThresholdMetrics m;
  m.threshold = threshold;
  int64_t in_map = 0, reported_in_map = 0, error_sum = 0;
  for (const auto& o : outcomes) {
    in_map += o.in_map ? 1 : 0;
    // The matcher's one outcome rule (empty gates have no votes: TuneOutcome of kNoMatch).
    const bool reported = DecideOutcome(false, o.has_votes ? 0 : kNoMatch, o.score, threshold) ==
                          MatchStatus::kMatched;
    if (reported) {
      if (o.accepted) {
        ++m.tp;
      } else {
        ++m.fp;
      }
      if (o.in_map) {
        ++reported_in_map;
        error_sum += o.error_frames;
      }
    } else if (!o.in_map) {
      ++m.tn;
    }
  }
  FillRates(in_map, static_cast<int64_t>(outcomes.size()) - in_map, reported_in_map, error_sum, &m);
  return m;
}

std::vector<ThresholdMetrics> PrecisionRecallCurve(const std::vector<TuneOutcome>& outcomes) {
  CurveScratch s;
  BuildCurve(outcomes, &s);
  return s.curve;
}

double AveragePrecision(const std::vector<ThresholdMetrics>& curve) {
  if (curve.empty()) return 0.0;
  // From the curve's first point ("report nothing": recall 0 when some query is in the map).
  AveragePrecisionSum ap(curve.front().recall);
  for (size_t k = 1; k < curve.size(); ++k) ap.Add(curve[k].recall, curve[k].precision);
  return std::clamp(ap.value(), 0.0, 1.0);
}

namespace {
// The windows the problem's null sample serves: the recorded range, or for a problem built by
// hand (none recorded) the windows its sample keeps honest. Needs problem.calibration.
std::pair<int64_t, int64_t> ServedWindows(const TuningProblem& problem) {
  if (problem.calibration_n_q_max > 0) {
    return {problem.calibration_n_q_min, problem.calibration_n_q_max};
  }
  return {1, MaxWindow(problem.calibration->options)};
}
}  // namespace

Status CheckCalibratedWindow(const TuningProblem& problem, int n_q) {
  if (!problem.calibration)
    return Status::InvalidArgument("tuning: the problem has no null sample");
  const auto [lo, hi] = ServedWindows(problem);
  if (n_q >= lo && n_q <= hi) return Status::Ok();
  // The matcher takes another null sample for this window (ChooseSample), with other vote
  // weights than the recorded ones: scoring it here would not be its decision.
  const CalibrationOptions& o = problem.calibration->options;
  return Status::InvalidArgument(
      "tuning: n_q = " + std::to_string(n_q) +
      " is weighed by the matcher against another null "
      "sample than the one these matches were recorded with, which serves n_q " +
      std::to_string(lo) + ".." + std::to_string(hi) + " (" + problem.calibration_id +
      "; a window is honest up to exclusion - rival radius = " +
      std::to_string(o.exclusion_radius_frames - o.rival_radius_frames) + " and the walk length " +
      std::to_string(o.walk_length) +
      "). Store that n_q in the map before recording, or a wider sample (mapcalibrate "
      "--exclusion-frames, --walk-length); mapmatch --ground-truth evaluates any n_q");
}

Result<std::vector<TuneOutcome>> ScoreWithCone(const TuningProblem& problem,
                                               const ScoreParams& params, int tolerance_frames) {
  ConeOptions co;
  co.n_q = params.n_q;
  co.v_min = params.v_min;
  co.v_max = params.v_max;
  co.weights = params.weights;
  co.segment_starts = problem.segment_starts;
  co.num_frames = problem.num_frames;
  MPR_ASSIGN_OR_RETURN(ConeScorer scorer, ConeScorer::Create(co));
  const bool calibrated = params.decision == DecisionRule::kCalibrated;
  NullTables null_scores;
  if (calibrated) {
    if (!problem.calibration) {
      return Status::InvalidArgument(
          "tuning: the calibrated decision needs the map's null sample (the problem has none)");
    }
    MPR_RETURN_IF_ERROR(CheckCalibratedWindow(problem, params.n_q));
    for (const auto& q : problem.queries) {
      if (q.vote_weight.empty() && !q.best.empty()) {
        return Status::InvalidArgument("tuning: traversal '" + q.name +
                                       "' has no vote weights (its matches were recorded for "
                                       "the paper's decision); the calibrated decision needs them");
      }
    }
    // The matcher's null fused scores for these exact cone options (Matcher::Create).
    // Only the gate nulls of the gate sizes the walks hold (none for ungated walks).
    std::vector<bool> needed(problem.calibration->gate_nulls.size(), false);
    for (const auto& q : problem.queries) {
      for (size_t i = 0; i < q.best.size(); ++i) {
        const std::vector<int64_t>* gate = q.Gate(i);
        const int g = gate ? problem.calibration->GateNullFor(*gate, problem.segment_starts,
                                                              problem.num_frames)
                           : -1;
        if (g >= 0) needed[static_cast<size_t>(g)] = true;
      }
    }
    MPR_ASSIGN_OR_RETURN(null_scores,
                         ComputeNullTables(*problem.calibration, problem.channels, co, &needed));
  }
  std::vector<TuneOutcome> out;
  out.reserve(problem.num_queries());
  uint32_t positive = 0;  // The channels of positive weight (those that count when dense).
  for (size_t c = 0; c < params.weights.size() && c < 32; ++c) {
    if (params.weights[c] > 0) positive |= 1u << c;
  }
  // The window of the queries since the walker was last lost (the matcher's SinceLost), reset
  // with the window for each walk.
  SinceLost since_lost(scorer);
  for (const auto& q : problem.queries) {
    scorer.Reset();
    since_lost.Reset();
    // The track a query may continue (the matcher's track state).
    Track track;
    const std::vector<uint8_t>* stationary_flags = calibrated ? q.StationaryFor(positive) : nullptr;
    for (size_t i = 0; i < q.best.size(); ++i) {
      // A stationary query's picture is already in the window (the matcher's rule).
      const bool stationary = stationary_flags != nullptr && (*stationary_flags)[i] != 0;
      if (!stationary) {
        MPR_RETURN_IF_ERROR(scorer.Push(q.best[i], calibrated ? &q.vote_weight[i] : nullptr));
        if (calibrated) MPR_RETURN_IF_ERROR(since_lost.Push(q.best[i], &q.vote_weight[i]));
      }
      if (q.EmptyGate(i)) {  // The matcher's "no candidates": nothing can be reported.
        if (!stationary) track = Track{};
        out.push_back(MakeOutcome(q.ground_truth, i, kNoMatch, 0.0, 0.0, tolerance_frames));
        out.back().full_window = scorer.window_length() >= params.n_q;
        continue;
      }
      // A gated query's winner lies in its gate (the matcher's rule, Matcher::Impl::Decide).
      const std::vector<int64_t>* gate = q.Gate(i);
      const ConeDecision d = gate ? ConeScorer::DecideFromRuns(
                                        ConeScorer::RestrictRuns(scorer.ScoreRuns(), *gate), 0, 0)
                                  : scorer.Decide(0, 0);
      double value = d.best_score;
      int64_t place = d.best_frame;  // The place told (the matcher's best_frame).
      if (calibrated) {
        // A small gate's query against the gate null, as the matcher (Matcher::Impl::Decide).
        const int g = gate ? problem.calibration->GateNullFor(*gate, problem.segment_starts,
                                                              problem.num_frames)
                           : -1;
        value = ScoreConfidence(null_scores.For(g, scorer.window_length()),
                                scorer.ConsensusScore(d.best_frame));
        // The query itself must see the place and bring new evidence (Matcher::Impl::Decide).
        const int64_t radius = problem.calibration->options.rival_radius_frames;
        double support = 0.0;
        int64_t missing = kNoMatch;
        if (stationary) {
          // No new evidence: nothing to support.
        } else if (d.best_frame != kNoMatch && problem.calibration->places_shown_twice) {
          // The query may see j*'s place in another survey (the matcher's test).
          const SamePlaceTable* table = problem.same_place.get();
          support =
              scorer.SupportWeight(d.best_frame, radius, [&](int64_t b, int64_t lo, int64_t hi) {
                if (table == nullptr || !table->Covers(b)) {
                  missing = b;
                  return false;
                }
                return table->ShowsPlaceIn(b, lo, hi);
              });
        } else {
          support = scorer.SupportWeight(d.best_frame, radius);
        }
        if (missing != kNoMatch) {
          return Status::InvalidArgument(
              "tuning: walk '" + q.name + "' query " + std::to_string(i) + " votes for frame " +
              std::to_string(missing) +
              ", whose same-place frames the problem lacks (the map shows places twice: "
              "AttachSamePlace after recording or loading the walks)");
        }
        const bool supported = support >= kMinSupportVoteWeight;
        if (!supported) value = 0.0;
        // A walk against the map's direction (the matcher's test, Matcher::Impl::Decide); only
        // where it can change the value (a second cone sweep per query otherwise).
        if (value > 0 && AgainstDirection(d.best_score, scorer.ReverseBestNear(d.best_frame, gate)))
          value = 0.0;
        // A walker lost a few queries ago, from what they saw since (the matcher's rule).
        value = CapSinceLost(since_lost, null_scores, g, d.best_frame, value);
        // An ungated query may continue the previous query's track, and only an ungated one
        // passes a track on: `next` stays no track otherwise (the matcher's rule).
        Track next;
        if (gate == nullptr) {
          value = TrackConfidence(scorer, track, d.best_frame, value, radius, &next);
        }
        if (!stationary) track = next;
        // A query that entered the window with a winner tells whether the walker is lost.
        if (!stationary && d.best_frame != kNoMatch && since_lost.Record(supported)) {
          track = Track{};
        }
        place = scorer.ReportedPlace(d.best_frame, radius, gate);  // The matcher's place.
      }
      out.push_back(MakeOutcome(q.ground_truth, i, place, value, d.best_score, tolerance_frames));
      out.back().full_window = scorer.window_length() >= params.n_q;
    }
  }
  return out;
}

WindowOneScorer::WindowOneScorer(const TuningProblem& problem, int tolerance_frames) {
  query_groups_.push_back(0);
  for (const auto& q : problem.queries) {
    for (size_t i = 0; i < q.best.size(); ++i) {
      const std::vector<int64_t>& b = q.best[i];
      in_map_.push_back(q.ground_truth.InMap(i));
      for (size_t c = 0; c < b.size(); ++c) {
        const int64_t f = b[c];
        if (f == kNoMatch) continue;
        bool seen = false;  // Frame already grouped from an earlier channel.
        for (size_t e = 0; e < c; ++e) seen = seen || b[e] == f;
        if (seen) continue;
        Group g;
        g.frame = f;
        g.first_channel = static_cast<uint32_t>(channels_.size());
        for (size_t e = c; e < b.size(); ++e) {
          if (b[e] == f) channels_.push_back(static_cast<uint32_t>(e));
        }
        g.num_channels = static_cast<uint32_t>(channels_.size()) - g.first_channel;
        g.accepted = q.ground_truth.Accepts(i, f, tolerance_frames);
        g.error_frames = q.ground_truth.InMap(i) ? q.ground_truth.Distance(i, f) : -1;
        groups_.push_back(g);
      }
      query_groups_.push_back(static_cast<uint32_t>(groups_.size()));
    }
  }
}

void WindowOneScorer::Score(const std::vector<double>& weights,
                            std::vector<TuneOutcome>* out) const {
  const size_t nq = in_map_.size();
  out->resize(nq);
  // The same sum, in the same order, as ConeScorer's weight_sum_.
  double weight_sum = 0.0;
  for (double w : weights) weight_sum += w;
  for (size_t q = 0; q < nq; ++q) {
    TuneOutcome& o = (*out)[q];
    o = TuneOutcome{};
    o.in_map = in_map_[q];
    if (!(weight_sum > 0)) continue;
    const Group* best = nullptr;
    double best_score = 0.0;
    for (uint32_t k = query_groups_[q]; k < query_groups_[q + 1]; ++k) {
      const Group& g = groups_[k];
      // ConeScorer: num = sum over channels, in channel order, of lambda_c * (count_c / w) with
      // w = 1 and count_c in {0, 1}; the zero terms add +0.0 and change nothing.
      double num = 0.0;
      for (uint32_t e = g.first_channel; e < g.first_channel + g.num_channels; ++e) {
        num += weights[channels_[e]] * (1.0 / 1.0);
      }
      const double score = num / weight_sum;
      if (!(score > 0)) continue;
      if (best == nullptr || score > best_score || (score == best_score && g.frame < best->frame)) {
        best_score = score;
        best = &g;
      }
    }
    if (best != nullptr) {
      o.has_votes = true;
      o.score = best_score;
      o.fused_score = best_score;
      o.accepted = best->accepted;
      o.error_frames = o.in_map ? best->error_frames : -1;
    }
  }
}

void ScoreWindowOne(const TuningProblem& problem, const std::vector<double>& weights,
                    int tolerance_frames, std::vector<TuneOutcome>* out) {
  WindowOneScorer(problem, tolerance_frames).Score(weights, out);
}

namespace {

constexpr map::EnumName<FitnessMetric> kFitnessMetricNames[] = {
    {FitnessMetric::kF1, "f1"},
    {FitnessMetric::kF1AtThreshold, "f1-at-threshold"},
    {FitnessMetric::kRecallAtPrecision, "recall-at-precision"},
    {FitnessMetric::kPrecisionAtRecall, "precision-at-recall"},
    {FitnessMetric::kAveragePrecision, "ap"},
    {FitnessMetric::kInmapRecallAtPrecision, "inmap-recall-at-precision"}};
constexpr map::EnumName<ThresholdObjective> kThresholdObjectiveNames[] = {
    {ThresholdObjective::kMaxF1, "max-f1"},
    {ThresholdObjective::kRecallAtPrecision, "recall-at-precision"},
    {ThresholdObjective::kInmapRecallAtPrecision, "inmap-recall-at-precision"}};
constexpr map::EnumName<WeightCombine> kWeightCombineNames[] = {{WeightCombine::kMean, "mean"},
                                                                {WeightCombine::kBest, "best"}};

// The table's value named `name`, or InvalidArgument "<what> '<name>' is not one of a, b, c".
template <typename E, size_t N>
Result<E> ParseOneOf(const map::EnumName<E> (&table)[N], const std::string& name,
                     const char* what) {
  Result<E> value = map::ParseName(table, name, what);
  if (value.ok()) return value;
  std::string names;
  for (const map::EnumName<E>& e : table) names += std::string(names.empty() ? "" : ", ") + e.name;
  return Status::InvalidArgument(std::string(what) + " '" + name + "' is not one of " + names);
}

}  // namespace

const char* FitnessMetricName(FitnessMetric metric) {
  return map::NameOf(kFitnessMetricNames, metric, "?");
}

Result<FitnessMetric> ParseFitnessMetric(const std::string& name) {
  return ParseOneOf(kFitnessMetricNames, name, "fitness metric");
}

const char* ThresholdObjectiveName(ThresholdObjective objective) {
  return map::NameOf(kThresholdObjectiveNames, objective, "?");
}

Result<ThresholdObjective> ParseThresholdObjective(const std::string& name) {
  return ParseOneOf(kThresholdObjectiveNames, name, "threshold objective");
}

const char* WeightCombineName(WeightCombine combine) {
  return map::NameOf(kWeightCombineNames, combine, "best");
}

Result<WeightCombine> ParseWeightCombine(const std::string& name) {
  return ParseOneOf(kWeightCombineNames, name, "combine");
}

double Fitness(const std::vector<TuneOutcome>& outcomes, FitnessMetric metric, double target,
               double fixed_threshold, double max_false_alarm_rate) {
  std::vector<TuneOutcome> storage;
  const std::vector<TuneOutcome>& steady = Steady(outcomes, &storage);
  CurveScratch s;
  if (metric != FitnessMetric::kF1AtThreshold) BuildCurve(steady, &s);
  return FitnessFromCurve(s.curve, steady, outcomes, metric, target, fixed_threshold,
                          max_false_alarm_rate);
}

// ---------------------------------------------------------------------------------------------

Status TuneOptions::Validate() const {
  auto bad = [](const std::string& field, const std::string& value, const std::string& why) {
    return Status::InvalidArgument("tuning options: " + field + " = " + value + " " + why);
  };
  MPR_RETURN_IF_ERROR(genetic.Validate());
  if (!(max_false_alarm_rate >= 0 && max_false_alarm_rate <= 1)) {
    return bad("max_false_alarm_rate", Num(max_false_alarm_rate), "must be in [0, 1]");
  }
  if (!(fitness_target > 0 && fitness_target <= 1)) {
    return bad("fitness_target", Num(fitness_target), "must be in (0, 1]");
  }
  if (!(fitness_threshold >= 0 && fitness_threshold < 1)) {
    return bad("fitness_threshold", Num(fitness_threshold), "must be in [0, 1)");
  }
  if (tolerance_frames < 0)
    return bad("tolerance_frames", std::to_string(tolerance_frames), "must be >= 0");
  for (size_t k = 0; k < v_min_values.size(); ++k) {
    if (!(std::isfinite(v_min_values[k]) && v_min_values[k] > 0)) {
      return bad("v_min_values[" + std::to_string(k) + "]", Num(v_min_values[k]),
                 "must be finite and > 0");
    }
  }
  // Windows up to map::kMaxWindowQueries, as the cone and the map accept: refused here, not
  // part-way through a sweep.
  const std::string window_range = "must be in [1, " + std::to_string(map::kMaxWindowQueries) + "]";
  auto bad_window = [&](int n) { return n < 1 || n > map::kMaxWindowQueries; };
  if (bad_window(weight_search_n_q)) {
    return bad("weight_search_n_q", std::to_string(weight_search_n_q), window_range);
  }
  if (bad_window(sweep_n_q)) return bad("sweep_n_q", std::to_string(sweep_n_q), window_range);
  if (n_q_min != 0 && (bad_window(n_q_min) || bad_window(n_q_max) || n_q_max < n_q_min)) {
    return bad("n_q_min..n_q_max", std::to_string(n_q_min) + ".." + std::to_string(n_q_max),
               "must satisfy 1 <= n_q_min <= n_q_max <= " + std::to_string(map::kMaxWindowQueries) +
                   " (or n_q_min = 0 to skip)");
  }
  if (n_q_step < 1) return bad("n_q_step", std::to_string(n_q_step), "must be >= 1");
  if (!(required_precision > 0 && required_precision <= 1)) {
    return bad("required_precision", Num(required_precision), "must be in (0, 1]");
  }
  for (size_t c = 0; c < initial.weights.size(); ++c) {
    if (!(std::isfinite(initial.weights[c]) && initial.weights[c] >= 0)) {
      return bad("initial.weights[" + std::to_string(c) + "]", Num(initial.weights[c]),
                 "must be finite and >= 0");
    }
  }
  if (bad_window(initial.n_q)) return bad("initial.n_q", std::to_string(initial.n_q), window_range);
  // > 0 as a map stores it (maptrim's gap rule divides by it): a tuned result is written there.
  if (!(initial.v_min > 0 && std::isfinite(initial.v_max) && initial.v_max >= initial.v_min)) {
    return bad("initial.v_min/v_max", Num(initial.v_min) + "/" + Num(initial.v_max),
               "must satisfy 0 < v_min <= v_max, finite");
  }
  if (!(initial_threshold >= 0 && initial_threshold < 1)) {
    return bad("initial_threshold", Num(initial_threshold), "must be in [0, 1)");
  }
  if (threads < 0) return bad("threads", std::to_string(threads), "must be >= 0");
  return Status::Ok();
}

map::MatcherParams TuneResult::ToMatcherParams(double gnss_radius_m,
                                               const map::MatcherParams& other) const {
  map::MatcherParams p;
  for (size_t c = 0; c < channels.size(); ++c) p.weights[channels[c]] = params.weights[c];
  p.n_q = params.n_q;
  p.v_min = params.v_min;
  p.v_max = params.v_max;
  p.threshold = other.threshold;
  p.confidence_threshold = other.confidence_threshold;
  p.decision_revision = other.decision_revision;
  if (params.decision == DecisionRule::kCalibrated) {
    p.confidence_threshold = threshold;
    p.decision_revision = kCalibratedDecisionRevision;
  } else {
    p.threshold = threshold;
  }
  p.gnss_radius_m = gnss_radius_m;
  return p;
}

Result<TuneResult> Tune(const TuningProblem& problem, const TuneOptions& options,
                        const TuneProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_RETURN_IF_ERROR(problem.Validate());
  if (problem.num_queries() == 0) return Status::InvalidArgument("tuning: no training queries");
  const size_t nc = problem.channels.size();
  if (!options.initial.weights.empty() && options.initial.weights.size() != nc) {
    return Status::InvalidArgument("tuning options: initial.weights has " +
                                   std::to_string(options.initial.weights.size()) +
                                   " entries for " + std::to_string(nc) + " channels");
  }
  const int tol = options.tolerance_frames;
  TuneResult result;
  result.channels = problem.channels;
  result.fitness_metric = FitnessMetricName(options.fitness);
  result.weight_search_n_q = options.weight_search_n_q;
  result.params = options.initial;
  result.params.decision = options.decision;
  if (result.params.weights.empty()) result.params.weights.assign(nc, 1.0);
  // Without an n_q sweep the window is kept (initial.n_q): the velocities are swept at it, not
  // at sweep_n_q, so the chosen v_min/v_max are those of the window that is kept.
  const int v_sweep_n_q = options.n_q_min == 0 ? result.params.n_q : options.sweep_n_q;
  // The batched scorer knows the paper's unweighted votes only.
  const bool window_one =
      options.weight_search_n_q == 1 && options.decision == DecisionRule::kPaper;
  if (options.decision == DecisionRule::kCalibrated) {
    // Fail now, not after the search, if the problem cannot be scored under this rule or a
    // fixed window of a step lies outside the windows its null sample serves.
    if (!problem.calibration) {
      return Status::InvalidArgument(
          "tuning: the calibrated decision needs the map's null sample (the problem has none)");
    }
    if (options.search_weights) {
      MPR_RETURN_IF_ERROR(CheckCalibratedWindow(problem, options.weight_search_n_q)
                              .WithContext("weight search (--weight-search-n-q)"));
    }
    if (!options.v_min_values.empty()) {
      MPR_RETURN_IF_ERROR(
          CheckCalibratedWindow(problem, v_sweep_n_q).WithContext("v_min sweep (--sweep-n-q)"));
    }
    if (options.n_q_min == 0) {
      MPR_RETURN_IF_ERROR(
          CheckCalibratedWindow(problem, result.params.n_q).WithContext("the fixed n_q"));
    }
    ScoreParams probe = result.params;
    probe.n_q = static_cast<int>(std::max<int64_t>(1, problem.calibration_n_q_min));
    MPR_RETURN_IF_ERROR(ScoreWithCone(problem, probe, tol).status());
  }
  result.threshold = options.initial_threshold;

  // Step 1: weights.
  auto t0 = std::chrono::steady_clock::now();
  if (options.search_weights) {
    std::optional<WindowOneScorer> window_one_scorer;
    if (window_one) window_one_scorer.emplace(problem, tol);
    GeneticOptions go = options.genetic;
    go.threads = options.threads;
    const GeneticFitness fitness = [&](const std::vector<double>& genes) {
      thread_local std::vector<TuneOutcome> outcomes;
      thread_local CurveScratch scratch;
      if (window_one) {
        window_one_scorer->Score(genes, &outcomes);
      } else {
        ScoreParams sp = result.params;
        sp.weights = genes;
        sp.n_q = options.weight_search_n_q;
        double sum = 0.0;
        for (double g : genes) sum += g;
        if (!(sum > 0)) return -std::numeric_limits<double>::infinity();
        auto scored = ScoreWithCone(problem, sp, tol);
        if (!scored.ok()) return -std::numeric_limits<double>::infinity();
        outcomes = std::move(scored).value();
      }
      std::vector<TuneOutcome> storage;
      const std::vector<TuneOutcome>& steady = Steady(outcomes, &storage);
      if (options.fitness != FitnessMetric::kF1AtThreshold) BuildCurve(steady, &scratch);
      return FitnessFromCurve(scratch.curve, steady, outcomes, options.fitness,
                              options.fitness_target, options.fitness_threshold,
                              options.max_false_alarm_rate);
    };
    const int64_t total = static_cast<int64_t>(go.restarts) * go.generations;
    GeneticProgress gp;
    if (progress) {
      gp = [&](int r, int g) {
        return progress("weights", static_cast<int64_t>(r) * go.generations + g + 1, total);
      };
    }
    MPR_ASSIGN_OR_RETURN(result.genetic, RunGenetic(static_cast<int>(nc), fitness, go, gp));
    for (const auto& run : result.genetic.runs) {
      std::vector<double> w = run.best_genes;
      const double mx = *std::max_element(w.begin(), w.end());
      if (mx > 0) {
        for (double& x : w) x /= mx;
      }
      result.run_weights.push_back(std::move(w));
    }
    std::vector<double> combined(nc, 0.0);
    if (options.combine == WeightCombine::kBest) {
      combined = result.run_weights[result.genetic.best_run];
    } else {
      for (const auto& w : result.run_weights) {
        for (size_t c = 0; c < nc; ++c) combined[c] += w[c];
      }
      for (double& x : combined) x /= static_cast<double>(result.run_weights.size());
    }
    double sum = 0.0;
    for (double x : combined) sum += x;
    if (!(sum > 0)) {
      return Status::Internal("tuning: the weight search ended with all weights 0");
    }
    result.params.weights = combined;
  }
  {
    std::vector<TuneOutcome> outcomes;
    if (window_one) {
      ScoreWindowOne(problem, result.params.weights, tol, &outcomes);
    } else {
      ScoreParams sp = result.params;
      sp.n_q = options.weight_search_n_q;
      // Without a search the window may lie outside the ones the problem's null sample serves
      // (checked above when searching): the fitness is then reported at the smallest served.
      if (options.decision == DecisionRule::kCalibrated && !options.search_weights &&
          !CheckCalibratedWindow(problem, sp.n_q).ok()) {
        sp.n_q = static_cast<int>(std::max<int64_t>(1, problem.calibration_n_q_min));
        result.weight_search_n_q = sp.n_q;
      }
      MPR_ASSIGN_OR_RETURN(outcomes, ScoreWithCone(problem, sp, tol));
    }
    result.weights_fitness = Fitness(outcomes, options.fitness, options.fitness_target,
                                     options.fitness_threshold, options.max_false_alarm_rate);
  }
  result.seconds_weights = Seconds(t0);

  // Steps 2 and 3: sweeps, each point through ConeScorer, points in parallel.
  t0 = std::chrono::steady_clock::now();
  auto score_points = [&](std::vector<SweepPoint>* points, const char* stage) -> Status {
    // Progress per point finished, reported on this thread; after a cancel no point starts.
    std::atomic<bool> cancelled{false};
    ParallelForOptions po;
    po.threads = options.threads;
    if (progress) {
      po.progress = [&](size_t done, size_t n) {
        if (!cancelled.load() &&
            !progress(stage, static_cast<int64_t>(done), static_cast<int64_t>(n))) {
          cancelled.store(true);
        }
      };
    }
    MPR_RETURN_IF_ERROR(ParallelFor(points->size(), po, [&](size_t k, int) {
      if (cancelled.load()) return Status::Cancelled("tuning cancelled");
      SweepPoint& p = (*points)[k];
      ScoreParams sp = result.params;
      sp.n_q = p.n_q;
      sp.v_min = p.v_min;
      sp.v_max = p.v_max;
      auto outcomes = ScoreWithCone(problem, sp, tol);
      if (!outcomes.ok()) return outcomes.status();
      std::vector<TuneOutcome> storage;
      const std::vector<TuneOutcome>& steady = Steady(*outcomes, &storage);
      CurveScratch s;
      BuildCurve(steady, &s);
      p.fitness =
          FitnessFromCurve(s.curve, steady, *outcomes, options.fitness, options.fitness_target,
                           options.fitness_threshold, options.max_false_alarm_rate);
      p.max_f1 = 0.0;
      for (const auto& m : s.curve) p.max_f1 = std::max(p.max_f1, m.f1);
      return Status::Ok();
    }));
    if (cancelled.load()) return Status::Cancelled("tuning cancelled");
    return Status::Ok();
  };
  if (!options.v_min_values.empty()) {
    for (double v : options.v_min_values) {
      SweepPoint p;
      p.v_min = v;
      p.v_max = 1.0 / v;
      p.n_q = v_sweep_n_q;
      result.v_sweep.push_back(p);
    }
    MPR_RETURN_IF_ERROR(score_points(&result.v_sweep, "v_min sweep"));
    // Best fitness; on a tie the v_min nearest the paper's 0.4 (then the smaller).
    const SweepPoint* best = &result.v_sweep[0];
    for (const auto& p : result.v_sweep) {
      if (p.fitness > best->fitness ||
          (p.fitness == best->fitness &&
           (std::abs(p.v_min - 0.4) < std::abs(best->v_min - 0.4) ||
            (std::abs(p.v_min - 0.4) == std::abs(best->v_min - 0.4) && p.v_min < best->v_min)))) {
        best = &p;
      }
    }
    result.params.v_min = best->v_min;
    result.params.v_max = best->v_max;
    result.params.n_q = v_sweep_n_q;
  }
  if (options.n_q_min != 0) {
    // Under the calibrated decision only the windows the problem's null sample serves
    // (CheckCalibratedWindow).
    int n_q_min = options.n_q_min, n_q_max = options.n_q_max;
    if (options.decision == DecisionRule::kCalibrated) {
      const auto [lo, hi] = ServedWindows(problem);
      n_q_min = static_cast<int>(std::max<int64_t>(n_q_min, lo));
      n_q_max = static_cast<int>(std::min<int64_t>(n_q_max, hi));
      if (n_q_max < n_q_min) {
        return Status::InvalidArgument("tuning: n_q sweep " + std::to_string(options.n_q_min) +
                                       ".." + std::to_string(options.n_q_max) +
                                       ": the null sample these matches were weighed "
                                       "against serves n_q " +
                                       std::to_string(lo) + ".." + std::to_string(hi) + " only (" +
                                       problem.calibration_id + ")");
      }
      if (n_q_max < options.n_q_max) {  // The last point swept.
        result.n_q_sweep_capped =
            n_q_min + (n_q_max - n_q_min) / options.n_q_step * options.n_q_step;
      }
    }
    // A window longer than every training walk has no steady state to be judged on.
    size_t longest = 0;
    for (const auto& q : problem.queries) longest = std::max(longest, q.best.size());
    if (static_cast<size_t>(n_q_min) > longest) {
      return Status::InvalidArgument("tuning: n_q sweep from " + std::to_string(n_q_min) +
                                     ": the longest training walk has " + std::to_string(longest) +
                                     " queries");
    }
    n_q_max = static_cast<int>(std::min<size_t>(static_cast<size_t>(n_q_max), longest));
    for (int n = n_q_min; n <= n_q_max; n += options.n_q_step) {
      SweepPoint p;
      p.v_min = result.params.v_min;
      p.v_max = result.params.v_max;
      p.n_q = n;
      result.n_q_sweep.push_back(p);
    }
    MPR_RETURN_IF_ERROR(score_points(&result.n_q_sweep, "n_q sweep"));
    // Best fitness; on a tie the smaller n_q (less computation, as the paper argues).
    const SweepPoint* best = &result.n_q_sweep[0];
    for (const auto& p : result.n_q_sweep) {
      if (p.fitness > best->fitness) best = &p;
    }
    result.params.n_q = best->n_q;
  }

  // Step 3: threshold.
  MPR_ASSIGN_OR_RETURN(std::vector<TuneOutcome> outcomes,
                       ScoreWithCone(problem, result.params, tol));
  result.pr_curve = PrecisionRecallCurve(outcomes);
  result.average_precision = AveragePrecision(result.pr_curve);
  if (options.choose_threshold) {
    // Chosen on the steady state (SteadyStateOutcomes), reported on every query.
    const std::vector<ThresholdMetrics> steady_curve =
        PrecisionRecallCurve(SteadyStateOutcomes(outcomes));
    const ThresholdMetrics* best = nullptr;
    for (const auto& p : steady_curve) {
      if (!(p.threshold < 1.0)) continue;  // The matcher's t must be < 1.
      if (p.tp + p.fp == 0) continue;      // Reports nothing past the walks' starts.
      if (options.threshold_objective == ThresholdObjective::kMaxF1) {
        if (best == nullptr || p.f1 > best->f1) best = &p;
      } else if (options.threshold_objective == ThresholdObjective::kRecallAtPrecision) {
        if (p.precision >= options.required_precision &&
            (best == nullptr || p.recall > best->recall ||
             (p.recall == best->recall && p.precision > best->precision))) {
          best = &p;
        }
      } else if (p.precision >= options.required_precision && std::isfinite(p.inmap_recall) &&
                 WithinFalseAlarms(p, options.max_false_alarm_rate)) {
        // Points come in decreasing threshold: on a full tie the first (safer) one stays.
        if (best == nullptr || p.inmap_recall > best->inmap_recall ||
            (p.inmap_recall == best->inmap_recall && p.precision > best->precision)) {
          best = &p;
        }
      }
    }
    const bool no_recall =
        best != nullptr &&
        ((options.threshold_objective == ThresholdObjective::kRecallAtPrecision &&
          best->recall == 0) ||
         (options.threshold_objective == ThresholdObjective::kInmapRecallAtPrecision &&
          !(best->inmap_recall > 0)));
    // Only the "report nothing" point: no full window has a score any threshold passes.
    if (steady_curve.size() < 2 || !(steady_curve[0].threshold > 0)) {
      return Status::InvalidArgument(
          "tuning: at n_q = " + std::to_string(result.params.n_q) +
          " no full window of the training walks is reported at any threshold (only a walk's "
          "first n_q - 1 queries could be): tune a shorter n_q");
    }
    if (best == nullptr || no_recall) {
      const bool inmap = options.threshold_objective == ThresholdObjective::kInmapRecallAtPrecision;
      return Status::InvalidArgument(
          "tuning: no threshold reaches precision " + Num(options.required_precision) +
          (inmap ? " and false-alarm rate <= " + Num(options.max_false_alarm_rate) : "") +
          " with a recall > 0 on the training queries past each walk's first n_q - 1 "
          "(lower required_precision, maptune "
          "--min-precision or --required-precision" +
          (inmap ? "; or raise max_false_alarm_rate, --max-false-alarm-rate)" : ")"));
    }
    result.threshold = best->threshold;
    result.chosen = EvaluateAtThreshold(outcomes, result.threshold);
    result.chosen_steady_state = *best;
  } else {
    result.chosen = EvaluateAtThreshold(outcomes, result.threshold);
  }
  result.seconds_sweeps = Seconds(t0);
  return result;
}

// ---------------------------------------------------------------------------------------------

Result<EvaluationSummary> EvaluateParams(const TuningProblem& problem, const ScoreParams& params,
                                         double threshold, int tolerance_frames,
                                         const std::string& label) {
  MPR_RETURN_IF_ERROR(problem.Validate());
  if (params.weights.size() != problem.channels.size()) {
    return Status::InvalidArgument("evaluation '" + label +
                                   "': " + std::to_string(params.weights.size()) + " weights for " +
                                   std::to_string(problem.channels.size()) + " channels");
  }
  MPR_ASSIGN_OR_RETURN(std::vector<TuneOutcome> outcomes,
                       ScoreWithCone(problem, params, tolerance_frames));
  EvaluationSummary s;
  s.label = label;
  s.params = params;
  s.channels = problem.channels;
  s.threshold = threshold;
  s.num_queries = static_cast<int64_t>(outcomes.size());
  s.at_threshold = EvaluateAtThreshold(outcomes, threshold);
  const auto curve = PrecisionRecallCurve(outcomes);
  for (const auto& p : curve) {
    s.max_f1 = std::max(s.max_f1, p.f1);
    if (p.precision >= 1.0)
      s.recall_at_full_precision = std::max(s.recall_at_full_precision, p.recall);
  }
  s.average_precision = AveragePrecision(curve);
  return s;
}

ScoreParams ScoreParamsFromMatcher(const map::MatcherParams& params,
                                   const std::vector<std::string>& channels) {
  ScoreParams s;
  for (const auto& c : channels) {
    auto it = params.weights.find(c);
    const double paper = PaperWeight(c);
    s.weights.push_back(it != params.weights.end() ? it->second : (paper > 0 ? paper : 1.0));
  }
  s.n_q = params.n_q;
  s.v_min = params.v_min;
  s.v_max = params.v_max;
  return s;
}

map::MatcherParams PaperDefaults(const std::vector<std::string>& channels) {
  map::MatcherParams p;  // n_q 10, v 0.4 / 2.5, t 0.16, g 15 m.
  for (const auto& c : channels) {
    const double paper = PaperWeight(c);
    p.weights[c] = paper > 0 ? paper : 1.0;
  }
  return p;
}

// ---------------------------------------------------------------------------------------------

nlohmann::json ThresholdMetricsToJson(const ThresholdMetrics& m) {
  nlohmann::json j = {
      {"threshold", m.threshold}, {"tp", m.tp},         {"fp", m.fp}, {"fn", m.fn}, {"tn", m.tn},
      {"precision", m.precision}, {"recall", m.recall}, {"f1", m.f1}};
  auto num_or_null = [](double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  };
  j["mean_localization_error_frames"] = num_or_null(m.mean_localization_error_frames);
  j["false_alarms"] = m.false_alarms;
  j["false_alarm_rate"] = num_or_null(m.false_alarm_rate);
  j["inmap_precision"] = num_or_null(m.inmap_precision);
  j["inmap_recall"] = num_or_null(m.inmap_recall);
  return j;
}

nlohmann::json TuneResultToJson(const TuneResult& r) {
  nlohmann::json j;
  nlohmann::json weights = nlohmann::json::object();
  for (size_t c = 0; c < r.channels.size(); ++c) weights[r.channels[c]] = r.params.weights[c];
  j["params"] = {{"weights", weights},
                 {"n_q", r.params.n_q},
                 {"v_min", r.params.v_min},
                 {"v_max", r.params.v_max},
                 {"decision", DecisionRuleName(r.params.decision)},
                 {"threshold", r.threshold}};
  j["channels"] = r.channels;
  j["fitness_metric"] = r.fitness_metric;
  nlohmann::json runs = nlohmann::json::array();
  for (size_t k = 0; k < r.genetic.runs.size(); ++k) {
    runs.push_back({{"best_fitness", r.genetic.runs[k].best_fitness},
                    {"weights", r.run_weights[k]},
                    {"best_per_generation", r.genetic.runs[k].best_per_generation},
                    {"mean_per_generation", r.genetic.runs[k].mean_per_generation}});
  }
  j["weight_search"] = {{"runs", runs},
                        {"evaluations", r.genetic.evaluations},
                        {"best_run", r.genetic.best_run},
                        {"n_q", r.weight_search_n_q},
                        {"combined_fitness", r.weights_fitness},
                        {"seconds", r.seconds_weights}};
  auto sweep = [](const std::vector<SweepPoint>& pts) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& p : pts) {
      a.push_back({{"v_min", p.v_min},
                   {"v_max", p.v_max},
                   {"n_q", p.n_q},
                   {"fitness", p.fitness},
                   {"max_f1", p.max_f1}});
    }
    return a;
  };
  j["v_min_sweep"] = sweep(r.v_sweep);
  j["n_q_sweep"] = sweep(r.n_q_sweep);
  if (r.n_q_sweep_capped > 0) j["n_q_sweep_capped"] = r.n_q_sweep_capped;
  nlohmann::json curve = nlohmann::json::array();
  for (const auto& p : r.pr_curve) curve.push_back(ThresholdMetricsToJson(p));
  j["pr_curve"] = curve;
  j["chosen"] = ThresholdMetricsToJson(r.chosen);
  j["chosen_steady_state"] = ThresholdMetricsToJson(r.chosen_steady_state);
  j["average_precision"] = r.average_precision;
  j["seconds_sweeps"] = r.seconds_sweeps;
  return j;
}

nlohmann::json EvaluationToJson(const EvaluationSummary& s) {
  nlohmann::json weights = nlohmann::json::object();  // By channel name, as in "params".
  for (size_t c = 0; c < s.channels.size() && c < s.params.weights.size(); ++c) {
    weights[s.channels[c]] = s.params.weights[c];
  }
  return {{"label", s.label},
          {"weights", weights},
          {"n_q", s.params.n_q},
          {"v_min", s.params.v_min},
          {"v_max", s.params.v_max},
          {"decision", DecisionRuleName(s.params.decision)},
          {"threshold", s.threshold},
          {"at_threshold", ThresholdMetricsToJson(s.at_threshold)},
          {"max_f1", s.max_f1},
          {"average_precision", s.average_precision},
          {"recall_at_full_precision", s.recall_at_full_precision},
          {"num_queries", s.num_queries}};
}

}  // namespace mpr::match
