// Pictures of an evaluation, drawn with OpenCV and written as PNG (atomically: a temporary
// file renamed onto the path).
//  - The query-by-database picture (as the paper's Figure 10, Cheng et al. 2019): x = query
//    frame, y = database frame (origin bottom left); the ground-truth band (accepted frames,
//    true index +- tolerance) shaded light blue, the columns of queries the map does not show
//    (empty set) light grey; each reported match a dot: green at the right place, red at a
//    wrong place of an in-map query, orange for a false alarm (a report on a not-in-map
//    query); axes with ticks and labels, a legend with the counts and a title.
//  - The precision-recall curve over the threshold (evaluation.h), recall on x, precision on y,
//    both [0, 1] with ticks every 0.1: the paper's recall in blue (its AUC in the legend) and
//    the literature's (TP / in-map queries) in orange (its AP); the matcher's own operating
//    point circled on both, with its false alarms and in-map precision / recall; the best
//    threshold with hindsight under the goals (Evaluation::hindsight_*) a black square on the
//    literature's curve.
// Pure functions (they only write the output file); thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/match/eval/evaluation.h"

namespace mpr::match {

struct MatrixPlotOptions {
  int width = 900;    ///< Image width, px, in [200, 8000].
  int height = 800;   ///< Image height, px, in [200, 8000]; taller if the legend needs it.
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
  int width = 700;   ///< Image width, px, in [200, 8000].
  int height = 600;  ///< Image height, px, in [200, 8000]; taller if the legend needs it.
  std::string title = "precision-recall over the threshold";  ///< AUC is appended.

  Status Validate() const;
};

/// Draws the PR curve of `evaluation` and writes it to `path` (PNG).
Status WritePrCurvePlot(const std::string& path, const Evaluation& evaluation,
                        const PrPlotOptions& options = {});

}  // namespace mpr::match
