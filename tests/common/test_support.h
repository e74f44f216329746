// Shared test helpers: dataset location, temporary directories, small files.
#pragma once

#include <string>

#include <catch2/catch.hpp>

namespace mpr::test {

/// The datasets folder: env MPR_DATASETS_DIR, else the CMake cache entry MPR_DATASETS_DIR
/// (default ../shared/datasets beside the checkout). Absolute path, no trailing slash.
std::string DatasetsDir();

/// True when running in CI (env CI=true): missing datasets are then a failure, not a skip.
bool InCi();

/// True if `relative` exists under DatasetsDir(). Otherwise: in CI, a failed check naming the
/// path; elsewhere a warning saying the test is skipped. Use as
///   if (!mpr::test::HaveDataset("gardens_point/day_left.txt")) return;
bool HaveDataset(const std::string& relative);

/// Absolute path of a dataset file.
std::string DatasetPath(const std::string& relative);

/// Absolute path of a file in the source tree (e.g. "examples/route").
std::string SourcePath(const std::string& relative);

/// Writes `text` to `path` as is (binary), replacing the file; the test fails if it cannot.
void WriteText(const std::string& path, const std::string& text);

/// A fresh empty temporary directory, removed (recursively) on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  /// path() + "/" + name.
  std::string File(const std::string& name) const;

 private:
  std::string path_;
};

/// Switches the whole process to a locale whose decimal point is a comma and whose numbers are
/// grouped (de_DE.UTF-8: setlocale(LC_ALL) and the C++ global locale), as an app embedding the
/// libraries may (a Python program after locale.setlocale, a GUI after
/// std::locale::global(std::locale(""))); restores "C" and the classic locale on destruction.
/// A system without that locale gets one compiled by localedef into a temporary folder
/// (LOCPATH). active() is false when neither works: in CI a failed check, elsewhere a warning
/// that the test is skipped. Not thread-safe (the locale is the process's).
class CommaDecimalLocale {
 public:
  CommaDecimalLocale();
  ~CommaDecimalLocale();
  CommaDecimalLocale(const CommaDecimalLocale&) = delete;
  CommaDecimalLocale& operator=(const CommaDecimalLocale&) = delete;
  bool active() const { return active_; }

 private:
  TempDir dir_;
  bool active_ = false;
  bool set_locpath_ = false;
};

}  // namespace mpr::test
