#include "tool_common.h"

#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <system_error>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"

namespace mpr::tools {
namespace {
double NowSeconds() {
  using Clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}
}  // namespace

namespace {
CLI::Validator FiniteCheck(bool allow_zero) {
  return CLI::Validator(
      [allow_zero](std::string& text) -> std::string {
        const std::string rule = allow_zero ? ">= 0" : "> 0";
        char* end = nullptr;
        errno = 0;
        const double v = std::strtod(text.c_str(), &end);
        const bool parsed = !text.empty() && end == text.c_str() + text.size() && errno == 0;
        if (!parsed || !std::isfinite(v) || v < 0 || (v == 0 && !allow_zero)) {
          return "'" + text + "' must be a finite number " + rule;
        }
        return std::string();
      },
      allow_zero ? "NUMBER>=0" : "NUMBER>0");
}
}  // namespace

CLI::Validator FinitePositive() { return FiniteCheck(false); }
CLI::Validator FiniteNonNegative() { return FiniteCheck(true); }

int Fail(const std::string& message) {
  std::fprintf(stderr, "error: %s\n", message.c_str());
  return kExitError;
}

int Fail(const map::Status& status) { return Fail(status.message()); }

std::string JoinNames(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

std::string FileSize(int64_t bytes) {
  if (bytes < 0) return "?";
  if (bytes < 1024) return std::to_string(bytes) + " B";
  if (bytes < 1024 * 1024) return map::FixedNum(static_cast<double>(bytes) / 1024.0, 1) + " KiB";
  return map::FixedNum(static_cast<double>(bytes) / (1024.0 * 1024.0), 2) + " MiB";
}

std::vector<std::string> SplitList(const std::string& text) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, ',')) {
    const size_t a = item.find_first_not_of(' '), b = item.find_last_not_of(' ');
    if (a != std::string::npos) out.push_back(item.substr(a, b - a + 1));
  }
  return out;
}

void Warn(const std::string& message) { std::fprintf(stderr, "warning: %s\n", message.c_str()); }

int RunTool(CLI::App& app, int argc, char** argv, const std::function<int()>& body) {
  map::SkipHdf5ShutdownAtExit();  // Before any HDF5 use: a full disk must end in exit 1.
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  // Every tool writes its outputs through temporary files: SIGINT / SIGTERM / SIGHUP remove
  // them (a live stream then installs its own stop handler over these).
  map::InstallCleanupSignalHandlers();
  int rc = 0;
  try {
    rc = body();
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  // Results printed to standard output (JSON reports, streamed rows) are output too: a full disk
  // or a closed pipe there must not end in success.
  errno = 0;
  std::cout.flush();
  const bool cout_failed = std::cout.fail();
  if ((std::fflush(stdout) != 0 || std::ferror(stdout) != 0 || cout_failed) && rc == 0) {
    return Fail(std::string("writing to standard output failed") +
                (errno != 0 ? std::string(": ") + std::strerror(errno) : std::string()));
  }
  return rc;
}

bool StderrIsTerminal() { return isatty(STDERR_FILENO) == 1; }

Progress::Progress(std::string label, size_t total, bool quiet)
    : label_(std::move(label)),
      total_(total),
      quiet_(quiet),
      tty_(StderrIsTerminal()),
      start_s_(NowSeconds()) {}

void Progress::Update(size_t done) {
  if (quiet_) return;
  const double now = NowSeconds();
  const double min_interval = tty_ ? 0.1 : 5.0;
  if (now - last_print_s_ < min_interval && done != total_) return;
  last_print_s_ = now;
  const double elapsed = now - start_s_;
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  const double eta = rate > 0 && total_ >= done ? (total_ - done) / rate : 0.0;
  const double frac = total_ ? static_cast<double>(done) / total_ : 1.0;
  if (tty_) {
    const int width = 30;
    const int filled = static_cast<int>(std::round(frac * width));
    std::string bar(filled, '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "\r%s [%s] %zu/%zu %.1f/s ETA %.0fs ", label_.c_str(), bar.c_str(), done,
                 total_, rate, eta);
  } else {
    std::fprintf(stderr, "%s: %zu/%zu (%.0f%%) %.1f/s ETA %.0fs\n", label_.c_str(), done, total_,
                 100.0 * frac, rate, eta);
  }
  std::fflush(stderr);
}

void Progress::Finish() {
  if (!quiet_ && tty_) std::fprintf(stderr, "\n");
}

map::Status CheckOutputs(const std::vector<OutputFile>& outputs,
                         const std::vector<std::string>& inputs) {
  namespace fs = std::filesystem;
  for (size_t i = 0; i < outputs.size(); ++i) {
    const OutputFile& o = outputs[i];
    if (o.path.empty()) continue;
    const std::string what = o.option + " " + o.path;
    const fs::path parent = fs::path(o.path).parent_path();
    std::error_code ec;
    if (!o.creates_folder && !parent.empty() && !fs::is_directory(parent, ec)) {
      return map::Status::NotFound(what + ": the folder " + parent.string() + " does not exist");
    }
    if (fs::is_directory(o.path, ec)) {
      return map::Status::InvalidArgument(what + ": is a folder, not a file");
    }
    if (!o.streamed && fs::exists(o.path, ec) && !fs::is_regular_file(o.path, ec)) {
      return map::Status::InvalidArgument(
          what +
          ": is not a regular file (a device or pipe); outputs are written atomically, "
          "which would replace it");
    }
    for (size_t k = 0; k < i; ++k) {
      if (!outputs[k].path.empty() && map::SameFile(outputs[k].path, o.path)) {
        return map::Status::InvalidArgument(what + ": also named by " + outputs[k].option);
      }
    }
    for (const std::string& in : inputs) {
      if (!in.empty() && map::SameFile(in, o.path)) {
        return map::Status::InvalidArgument(what + ": is an input of this run (" + in +
                                            "); it would be replaced");
      }
    }
  }
  return map::Status::Ok();
}

}  // namespace mpr::tools
