// Pictures of a tuning run (WriteTunePlots, tuning.h): simple OpenCV line and bar charts with
// labelled axes, drawn off-screen and written as PNG. No windows are opened.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/tune/tuning.h"

namespace mpr::match {
namespace {

using map::FixedNum;

constexpr int kWidth = 800, kHeight = 520;
constexpr int kLeft = 100, kRight = 30, kTop = 50, kBottom = 70;
const cv::Scalar kWhite(255, 255, 255), kBlack(0, 0, 0), kGrey(200, 200, 200);
const cv::Scalar kBlue(180, 90, 20), kRed(40, 40, 220), kOrange(0, 140, 255);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

void Text(cv::Mat* img, const std::string& s, cv::Point at, double scale, const cv::Scalar& color,
          bool center = false) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  if (center) at.x -= sz.width / 2;
  cv::putText(*img, s, at, kFont, scale, color, 1, cv::LINE_AA);
}

// A plotting frame with axes, grid and tick labels for x in [x0, x1], y in [y0, y1].
struct Frame {
  cv::Mat img;
  double x0, x1, y0, y1;
  cv::Point Map(double x, double y) const {
    const double fx = (x - x0) / (x1 - x0), fy = (y - y0) / (y1 - y0);
    return {kLeft + static_cast<int>(std::lround(fx * (kWidth - kLeft - kRight))),
            kHeight - kBottom - static_cast<int>(std::lround(fy * (kHeight - kTop - kBottom)))};
  }
};

Frame MakeFrame(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                double x0, double x1, double y0, double y1, int x_ticks, int x_decimals) {
  Frame f{cv::Mat(kHeight, kWidth, CV_8UC3, kWhite), x0, x1, y0, y1};
  if (f.x1 <= f.x0) f.x1 = f.x0 + 1;
  if (f.y1 <= f.y0) f.y1 = f.y0 + 1;
  for (int k = 0; k <= 5; ++k) {
    const double y = f.y0 + (f.y1 - f.y0) * k / 5.0;
    cv::line(f.img, f.Map(f.x0, y), f.Map(f.x1, y), kGrey, 1);
    Text(&f.img, FixedNum(y, 2), f.Map(f.x0, y) + cv::Point(-55, 5), 0.45, kBlack);
  }
  for (int k = 0; k <= x_ticks; ++k) {
    const double x = f.x0 + (f.x1 - f.x0) * k / x_ticks;
    cv::line(f.img, f.Map(x, f.y0), f.Map(x, f.y1), kGrey, 1);
    Text(&f.img, FixedNum(x, x_decimals), f.Map(x, f.y0) + cv::Point(0, 20), 0.45, kBlack, true);
  }
  cv::rectangle(f.img, f.Map(f.x0, f.y1), f.Map(f.x1, f.y0), kBlack, 1);
  Text(&f.img, title, {kWidth / 2, 30}, 0.65, kBlack, true);
  Text(&f.img, xlabel, {kLeft + (kWidth - kLeft - kRight) / 2, kHeight - 20}, 0.55, kBlack, true);
  // Vertical y label: draw horizontally into a strip and rotate it.
  cv::Mat strip(30, kHeight - kTop - kBottom, CV_8UC3, kWhite);
  Text(&strip, ylabel, {strip.cols / 2, 20}, 0.55, kBlack, true);
  cv::Mat rotated;
  cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  rotated.copyTo(f.img(cv::Rect(5, kTop, rotated.cols, rotated.rows)));
  return f;
}

// Encodes `img` as PNG into `batch` (written under a temporary name; the caller commits).
Status Save(const cv::Mat& img, const std::string& path, map::AtomicOutputBatch* batch) {
  std::vector<uchar> buf;
  try {
    if (!cv::imencode(".png", img, buf)) return Status::IoError(path + ": PNG encoding failed");
  } catch (const cv::Exception& e) {
    return Status::IoError(path + ": PNG encoding failed: " + e.what());
  }
  return batch->Write(path, buf.data(), buf.size());
}

Status SweepPlot(const std::vector<SweepPoint>& pts, bool by_v_min, double chosen,
                 const std::string& metric, const std::string& path,
                 map::AtomicOutputBatch* batch) {
  double x0 = 1e300, x1 = -1e300, y1 = 0.0;
  for (const auto& p : pts) {
    const double x = by_v_min ? p.v_min : p.n_q;
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    y1 = std::max({y1, p.fitness, p.max_f1});
  }
  y1 = std::min(1.0, std::ceil(y1 * 10 + 0.5) / 10);
  const std::string xl = by_v_min ? "v_min  (v_max = 1 / v_min)" : "n_q (queries in the window)";
  Frame f = MakeFrame(by_v_min ? "Fitness vs v_min" : "Fitness vs n_q", xl, "F1 / fitness", x0, x1,
                      0.0, y1, by_v_min ? 13 : 8, by_v_min ? 2 : 0);
  auto draw = [&](bool fit, const cv::Scalar& color) {
    for (size_t k = 0; k < pts.size(); ++k) {
      const double x = by_v_min ? pts[k].v_min : pts[k].n_q;
      const cv::Point p = f.Map(x, fit ? pts[k].fitness : pts[k].max_f1);
      if (k > 0) {
        const double xp = by_v_min ? pts[k - 1].v_min : pts[k - 1].n_q;
        cv::line(f.img, f.Map(xp, fit ? pts[k - 1].fitness : pts[k - 1].max_f1), p, color, 2,
                 cv::LINE_AA);
      }
      cv::circle(f.img, p, 3, color, cv::FILLED, cv::LINE_AA);
    }
  };
  draw(false, kBlue);
  if (metric != "f1") draw(true, kOrange);
  cv::line(f.img, f.Map(chosen, 0.0), f.Map(chosen, y1), kRed, 1, cv::LINE_AA);
  Text(&f.img, "chosen " + (by_v_min ? FixedNum(chosen, 2) : FixedNum(chosen, 0)),
       f.Map(chosen, y1) + cv::Point(5, 15), 0.45, kRed);
  Text(&f.img, "blue: max F1 over t", {kLeft + 10, kTop + 20}, 0.45, kBlue);
  if (metric != "f1")
    Text(&f.img, "orange: fitness (" + metric + ")", {kLeft + 10, kTop + 40}, 0.45, kOrange);
  return Save(f.img, path, batch);
}

}  // namespace

Result<std::vector<std::string>> WriteTunePlots(const TuneResult& r, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::IoError(dir + ": cannot create directory: " + ec.message());
  const std::string& metric = r.fitness_metric;
  map::AtomicOutputBatch batch;  // Every picture, or none (earlier ones kept as they were).
  std::vector<std::string> names;
  if (!r.v_sweep.empty()) {
    MPR_RETURN_IF_ERROR(
        SweepPlot(r.v_sweep, true, r.params.v_min, metric, dir + "/f1_vs_vmin.png", &batch));
    names.push_back("f1_vs_vmin.png");
  }
  if (!r.n_q_sweep.empty()) {
    MPR_RETURN_IF_ERROR(
        SweepPlot(r.n_q_sweep, false, r.params.n_q, metric, dir + "/f1_vs_nq.png", &batch));
    names.push_back("f1_vs_nq.png");
  }
  {
    Frame f = MakeFrame("Precision-recall over the threshold t (training queries)", "recall",
                        "precision", 0.0, 1.0, 0.0, 1.0, 10, 1);
    for (size_t k = 1; k < r.pr_curve.size(); ++k) {
      cv::line(f.img, f.Map(r.pr_curve[k - 1].recall, r.pr_curve[k - 1].precision),
               f.Map(r.pr_curve[k].recall, r.pr_curve[k].precision), kBlue, 2, cv::LINE_AA);
    }
    const cv::Point c = f.Map(r.chosen.recall, r.chosen.precision);
    cv::circle(f.img, c, 7, kRed, 2, cv::LINE_AA);
    const std::string label =
        "t = " + FixedNum(r.threshold, 3) + "  P = " + FixedNum(r.chosen.precision, 3) +
        "  R = " + FixedNum(r.chosen.recall, 3) + "  F1 = " + FixedNum(r.chosen.f1, 3);
    Text(&f.img, label, {kLeft + 10, kHeight - kBottom - 15}, 0.5, kRed);
    MPR_RETURN_IF_ERROR(Save(f.img, dir + "/pr_curve.png", &batch));
    names.push_back("pr_curve.png");
  }
  {
    const size_t n = r.channels.size();
    double wmax = 0.0, pmax = 0.0;
    for (size_t c = 0; c < n; ++c) {
      wmax = std::max(wmax, r.params.weights[c]);
      pmax = std::max(pmax, PaperWeight(r.channels[c]));
    }
    Frame f = MakeFrame("Fusion weights (tuned: blue; paper Table 3 scaled to the same max: grey)",
                        "channel", "weight", 0.0, static_cast<double>(n), 0.0,
                        std::max(1e-9, wmax) * 1.1, 1, 0);
    // Replace the numeric x ticks by channel names.
    cv::rectangle(f.img, cv::Point(kLeft - 20, kHeight - kBottom + 2),
                  cv::Point(kWidth, kHeight - kBottom + 30), kWhite, cv::FILLED);
    const double slot = 1.0;
    for (size_t c = 0; c < n; ++c) {
      const double x = c * slot;
      const double w = r.params.weights[c];
      cv::rectangle(f.img, f.Map(x + 0.15, w), f.Map(x + 0.5, 0.0), kBlue, cv::FILLED);
      Text(&f.img, FixedNum(w, 3), f.Map(x + 0.32, w) + cv::Point(0, -6), 0.45, kBlack, true);
      const double paper = PaperWeight(r.channels[c]);
      if (paper > 0 && pmax > 0) {
        const double pw = paper / pmax * wmax;
        cv::rectangle(f.img, f.Map(x + 0.55, pw), f.Map(x + 0.85, 0.0), kGrey, cv::FILLED);
      }
      Text(&f.img, r.channels[c], f.Map(x + 0.5, 0.0) + cv::Point(0, 20), 0.5, kBlack, true);
    }
    MPR_RETURN_IF_ERROR(Save(f.img, dir + "/weights.png", &batch));
    names.push_back("weights.png");
  }
  MPR_RETURN_IF_ERROR(batch.Commit());
  return names;
}

}  // namespace mpr::match
