// Fuzz target: the traversal manifest parser (mpr::map::ReadManifest) on untrusted bytes, and,
// through LoadTraversal, the layout autodetection. Image checks are off (only existence), so the
// run measures the parser, not OpenCV's decoders.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/import/import.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const bool init = [] {
    // Image files a manifest may name (relative to its folder).
    for (const char* name : {"a.png", "b.png", "d.png", "ir.png"}) {
      mpr::fuzz::WriteScratchFile(name, reinterpret_cast<const uint8_t*>("x"), 1);
    }
    return true;
  }();
  (void)init;
  const std::string path = mpr::fuzz::WriteScratchFile("manifest.csv", data, size);
  mpr::map::LoadOptions options;
  options.check_images = false;
  (void)mpr::map::ReadManifest(path, options);
  (void)mpr::map::LoadTraversal(path, options);
  return 0;
}
