#include "common/test_support.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

namespace fs = std::filesystem;

namespace mpr::test {

std::string DatasetsDir() {
  const char* env = std::getenv("MPR_DATASETS_DIR");
  std::string dir = (env && *env) ? env : MPR_DEFAULT_DATASETS_DIR;
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::path(dir), ec);
  std::string out = ec ? dir : p.string();
  while (out.size() > 1 && out.back() == '/') out.pop_back();
  return out;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  INFO("writing " << path);
  REQUIRE(out.good());
}

bool InCi() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}

std::string DatasetPath(const std::string& relative) { return DatasetsDir() + "/" + relative; }

bool HaveDataset(const std::string& relative) {
  const std::string path = DatasetPath(relative);
  if (fs::exists(path)) return true;
  if (InCi()) {
    FAIL("dataset missing in CI: " << path << " (set MPR_DATASETS_DIR)");
  } else {
    WARN("SKIPPED: dataset not found: " << path << " (set MPR_DATASETS_DIR)");
  }
  return false;
}

std::string SourcePath(const std::string& relative) {
  return std::string(MPR_SOURCE_DIR) + "/" + relative;
}

TempDir::TempDir() {
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    fs::path p = fs::temp_directory_path() / ("mpr-test-" + std::to_string(rd()));
    std::error_code ec;
    if (fs::create_directory(p, ec)) {
      path_ = p.string();
      return;
    }
  }
  FAIL("cannot create a temporary directory");
}

TempDir::~TempDir() {
  std::error_code ec;
  if (!path_.empty()) fs::remove_all(path_, ec);
}

std::string TempDir::File(const std::string& name) const { return path_ + "/" + name; }

}  // namespace mpr::test
