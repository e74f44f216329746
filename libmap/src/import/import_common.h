// Private helpers shared by the traversal importers: paths, natural order, image checks.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/import/import.h"

namespace mpr::map::internal {

/// `p` made absolute against `base_dir` (if relative) and lexically normalised.
std::string AbsolutePath(const std::string& p, const std::string& base_dir);
/// Directory of a path (absolute, normalised).
std::string ParentDir(const std::string& path);
/// File name without directory and last extension.
std::string FileStem(const std::string& path);
/// Last path component (trailing slashes ignored).
std::string BaseName(const std::string& path);

/// Natural order: runs of digits compare by numeric value (then by length, so "01" > "1"),
/// everything else bytewise. A strict weak ordering.
bool NaturalLess(const std::string& a, const std::string& b);

/// True if the file name has an image extension OpenCV reads (.png .jpg .jpeg .bmp .tif .tiff
/// .ppm .pgm .pnm .webp .jp2 .exr .hdr), case-insensitive.
bool HasImageExtension(const std::string& name);

/// Image files (regular files with an image extension) of a folder, as file names, in
/// natural order. Error: not a folder / unreadable.
Result<std::vector<std::string>> ListImageFiles(const std::string& dir);

/// One entry of an image list file.
struct ListEntry {
  int line = 0;           ///< 1-based line in the list file (0 for folders).
  std::string as_listed;  ///< The text of the line (or the file name for a folder).
  std::string path;       ///< Absolute path.
};

/// Reads a list file (paths relative to its folder, '#' comments, blank lines skipped) or a
/// folder of images. `where` for errors is the list path. Error when the list is empty.
Result<std::vector<ListEntry>> ReadImageListOrFolder(const std::string& path);

/// Reads an image file once and decodes those bytes (cv::imdecode with `flags`), refusing a
/// truncated JPEG (CheckJpegComplete: libjpeg only warns, and OpenCV fills in the missing
/// rows). Errors: the file's read error; kCorrupt "'<path>': truncated JPEG: ..."; a decoder
/// exception "'<path>' cannot be decoded: ...". An empty Mat: no decoder could decode it.
Result<cv::Mat> ReadImageChecked(const std::string& path, int flags);

/// Checks one image: exists, is a regular file, and (check_images) OpenCV has a decoder for
/// its content; (decode_images) decodes fully. `kind` is "color"/"depth"/"infrared".
/// Error: "<where>: <kind> image '<path>' does not exist" / "... cannot be read: ...".
Status CheckImage(const std::string& path, const std::string& kind, const std::string& where,
                  const LoadOptions& options);

/// Checks all images of a traversal (see CheckImage); `where[k]` names frame k's origin
/// ("file:line"), or empty to use "frame <id>".
Status CheckTraversalImages(const Traversal& t, const std::vector<std::string>& where,
                            const LoadOptions& options);

/// Error on an empty traversal, an empty or duplicate frame id, an empty color path, or an
/// invalid fix; appends a warning for each timestamp that is smaller than its predecessor.
/// `where[k]` as above; `name` names the traversal source for the empty error.
Status CheckFramesAndWarn(const std::string& name, const std::vector<std::string>& where,
                          Traversal* t);

}  // namespace mpr::map::internal
