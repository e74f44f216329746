// Fuzz target: the GNSS CSV of an image import (ImportImages with gnss_csv). The input is the
// CSV; the image list names three existing files (a.png, sub/b.png, c.png) so that rows can
// match by listed path, by path relative to the CSV and by bare file name.
#include <sys/stat.h>
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/import/import.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const bool init = [] {
    const uint8_t x = 'x';
    mkdir((mpr::fuzz::ScratchDir() + "/sub").c_str(), 0755);
    for (const char* name : {"a.png", "sub/b.png", "c.png"}) {
      mpr::fuzz::WriteScratchFile(name, &x, 1);
    }
    const std::string list = "a.png\nsub/b.png\n# comment\nc.png\n";
    mpr::fuzz::WriteScratchFile("images.txt", reinterpret_cast<const uint8_t*>(list.data()),
                                list.size());
    return true;
  }();
  (void)init;
  mpr::map::ImageImportOptions options;
  options.images = mpr::fuzz::ScratchDir() + "/images.txt";
  options.gnss_csv = mpr::fuzz::WriteScratchFile("gnss.csv", data, size);
  options.load.check_images = false;
  (void)mpr::map::ImportImages(options);
  return 0;
}
