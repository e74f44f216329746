#include "mpr/match/eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"

namespace mpr::match {
namespace {

using map::FixedNum;

const cv::Scalar kBlack(0, 0, 0), kWhite(255, 255, 255), kGrid(225, 225, 225);
const cv::Scalar kBand(250, 225, 190);  // Light blue (BGR).
const cv::Scalar kGreen(40, 170, 40), kRed(30, 30, 220), kBlue(200, 90, 20);
const cv::Scalar kOrange(0, 140, 255);      // False alarms; the literature's curve.
const cv::Scalar kNotInMap(232, 232, 232);  // Columns of queries the map does not show.
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

Status CheckSize(int w, int h, const char* what) {
  if (w < 200 || w > 8000) {
    return Status::InvalidArgument(std::string(what) + ".width = " + std::to_string(w) +
                                   " must be in [200, 8000]");
  }
  if (h < 200 || h > 8000) {
    return Status::InvalidArgument(std::string(what) + ".height = " + std::to_string(h) +
                                   " must be in [200, 8000]");
  }
  return Status::Ok();
}

// Tick step 1, 2 or 5 x 10^k giving at most `max_ticks` ticks over [0, range].
double NiceStep(double range, int max_ticks) {
  if (range <= 0) return 1;
  const double raw = range / std::max(1, max_ticks);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return std::max(1.0, m * p);
  }
  return std::max(1.0, 10 * p);
}

void Text(cv::Mat& img, const std::string& s, cv::Point p, double scale, const cv::Scalar& c,
          int thickness = 1) {
  cv::putText(img, s, p, kFont, scale, c, thickness, cv::LINE_AA);
}

cv::Size TextSize(const std::string& s, double scale, int thickness = 1) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, thickness, &base);
}

// Text centred horizontally at x, baseline at y.
void TextCentered(cv::Mat& img, const std::string& s, int x, int y, double scale,
                  const cv::Scalar& c, int thickness = 1) {
  Text(img, s, {x - TextSize(s, scale, thickness).width / 2, y}, scale, c, thickness);
}

// Vertical text (rotated 90 degrees counter-clockwise), centred at (x, y).
void TextVertical(cv::Mat& img, const std::string& s, int x, int y, double scale,
                  const cv::Scalar& c) {
  const cv::Size ts = TextSize(s, scale);
  cv::Mat tmp(ts.height + 8, ts.width + 4, img.type(), kWhite);
  Text(tmp, s, {2, ts.height + 2}, scale, c);
  cv::Mat rot;
  cv::rotate(tmp, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int x0 = std::clamp(x - rot.cols / 2, 0, img.cols - rot.cols);
  const int y0 = std::clamp(y - rot.rows / 2, 0, img.rows - rot.rows);
  rot.copyTo(img(cv::Rect(x0, y0, rot.cols, rot.rows)));
}

Status WritePng(const std::string& path, const cv::Mat& img) {
  std::vector<uchar> buf;
  try {
    if (!cv::imencode(".png", img, buf)) {
      return Status::IoError(path + ": PNG encoding failed");
    }
  } catch (const cv::Exception& e) {
    return Status::IoError(path + ": PNG encoding failed: " + e.what());
  }
  return map::WriteFileAtomically(path, std::string(buf.begin(), buf.end()));
}

// The plot area and its axes.
struct Axes {
  cv::Rect area;
  double x_max = 1, y_max = 1;  // Data ranges [0, x_max] x [0, y_max].
  int X(double v) const { return area.x + static_cast<int>(std::lround(v / x_max * area.width)); }
  int Y(double v) const {
    return area.y + area.height - static_cast<int>(std::lround(v / y_max * area.height));
  }
};

void DrawAxes(cv::Mat& img, const Axes& ax, double x_step, double y_step, int x_decimals,
              int y_decimals, const std::string& x_label, const std::string& y_label, bool grid) {
  const double fs = 0.45;
  for (double v = 0; v <= ax.x_max + 1e-9; v += x_step) {
    const int x = ax.X(v);
    if (grid) cv::line(img, {x, ax.area.y}, {x, ax.area.y + ax.area.height}, kGrid, 1);
    cv::line(img, {x, ax.area.y + ax.area.height}, {x, ax.area.y + ax.area.height + 5}, kBlack, 1);
    TextCentered(img, FixedNum(v, x_decimals), x, ax.area.y + ax.area.height + 20, fs, kBlack);
  }
  for (double v = 0; v <= ax.y_max + 1e-9; v += y_step) {
    const int y = ax.Y(v);
    if (grid) cv::line(img, {ax.area.x, y}, {ax.area.x + ax.area.width, y}, kGrid, 1);
    cv::line(img, {ax.area.x - 5, y}, {ax.area.x, y}, kBlack, 1);
    const std::string s = FixedNum(v, y_decimals);
    Text(img, s, {ax.area.x - 8 - TextSize(s, fs).width, y + 5}, fs, kBlack);
  }
  cv::rectangle(img, ax.area, kBlack, 1);
  TextCentered(img, x_label, ax.area.x + ax.area.width / 2, ax.area.y + ax.area.height + 42, 0.55,
               kBlack);
  TextVertical(img, y_label, 14, ax.area.y + ax.area.height / 2, 0.55, kBlack);
}

// The legend: a strip below the x axis's label, so it never covers data. Entries flow left to
// right and wrap; an entry with `own_row` takes a row of its own, its text shrunk to fit.
struct LegendEntry {
  enum Marker { kSwatch, kDot, kNone };
  cv::Scalar color;
  std::string text;
  Marker marker = kNone;
  bool own_row = false;
};

constexpr int kLegendRow = 18;
constexpr double kLegendScale = 0.42;

int MarkerWidth(const LegendEntry& e) { return e.marker == LegendEntry::kNone ? 0 : 20; }

double FitScale(const std::string& s, int width) {
  double scale = kLegendScale;
  while (scale > 0.25 && TextSize(s, scale).width > width) scale -= 0.02;
  return scale;
}

// Rows the entries take in a strip of `width` pixels.
int LegendRows(const std::vector<LegendEntry>& entries, int width) {
  int rows = 0, x = width;  // x = width: the first entry opens a row.
  for (const LegendEntry& e : entries) {
    const int w = MarkerWidth(e) + TextSize(e.text, kLegendScale).width + 16;
    if (e.own_row || x + w > width) {
      ++rows;
      x = 0;
    }
    x = e.own_row ? width : x + w;
  }
  return rows;
}

// Height of the legend strip, pixels (0 without entries).
int LegendHeight(const std::vector<LegendEntry>& entries, int width) {
  const int rows = LegendRows(entries, width);
  return rows == 0 ? 0 : rows * kLegendRow + 6;
}

void DrawLegend(cv::Mat& img, const std::vector<LegendEntry>& entries, int left, int top,
                int width) {
  int x = width, y = top;
  for (const LegendEntry& e : entries) {
    const int w = MarkerWidth(e) + TextSize(e.text, kLegendScale).width + 16;
    if (e.own_row || x + w > width) {
      y += kLegendRow;
      x = 0;
    }
    const int px = left + x;
    if (e.marker == LegendEntry::kSwatch) {
      cv::rectangle(img, cv::Rect(px, y - 9, 14, 10), e.color, cv::FILLED);
      cv::rectangle(img, cv::Rect(px, y - 9, 14, 10), kBlack, 1);  // Seen on any colour.
    } else if (e.marker == LegendEntry::kDot) {
      cv::circle(img, {px + 7, y - 4}, 5, e.color, cv::FILLED, cv::LINE_AA);
    }
    const cv::Scalar& text_color = e.marker == LegendEntry::kNone ? e.color : kBlack;
    const double scale = e.own_row ? FitScale(e.text, width - MarkerWidth(e)) : kLegendScale;
    Text(img, e.text, {px + MarkerWidth(e), y}, scale, text_color);
    x = e.own_row ? width : x + w;
  }
}

// The plot area of a picture of `width` x `height` with a legend strip of `legend` pixels:
// 72 px left for the y ticks and label, 24 right, 40 above for the title, 62 below for the x
// ticks and label, then the legend. At least 40 px high: PictureHeight grows a picture too
// small for that, so the legend is never clipped.
constexpr int kMinAreaHeight = 40;
cv::Rect PlotArea(int width, int height, int legend) {
  return cv::Rect(72, 40, width - 72 - 24, std::max(kMinAreaHeight, height - 40 - 62 - legend));
}
int PictureHeight(int height, int legend) {
  return std::max(height, 40 + kMinAreaHeight + 62 + legend);
}

}  // namespace

Status MatrixPlotOptions::Validate() const {
  MPR_RETURN_IF_ERROR(CheckSize(width, height, "matrix plot"));
  if (tolerance < 0) return Status::InvalidArgument("matrix plot.tolerance must be >= 0");
  return Status::Ok();
}

Status PrPlotOptions::Validate() const { return CheckSize(width, height, "PR plot"); }

Status WriteMatchMatrixPlot(const std::string& path, const std::vector<QueryOutcome>& outcomes,
                            const map::GroundTruth* gt, int64_t num_db_frames,
                            const MatrixPlotOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (num_db_frames < 1) return Status::InvalidArgument("matrix plot: the map has no frames");
  if (gt && gt->num_queries() != outcomes.size()) {
    return Status::Mismatch("matrix plot: " + std::to_string(outcomes.size()) +
                            " query results but the ground truth has " +
                            std::to_string(gt->num_queries()) + " queries");
  }
  // Counts first: the legend's size sets the plot area.
  int64_t n_not_in_map = 0, n_tp = 0, n_wrong = 0, n_false_alarm = 0;
  for (size_t q = 0; q < outcomes.size() && gt; ++q) {
    n_not_in_map += gt->InMap(q) ? 0 : 1;
    const QueryOutcome& o = outcomes[q];
    if (!o.reported || o.best_frame < 0) continue;
    if (!gt->InMap(q)) {
      ++n_false_alarm;
    } else if (gt->Accepts(q, o.best_frame, options.tolerance)) {
      ++n_tp;
    } else {
      ++n_wrong;
    }
  }
  std::vector<LegendEntry> legend;
  if (gt) {
    legend = {
        {kBand, "ground truth +-" + std::to_string(options.tolerance), LegendEntry::kSwatch},
        {kNotInMap, "not in map (" + std::to_string(n_not_in_map) + " queries)",
         LegendEntry::kSwatch},
        {kGreen, "right place (" + std::to_string(n_tp) + ")", LegendEntry::kDot},
        {kRed, "wrong place, query in map (" + std::to_string(n_wrong) + ")", LegendEntry::kDot},
        {kOrange, "false alarm, query not in map (" + std::to_string(n_false_alarm) + ")",
         LegendEntry::kDot}};
  } else {
    legend = {{kBlue, "reported match", LegendEntry::kDot}};
  }
  const int legend_width = options.width - 24;
  const int legend_height = LegendHeight(legend, legend_width);
  const int height = PictureHeight(options.height, legend_height);
  cv::Mat img(height, options.width, CV_8UC3, kWhite);
  Axes ax;
  ax.area = PlotArea(options.width, height, legend_height);
  const int64_t nq = std::max<int64_t>(1, static_cast<int64_t>(outcomes.size()));
  ax.x_max = static_cast<double>(nq);
  ax.y_max = static_cast<double>(num_db_frames);
  // Query columns: first the queries the map does not show, whole columns grey; then the
  // ground-truth band of the others (their accepted frames), so a band is never painted over
  // by a neighbour's grey column when queries are narrower than a pixel.
  auto column = [&](size_t q) {
    const int x0 = ax.X(static_cast<double>(q));
    return std::make_pair(x0, std::max(x0 + 1, ax.X(static_cast<double>(q + 1))));
  };
  for (size_t q = 0; q < outcomes.size() && gt; ++q) {
    if (gt->InMap(q)) continue;
    const auto [x0, x1] = column(q);
    cv::rectangle(img, cv::Rect(x0, ax.area.y, x1 - x0, ax.area.height), kNotInMap, cv::FILLED);
  }
  for (size_t q = 0; q < outcomes.size() && gt; ++q) {
    const auto [x0, x1] = column(q);
    for (int64_t t : gt->true_db[q]) {
      const double lo = std::max<double>(0, t - options.tolerance);
      const double hi = std::min<double>(num_db_frames, t + options.tolerance + 1);
      if (hi <= lo) continue;
      const int y0 = ax.Y(hi), y1 = std::max(ax.Y(hi) + 1, ax.Y(lo));
      cv::rectangle(img, cv::Rect(x0, y0, x1 - x0, y1 - y0), kBand, cv::FILLED);
    }
  }
  DrawAxes(img, ax, NiceStep(ax.x_max, 10), NiceStep(ax.y_max, 10), 0, 0, "query frame",
           "database frame", false);
  const double cell = std::min(static_cast<double>(ax.area.width) / nq,
                               static_cast<double>(ax.area.height) / num_db_frames);
  const int radius = std::clamp(static_cast<int>(cell / 2), 2, 5);
  for (size_t q = 0; q < outcomes.size(); ++q) {
    const QueryOutcome& o = outcomes[q];
    if (!o.reported || o.best_frame < 0) continue;
    cv::Scalar color = kBlue;
    if (gt) {
      color = !gt->InMap(q)                                     ? kOrange
              : gt->Accepts(q, o.best_frame, options.tolerance) ? kGreen
                                                                : kRed;
    }
    const cv::Point c(ax.X(q + 0.5), ax.Y(o.best_frame + 0.5));
    cv::circle(img, c, radius, color, cv::FILLED, cv::LINE_AA);
  }
  TextCentered(img, options.title, options.width / 2, 26, 0.6, kBlack, 1);
  DrawLegend(img, legend, 12, ax.area.y + ax.area.height + 62, legend_width);
  return WritePng(path, img);
}

Status WritePrCurvePlot(const std::string& path, const Evaluation& e,
                        const PrPlotOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  // The hindsight point (the curve point whose threshold the evaluation names).
  const PrPoint* hindsight = nullptr;
  if (std::isfinite(e.hindsight_threshold) && e.hindsight_inmap_recall > 0) {
    for (const PrPoint& p : e.pr_curve) {
      if (p.min_score > e.hindsight_threshold && p.threshold <= e.hindsight_threshold) {
        hindsight = &p;
      }
    }
  }
  auto num = [](double v) { return std::isfinite(v) ? FixedNum(v, 3) : std::string("n/a"); };
  std::vector<LegendEntry> legend;
  legend.push_back({kBlue, "paper: a wrong in-map report is no miss (AUC " + num(e.auc_pr) + ")",
                    LegendEntry::kNone, true});
  legend.push_back(
      {kOrange,
       "literature: recall = TP / in-map queries (AP " + num(e.lit_average_precision) + ")",
       LegendEntry::kNone, true});
  const bool operating = std::isfinite(e.precision) && std::isfinite(e.recall) && e.tp + e.fp > 0;
  if (operating) {
    legend.push_back({kRed,
                      "circles: operating point, false alarms " + std::to_string(e.false_alarms) +
                          " (rate " + num(e.false_alarm_rate) + "), in-map P " +
                          num(e.inmap_precision) + ", R " + num(e.inmap_recall),
                      LegendEntry::kNone, true});
  }
  if (hindsight != nullptr) {
    legend.push_back({kBlack,
                      "square: best threshold with hindsight (false alarms <= " +
                          FixedNum(e.goal_max_false_alarm_rate, 2) +
                          ", in-map P >= " + FixedNum(e.goal_min_inmap_precision, 2) +
                          "): in-map R " + num(e.hindsight_inmap_recall) + " at " +
                          FixedNum(e.hindsight_threshold, 4),
                      LegendEntry::kNone, true});
  }
  const int legend_width = options.width - 24;
  const int legend_height = LegendHeight(legend, legend_width);
  const int height = PictureHeight(options.height, legend_height);
  cv::Mat img(height, options.width, CV_8UC3, kWhite);
  Axes ax;
  ax.area = PlotArea(options.width, height, legend_height);
  DrawAxes(img, ax, 0.1, 0.1, 1, 1, "recall", "precision", true);
  // Step curves in the order of the points (increasing recall), starting at recall 0: the
  // paper's recall (a wrong in-map report is an FP only) and the literature's (TP / in-map
  // queries: a wrong in-map report is an FP and a miss), over the same thresholds.
  if (!e.pr_curve.empty()) {
    // The literature's first: where the two coincide, the paper's thinner line stays visible.
    for (const bool literature : {true, false}) {
      auto recall = [&](const PrPoint& p) { return literature ? p.lit_recall : p.recall; };
      if (!std::isfinite(recall(e.pr_curve.front()))) continue;  // No in-map query.
      const cv::Scalar& color = literature ? kOrange : kBlue;
      std::vector<cv::Point> pts;
      pts.emplace_back(ax.X(0.0), ax.Y(e.pr_curve.front().precision));
      for (const PrPoint& p : e.pr_curve) {
        pts.emplace_back(ax.X(recall(p)), pts.back().y);
        pts.emplace_back(ax.X(recall(p)), ax.Y(p.precision));
      }
      cv::polylines(img, pts, false, color, literature ? 3 : 1, cv::LINE_AA);
      for (const PrPoint& p : e.pr_curve) {
        cv::circle(img, {ax.X(recall(p)), ax.Y(p.precision)}, 2, color, cv::FILLED, cv::LINE_AA);
      }
    }
  } else {
    TextCentered(img, "no query had a candidate", ax.area.x + ax.area.width / 2,
                 ax.area.y + ax.area.height / 2, 0.6, kRed);
  }
  // The matcher's own operating point, on both curves.
  if (operating) {
    cv::circle(img, {ax.X(e.recall), ax.Y(e.precision)}, 7, kRed, 2, cv::LINE_AA);
    if (std::isfinite(e.lit_recall)) {
      cv::circle(img, {ax.X(e.lit_recall), ax.Y(e.lit_precision)}, 7, kRed, 2, cv::LINE_AA);
    }
  }
  if (hindsight != nullptr) {
    const cv::Point c(ax.X(hindsight->lit_recall), ax.Y(hindsight->precision));
    cv::rectangle(img, cv::Rect(c.x - 6, c.y - 6, 13, 13), kBlack, 2, cv::LINE_AA);
  }
  TextCentered(img, options.title, options.width / 2, 26, 0.6, kBlack);
  DrawLegend(img, legend, 12, ax.area.y + ax.area.height + 62, legend_width);
  return WritePng(path, img);
}

}  // namespace mpr::match
