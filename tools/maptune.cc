// maptune: tune a map's matcher parameters on training walks (paper Section 4.2) and evaluate
// them on held-apart walks. A thin shell over mpr::match::RunTuneJob (tune_job.h).
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/tune/tune_job.h"
#include "sign_key_option.h"
#include "tool_common.h"

namespace {

// "A:B:S" (inclusive range with step) or "a,b,c" -> values. False on bad text.
bool ParseValues(const std::string& s, std::vector<double>* out) {
  out->clear();
  if (s.find(':') != std::string::npos) {
    double a = 0, b = 0, step = 0;
    char c1 = 0, c2 = 0;
    std::istringstream in(s);
    if (!(in >> a >> c1 >> b >> c2 >> step) || c1 != ':' || c2 != ':' || in.peek() != EOF ||
        !(step > 0) || b < a) {
      return false;
    }
    // Index-based, so the grid has no accumulated rounding (0.1 + k*0.05).
    const int n = static_cast<int>(std::floor((b - a) / step + 1e-9));
    for (int k = 0; k <= n; ++k) out->push_back(a + k * step);
    return true;
  }
  for (const auto& item : mpr::tools::SplitList(s)) {
    try {
      size_t used = 0;
      out->push_back(std::stod(item, &used));
      if (used != item.size()) return false;
    } catch (...) {
      return false;
    }
  }
  return !out->empty();
}

// "A:B" or "A:B:S" integers.
bool ParseIntRange(const std::string& s, int* a, int* b, int* step) {
  char c1 = 0, c2 = 0;
  std::istringstream in(s);
  *step = 1;
  if (!(in >> *a >> c1 >> *b) || c1 != ':') return false;
  if (in.peek() != EOF && (!(in >> c2 >> *step) || c2 != ':')) return false;
  return in.peek() == EOF && *a >= 1 && *b >= *a && *step >= 1;
}

// A rate that may be null (no denominator) as "-" or "0.123".
std::string Rate(const nlohmann::json& v) {
  if (!v.is_number()) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", v.get<double>());
  return buf;
}

void PrintTable(const nlohmann::json& summary) {
  if (summary.contains("params")) {
    const auto& p = summary["params"];
    std::fprintf(stderr, "maptune: parameters: n_q %d, v_min %.3f, v_max %.3f, threshold %.4f",
                 p["n_q"].get<int>(), p["v_min"].get<double>(), p["v_max"].get<double>(),
                 p["threshold"].get<double>());
    if (p.contains("confidence_threshold")) {
      std::fprintf(stderr, ", confidence threshold %.4f", p["confidence_threshold"].get<double>());
    }
    std::fprintf(stderr, "\n");
    for (const auto& [name, w] : p["weights"].items()) {
      std::fprintf(stderr, "  weight %-16s %.4f\n", name.c_str(), w.get<double>());
    }
  }
  if (summary.contains("result") && summary["result"].contains("n_q_sweep_capped")) {
    std::fprintf(stderr,
                 "maptune: the n_q sweep stopped at %d: the matcher weighs longer windows against "
                 "another null sample than these matches' (mapcalibrate --exclusion-frames, "
                 "--walk-length store a wider one)\n",
                 summary["result"]["n_q_sweep_capped"].get<int>());
  }
  if (summary.contains("result")) {
    const auto& c = summary["result"]["chosen"];
    std::fprintf(stderr,
                 "maptune: training (%s decision): precision %.3f recall %.3f F1 %.3f, false "
                 "alarms %s, in-map precision %s recall %s (%.1f s search)\n",
                 summary["decision"].get<std::string>().c_str(), c["precision"].get<double>(),
                 c["recall"].get<double>(), c["f1"].get<double>(),
                 Rate(c["false_alarm_rate"]).c_str(), Rate(c["inmap_precision"]).c_str(),
                 Rate(c["inmap_recall"]).c_str(),
                 summary["result"]["weight_search"]["seconds"].get<double>() +
                     summary["result"]["seconds_sweeps"].get<double>());
  }
  if (summary.contains("evaluation")) {
    std::fprintf(stderr, "maptune: evaluation on held-apart walks:\n");
    std::fprintf(stderr, "  %-16s %-10s %9s %9s %9s %9s %9s %9s %7s %7s %7s\n", "parameters",
                 "decision", "precision", "recall", "F1", "maxF1", "AUC", "R@P100", "FA", "inP",
                 "inR");
    for (const auto& r : summary["evaluation"]["results"]) {
      const auto& m = r["at_threshold"];
      std::fprintf(stderr, "  %-16s %-10s %9.3f %9.3f %9.3f %9.3f %9.3f %9.3f %7s %7s %7s\n",
                   r["label"].get<std::string>().c_str(), r["decision"].get<std::string>().c_str(),
                   m["precision"].get<double>(), m["recall"].get<double>(), m["f1"].get<double>(),
                   r["max_f1"].get<double>(), r["average_precision"].get<double>(),
                   r["recall_at_full_precision"].get<double>(), Rate(m["false_alarm_rate"]).c_str(),
                   Rate(m["inmap_precision"]).c_str(), Rate(m["inmap_recall"]).c_str());
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  mpr::match::TuneJobOptions o;
  mpr::match::TuneOptions& t = o.tune;
  std::vector<std::string> queries, gts, eval_queries, eval_gts;
  std::string channels, combine = "mean", fitness = "f1", objective = "max-f1";
  std::string decision = "calibrated", goal;
  double min_precision = 0.98;
  std::string v_values = "0.10:0.75:0.05", n_q_range = "3:79";
  bool no_weights = false, no_v = false, no_nq = false, keep_threshold = false, no_gnss = false;
  bool quiet = false;
  double gnss_radius = 0;

  CLI::App app{
      "maptune: tune a map's matcher parameters on training walks with ground truth (OpenMPR "
      "Section 4.2):\n"
      "genetic search of the fusion weights at n_q = 1, then a v_min sweep (v_max = 1/v_min), an "
      "n_q sweep,\nand the threshold from the precision-recall curve. Per-channel best matches "
      "are computed once.\nBy default the matcher's calibrated decision is tuned (its confidence "
      "threshold); ground truth rows\nwithout a database frame are off-route queries, and "
      "--objective inmap-recall-at-precision\npenalises reports on them (false alarms).\n"
      "Prints a JSON summary on stdout; --evaluate-on scores paper defaults, "
      "the map's stored and\nthe tuned parameters side by side on held-apart walks."};
  app.add_option("--map", o.map_path, "The map (.h5) to tune")->required();
  app.add_option("--query", queries,
                 "Training query traversal (repeatable; pairs with --ground-truth)");
  app.add_option("--ground-truth", gts, "Ground truth of the preceding --query (repeatable)");
  app.add_option("--tolerance", t.tolerance_frames, "Ground-truth tolerance, frames")
      ->capture_default_str();
  auto* write =
      app.add_flag("--write", o.write_map, "Write the tuned parameters into the map (atomically)");
  app.add_option("--params-out", o.params_out, "Write the tuned parameters to this JSON file")
      ->excludes(write);
  app.add_option("--report", o.report_dir, "Directory for summary.json and the PNG plots");
  app.add_option("--seed", t.genetic.seed, "Seed of the genetic search")->capture_default_str();
  app.add_option("--threads", t.threads,
                 "Worker threads (0 = all cores); results do not depend on it")
      ->capture_default_str();
  app.add_option("--channels", channels,
                 "Comma-separated channel subset (default: all of the map)");
  app.add_option("--gnss-radius-m", gnss_radius, "GNSS gate radius, metres (default: the map's)")
      ->check(mpr::tools::FinitePositive());
  app.add_flag("--no-gnss", no_gnss, "Ignore the query fixes (ungated matching)");
  app.add_option("--stationary-fraction", o.matcher.stationary_fraction,
                 "Calibrated decision: the matcher's stationary test (mapmatch "
                 "--stationary-fraction) the walks are recorded and scored with; in [0, 1), "
                 "0 = off. Saved matches keep it; loading them with another is refused")
      ->capture_default_str();
  app.add_option("--decision", decision,
                 "Decision rule tuned: calibrated (the matcher's default; its confidence "
                 "threshold) or paper (the fused-score threshold)")
      ->capture_default_str();
  // Genetic search.
  auto* ga = app.add_option_group("genetic search");
  ga->add_option("--population", t.genetic.population, "Individuals per generation")
      ->capture_default_str();
  ga->add_option("--generations", t.genetic.generations, "Generations per restart")
      ->capture_default_str();
  ga->add_option("--elite", t.genetic.elite_count, "Elite individuals kept per generation")
      ->capture_default_str();
  ga->add_option("--tournament", t.genetic.tournament_size, "Tournament size")
      ->capture_default_str();
  ga->add_option("--crossover-rate", t.genetic.crossover_rate, "Probability of BLX-alpha crossover")
      ->capture_default_str();
  ga->add_option("--blend-alpha", t.genetic.blend_alpha, "BLX-alpha extension")
      ->capture_default_str();
  ga->add_option("--mutation-rate", t.genetic.mutation_rate, "Per-gene mutation probability")
      ->capture_default_str();
  ga->add_option("--mutation-sigma", t.genetic.mutation_sigma, "Gaussian mutation std dev")
      ->capture_default_str();
  ga->add_option("--restarts", t.genetic.restarts, "Independent runs")->capture_default_str();
  ga->add_option("--combine", combine, "Combine restarts: mean (paper) or best")
      ->capture_default_str();
  auto* fitness_opt = ga->add_option("--fitness", fitness,
                                     "f1 (best F1 over t), f1-at-threshold, recall-at-precision, "
                                     "precision-at-recall, ap, inmap-recall-at-precision")
                          ->capture_default_str();
  ga->add_option("--fitness-target", t.fitness_target, "Target of the *-at-* fitness metrics")
      ->capture_default_str();
  ga->add_option("--fitness-threshold", t.fitness_threshold, "t of f1-at-threshold")
      ->capture_default_str();
  ga->add_option("--weight-search-n-q", t.weight_search_n_q,
                 "Sequence window while searching the weights (1 = the paper; larger windows "
                 "score every candidate through the cone search: slower, but a useless channel "
                 "can then be pushed to weight 0)")
      ->capture_default_str();
  ga->add_flag("--no-weight-search", no_weights, "Keep the map's stored weights");
  // Sweeps and threshold.
  auto* sw = app.add_option_group("sweeps and threshold");
  sw->add_option("--v-min-values", v_values, "v_min grid, A:B:STEP or a,b,c (v_max = 1/v_min)")
      ->capture_default_str();
  sw->add_option("--sweep-n-q", t.sweep_n_q, "n_q during the v_min sweep")->capture_default_str();
  sw->add_option("--n-q-range", n_q_range,
                 "n_q sweep A:B[:STEP] (calibrated decision: at most the null sample's longest "
                 "honest window, exclusion - rival radius)")
      ->capture_default_str();
  sw->add_flag("--no-v-sweep", no_v, "Keep the map's stored v_min/v_max");
  sw->add_flag("--no-n-q-sweep", no_nq, "Keep the map's stored n_q");
  auto* objective_opt = sw->add_option("--threshold-objective", objective,
                                       "max-f1, recall-at-precision or inmap-recall-at-precision")
                            ->capture_default_str();
  sw->add_option("--objective", goal,
                 "Sets --fitness and --threshold-objective together: f1 (best F1; the default) "
                 "or inmap-recall-at-precision (the highest in-map recall whose precision, "
                 "reports on off-route queries counted as false positives, is >= "
                 "--min-precision, with at most --max-false-alarm-rate of the off-route "
                 "queries reported)")
      ->excludes(fitness_opt)
      ->excludes(objective_opt);
  sw->add_option("--min-precision", min_precision,
                 "Precision target of --objective inmap-recall-at-precision")
      ->capture_default_str();
  sw->add_option("--max-false-alarm-rate", t.max_false_alarm_rate,
                 "The in-map objectives consider only thresholds reporting at most this fraction "
                 "of the off-route (not-in-map) training queries, in [0, 1] (1 = no limit)")
      ->capture_default_str();
  sw->add_option("--required-precision", t.required_precision,
                 "Precision required by recall-at-precision")
      ->capture_default_str();
  sw->add_flag("--keep-threshold", keep_threshold, "Keep the map's stored threshold");
  // Matches cache and evaluation.
  app.add_option("--save-matches", o.save_matches, "Save the training best matches (JSON)");
  app.add_option("--load-matches", o.load_matches,
                 "Tune from saved best matches instead of --query");
  app.add_option("--evaluate-on", eval_queries, "Held-apart query traversal (repeatable)");
  app.add_option("--evaluate-gt", eval_gts, "Ground truth of the preceding --evaluate-on");
  app.add_option("--evaluate-map", o.evaluation_map, "Map of the evaluation walks (default --map)");
  app.add_option("--evaluate-tolerance", o.evaluation_tolerance_frames,
                 "Ground-truth tolerance of the evaluation walks, frames (default --tolerance)")
      ->check(mpr::tools::FiniteNonNegative());
  app.add_option("--evaluate-params", o.evaluate_params,
                 "Evaluate this parameter file (no tuning) against paper defaults, on the "
                 "--evaluate-on walks or the walks saved in --load-matches");
  app.add_flag("--check-images", o.check_images, "Open every image header while loading");
  app.add_flag("-q,--quiet", quiet, "No progress or table on stderr");

  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    // The parameter file and the saved matches are written after the whole search: a bad
    // folder fails now (the matches' folder is made if missing), and neither may replace an
    // input or the other.
    {
      std::vector<std::string> inputs = {o.map_path, o.load_matches, o.evaluate_params,
                                         o.evaluation_map};
      for (const auto* list : {&queries, &gts, &eval_queries, &eval_gts}) {
        inputs.insert(inputs.end(), list->begin(), list->end());
      }
      std::vector<mpr::tools::OutputFile> outputs = {{"--params-out", o.params_out},
                                                     {"--save-matches", o.save_matches, true}};
      if (!o.report_dir.empty()) {  // the report's files, so that no output replaces another
        for (const char* f :
             {"summary.json", "f1_vs_vmin.png", "f1_vs_nq.png", "pr_curve.png", "weights.png"}) {
          outputs.push_back({"--report", o.report_dir + "/" + f, true});
        }
      }
      if (mpr::map::Status s = mpr::tools::CheckOutputs(outputs, inputs); !s.ok()) {
        return mpr::tools::Fail(s);
      }
    }
    if (queries.size() != gts.size()) {
      return mpr::tools::Fail("--query and --ground-truth must come in pairs (" +
                              std::to_string(queries.size()) + " vs " + std::to_string(gts.size()) +
                              ")");
    }
    if (eval_queries.size() != eval_gts.size()) {
      return mpr::tools::Fail("--evaluate-on and --evaluate-gt must come in pairs (" +
                              std::to_string(eval_queries.size()) + " vs " +
                              std::to_string(eval_gts.size()) + ")");
    }
    for (size_t k = 0; k < queries.size(); ++k) o.training.push_back({queries[k], gts[k]});
    for (size_t k = 0; k < eval_queries.size(); ++k)
      o.evaluation.push_back({eval_queries[k], eval_gts[k]});
    o.matcher.channels = mpr::tools::SplitList(channels);
    o.matcher.gnss_gating = !no_gnss;
    if (gnss_radius > 0) o.matcher.gnss_radius_m = gnss_radius;
    auto c = mpr::match::ParseWeightCombine(combine);
    if (!c.ok()) return mpr::tools::Fail("--combine: " + c.status().message());
    t.combine = *c;
    auto f = mpr::match::ParseFitnessMetric(fitness);
    if (!f.ok()) return mpr::tools::Fail("--fitness: " + f.status().message());
    t.fitness = *f;
    auto obj = mpr::match::ParseThresholdObjective(objective);
    if (!obj.ok()) return mpr::tools::Fail("--threshold-objective: " + obj.status().message());
    t.threshold_objective = *obj;
    if (goal == "f1") {
      t.fitness = mpr::match::FitnessMetric::kF1;
      t.threshold_objective = mpr::match::ThresholdObjective::kMaxF1;
    } else if (goal == "inmap-recall-at-precision") {
      if (!(min_precision > 0 && min_precision <= 1)) {
        return mpr::tools::Fail("--min-precision = " + std::to_string(min_precision) +
                                " must be in (0, 1]");
      }
      t.fitness = mpr::match::FitnessMetric::kInmapRecallAtPrecision;
      t.fitness_target = min_precision;
      t.threshold_objective = mpr::match::ThresholdObjective::kInmapRecallAtPrecision;
      t.required_precision = min_precision;
    } else if (!goal.empty()) {
      return mpr::tools::Fail("--objective: '" + goal +
                              "' is not one of f1, inmap-recall-at-precision");
    }
    auto rule = mpr::match::ParseDecisionRule(decision);
    if (!rule.ok()) return mpr::tools::Fail("--decision: " + rule.status().message());
    t.decision = *rule;
    if (!ParseValues(v_values, &t.v_min_values)) {
      return mpr::tools::Fail("--v-min-values: expected A:B:STEP or a,b,c, got '" + v_values + "'");
    }
    if (!ParseIntRange(n_q_range, &t.n_q_min, &t.n_q_max, &t.n_q_step)) {
      return mpr::tools::Fail("--n-q-range: expected A:B or A:B:STEP with 1 <= A <= B, got '" +
                              n_q_range + "'");
    }
    t.search_weights = !no_weights;
    if (no_v) t.v_min_values.clear();
    if (no_nq) t.n_q_min = 0;
    t.choose_threshold = !keep_threshold;
    mpr::match::RegisterCnnExtractor();

    std::string stage;
    mpr::tools::Progress bar("maptune", 0, quiet);
    auto summary =
        mpr::match::RunTuneJob(o, [&](const std::string& s, int64_t done, int64_t total) {
          if (s != stage) {
            bar.Finish();
            bar = mpr::tools::Progress("maptune " + s, static_cast<size_t>(total), quiet);
            stage = s;
          }
          bar.Update(static_cast<size_t>(done), static_cast<size_t>(total));
          return true;
        });
    bar.Finish();
    if (!summary.ok()) return mpr::tools::Fail(summary.status());
    if (o.write_map) {
      if (mpr::map::Status s = mpr::tools::RemoveStaleSignature(o.map_path); !s.ok()) {
        return mpr::tools::Fail(s);
      }
    }
    if (!quiet) PrintTable(*summary);
    for (const auto& w : summary->value("warnings", nlohmann::json::array())) {
      mpr::tools::Warn(w.get<std::string>());
    }
    std::printf("%s\n", mpr::map::JsonText(*summary, 2).c_str());
    return mpr::tools::kExitOk;
  });
}
