// Query frames arriving one at a time as traversal-manifest rows (schemas/traversal_manifest.md),
// e.g. on a camera process's stdout piped into `mapmatch --stdin`, and loading a frame's images
// for the matcher.
//
// The row format is the manifest's: the same columns, names and checks, one frame per line
// after a header line; `#` comments and blank lines are skipped. Unlike a manifest file, a
// quoted field cannot span lines (each line is one row, so a stream can be answered row by
// row), and image files are only opened when the frame is loaded. Relative image paths are
// resolved against `base_dir`. Not thread-safe (it remembers the frame ids seen, to refuse a
// duplicate as the manifest reader does).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {

class ManifestRowParser {
 public:
  /// Parses the header line (columns identified by name, any order; unknown, duplicate or
  /// missing required columns are errors naming `source`:`line_number`).
  static Result<ManifestRowParser> Create(const std::string& header_line, int64_t line_number,
                                          const std::string& base_dir,
                                          const std::string& source = "stdin");
  /// Parses one row. Returns std::nullopt for a comment or blank line. Errors name
  /// `source`:`line_number` and the column.
  Result<std::optional<map::TraversalFrame>> ParseRow(const std::string& line, int64_t line_number);

 private:
  ManifestRowParser() = default;
  std::string base_dir_;
  std::string source_;
  std::vector<std::string> columns_;
  std::set<std::string> seen_ids_;
};

/// Splits one CSV line (RFC 4180 quoting within the line; unquoted fields trimmed of spaces).
/// Errors: an unterminated quote, text after a closing quote.
Result<std::vector<std::string>> SplitCsvLine(const std::string& line);

/// Loads the images of `frame` that the modalities in `needed` use (LoadImage: types checked)
/// into a QueryFrame with the frame's id and fix. A needed modality without a path, or an
/// unreadable image, is an error naming the frame and the path.
Result<QueryFrame> LoadQueryFrame(const map::TraversalFrame& frame,
                                  const std::vector<Modality>& needed);

/// The modalities the matcher's searched channels (weight > 0) describe.
std::vector<Modality> NeededModalities(const Matcher& matcher);

/// Runs every frame of `traversal` through `matcher`, in order (the matcher is not Reset first).
/// A frame whose images cannot be loaded gives an error result (status kError, message naming
/// the frame and file) and the walk continues. `progress(done, total)` is called after each
/// frame if set. Never throws.
std::vector<MatchResult> MatchTraversal(Matcher& matcher, const map::Traversal& traversal,
                                        const std::function<void(size_t, size_t)>& progress = {});

}  // namespace mpr::match
