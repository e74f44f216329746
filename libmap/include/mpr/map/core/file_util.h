// File helpers shared by every writer: atomic output and content hashes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map {

/// An output file written under a temporary name in the same directory as `final_path` and
/// renamed onto it only by Commit(). If the object is destroyed without Commit() (error, early
/// return, exception) the temporary file is removed, so `final_path` never holds a partial file.
/// A SIGKILL can leave the temporary file (named "<final>.tmp-<pid>-<n>") but never a partial
/// final file. Temporary files created by this process are also removed on SIGINT / SIGTERM
/// when InstallCleanupSignalHandlers() was called. Not thread-safe per object.
class AtomicOutput {
 public:
  /// Picks the temporary name; does not create anything. (A final_path that is a symbolic link
  /// is replaced by the new file, the link's target left as it was: a signature beside the
  /// name given, MAP.sig, stays the one that name's content is checked against.)
  explicit AtomicOutput(std::string final_path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  /// Path to write to (the temporary file).
  const std::string& temp_path() const { return temp_path_; }
  const std::string& final_path() const { return final_path_; }
  /// fsyncs the temporary file (once: Commit does not repeat it). Error names final_path.
  Status Flush();
  /// Flushes (if not yet) and renames the temporary file onto final_path. A final_path that
  /// exists and is not a regular file (a device such as /dev/null, a pipe, a folder) is refused
  /// (IoError): the rename would replace it. The new file takes the permission bits of the one
  /// it replaces where the file system allows (its owner is the writer's).
  Status Commit();

 private:
  std::string final_path_;
  std::string temp_path_;
  bool committed_ = false;
  bool flushed_ = false;
};

/// Writes `contents` atomically to `path` (via AtomicOutput).
Status WriteFileAtomically(const std::string& path, const std::string& contents);

/// A set of output files that appear together or not at all: Write() puts each under a
/// temporary name beside its final path (an AtomicOutput); Commit() renames them all onto their
/// final paths. Destroyed without Commit() (an error part-way through an import), it removes the
/// temporary files and every final path keeps what it held before, so a failed re-run into a
/// folder leaves an earlier run's files as they were. Commit() first flushes every file and
/// checks every final path (a final path that exists and is not a regular file is refused before
/// anything is renamed); a rename that still fails part-way leaves the files before it renamed
/// and is reported naming the file. The signal handlers of InstallCleanupSignalHandlers() know
/// only the first 64 live temporary files of the process; a SIGKILL or SIGINT during a large
/// batch can leave hidden temporary files ("." + name + ".tmp-<pid>-<n>"), never a partial or
/// half-replaced final file. Not thread-safe per object.
class AtomicOutputBatch {
 public:
  AtomicOutputBatch() = default;
  AtomicOutputBatch(const AtomicOutputBatch&) = delete;
  AtomicOutputBatch& operator=(const AtomicOutputBatch&) = delete;
  AtomicOutputBatch(AtomicOutputBatch&&) = default;
  AtomicOutputBatch& operator=(AtomicOutputBatch&&) = default;

  /// Writes `size` bytes for `path` under its temporary name. Error names `path`.
  Status Write(const std::string& path, const void* data, size_t size);
  /// Renames every written file onto its final path; at most once.
  Status Commit();
  /// Files written so far.
  size_t size() const { return outputs_.size(); }

 private:
  std::vector<std::unique_ptr<AtomicOutput>> outputs_;
  bool committed_ = false;
};

/// Installs SIGINT/SIGTERM handlers that delete every live AtomicOutput temporary file and then
/// re-raise the signal with the default action (exit status 128+signal). Idempotent.
void InstallCleanupSignalHandlers();

/// Reads a whole file. Error names the path.
Result<std::string> ReadFileToString(const std::string& path);

/// Lowercase hex SHA-256 of a file's contents (streamed). Error names the path.
Result<std::string> Sha256File(const std::string& path);
/// Lowercase hex SHA-256 of a byte buffer.
std::string Sha256Hex(const void* data, size_t size);

/// True if both paths name the same existing file (same device and inode) or are equal after
/// normalisation; used to refuse "output == input".
bool SameFile(const std::string& a, const std::string& b);

/// For bytes that begin a JPEG stream (FF D8): walks its marker segments (each length-prefixed;
/// after a start of scan, the entropy-coded data to the next marker, with stuffed FF 00 bytes
/// and restart markers skipped; stray bytes before a marker skipped, as libjpeg does) and returns
/// OK once it reaches the end-of-image marker FF D9, whatever follows that. A stream that ends
/// first, or a segment that runs past the end, is kCorrupt naming `name` and its size. Bytes that
/// are not a JPEG stream: OK (the PNG and TIFF decoders report their own truncation). Needed
/// because libjpeg only warns ("Premature end of JPEG file") and OpenCV then returns the image with
/// its missing part filled in.
Status CheckJpegComplete(const std::string& name, const void* data, size_t size);

/// The most pixels an image may have to be decoded (2^28 = 16384 x 16384: above a 200 MP
/// phone photo, 16320 x 12240, and any video frame; 800 MB decoded as 8-bit BGR). A larger
/// image would need gigabytes before anything could refuse it (a 30000 x 30000 PNG decodes to
/// 2.7 GB).
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 28;

/// Checks image bytes before they are decoded: a JPEG stream as CheckJpegComplete; a PNG stream
/// chunk by chunk up to its IEND chunk (a stream that ends first, or a chunk that runs past the
/// end, is kCorrupt naming `name`: a truncated PNG, where OpenCV says only that it cannot read
/// the image); for either, the size its header gives (JPEG start of frame, PNG IHDR) must not
/// exceed `max_pixels` (kInvalidArgument naming the size and the limit). Other formats: OK (the
/// decoder reports its own errors, and OpenCV's limit, OPENCV_IO_MAX_IMAGE_PIXELS, applies).
Status CheckImageBytes(const std::string& name, const void* data, size_t size,
                       int64_t max_pixels = kMaxImagePixels);

/// Current UTC time as ISO 8601 ("2026-12-13T22:58:54Z").
std::string UtcNowIso8601();

}  // namespace mpr::map
