// Helpers shared by the command-line tools: uniform error reporting and exit codes.
// Exit codes: 0 ok, 1 data or runtime error, CLI11's own codes (>= 100) for usage errors.
#pragma once

#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "mpr/map/core/status.h"

namespace mpr::tools {

inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;

/// Prints "error: <message>" to stderr and returns kExitError.
int Fail(const std::string& message);
/// Prints the status as "error: <message>" and returns kExitError.
int Fail(const map::Status& status);
/// Prints "warning: <message>" to stderr.
void Warn(const std::string& message);

/// Parses with CLI11 and runs `body`; catches CLI11 parse errors (their exit codes) and any
/// exception once (exit 1), so each tool's main is `return RunTool(app, argc, argv, body)`.
/// Before `body` it installs map::InstallCleanupSignalHandlers(): an interrupted tool leaves
/// no temporary file of its outputs behind.
int RunTool(CLI::App& app, int argc, char** argv, const std::function<int()>& body);

/// Checks of numeric options whose message states the rule ("0 must be a finite number > 0");
/// CLI11's PositiveNumber / NonNegativeNumber print a range up to 1.8e308 and accept inf.
CLI::Validator FinitePositive();
CLI::Validator FiniteNonNegative();

/// A file size for the tools' summaries: "512 B", "1.5 KiB", "2.25 MiB" (MiB above 1 MiB);
/// "?" for a negative (unknown) size.
std::string FileSize(int64_t bytes);

/// Names for the tools' summaries, ", "-separated, in order ("" for none).
std::string JoinNames(const std::vector<std::string>& names);

/// The items of a comma-separated list option, in order, each without the spaces around it,
/// empty items dropped ("a, ,b" -> {"a", "b"}; "gist/color, ldb/color" as written by hand).
std::vector<std::string> SplitList(const std::string& text);

/// An output file named on the command line: its option and path ("" = not asked for).
struct OutputFile {
  std::string option;
  std::string path;
  bool creates_folder = false;  ///< The tool makes a missing folder itself (no folder check).
  /// Written in place as it goes, not atomically (a live stream): a device or pipe is fine.
  bool streamed = false;
};

/// Checks, before any work, the outputs a tool was asked to write: each one's folder exists,
/// no output is one of `inputs` (files the tool reads, including the images a traversal names;
/// "" ignored; links and hard links are followed) or another output. Writing happens
/// atomically later, so a bad path would otherwise fail only after the whole job, and an
/// output named like an input would replace it. Errors name the option and the path.
map::Status CheckOutputs(const std::vector<OutputFile>& outputs,
                         const std::vector<std::string>& inputs);

/// True when stderr is a terminal (progress bars only then).
bool StderrIsTerminal();

/// Progress reporter for long jobs: a bar with rate and ETA on a terminal, a plain line every
/// few seconds otherwise, nothing when quiet. Call Update(done) from one thread.
class Progress {
 public:
  Progress(std::string label, size_t total, bool quiet);
  void Update(size_t done);
  /// Same, also setting the total (for jobs whose size is known only once they run).
  void Update(size_t done, size_t total) {
    total_ = total;
    Update(done);
  }
  void Finish();

 private:
  std::string label_;
  size_t total_;
  bool quiet_;
  bool tty_;
  double start_s_;
  double last_print_s_ = -1e9;
};

}  // namespace mpr::tools
