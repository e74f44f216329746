#include "mpr/match/eval/matcher_eval.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <opencv2/core.hpp>

#include "mpr/map/core/text_format.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"
#include "mpr/match/descriptors/ldb.h"
#include "mpr/match/descriptors/parallel.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/matcher/cone.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {
namespace {

namespace fs = std::filesystem;
using map::FixedNum;
using map::Num;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// ParallelFor options on `threads` threads that pass the finished count to `on_done`.
ParallelForOptions Reporting(int threads, std::function<void(size_t)> on_done) {
  ParallelForOptions o;
  o.threads = threads;
  o.progress = [on_done = std::move(on_done)](size_t done, size_t) { on_done(done); };
  return o;
}

// Imports one side, truncates it and writes its manifest (derived notes kept as comments).
Result<map::Traversal> PrepareTraversal(map::ImportJobOptions job, int64_t max_frames,
                                        const std::string& manifest, const std::string& what) {
  job.output.clear();
  auto t = map::RunImportJob(job);
  if (!t.ok()) return t.status().WithContext(what);
  if (max_frames > 0 && static_cast<int64_t>(t->frames.size()) > max_frames) {
    t->frames.resize(static_cast<size_t>(max_frames));
  }
  MPR_RETURN_IF_ERROR(map::WriteManifest(*t, manifest).WithContext(what));
  return t;
}

// The ground truth restricted to the first `nq` queries and `ndb` database frames.
Result<map::GroundTruth> LoadGroundTruth(const std::string& path, size_t nq, size_t ndb,
                                         bool truncated) {
  auto gt = map::ReadGroundTruth(path, truncated ? 0 : nq, truncated ? 0 : ndb);
  if (!gt.ok()) return gt.status();
  if (truncated) {
    if (gt->true_db.size() < nq) {
      return Status::InvalidArgument(path + ": lists " + std::to_string(gt->true_db.size()) +
                                     " queries, fewer than the " + std::to_string(nq) + " used");
    }
    gt->true_db.resize(nq);
    for (auto& set : gt->true_db) {
      set.erase(std::remove_if(set.begin(), set.end(),
                               [&](int64_t j) { return j >= static_cast<int64_t>(ndb); }),
                set.end());
    }
  }
  return gt;
}

bool IsGrey(const cv::Mat& bgr) {
  std::vector<cv::Mat> ch;
  cv::split(bgr, ch);
  return cv::countNonZero(ch[0] != ch[1]) == 0 && cv::countNonZero(ch[1] != ch[2]) == 0;
}

// Per-query inputs, computed once.
struct QueryData {
  std::vector<std::map<std::string, Descriptor>> descriptors;
  std::vector<map::GnssFix> fixes;
  std::vector<cv::Mat> sad;
};

// One matcher configuration over every query.
Result<MatcherEvalRow> RunMatcherRow(const std::shared_ptr<const MapView>& view,
                                     const MatcherEvalDataset& ds, const QueryData& q,
                                     const map::GroundTruth& gt, const std::string& method,
                                     const std::vector<std::string>& channels, int n_q,
                                     bool gated) {
  MatcherOptions mo;
  // The paper's rule: these tables compare descriptors and sequence search with the paper
  // (docs/evaluation.md); off-route safety is measured by tests/tools/offroute_eval.py.
  mo.decision = DecisionRule::kPaper;
  mo.channels = channels;
  mo.n_q = n_q;
  mo.gnss_gating = gated;
  if (gated) mo.gnss_radius_m = ds.gnss_radius_m;
  mo.create_extractors = false;
  auto m = Matcher::Create(view, mo);
  if (!m.ok()) return m.status().WithContext(ds.name + ": " + method);
  MatcherEvalRow row;
  row.dataset = ds.name;
  row.method = method;
  row.channels = m->channels();
  row.n_q = n_q;
  row.gated = gated;
  row.gnss_radius_m = gated ? ds.gnss_radius_m : 0.0;
  std::vector<MatchResult> results;
  results.reserve(q.descriptors.size());
  double us = 0.0;
  for (size_t i = 0; i < q.descriptors.size(); ++i) {
    MatchResult r = m->PushDescriptors(q.descriptors[i], q.fixes[i]);
    if (r.status == MatchStatus::kError) {
      return r.error.WithContext(ds.name + ": " + method + ": query " + std::to_string(i));
    }
    if (r.gated) ++row.gated_queries;
    if (r.status == MatchStatus::kNoCandidates) ++row.no_candidates;
    us += r.matching_us;
    results.push_back(std::move(r));
  }
  row.matching_us_per_query = results.empty() ? 0.0 : us / static_cast<double>(results.size());
  EvaluationOptions eo;
  eo.tolerance = ds.tolerance;
  auto e = Evaluate(results, gt, eo);
  if (!e.ok()) return e.status().WithContext(ds.name + ": " + method);
  row.evaluation = std::move(*e);
  return row;
}

// The SAD baseline's best match per query (ungated or gated), then the same cone and threshold.
Result<std::vector<MatcherEvalRow>> RunSadRows(const std::shared_ptr<const MapView>& view,
                                               const MatcherEvalDataset& ds, const QueryData& q,
                                               const std::vector<cv::Mat>& db_sad,
                                               const map::GroundTruth& gt, bool gated,
                                               int threads) {
  const size_t nq = q.sad.size();
  const int64_t ndb = static_cast<int64_t>(db_sad.size());
  // best[i] = smallest-SAD candidate (ties: lowest index); -2 = empty gate (abstain).
  std::vector<int64_t> best(nq, kNoMatch);
  std::vector<char> was_gated(nq, 0);
  std::vector<std::vector<int64_t>> gates(nq);  // A gated query's candidates (its answer's set).
  const bool can_gate = gated && view->num_positioned_frames() > 0;
  MPR_RETURN_IF_ERROR(ParallelFor(nq, threads, [&](size_t i, int) -> Status {
    std::vector<int64_t> cand;
    const std::vector<int64_t>* c = nullptr;
    if (can_gate && q.fixes[i].valid()) {
      auto near = view->FramesNear(q.fixes[i], ds.gnss_radius_m);
      if (!near.ok())
        return near.status().WithContext(ds.name + ": sad: query " + std::to_string(i));
      cand = std::move(*near);
      c = &cand;
      was_gated[i] = 1;
      gates[i] = cand;
      if (cand.empty()) {
        best[i] = -2;
        return Status::Ok();
      }
    }
    float best_d = 0.0f;
    int64_t b = kNoMatch;
    const size_t count = c ? c->size() : static_cast<size_t>(ndb);
    for (size_t k = 0; k < count; ++k) {
      const int64_t j = c ? (*c)[k] : static_cast<int64_t>(k);
      const float d = SadDistance(q.sad[i], db_sad[static_cast<size_t>(j)]);
      if (b == kNoMatch || d < best_d) {
        best_d = d;
        b = j;
      }
    }
    best[i] = b;
    return Status::Ok();
  }));
  std::vector<MatcherEvalRow> rows;
  const map::MatcherParams& p = view->stored_params();
  for (int n_q : {p.n_q, 1}) {
    ConeOptions co;
    co.n_q = n_q;
    co.v_min = p.v_min;
    co.v_max = p.v_max;
    co.weights = {1.0};
    co.segment_starts = view->segment_starts();
    co.num_frames = ndb;
    auto scorer = ConeScorer::Create(co);
    if (!scorer.ok()) return scorer.status().WithContext(ds.name + ": sad");
    MatcherEvalRow row;
    row.dataset = ds.name;
    row.method = "sad";
    row.n_q = n_q;
    row.gated = gated;
    row.gnss_radius_m = gated ? ds.gnss_radius_m : 0.0;
    std::vector<QueryOutcome> outcomes(nq);
    for (size_t i = 0; i < nq; ++i) {
      if (was_gated[i]) ++row.gated_queries;
      const bool empty_gate = best[i] == -2;
      MPR_RETURN_IF_ERROR(scorer->Push({empty_gate ? kNoMatch : best[i]}));
      if (empty_gate) {  // As the matcher: every channel abstains, nothing is reported.
        ++row.no_candidates;
        continue;
      }
      // As the matcher: a gated query's answer lies in its gate.
      const ConeDecision d =
          was_gated[i] ? ConeScorer::DecideFromRuns(
                             ConeScorer::RestrictRuns(scorer->ScoreRuns(), gates[i]), 5, 5)
                       : scorer->Decide(5, 5);
      QueryOutcome& o = outcomes[i];
      o.best_frame = d.best_frame;
      o.score = d.best_score;
      // The matcher's one outcome rule (the paper's threshold: the baseline has no calibration).
      o.reported =
          DecideOutcome(false, d.best_frame, d.best_score, p.threshold) == MatchStatus::kMatched;
      for (const ScoredFrame& f : d.top) o.top.push_back(f.frame);
    }
    EvaluationOptions eo;
    eo.tolerance = ds.tolerance;
    auto e = Evaluate(outcomes, gt, eo);
    if (!e.ok()) return e.status().WithContext(ds.name + ": sad");
    row.evaluation = std::move(*e);
    rows.push_back(std::move(row));
  }
  return rows;
}

Status RunDataset(const MatcherEvalDataset& ds, const std::string& work_dir, int threads,
                  const RouteMapBuildFn& build, const MatcherEvalProgress& progress,
                  MatcherEvalResult* out) {
  auto report = [&](const std::string& stage, size_t done, size_t total) {
    if (progress) progress(ds.name + ": " + stage, done, total);
  };
  MatcherEvalDatasetInfo info;
  info.name = ds.name;
  info.tolerance = ds.tolerance;
  info.notes = ds.notes;

  const std::string db_manifest = (fs::path(work_dir) / (ds.name + "_database.csv")).string();
  const std::string q_manifest = (fs::path(work_dir) / (ds.name + "_query.csv")).string();
  MPR_ASSIGN_OR_RETURN(map::Traversal db, PrepareTraversal(ds.database, ds.max_frames, db_manifest,
                                                           ds.name + ": database"));
  MPR_ASSIGN_OR_RETURN(map::Traversal qt,
                       PrepareTraversal(ds.query, ds.max_frames, q_manifest, ds.name + ": query"));
  info.database_source = db.source;
  info.query_source = qt.source;
  info.database_frames = static_cast<int64_t>(db.frames.size());
  info.query_frames = static_cast<int64_t>(qt.frames.size());
  info.database_fixes = static_cast<int64_t>(db.NumFixes());
  info.query_fixes = static_cast<int64_t>(qt.NumFixes());
  if (ds.gnss_radius_m > 0 && info.database_fixes == 0) {
    return Status::InvalidArgument(ds.name + ": gnss_radius_m > 0 but the database has no fix");
  }
  auto gt_r =
      LoadGroundTruth(ds.ground_truth, qt.frames.size(), db.frames.size(), ds.max_frames > 0);
  if (!gt_r.ok()) return gt_r.status().WithContext(ds.name);
  const map::GroundTruth gt = std::move(*gt_r);

  // Map, through the library's builder.
  BuildOptions bo;
  bo.traversals = {db_manifest};
  bo.channels = ds.channels;
  bo.image_width = ds.image_width;
  bo.image_height = ds.image_height;
  bo.gist = ds.gist;
  bo.ldb = ds.ldb;
  bo.orb = ds.orb;
  bo.cnn = ds.cnn;
  bo.vocabulary = ds.vocabulary;
  bo.vocabulary.threads = ResolveThreadCount(threads);
  bo.threads = threads;
  if (ds.gnss_radius_m > 0) bo.matcher.gnss_radius_m = ds.gnss_radius_m;
  report("building map", 0, 1);
  const auto t_build = Clock::now();
  auto built = build(bo);
  if (!built.ok()) return built.status().WithContext(ds.name + ": building the map");
  info.build_seconds = SecondsSince(t_build);
  report("building map", 1, 1);
  auto view_r = MapView::FromRouteMap(std::move(*built), {}, ds.name + " database map");
  if (!view_r.ok()) return view_r.status().WithContext(ds.name);
  std::shared_ptr<const MapView> view = *view_r;
  info.channels = view->ChannelNames();
  info.params = view->stored_params();

  // Query descriptors (once), fixes and baseline images.
  const int nthreads = ResolveThreadCount(threads);
  std::vector<std::unique_ptr<Matcher>> extractors;
  for (int w = 0; w < nthreads; ++w) {
    auto m = Matcher::Create(view, {});
    if (!m.ok()) return m.status().WithContext(ds.name + ": query extractors");
    extractors.push_back(std::make_unique<Matcher>(std::move(*m)));
  }
  QueryData q;
  const size_t nq = qt.frames.size();
  q.descriptors.resize(nq);
  q.sad.resize(nq);
  q.fixes.resize(nq);
  std::vector<double> q_ms(nq, 0.0);
  MPR_RETURN_IF_ERROR(ParallelFor(
      nq, Reporting(nthreads, [&](size_t done) { report("query descriptors", done, nq); }),
      [&](size_t i, int worker) -> Status {
        const auto t0 = Clock::now();
        const map::TraversalFrame& f = qt.frames[i];
        auto img = LoadImage(f.color_path, Modality::kColor);
        if (!img.ok()) return img.status().WithContext(ds.name + ": query frame " + f.id);
        QueryFrame frame;
        frame.id = f.id;
        frame.color = *img;
        MPR_RETURN_IF_ERROR(extractors[worker]
                                ->ComputeDescriptors(frame, &q.descriptors[i])
                                .WithContext(ds.name + ": query frame " + f.id));
        q_ms[i] = SecondsSince(t0) * 1e3;
        q.sad[i] = SadBaselineImage(*img, ds.sad);
        q.fixes[i] = f.fix;
        return Status::Ok();
      }));
  double sum_ms = 0.0;
  for (double v : q_ms) sum_ms += v;
  info.query_extraction_ms = nq ? sum_ms / static_cast<double>(nq) : 0.0;

  // Database baseline images, and the grey check (LDB's invariant transform on grey images).
  const size_t ndb = db.frames.size();
  std::vector<cv::Mat> db_sad(ndb);
  std::vector<char> grey(ndb, 0);
  std::vector<std::vector<uint8_t>> inv_ldb(ndb);
  std::vector<double> inv_dev(ndb, 0.0);
  const bool has_ldb_color =
      std::find(info.channels.begin(), info.channels.end(), "ldb/color") != info.channels.end();
  const LdbOptions& inv_opts = ds.ldb;
  MPR_RETURN_IF_ERROR(ParallelFor(
      ndb, Reporting(nthreads, [&](size_t done) { report("database baseline images", done, ndb); }),
      [&](size_t j, int) -> Status {
        const map::TraversalFrame& f = db.frames[j];
        auto img = LoadImage(f.color_path, Modality::kColor);
        if (!img.ok()) return img.status().WithContext(ds.name + ": database frame " + f.id);
        db_sad[j] = SadBaselineImage(*img, ds.sad);
        grey[j] = IsGrey(*img) ? 1 : 0;
        if (has_ldb_color && grey[j]) {
          auto pre = Preprocess(*img, Modality::kColor, ds.image_width, ds.image_height);
          if (!pre.ok()) return pre.status();
          const cv::Mat inv = IlluminationInvariant(*pre, inv_opts.alpha);
          double lo = 0, hi = 0;
          cv::minMaxLoc(inv, &lo, &hi);
          inv_dev[j] = std::max(std::abs(lo - 0.5), std::abs(hi - 0.5));
          MPR_RETURN_IF_ERROR(ComputeLdb(inv, inv_opts, &inv_ldb[j]));
        }
        return Status::Ok();
      }));
  const int64_t grey_count = std::count(grey.begin(), grey.end(), 1);
  if (grey_count == static_cast<int64_t>(ndb) && ndb > 0) {
    info.notes.push_back("every database image is grey (R = G = B in all " + std::to_string(ndb) +
                         " frames)");
    if (has_ldb_color) {
      std::set<std::vector<uint8_t>> distinct(inv_ldb.begin(), inv_ldb.end());
      const double dev = *std::max_element(inv_dev.begin(), inv_dev.end());
      info.notes.push_back(
          "checked: the paper's illumination-invariant image 0.5 + log G - a log B - (1-a) log R "
          "is constant on grey images (measured max |I - 0.5| = " +
          Num(dev, 2) +
          " over the database): all its cell comparisons tie, so the invariant plane of ldb/color "
          "adds no distance (" +
          std::to_string(distinct.size()) + " distinct invariant-plane descriptors in " +
          std::to_string(ndb) + " frames); its intensity and gradient planes do the work");
    }
  }

  // The rows.
  const map::MatcherParams& p = view->stored_params();
  struct Config {
    std::string method;
    std::vector<std::string> channels;
    int n_q;
    bool gated;
  };
  std::vector<Config> configs;
  auto add_block = [&](bool gated) {
    for (int n_q : {p.n_q, 1}) {
      configs.push_back({"fused", {}, n_q, gated});
      for (const std::string& c : info.channels) configs.push_back({c, {c}, n_q, gated});
    }
  };
  add_block(false);
  if (ds.gnss_radius_m > 0) add_block(true);
  size_t done = 0;
  const size_t total = configs.size() + (ds.gnss_radius_m > 0 ? 2 : 1);
  std::vector<MatcherEvalRow> rows;
  for (const Config& c : configs) {
    MPR_ASSIGN_OR_RETURN(MatcherEvalRow row,
                         RunMatcherRow(view, ds, q, gt, c.method, c.channels, c.n_q, c.gated));
    rows.push_back(std::move(row));
    report("matching", ++done, total);
  }
  for (bool gated : {false, true}) {
    if (gated && ds.gnss_radius_m <= 0) continue;
    MPR_ASSIGN_OR_RETURN(std::vector<MatcherEvalRow> sad,
                         RunSadRows(view, ds, q, db_sad, gt, gated, nthreads));
    for (auto& r : sad) rows.push_back(std::move(r));
    report("matching", ++done, total);
  }
  // Table order: per gating, fused / channels / sad with n_q = 10 first, then n_q = 1.
  std::stable_sort(rows.begin(), rows.end(), [&](const MatcherEvalRow& a, const MatcherEvalRow& b) {
    if (a.gated != b.gated) return !a.gated;
    if (a.n_q != b.n_q) return a.n_q > b.n_q;
    return false;
  });
  for (auto& r : rows) out->rows.push_back(std::move(r));
  out->datasets.push_back(std::move(info));
  return Status::Ok();
}

}  // namespace

Status MatcherEvalDataset::Validate() const {
  if (name.empty()) return Status::InvalidArgument("dataset name is empty");
  const std::string n = "dataset '" + name + "': ";
  if (ground_truth.empty()) return Status::InvalidArgument(n + "ground_truth is empty");
  if (tolerance < 0) {
    return Status::InvalidArgument(n + "tolerance = " + std::to_string(tolerance) + " is < 0");
  }
  if (channels.empty()) return Status::InvalidArgument(n + "channels is empty");
  for (const std::string& c : channels) {
    auto p = ParseChannelName(c);
    if (!p.ok()) return p.status().WithContext(n + "channels");
  }
  if (image_width < 16 || image_width > 4096 || image_height < 16 || image_height > 4096) {
    return Status::InvalidArgument(n + "image size " + std::to_string(image_width) + "x" +
                                   std::to_string(image_height) + " is outside [16, 4096]");
  }
  if (!(std::isfinite(gnss_radius_m) && gnss_radius_m >= 0)) {
    return Status::InvalidArgument(n + "gnss_radius_m must be finite and >= 0");
  }
  if (max_frames < 0) return Status::InvalidArgument(n + "max_frames is < 0");
  MPR_RETURN_IF_ERROR(sad.Validate().WithContext(n + "sad"));
  MPR_RETURN_IF_ERROR(database.Validate().WithContext(n + "database"));
  MPR_RETURN_IF_ERROR(query.Validate().WithContext(n + "query"));
  return Status::Ok();
}

Status MatcherEvalOptions::Validate() const {
  if (datasets.empty()) return Status::InvalidArgument("datasets is empty");
  std::set<std::string> names;
  for (const auto& d : datasets) {
    MPR_RETURN_IF_ERROR(d.Validate());
    if (!names.insert(d.name).second) {
      return Status::InvalidArgument("datasets: name '" + d.name + "' appears twice");
    }
  }
  if (threads < 0) return Status::InvalidArgument("threads is < 0");
  return Status::Ok();
}

Result<MatcherEvalResult> EvaluateMatchers(const MatcherEvalOptions& options,
                                           const RouteMapBuildFn& build,
                                           const MatcherEvalProgress& progress) {
  try {
    MPR_RETURN_IF_ERROR(options.Validate());
    if (!build) return Status::InvalidArgument("build: no map builder given");
    std::string work = options.work_dir;
    bool remove_work = false;
    if (work.empty()) {
      std::string tmpl = (fs::temp_directory_path() / "mpr_matcher_eval_XXXXXX").string();
      std::vector<char> buf(tmpl.begin(), tmpl.end());
      buf.push_back('\0');
      if (mkdtemp(buf.data()) == nullptr) {
        return Status::IoError("cannot create a temporary directory from " + tmpl);
      }
      work = buf.data();
      remove_work = true;
    } else {
      std::error_code ec;
      fs::create_directories(work, ec);
      if (ec) return Status::IoError(work + ": cannot create directory: " + ec.message());
    }
    MatcherEvalResult result;
    Status s;
    for (const auto& ds : options.datasets) {
      s = RunDataset(ds, work, options.threads, build, progress, &result);
      if (!s.ok()) break;
    }
    if (remove_work) {
      std::error_code ec;
      fs::remove_all(work, ec);
    }
    if (!s.ok()) return s;
    return result;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("matcher evaluation: ") + e.what());
  }
}

std::string MatcherEvalResult::ToTable() const {
  std::ostringstream o;
  char line[256];
  std::snprintf(line, sizeof(line), "%-14s %-12s %4s %7s %6s %6s %6s %8s %6s %6s %6s\n", "dataset",
                "method", "n_q", "gnss_m", "P", "R", "F1", "err_fr", "R@1", "AUC", "us/q");
  o << line;
  std::string last;
  for (const MatcherEvalRow& r : rows) {
    if (!last.empty() && r.dataset != last) o << "\n";
    last = r.dataset;
    const Evaluation& e = r.evaluation;
    const std::string gnss = r.gated ? FixedNum(r.gnss_radius_m, 0) : "-";
    const std::string err = std::isfinite(e.mean_error) ? FixedNum(e.mean_error, 1) : "n/a";
    // Numbers through FixedNum: printf's %f would follow an embedding app's LC_NUMERIC.
    auto f3 = [](double v) { return FixedNum(v, 3); };
    std::snprintf(line, sizeof(line), "%-14s %-12s %4d %7s %6s %6s %6s %8s %6s %6s %6s\n",
                  r.dataset.c_str(), r.method.c_str(), r.n_q, gnss.c_str(), f3(e.precision).c_str(),
                  f3(e.recall).c_str(), f3(e.f1).c_str(), err.c_str(), f3(e.recall_at_1).c_str(),
                  f3(e.auc_pr).c_str(), FixedNum(r.matching_us_per_query, 0).c_str());
    o << line;
  }
  return o.str();
}

nlohmann::json MatcherEvalResult::ToJson() const {
  nlohmann::json j;
  j["datasets"] = nlohmann::json::array();
  for (const auto& d : datasets) {
    j["datasets"].push_back({{"name", d.name},
                             {"database_source", d.database_source},
                             {"query_source", d.query_source},
                             {"database_frames", d.database_frames},
                             {"query_frames", d.query_frames},
                             {"database_fixes", d.database_fixes},
                             {"query_fixes", d.query_fixes},
                             {"tolerance", d.tolerance},
                             {"channels", d.channels},
                             {"build_seconds", d.build_seconds},
                             {"query_extraction_ms", d.query_extraction_ms},
                             {"n_q", d.params.n_q},
                             {"v_min", d.params.v_min},
                             {"v_max", d.params.v_max},
                             {"threshold", d.params.threshold},
                             {"weights", d.params.weights},
                             {"notes", d.notes}});
  }
  j["rows"] = nlohmann::json::array();
  for (const auto& r : rows) {
    nlohmann::json e = EvaluationToJson(r.evaluation);
    e["dataset"] = r.dataset;
    e["method"] = r.method;
    e["channels"] = r.channels;
    e["n_q"] = r.n_q;
    e["gated"] = r.gated;
    e["gnss_radius_m"] = r.gnss_radius_m;
    e["gated_queries"] = r.gated_queries;
    e["no_candidates"] = r.no_candidates;
    e["matching_us_per_query"] = r.matching_us_per_query;
    j["rows"].push_back(std::move(e));
  }
  return j;
}

}  // namespace mpr::match
