#include "mpr/match/tune/tune_job.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <utility>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/tune/params_file.h"

namespace mpr::match {
namespace {

// Saved matches (read from `path`) scored with `current`'s null sample, which is not saved with
// them (it belongs to the map). Their vote weights were weighed against one null sample:
// scoring them against another would not be the matcher's decision, so that is refused. The
// same-place rows of their votes are derived from `view`, the map they were recorded on.
Status AdoptNullSample(const MapView& view, const TuningProblem& current, const std::string& path,
                       TuningProblem* loaded) {
  bool weights = false;
  for (const auto& q : loaded->queries) weights = weights || !q.vote_weight.empty();
  if (weights && !current.calibration_id.empty() &&
      loaded->calibration_id != current.calibration_id) {
    return Status::Mismatch(path +
                            ": the saved vote weights were weighed against the null "
                            "sample '" +
                            loaded->calibration_id + "', this run's is '" + current.calibration_id +
                            "' (another n_q or calibration option; record the matches again)");
  }
  // Under the calibrated decision the stationary flags decide which queries enter the window,
  // as the matcher's fraction would: flags recorded with another fraction are another walk.
  bool flags = false;
  for (const auto& q : loaded->queries) flags = flags || !q.stationary.empty();
  if (flags && current.calibration != nullptr &&
      loaded->stationary_fraction != current.stationary_fraction) {
    return Status::Mismatch(path +
                            ": the saved stationary flags were recorded with "
                            "stationary_fraction " +
                            map::Num(loaded->stationary_fraction) + ", this run's is " +
                            map::Num(current.stationary_fraction) +
                            " (pass the same --stationary-fraction or record the matches again)");
  }
  loaded->calibration = current.calibration;
  loaded->calibration_n_q_min = current.calibration_n_q_min;
  loaded->calibration_n_q_max = current.calibration_n_q_max;
  loaded->calibration_id = current.calibration_id;
  AttachSamePlace(view, loaded);
  return Status::Ok();
}

// Best matches of each walk against `view`, with its ground truth.
Status AddWalks(const std::shared_ptr<const MapView>& view, const std::vector<QuerySpec>& walks,
                const MatcherOptions& matcher, int threads, bool check_images,
                const TuneProgress& progress, TuningProblem* problem) {
  map::LoadOptions load;
  load.check_images = check_images;
  for (const auto& w : walks) {
    MPR_ASSIGN_OR_RETURN(map::Traversal t, map::LoadTraversal(w.traversal, load));
    MPR_ASSIGN_OR_RETURN(map::GroundTruth gt,
                         map::ReadGroundTruth(w.ground_truth, t.frames.size(),
                                              static_cast<size_t>(view->num_frames())));
    TuneProgress p;
    if (progress) {
      p = [&](const std::string& stage, int64_t done, int64_t total) {
        return progress(stage + " " + w.traversal, done, total);
      };
    }
    MPR_ASSIGN_OR_RETURN(QueryMatches q, ComputeQueryMatches(view, t, matcher, threads, p));
    q.name = w.traversal;
    q.ground_truth = std::move(gt);
    problem->queries.push_back(std::move(q));
  }
  AttachSamePlace(*view, problem);
  return Status::Ok();
}

// On held-apart walks, tuned parameters that report more off-route queries than the stored
// ones and more than the limit, or (in-map objective) give a lower in-map precision than the
// stored ones and below the target, are less safe: the map would tell walkers off the route a
// confident wrong place more often than it does now. Returns why, or "" (also without both
// rows). maptune warns with it and RunTuneJob refuses --write on it.
std::string LessSafeOnHeldApartWalks(const nlohmann::json& rows, const TuneOptions& tune) {
  const nlohmann::json* stored = nullptr;
  const nlohmann::json* tuned = nullptr;
  for (const auto& r : rows) {
    if (r["label"] == "map stored") stored = &r["at_threshold"];
    if (r["label"] == "tuned") tuned = &r["at_threshold"];
  }
  if (stored == nullptr || tuned == nullptr) return "";
  auto num = [](const nlohmann::json& m, const char* k) {
    return m.contains(k) && m[k].is_number() ? m[k].get<double>() : map::kNaN;
  };
  const double s_fa = num(*stored, "false_alarm_rate"), t_fa = num(*tuned, "false_alarm_rate");
  // Stored parameters that report no in-map place make no wrong report: precision 1.
  const double s_p_raw = num(*stored, "inmap_precision");
  const double s_p = std::isnan(s_p_raw) ? 1.0 : s_p_raw;
  const double t_p = num(*tuned, "inmap_precision");
  std::string what;
  if (t_fa > s_fa && t_fa > tune.max_false_alarm_rate) {
    what = "parameters report " + map::FixedNum(t_fa, 3) + " of the off-route queries against " +
           map::FixedNum(s_fa, 3) + " with the map's stored ones (limit " +
           map::Num(tune.max_false_alarm_rate) + ")";
  } else if (tune.threshold_objective == ThresholdObjective::kInmapRecallAtPrecision && t_p < s_p &&
             t_p < tune.required_precision) {
    what = "parameters' in-map precision is " + map::FixedNum(t_p, 3) + " against " +
           map::FixedNum(s_p, 3) + " with the map's stored ones (target " +
           map::Num(tune.required_precision) + ")";
  } else {
    return "";
  }
  return "on the held-apart walks the tuned " + what;
}

// Saved matches belong to the map whose frame ids they were recorded on (an old file without
// a fingerprint is taken on its frame count and segments, as before).
bool SameMap(const std::string& saved, const std::string& current) {
  return saved.empty() || current.empty() || saved == current;
}

nlohmann::json WalksJson(const TuningProblem& p) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& q : p.queries) {
    int64_t in_map = 0;
    for (size_t i = 0; i < q.best.size(); ++i) in_map += q.ground_truth.InMap(i) ? 1 : 0;
    a.push_back({{"traversal", q.name}, {"queries", q.best.size()}, {"queries_in_map", in_map}});
  }
  return a;
}

nlohmann::json ParamsJson(const map::MatcherParams& p) {
  nlohmann::json j = {{"weights", p.weights},     {"n_q", p.n_q},
                      {"v_min", p.v_min},         {"v_max", p.v_max},
                      {"threshold", p.threshold}, {"gnss_radius_m", p.gnss_radius_m}};
  if (p.confidence_threshold) j["confidence_threshold"] = *p.confidence_threshold;
  // The calibrated decision's revision the threshold was chosen under (the map's
  // matcher/decision_revision; a parameter file's provenance).
  if (p.confidence_threshold && p.decision_revision) {
    j["decision_revision"] = *p.decision_revision;
  }
  return j;
}

// The threshold `params` give the decision `rule` (the matcher's resolution of an unset
// confidence threshold included).
double ThresholdOf(const map::MatcherParams& params, DecisionRule rule) {
  return rule == DecisionRule::kCalibrated
             ? params.confidence_threshold.value_or(kDefaultConfidenceThreshold)
             : params.threshold;
}

}  // namespace

Status TuneJobOptions::Validate() const {
  if (map_path.empty()) return Status::InvalidArgument("map: no map file given");
  const bool tuning = evaluate_params.empty();
  if (tuning && training.empty() && load_matches.empty()) {
    return Status::InvalidArgument("query: at least one training traversal (or --load-matches)");
  }
  if (!tuning && !evaluation.empty() && !load_matches.empty()) {
    return Status::InvalidArgument(
        "load_matches: with evaluate_params, either saved matches or --evaluate-on walks");
  }
  if (!training.empty() && !load_matches.empty()) {
    return Status::InvalidArgument("load_matches: cannot be combined with training traversals");
  }
  for (size_t k = 0; k < training.size(); ++k) {
    if (training[k].traversal.empty() || training[k].ground_truth.empty()) {
      return Status::InvalidArgument("query[" + std::to_string(k) +
                                     "]: each query needs a traversal and a ground truth");
    }
  }
  for (size_t k = 0; k < evaluation.size(); ++k) {
    if (evaluation[k].traversal.empty() || evaluation[k].ground_truth.empty()) {
      return Status::InvalidArgument(
          "evaluate_on[" + std::to_string(k) +
          "]: each evaluation walk needs a traversal and a ground truth");
    }
  }
  if (write_map && !params_out.empty()) {
    return Status::InvalidArgument("write_map: choose either writing the map or params_out");
  }
  if (!tuning && evaluation.empty() && load_matches.empty()) {
    return Status::InvalidArgument(
        "evaluate_params: needs evaluation walks (--evaluate-on) or saved matches "
        "(--load-matches)");
  }
  if (!tuning && (write_map || !params_out.empty())) {
    return Status::InvalidArgument("evaluate_params: nothing is tuned, so nothing can be written");
  }
  return tune.Validate();
}

namespace {

// Warnings a surveyor must not miss in the table:
// - on held-apart walks, tuned parameters that do worse than the map's stored ones by the
//   objective tuned for (in-map recall, or F1), or that are less safe than them (the library's
//   judgement, evaluation.tuned_less_safe, on which --write is refused): fitted to too few or
//   too unlike training walks;
// - a calibrated threshold below the confidence's own guarantee (1 - the false-alarm limit)
//   that rests on too few off-route training queries to show the limit: with none of k
//   off-route queries reported, the rate is shown <= a (95% one-sided) only for
//   k >= ln(0.05) / ln(1 - a), 149 queries for a = 0.02.
std::vector<std::string> TuningWarnings(const nlohmann::json& summary) {
  std::vector<std::string> out;
  const double max_fa = summary.value("max_false_alarm_rate", 0.02);
  const bool inmap = summary.contains("result") &&
                     summary["result"]["fitness_metric"] == "inmap-recall-at-precision";
  int64_t off = 0;  // off-route training queries
  if (summary.contains("training")) {
    for (const auto& w : summary["training"]) {
      off += w.value("queries", int64_t{0}) - w.value("queries_in_map", int64_t{0});
    }
  }
  if (inmap && summary.contains("training") && off == 0) {
    out.push_back("the training walks hold no off-route query, so the false-alarm limit (" +
                  map::Num(max_fa) +
                  ") was not checked: walk off the route in a training walk, or check the "
                  "result on a held-apart walk that does (--evaluate-on)");
  }
  if (summary.contains("result") && summary["decision"] == "calibrated") {
    const double t = summary["params"].value("confidence_threshold", 1.0);
    // Off-route queries it takes, none reported, to show the limit at 95% confidence; a limit of
    // 0 no finite number shows.
    const double needed = max_fa <= 0  ? std::numeric_limits<double>::infinity()
                          : max_fa < 1 ? std::log(0.05) / std::log(1 - max_fa)
                                       : 0;
    if (t < 1 - max_fa && static_cast<double>(off) < needed) {
      out.push_back(
          "the tuned confidence threshold " + map::FixedNum(t, 4) + " is below " +
          map::FixedNum(1 - max_fa, 4) +
          ", under which the calibration no longer keeps an off-route walk's false alarms "
          "<= " +
          map::Num(max_fa) +
          " (a window off the route that continues no track passes with "
          "probability up to " +
          map::FixedNum(1 - t, 2) + "), and the training walks' " + std::to_string(off) +
          " off-route queries cannot show that limit (" +
          (std::isfinite(needed)
               ? "it takes " + std::to_string(static_cast<int64_t>(std::ceil(needed))) +
                     " with none reported"
               : std::string("no number of them shows a rate of 0")) +
          "); check it on held-apart walks with off-route queries (--evaluate-on) before "
          "--write");
    }
  }
  if (!summary.contains("evaluation") || !summary.contains("result")) return out;
  const nlohmann::json& ev = summary["evaluation"];
  if (ev.contains("tuned_less_safe") && ev["tuned_less_safe"].is_string()) {
    out.push_back(ev["tuned_less_safe"].get<std::string>() +
                  "; keep the stored parameters (without --write, or mapmatch without "
                  "--params)");
  }
  const nlohmann::json* stored = nullptr;
  const nlohmann::json* tuned = nullptr;
  for (const auto& r : ev["results"]) {
    if (r["label"] == "map stored") stored = &r["at_threshold"];
    if (r["label"] == "tuned") tuned = &r["at_threshold"];
  }
  if (stored == nullptr || tuned == nullptr) return out;
  const char* key = inmap ? "inmap_recall" : "f1";
  if ((*stored)[key].is_number() && (*tuned)[key].is_number() &&
      (*tuned)[key].get<double>() < (*stored)[key].get<double>()) {
    out.push_back(std::string("on the held-apart walks the tuned parameters do worse than the "
                              "map's stored ones (") +
                  (inmap ? "in-map recall " : "F1 ") +
                  map::FixedNum((*tuned)[key].get<double>(), 3) + " against " +
                  map::FixedNum((*stored)[key].get<double>(), 3) +
                  "): the training walks may be too few or unlike these; keep the stored "
                  "parameters (without --write, or mapmatch without --params)");
  }
  return out;
}

}  // namespace

Result<nlohmann::json> RunTuneJob(const TuneJobOptions& options, const TuneProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (options.write_map) {
    // Fail before hours of work if the map cannot be written back.
    std::error_code ec;
    const auto perms = std::filesystem::status(options.map_path, ec).permissions();
    if (!ec && (perms & std::filesystem::perms::owner_write) == std::filesystem::perms::none) {
      return Status::IoError(options.map_path + ": the map is not writable (--write)");
    }
  }
  if (!options.report_dir.empty()) {  // made now: a folder that cannot be made fails first
    std::error_code ec;
    std::filesystem::create_directories(options.report_dir, ec);
    if (ec || !std::filesystem::is_directory(options.report_dir)) {
      return Status::IoError(options.report_dir + ": the report folder cannot be made" +
                             (ec ? ": " + ec.message() : ""));
    }
  }
  const int threads = options.tune.threads;
  const DecisionRule decision = options.tune.decision;
  // Best matches are recorded under the rule being tuned (vote weights for the calibrated one).
  MatcherOptions matcher = options.matcher;
  matcher.decision = decision;
  MapViewOptions vo;
  vo.channels = options.matcher.channels;
  MPR_ASSIGN_OR_RETURN(std::shared_ptr<const MapView> view, MapView::Open(options.map_path, vo));
  MPR_ASSIGN_OR_RETURN(TuningProblem problem, MakeTuningProblem(*view, matcher));

  nlohmann::json summary;
  summary["map"] = {{"path", options.map_path},
                    {"frames", view->num_frames()},
                    {"segments", view->segments().size()},
                    {"channels", problem.channels},
                    {"stored_params", ParamsJson(view->stored_params())}};
  summary["decision"] = DecisionRuleName(decision);
  if (decision == DecisionRule::kCalibrated) {
    summary["stationary_fraction"] = problem.stationary_fraction;  // Not a stored parameter.
  }
  // The off-route limit of the in-map objectives, so a summary says what it was tuned under.
  summary["max_false_alarm_rate"] = options.tune.max_false_alarm_rate;
  summary["outputs"] = nlohmann::json::object();

  map::MatcherParams final_params;
  std::string tuned_label = "tuned";
  std::optional<TuneResult> tuned;  // set when tuning (its outputs are written at the end)
  nlohmann::json provenance;
  if (options.evaluate_params.empty()) {
    if (!options.load_matches.empty()) {
      MPR_ASSIGN_OR_RETURN(TuningProblem loaded, ReadTuningProblem(options.load_matches));
      if (loaded.channels != problem.channels || loaded.num_frames != problem.num_frames ||
          loaded.segment_starts != problem.segment_starts ||
          !SameMap(loaded.map_fingerprint, problem.map_fingerprint)) {
        return Status::Mismatch(options.load_matches +
                                ": the saved matches were computed on another map or channel "
                                "set than " +
                                options.map_path);
      }
      // The gate is in the saved best matches: a radius given with this run cannot change it.
      if (options.matcher.gnss_radius_m && loaded.gnss_radius_m != problem.gnss_radius_m) {
        return Status::Mismatch(options.load_matches + ": the saved matches were recorded with a " +
                                map::Num(loaded.gnss_radius_m) +
                                " m GNSS gate, this run asks for " +
                                map::Num(problem.gnss_radius_m) +
                                " m; record the walks again (--query) to tune at that radius");
      }
      MPR_RETURN_IF_ERROR(AdoptNullSample(*view, problem, options.load_matches, &loaded));
      if (loaded.map_fingerprint.empty()) loaded.map_fingerprint = problem.map_fingerprint;
      problem = std::move(loaded);
    } else {
      MPR_RETURN_IF_ERROR(AddWalks(view, options.training, matcher, threads, options.check_images,
                                   progress, &problem));
    }
    summary["training"] = WalksJson(problem);
    int64_t in_map = 0;
    for (const auto& w : summary["training"]) in_map += w["queries_in_map"].get<int64_t>();
    if (in_map == 0) {
      return Status::InvalidArgument(
          "tuning: the training walks hold no in-map query (their ground truth puts every "
          "query off the map): there is no place to learn to report; add walks along the "
          "mapped route");
    }
    if (!options.save_matches.empty()) {
      MPR_RETURN_IF_ERROR(WriteTuningProblem(problem, options.save_matches));
      summary["outputs"]["matches"] = options.save_matches;
    }
    TuneOptions to = options.tune;
    if (to.initial.weights.empty()) {
      to.initial = ScoreParamsFromMatcher(view->stored_params(), problem.channels);
      to.initial_threshold = ThresholdOf(view->stored_params(), decision);
    }
    MPR_ASSIGN_OR_RETURN(TuneResult result, Tune(problem, to, progress));
    final_params = result.ToMatcherParams(problem.gnss_radius_m, view->stored_params());
    summary["result"] = TuneResultToJson(result);
    summary["params"] = ParamsJson(final_params);
    provenance = {{"tool", "maptune"},
                  {"created_utc", map::UtcNowIso8601()},
                  {"map", options.map_path},
                  {"training", summary["training"]},
                  {"seed", options.tune.genetic.seed},
                  {"decision", DecisionRuleName(decision)},
                  {"max_false_alarm_rate", options.tune.max_false_alarm_rate},
                  {"fitness", result.fitness_metric},
                  {"train_f1", result.chosen.f1}};
    // Not a stored parameter: a matcher run with another fraction decides other queries.
    if (decision == DecisionRule::kCalibrated) {
      provenance["stationary_fraction"] = problem.stationary_fraction;
      provenance["decision_revision"] = kCalibratedDecisionRevision;
    } else if (final_params.confidence_threshold && final_params.decision_revision) {
      // The map's calibrated threshold, carried into the file: the revision it was chosen under.
      provenance["decision_revision"] = *final_params.decision_revision;
    }
    tuned = std::move(result);
  } else {
    MPR_ASSIGN_OR_RETURN(MatcherParamsFile file, ReadMatcherParamsFile(options.evaluate_params));
    MPR_ASSIGN_OR_RETURN(std::vector<map::ChannelExtent> extents,
                         map::ReadChannelExtents(options.map_path));
    std::vector<std::string> stored;
    for (const map::ChannelExtent& e : extents) stored.push_back(e.name);
    MPR_RETURN_IF_ERROR(
        CheckParamsFileChannels(file, stored, options.evaluate_params, options.map_path));
    MatcherOptions mo = options.matcher;
    mo.channels = problem.channels;
    ApplyMatcherParamsFile(file, &mo);
    MPR_ASSIGN_OR_RETURN(MatcherOptions resolved, mo.Resolve(*view));
    final_params.weights = resolved.weights;
    final_params.n_q = *resolved.n_q;
    final_params.v_min = *resolved.v_min;
    final_params.v_max = *resolved.v_max;
    final_params.threshold = *resolved.threshold;
    final_params.gnss_radius_m = *resolved.gnss_radius_m;
    final_params.confidence_threshold = resolved.confidence_threshold;
    // The revision of the threshold used: the file's own (its provenance), or the map's; none
    // for one given with the run.
    if (!options.matcher.confidence_threshold) {
      final_params.decision_revision = file.confidence_threshold
                                           ? ProvenanceDecisionRevision(file)
                                           : view->stored_params().decision_revision;
    }
    summary["params"] = ParamsJson(final_params);
    tuned_label = "params file";
  }

  // Evaluation walks, or (a parameter file evaluated without tuning) the saved matches.
  const bool saved_walks = !options.evaluate_params.empty() && !options.load_matches.empty() &&
                           options.evaluation.empty();
  if (!options.evaluation.empty() || saved_walks) {
    std::shared_ptr<const MapView> eval_view = view;
    if (!options.evaluation_map.empty()) {
      MapViewOptions evo;
      evo.channels = problem.channels;
      MPR_ASSIGN_OR_RETURN(eval_view, MapView::Open(options.evaluation_map, evo));
    }
    MatcherOptions mo = matcher;
    mo.channels = problem.channels;
    MPR_ASSIGN_OR_RETURN(TuningProblem test, MakeTuningProblem(*eval_view, mo));
    if (saved_walks) {
      MPR_ASSIGN_OR_RETURN(TuningProblem loaded, ReadTuningProblem(options.load_matches));
      if (loaded.channels != test.channels || loaded.num_frames != test.num_frames ||
          loaded.segment_starts != test.segment_starts ||
          !SameMap(loaded.map_fingerprint, test.map_fingerprint)) {
        return Status::Mismatch(options.load_matches +
                                ": the saved matches were computed on another map or channel "
                                "set than the evaluation map");
      }
      MPR_RETURN_IF_ERROR(AdoptNullSample(*eval_view, test, options.load_matches, &loaded));
      test = std::move(loaded);
    } else {
      MPR_RETURN_IF_ERROR(AddWalks(eval_view, options.evaluation, mo, threads, options.check_images,
                                   progress, &test));
    }
    const int tol = options.evaluation_tolerance_frames >= 0 ? options.evaluation_tolerance_frames
                                                             : options.tune.tolerance_frames;
    nlohmann::json rows = nlohmann::json::array();
    const map::MatcherParams paper = PaperDefaults(test.channels);
    // The paper's defaults under the paper's rule; the stored and the tuned parameters under
    // the rule being tuned (the matcher's default is the calibrated one).
    struct Set {
      std::string label;
      map::MatcherParams params;
      DecisionRule rule;
    };
    const std::vector<Set> sets = {{"paper defaults", paper, DecisionRule::kPaper},
                                   {"map stored", eval_view->stored_params(), decision},
                                   {tuned_label, final_params, decision}};
    // A calibrated set whose window the walks' null sample does not serve (a parameter file
    // with a long n_q) is weighed by the matcher against another sample, with other vote
    // weights; a set with a gate radius of its own (the map's stored parameters, a parameter
    // file) gates its queries with that radius, as mapmatch with those parameters does: its
    // walks are recorded again with that window and radius (not possible from saved ones; the
    // row then says the radius it was scored at). The paper's defaults are scored at the run's
    // radius: the gate is the deployment's, not the paper's.
    std::map<std::pair<int, double>, TuningProblem> rerecorded;
    for (const auto& [label, params, rule] : sets) {
      ScoreParams sp = ScoreParamsFromMatcher(params, test.channels);
      sp.decision = rule;
      const TuningProblem* scored = &test;
      const bool other_window =
          rule == DecisionRule::kCalibrated && !CheckCalibratedWindow(test, sp.n_q).ok();
      const bool other_radius =
          mo.gnss_gating && label != "paper defaults" && params.gnss_radius_m != test.gnss_radius_m;
      if (!saved_walks && (other_window || other_radius)) {
        const std::pair<int, double> key(other_window ? sp.n_q : 0,
                                         other_radius ? params.gnss_radius_m : 0.0);
        auto it = rerecorded.find(key);
        if (it == rerecorded.end()) {
          MatcherOptions own = mo;
          if (other_window) own.n_q = sp.n_q;
          if (other_radius) own.gnss_radius_m = params.gnss_radius_m;
          MPR_ASSIGN_OR_RETURN(TuningProblem p, MakeTuningProblem(*eval_view, own));
          MPR_RETURN_IF_ERROR(AddWalks(eval_view, options.evaluation, own, threads,
                                       options.check_images, progress, &p));
          it = rerecorded.emplace(key, std::move(p)).first;
        }
        scored = &it->second;
      }
      MPR_ASSIGN_OR_RETURN(EvaluationSummary s,
                           EvaluateParams(*scored, sp, ThresholdOf(params, rule), tol, label));
      nlohmann::json row = EvaluationToJson(s);
      row["channels"] = test.channels;
      // The gate the row's queries had (a saved walk keeps the one it was recorded with).
      row["gnss_radius_m"] = mo.gnss_gating ? nlohmann::json(scored->gnss_radius_m) : nullptr;
      if (rule == DecisionRule::kCalibrated) row["null_sample"] = scored->calibration_id;
      rows.push_back(row);
    }
    summary["evaluation"] = {
        {"map", options.evaluation_map.empty() ? options.map_path : options.evaluation_map},
        {"walks", WalksJson(test)},
        {"tolerance_frames", tol},
        {"results", rows}};
  }
  // Written once the held-apart walks are evaluated too (a failure there, a bad list or a
  // Ctrl-C, leaves every output and the map as they were): the files first, the map last (a
  // failure writing a file leaves the map as it was), and the map not at all if the held-apart
  // walks show the tuned parameters less safe than the stored ones.
  std::string refused;
  if (tuned) {
    if (summary.contains("evaluation")) {
      const std::string why =
          LessSafeOnHeldApartWalks(summary["evaluation"]["results"], options.tune);
      summary["evaluation"]["tuned_less_safe"] =
          why.empty() ? nlohmann::json() : nlohmann::json(why);
      if (options.write_map && !why.empty()) {
        refused = "--write refused, the map is unchanged: " + why +
                  "; the tuned parameters are in the --report summary, if given";
        summary["write_refused"] = refused;
      }
    }
    if (!options.params_out.empty()) {
      MPR_RETURN_IF_ERROR(WriteMatcherParamsFile(
          ParamsFileFromMatcherParams(final_params, provenance), options.params_out));
      summary["outputs"]["params"] = options.params_out;
    }
    if (!options.report_dir.empty()) {
      MPR_ASSIGN_OR_RETURN(std::vector<std::string> plots,
                           WriteTunePlots(*tuned, options.report_dir));
      summary["outputs"]["plots"] = plots;  // Those written: a skipped sweep has none.
    }
    if (options.write_map && refused.empty()) summary["outputs"]["map"] = options.map_path;
  }
  summary["warnings"] = TuningWarnings(summary);
  if (tuned && (!options.params_out.empty() || options.write_map)) {
    // Tuned on a channel subset, the parameters are the subset's; mapmatch fuses every channel
    // of the map unless told otherwise.
    auto extents = map::ReadChannelExtents(options.map_path);
    if (extents.ok() && extents->size() > problem.channels.size()) {
      std::string subset, others;
      for (const std::string& c : problem.channels) subset += (subset.empty() ? "" : ", ") + c;
      for (const map::ChannelExtent& e : *extents) {
        if (std::find(problem.channels.begin(), problem.channels.end(), e.name) ==
            problem.channels.end()) {
          others += (others.empty() ? "" : ", ") + e.name;
        }
      }
      summary["warnings"].push_back(
          "tuned on a subset of the map's channels (" + subset +
          "): mapmatch fuses every channel of the map, also " + others +
          ", unless its --channels names the subset, and the tuned threshold holds only for the "
          "subset's fusion" +
          (options.write_map ? " (--write keeps the other channels' stored weights)" : ""));
    }
  }
  if (!options.report_dir.empty()) {
    const std::string path = options.report_dir + "/summary.json";
    MPR_RETURN_IF_ERROR(map::WriteFileAtomically(path, summary.dump(2) + "\n"));
    summary["outputs"]["summary"] = path;
  }
  if (!refused.empty()) return Status::Mismatch(refused);
  if (tuned && options.write_map) {
    MPR_RETURN_IF_ERROR(WriteMatcherParamsIntoMap(options.map_path, final_params));
  }
  return summary;
}

}  // namespace mpr::match
