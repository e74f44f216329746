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

}  // namespace mpr::test
