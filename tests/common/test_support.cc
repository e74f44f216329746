#include "common/test_support.h"

#include <clocale>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <locale>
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

namespace {

constexpr const char* kCommaLocale = "de_DE.UTF-8";

bool SetCommaLocale() {
  if (!std::setlocale(LC_ALL, kCommaLocale)) return false;
  try {
    std::locale::global(std::locale(kCommaLocale));
  } catch (const std::exception&) {
    std::setlocale(LC_ALL, "C");
    return false;
  }
  return std::string(std::localeconv()->decimal_point) == ",";
}

}  // namespace

CommaDecimalLocale::CommaDecimalLocale() {
  active_ = SetCommaLocale();
  if (!active_) {
    // glibc reads LOCPATH at every setlocale: a locale compiled here is found by the next one.
    const std::string cmd =
        "localedef -i de_DE -f UTF-8 '" + dir_.File(kCommaLocale) + "' >/dev/null 2>&1";
    if (std::system(cmd.c_str()) == 0 && setenv("LOCPATH", dir_.path().c_str(), 1) == 0) {
      set_locpath_ = true;
      active_ = SetCommaLocale();
    }
  }
  if (active_) return;
  if (InCi()) {
    FAIL("no comma-decimal locale (" << kCommaLocale
                                     << "): install Debian's 'locales' (localedef) for this test");
  } else {
    WARN("SKIPPED: no comma-decimal locale (" << kCommaLocale << ") and localedef failed");
  }
}

CommaDecimalLocale::~CommaDecimalLocale() {
  std::locale::global(std::locale::classic());
  std::setlocale(LC_ALL, "C");
  if (set_locpath_) unsetenv("LOCPATH");
}

}  // namespace mpr::test
