// Pictures of an evaluation, drawn with OpenCV and written as PNG (atomically: a temporary
// file renamed onto the path).
//  - The query-by-database picture (as the paper's Figure 10, Cheng et al. 2019): x = query
//    frame, y = database frame (origin bottom left); the ground-truth band (accepted frames,
//    true index +- tolerance) shaded light blue; each reported match a dot, green for a TP,
//    red for an FP; axes with ticks and labels, a legend and a title.
//  - The precision-recall curve over the threshold (evaluation.h), recall on x, precision on y,
//    both [0, 1] with ticks every 0.1; the matcher's own operating point circled; AUC in the
//    title.
// Pure functions (they only write the output file); thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/import/ground_truth.h"
#include "mpr/map/core/status.h"
#include "mpr/match/eval/evaluation.h"

namespace mpr::match {

struct MatrixPlotOptions {
  int width = 900;    ///< Image width, px, in [200, 8000].
  int height = 800;   ///< Image height, px, in [200, 8000].
  int tolerance = 5;  ///< Half-width of the ground-truth band, frames, >= 0.
  std::string title = "query-by-database matches";  ///< Drawn at the top (ASCII).

  Status Validate() const;
};

/// Draws the query-by-database picture of `outcomes` (one per query) against a map of
/// `num_db_frames` frames and writes it to `path` (PNG). `gt` may be nullptr (no band, every
/// reported match drawn in blue); otherwise it must have outcomes.size() queries.
Status WriteMatchMatrixPlot(const std::string& path, const std::vector<QueryOutcome>& outcomes,
                            const map::GroundTruth* gt, int64_t num_db_frames,
                            const MatrixPlotOptions& options = {});

struct PrPlotOptions {
  int width = 700;                                            ///< Image width, px, in [200, 8000].
  int height = 600;                                           ///< Image height, px, in [200, 8000].
  std::string title = "precision-recall over the threshold";  ///< AUC is appended.

  Status Validate() const;
};

/// Draws the PR curve of `evaluation` and writes it to `path` (PNG).
Status WritePrCurvePlot(const std::string& path, const Evaluation& evaluation,
                        const PrPlotOptions& options = {});

}  // namespace mpr::match
