// Evaluation metrics on hand-computed examples, and the PNG pictures.
#include "mpr/match/eval/evaluation.h"

#include <cmath>
#include <fstream>
#include <random>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "mpr/match/eval/plots.h"

namespace mpr::match {
namespace {

QueryOutcome Out(bool reported, int64_t frame, double score, std::vector<int64_t> top) {
  QueryOutcome o;
  o.reported = reported;
  o.best_frame = frame;
  o.score = score;
  o.top = std::move(top);
  return o;
}

// 8 queries, tolerance 1. Ground truth: q3 and q6 are not in the map.
map::GroundTruth HandGroundTruth() {
  map::GroundTruth gt;
  gt.true_db = {{10}, {11}, {12}, {}, {14}, {15}, {}, {17}};
  return gt;
}

std::vector<QueryOutcome> HandOutcomes() {
  return {
      Out(true, 10, 0.9, {10, 11}),  // q0 TP, error 0
      Out(true, 13, 0.8, {13, 11}),  // q1 FP (|13-11| = 2 > 1), error 2; top-5 has 11
      Out(false, 12, 0.1, {12}),     // q2 FN (below threshold), top-1 correct
      Out(true, 30, 0.7, {30}),      // q3 FP (not in map)
      Out(true, 15, 0.9, {15}),      // q4 TP (|15-14| = 1), error 1
      Out(false, -1, 0.0, {}),       // q5 FN (no candidate)
      Out(false, 5, 0.05, {5}),      // q6 TN (below threshold, not in map)
      Out(true, 17, 0.5, {17}),      // q7 TP, error 0
  };
}

// The plot area of a picture: its frame's left edge is the black line at x = 72 (the tick at
// x = 0 continues it a few pixels below), its bottom edge the black line right from there
// (the curves and dots leave both alone here).
cv::Rect PlotAreaOf(const cv::Mat& img) {
  auto dark = [&](int x, int y) {
    const cv::Vec3b v = img.at<cv::Vec3b>(y, x);
    return v[0] < 80 && v[1] < 80 && v[2] < 80;
  };
  int bottom = img.rows / 3;  // Inside the area: the curves may cover its top corner.
  REQUIRE(dark(72, bottom));
  while (bottom + 1 < img.rows && dark(72, bottom + 1)) ++bottom;
  while (bottom > 40 && !dark(73, bottom)) --bottom;  // Up from the tick below the corner.
  int right = 72;
  while (right + 1 < img.cols && dark(right + 1, bottom)) ++right;
  return cv::Rect(72, 40, right - 72 + 1, bottom - 40 + 1);
}

bool IsPng(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char sig[8] = {0};
  in.read(reinterpret_cast<char*>(sig), 8);
  const unsigned char want[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  return in.good() && std::equal(sig, sig + 8, want);
}

}  // namespace

TEST_CASE("F1 is 0, not undefined, when every report is wrong", "[eval]") {
  // Both counts: P = 0 and R = 0, so F1 = 0 (metrics.h: the one 0/0 rule), the paper's and the
  // literature's alike; the literature's is NaN only without in-map queries.
  map::GroundTruth gt;
  gt.true_db = {{10}, {11}, {}};
  EvaluationOptions opt;
  opt.tolerance = 0;
  auto e = Evaluate({Out(true, 40, 0.9, {40}), Out(true, 41, 0.8, {41}), Out(true, 5, 0.7, {5})},
                    gt, opt);
  REQUIRE(e.ok());
  CHECK(e->tp == 0);
  CHECK(e->f1 == 0.0);
  CHECK(e->lit_precision == 0.0);
  CHECK(e->lit_recall == 0.0);
  CHECK(e->lit_f1 == 0.0);
  map::GroundTruth none;
  none.true_db = {{}, {}};
  auto n = Evaluate({Out(true, 40, 0.9, {40}), Out(false, 41, 0.1, {41})}, none, opt);
  REQUIRE(n.ok());
  CHECK(std::isnan(n->lit_f1));
}

TEST_CASE("evaluation of a hand-computed example", "[eval]") {
  EvaluationOptions opt;
  opt.tolerance = 1;
  opt.recall_at = {1, 2, 5};
  auto e = Evaluate(HandOutcomes(), HandGroundTruth(), opt);
  REQUIRE(e.ok());
  CHECK(e->num_queries == 8);
  CHECK(e->num_in_map == 6);
  CHECK(e->tp == 3);
  CHECK(e->fp == 2);
  CHECK(e->fn == 2);
  CHECK(e->tn == 1);
  CHECK(e->precision == Approx(3.0 / 5.0));
  CHECK(e->recall == Approx(3.0 / 5.0));
  CHECK(e->f1 == Approx(0.6));
  CHECK(e->mean_error == Approx(3.0 / 4.0));  // q0 0, q1 2, q4 1, q7 0.
  CHECK(e->num_error_samples == 4);
  CHECK(e->recall_at_1 == Approx(4.0 / 6.0));  // q0, q2, q4, q7.
  CHECK(e->recall_at_5 == Approx(5.0 / 6.0));  // + q1 through frame 11.
  REQUIRE(e->recall_at_k.size() == 3);
  CHECK(e->recall_at_k[1].first == 2);
  CHECK(e->recall_at_k[1].second == Approx(5.0 / 6.0));
  // PR curve: scores 0.9 (q0 TP, q4 TP), 0.8 (q1 FP in map), 0.7 (q3 FP), 0.5 (q7 TP),
  // 0.1 (q2 TP), 0.05 (q6 FP). Recall = TP / (TP + FN), FN = in-map queries not reported.
  REQUIRE(e->pr_curve.size() == 6);
  const double want_p[] = {1.0, 2.0 / 3.0, 0.5, 0.6, 4.0 / 6.0, 4.0 / 7.0};
  const double want_r[] = {2.0 / 6.0, 2.0 / 5.0, 2.0 / 5.0, 3.0 / 5.0, 4.0 / 5.0, 4.0 / 5.0};
  const double want_t[] = {0.8, 0.7, 0.5, 0.1, 0.05, 0.0};
  for (int k = 0; k < 6; ++k) {
    INFO("point " << k);
    CHECK(e->pr_curve[k].precision == Approx(want_p[k]));
    CHECK(e->pr_curve[k].recall == Approx(want_r[k]));
    CHECK(e->pr_curve[k].threshold == Approx(want_t[k]));
  }
  // The matcher's operating point (threshold between 0.1 and 0.5) lies on the curve.
  CHECK(e->pr_curve[3].precision == Approx(e->precision));
  CHECK(e->pr_curve[3].recall == Approx(e->recall));
  // Step-wise area: 1/3*1 + (2/5-1/3)*2/3 + 0 + (3/5-2/5)*3/5 + (4/5-3/5)*4/6 + 0 = 142/225.
  CHECK(e->auc_pr == Approx(142.0 / 225.0));
  CHECK(e->recall_at_100p == Approx(1.0 / 3.0));
  REQUIRE(e->classes.size() == 8);
  CHECK(e->classes[1] == QueryClass::kFalsePositive);
  CHECK(e->classes[6] == QueryClass::kTrueNegative);
  // The per-query outcomes of the off-route counting (mapmatch --output with ground truth).
  const map::GroundTruth gt = HandGroundTruth();
  const char* want_outcome[] = {"correct", "wrong_place",       "missed", "false_alarm", "correct",
                                "missed",  "correct_rejection", "correct"};
  for (size_t q = 0; q < 8; ++q) {
    INFO("query " << q);
    CHECK(std::string(OffRouteOutcomeName(gt.InMap(q), e->classes[q])) == want_outcome[q]);
  }
  CHECK(std::string(OffRouteOutcomeName(false, QueryClass::kTruePositive)) == "?");
  const auto j = EvaluationToJson(*e, true);
  for (const char* key : {"precision", "recall", "f1", "mean_error", "tp", "fp", "fn", "tn",
                          "recall_at_1", "recall_at_5", "auc_pr", "recall_at_100p"}) {
    CHECK(j.contains(key));
  }
  CHECK(j["pr_curve"].size() == 6);
  CHECK(j["recall_at"]["2"] == Approx(5.0 / 6.0));
}

TEST_CASE("the hindsight recall is the best threshold under the goals", "[eval]") {
  // Default goals (FA <= 0.02 of 2 off-route queries: none; in-map precision >= 0.98): only
  // the top point (q0, q4 at 0.9) qualifies; the next adds q1's wrong report.
  auto e = Evaluate(HandOutcomes(), HandGroundTruth(), EvaluationOptions{1});
  REQUIRE(e.ok());
  CHECK(e->hindsight_inmap_recall == Approx(2.0 / 6.0));
  CHECK(e->hindsight_threshold == Approx(0.85));  // Halfway from 0.9 to the next score, 0.8.
  // One false alarm allowed, precision >= 0.6: down to q2 at 0.1 (TP 4 of 5 in-map reports,
  // FA 1); q6 at 0.05 would be the second false alarm.
  EvaluationOptions loose{1};
  loose.goal_max_false_alarm_rate = 0.5;
  loose.goal_min_inmap_precision = 0.6;
  e = Evaluate(HandOutcomes(), HandGroundTruth(), loose);
  REQUIRE(e.ok());
  CHECK(e->hindsight_inmap_recall == Approx(4.0 / 6.0));
  CHECK(e->hindsight_threshold == Approx(0.075));
  const auto j = EvaluationToJson(*e);
  CHECK(j["hindsight"]["inmap_recall"] == Approx(4.0 / 6.0));
  CHECK(j["hindsight"]["max_false_alarm_rate"] == Approx(0.5));
  // No point qualifies: recall 0, no threshold; no in-map query: NaN.
  map::GroundTruth gt;
  gt.true_db = {{3}, {}};
  e = Evaluate({Out(true, 9, 0.9, {9}), Out(true, 3, 0.5, {3})}, gt);
  REQUIRE(e.ok());
  CHECK(e->hindsight_inmap_recall == 0.0);
  CHECK(std::isnan(e->hindsight_threshold));
  CHECK(EvaluationToJson(*e)["hindsight"]["threshold"].is_null());
  gt.true_db = {{}, {}};
  e = Evaluate({Out(true, 9, 0.9, {9}), Out(false, -1, 0, {})}, gt);
  REQUIRE(e.ok());
  CHECK(std::isnan(e->hindsight_inmap_recall));
  EvaluationOptions bad;
  bad.goal_min_inmap_precision = 1.5;
  CHECK(bad.Validate().code() == map::StatusCode::kInvalidArgument);
  CHECK(bad.Validate().message().find("goal_min_inmap_precision") != std::string::npos);
}

TEST_CASE("the hindsight recall equals a brute-force search over thresholds", "[eval]") {
  std::mt19937 rng(7);
  int nontrivial = 0;  // Trials whose best recall is > 0.
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 30);
    map::GroundTruth gt;
    std::vector<QueryOutcome> out;
    for (int q = 0; q < n; ++q) {
      const bool in_map = rng() % 3 != 0;
      gt.true_db.push_back(in_map ? std::vector<int64_t>{q} : std::vector<int64_t>{});
      const bool has_best = rng() % 8 != 0;
      const int64_t frame = has_best ? (rng() % 4 == 0 ? q + 7 : q) : -1;
      // Few distinct scores, so ties are common; a best frame may score 0 too.
      const double score = has_best ? static_cast<double>(rng() % 7) / 8.0 : 0.0;
      out.push_back(Out(rng() % 2 == 0, frame, score, {}));
    }
    EvaluationOptions opt{0};
    opt.goal_max_false_alarm_rate = static_cast<double>(rng() % 4) / 6.0;
    opt.goal_min_inmap_precision = 0.3 + static_cast<double>(rng() % 8) / 10.0;
    auto e = Evaluate(out, gt, opt);
    REQUIRE(e.ok());
    // The matcher's rule, score > t, for t just below every score and at the top.
    int64_t in_map = 0, off = 0;
    for (int q = 0; q < n; ++q) (gt.true_db[q].empty() ? off : in_map) += 1;
    // Reports "score > t" (the matcher's rule; every query with a best frame is a candidate):
    // (true positives, false alarms, wrong in-map reports).
    auto report = [&](double t) {
      int64_t tp = 0, wrong = 0, fa = 0;
      for (int q = 0; q < n; ++q) {
        if (out[q].best_frame < 0 || !(out[q].score > t)) continue;
        if (gt.true_db[q].empty()) {
          ++fa;
        } else if (out[q].best_frame == q) {
          ++tp;
        } else {
          ++wrong;
        }
      }
      const bool safe = off == 0 || fa <= opt.goal_max_false_alarm_rate * off;
      const bool precise = tp >= opt.goal_min_inmap_precision * (tp + wrong);
      return std::make_pair(tp, safe && precise);
    };
    // Every threshold just below a score; thresholds are >= 0, so a best frame scoring 0 is
    // never reported (nor a curve candidate).
    double best = in_map > 0 ? 0.0 : std::nan("");
    for (int k = 0; k <= 8 && in_map > 0; ++k) {
      const auto [tp, ok] = report(std::max(0.0, static_cast<double>(k) / 8.0 - 1e-9));
      if (ok && tp > 0) best = std::max(best, static_cast<double>(tp) / in_map);
    }
    INFO("trial " << trial);
    if (std::isnan(best)) {
      CHECK(std::isnan(e->hindsight_inmap_recall));
    } else {
      CHECK(e->hindsight_inmap_recall == Approx(best));
      nontrivial += best > 0;
    }
    // The threshold it names gives that recall within the goals, with the matcher's rule.
    if (best > 0) {
      const auto [tp, ok] = report(e->hindsight_threshold);
      CHECK(ok);
      CHECK(static_cast<double>(tp) / in_map == Approx(best));
    } else {
      CHECK(std::isnan(e->hindsight_threshold));
    }
  }
  CHECK(nontrivial > 150);
}

TEST_CASE("evaluation 0/0 cases are defined", "[eval]") {
  map::GroundTruth gt;
  gt.true_db = {{3}, {4}, {}};
  // Nothing reported, no candidates.
  std::vector<QueryOutcome> none(3);
  auto e = Evaluate(none, gt);
  REQUIRE(e.ok());
  CHECK(e->precision == 1.0);  // No false report.
  CHECK(e->recall == 0.0);
  CHECK(e->f1 == 0.0);
  CHECK(std::isnan(e->mean_error));
  CHECK(e->pr_curve.empty());
  CHECK(e->auc_pr == 0.0);
  CHECK(e->recall_at_100p == 0.0);
  CHECK(EvaluationToJson(*e)["mean_error"].is_null());
  // Every in-map query reported wrongly: TP + FN = 0, recall 0.
  std::vector<QueryOutcome> wrong = {Out(true, 50, 0.5, {50}), Out(true, 60, 0.5, {60}),
                                     Out(false, -1, 0, {})};
  e = Evaluate(wrong, gt);
  REQUIRE(e.ok());
  CHECK(e->fp == 2);
  CHECK(e->recall == 0.0);
  CHECK(e->precision == 0.0);
  // No in-map query at all: recall 1 if nothing is reported, the rest undefined (NaN).
  map::GroundTruth empty;
  empty.true_db = {{}, {}};
  std::vector<QueryOutcome> quiet(2);
  e = Evaluate(quiet, empty);
  REQUIRE(e.ok());
  CHECK(e->tn == 2);
  CHECK(e->precision == 1.0);
  CHECK(e->recall == 1.0);
  CHECK(e->f1 == 1.0);
  CHECK(std::isnan(e->auc_pr));
  CHECK(std::isnan(e->recall_at_1));
  // Count mismatch and bad options are errors.
  auto bad = Evaluate(quiet, gt);
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("2 query results") && Catch::Contains("3"));
  EvaluationOptions o;
  o.tolerance = -1;
  CHECK_THAT(Evaluate(quiet, empty, o).status().message(), Catch::Contains("tolerance"));
}

TEST_CASE("outcomes of match results", "[eval]") {
  MatchResult r;
  r.status = MatchStatus::kNotInMap;
  r.best_frame = 7;
  r.score = 0.1;
  r.top = {{7, 0.1}, {8, 0.05}};
  QueryOutcome o = OutcomeOf(r);
  CHECK_FALSE(o.reported);
  CHECK(o.best_frame == 7);
  CHECK(o.top == std::vector<int64_t>{7, 8});
  r.status = MatchStatus::kNoCandidates;
  o = OutcomeOf(r);
  CHECK(o.best_frame == -1);
  CHECK(o.score == 0.0);
  r.status = MatchStatus::kMatched;
  r.frame_index = 7;
  CHECK(OutcomeOf(r).reported);
  // The place told a frame behind the window's winner comes first, then the window's ranking
  // without it, as many answers as the ranking holds (recall@K counts the first K).
  r.window_winner = 7;
  r.best_frame = r.frame_index = 6;
  r.top = {{7, 0.3}, {6, 0.2}, {8, 0.1}};
  o = OutcomeOf(r);
  CHECK(o.best_frame == 6);
  CHECK(o.top == std::vector<int64_t>{6, 7, 8});
  r.top = {{7, 0.3}, {8, 0.2}, {9, 0.1}};
  CHECK(OutcomeOf(r).top == std::vector<int64_t>{6, 7, 8});
  r.top.clear();
  CHECK(OutcomeOf(r).top.empty());
  // Evaluated, recall@1 and the report count the place told (6), not the window's winner (7):
  // the ground truth accepts 6 alone at tolerance 0; recall@2 counts the winner too.
  r.top = {{7, 0.3}, {8, 0.2}};
  r.confidence = 0.99;
  map::GroundTruth gt;
  gt.true_db = {{6}};
  EvaluationOptions eo;
  eo.tolerance = 0;
  eo.recall_at = {1, 2};
  auto e = Evaluate(std::vector<MatchResult>{r}, gt, eo);
  REQUIRE(e.ok());
  CHECK(e->recall_at_1 == 1.0);
  CHECK(e->tp == 1);
  gt.true_db = {{7}};
  e = Evaluate(std::vector<MatchResult>{r}, gt, eo);
  REQUIRE(e.ok());
  CHECK(e->recall_at_1 == 0.0);
  CHECK(e->tp == 0);
  REQUIRE(e->recall_at_k.size() == 2);
  CHECK(e->recall_at_k[1] == std::pair<int, double>{2, 1.0});
}

TEST_CASE("plots are valid PNGs of the requested size with the documented colours",
          "[eval][plots]") {
  mpr::test::TempDir tmp;
  EvaluationOptions opt;
  opt.tolerance = 1;
  auto e = Evaluate(HandOutcomes(), HandGroundTruth(), opt);
  REQUIRE(e.ok());
  MatrixPlotOptions mo;
  mo.width = 640;
  mo.height = 480;
  mo.tolerance = 1;
  const std::string matrix = tmp.File("matrix.png");
  const map::GroundTruth gt = HandGroundTruth();
  REQUIRE(WriteMatchMatrixPlot(matrix, HandOutcomes(), &gt, 40, mo).ok());
  REQUIRE(IsPng(matrix));
  cv::Mat img = cv::imread(matrix, cv::IMREAD_COLOR);
  REQUIRE(img.cols == 640);
  REQUIRE(img.rows == 480);
  // q0 -> right place at frame 10 (green), q1 -> wrong place 13 of an in-map query (red), q3
  // (not in map) -> false alarm at 30 (orange). The legend lies below the plot area, so it
  // covers none of them (at 640 x 480 it would cover q3's dot inside the area).
  const cv::Rect area = PlotAreaOf(img);
  CHECK(area.width == 640 - 72 - 24);
  CHECK(area.height < 480 - 40 - 62);  // The legend strip below it.
  auto at = [&](double q, double db) {
    const int x = area.x + static_cast<int>(std::lround(q / 8.0 * area.width));
    const int y = area.y + area.height - static_cast<int>(std::lround(db / 40.0 * area.height));
    return img.at<cv::Vec3b>(y, x);
  };
  const cv::Vec3b tp = at(0.5, 10.5), wrong = at(1.5, 13.5), alarm = at(3.5, 30.5),
                  band = at(5.5, 15.5), off = at(6.5, 20.0);
  CHECK(tp[1] > 150);
  CHECK(tp[2] < 100);  // Green.
  CHECK(wrong[2] > 180);
  CHECK(wrong[1] < 100);  // Red.
  CHECK(alarm[2] > 200);
  CHECK(alarm[1] > 100);
  CHECK(alarm[0] < 60);      // Orange.
  CHECK(band[0] > band[2]);  // Light blue band around q5's true frame 15, no dot (FN).
  CHECK(band[0] < 255);
  // q6's column (not in map, not reported) is grey from bottom to top.
  CHECK(off[0] == off[1]);
  CHECK(off[1] == off[2]);
  CHECK(off[0] < 250);
  CHECK(off[0] > 200);
  CHECK(at(6.5, 1.0) == off);
  const std::string pr = tmp.File("pr.png");
  PrPlotOptions po;
  po.width = 500;
  po.height = 400;
  REQUIRE(WritePrCurvePlot(pr, *e, po).ok());
  REQUIRE(IsPng(pr));
  cv::Mat p = cv::imread(pr, cv::IMREAD_COLOR);
  CHECK(p.cols == 500);
  CHECK(p.rows == 400);
  // Not blank: both curves are drawn, the paper's (blue) and the literature's (orange).
  int blue = 0, orange = 0;
  for (int y = 0; y < p.rows; ++y) {
    for (int x = 0; x < p.cols; ++x) {
      const cv::Vec3b v = p.at<cv::Vec3b>(y, x);
      blue += v[0] > 150 && v[2] < 80;
      orange += v[0] < 60 && v[1] > 100 && v[1] < 180 && v[2] > 200;
    }
  }
  CHECK(blue > 100);
  CHECK(orange > 100);
  // The hindsight point (recall 1/3 at precision 1, default goals) is a black square on the
  // literature's curve: x = 72 + 1/3 of the area's width, y = 40 (precision 1).
  {
    const cv::Rect pa = PlotAreaOf(p);
    CHECK(pa.width == 500 - 72 - 24);
    const int cx = 72 + static_cast<int>(std::lround(pa.width / 3.0));
    // Its left and right sides, below the plot's top border (the curves there are coloured).
    for (const int x : {cx - 6, cx + 6}) {
      const cv::Vec3b v = p.at<cv::Vec3b>(44, x);
      INFO("x " << x << ": " << v);
      CHECK((v[0] < 90 && v[1] < 90 && v[2] < 90));
    }
  }
  // Bad sizes and mismatched ground truth are errors; nothing is written then.
  mo.width = 10;
  CHECK_THAT(WriteMatchMatrixPlot(tmp.File("x.png"), HandOutcomes(), &gt, 40, mo).message(),
             Catch::Contains("width"));
  mo.width = 640;
  map::GroundTruth short_gt;
  short_gt.true_db = {{1}};
  CHECK_FALSE(WriteMatchMatrixPlot(tmp.File("x.png"), HandOutcomes(), &short_gt, 40, mo).ok());
  CHECK_FALSE(std::ifstream(tmp.File("x.png")).good());
  // Without ground truth: every match in blue.
  REQUIRE(WriteMatchMatrixPlot(tmp.File("nogt.png"), HandOutcomes(), nullptr, 40, mo).ok());
  CHECK(IsPng(tmp.File("nogt.png")));
  // The smallest pictures grow to hold the plot area and the legend rather than clip it: the
  // legend's bottom row of pixels stays white (the text ends above the edge).
  for (const int width : {200, 640}) {
    mo.width = width;
    mo.height = 200;
    po.width = width;
    po.height = 200;
    REQUIRE(WriteMatchMatrixPlot(tmp.File("small_m.png"), HandOutcomes(), &gt, 40, mo).ok());
    REQUIRE(WritePrCurvePlot(tmp.File("small_p.png"), *e, po).ok());
    for (const char* f : {"small_m.png", "small_p.png"}) {
      INFO(f << " width " << width);
      const cv::Mat s = cv::imread(tmp.File(f), cv::IMREAD_COLOR);
      REQUIRE(s.cols == width);
      CHECK(s.rows >= 200);
      if (width == 200) CHECK(s.rows > 200);  // Grown: the legend's many lines need it.
      bool white = true;
      for (int x = 0; x < s.cols; ++x) {
        const cv::Vec3b v = s.at<cv::Vec3b>(s.rows - 1, x);
        white = white && v[0] == 255 && v[1] == 255 && v[2] == 255;
      }
      CHECK(white);
    }
  }
}

}  // namespace mpr::match
