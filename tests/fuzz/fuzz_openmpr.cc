// Fuzz target: the OpenMPR of.txt parser. The input becomes of.txt of a folder holding three
// frames (prefixes 1..3, each with color/depth/rightIR files); the rows are parsed by the
// importer's own parser (internal::ReadOfTxt) and the folder is imported with ImportOpenMpr
// (image checks off) and read as ground truth (ReadGroundTruth on of.txt).
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"
#include "import/openmpr_layout.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const bool init = [] {
    for (const char* p : {"1", "2", "3"}) {
      for (const char* suffix : {"color.png", "depth.png", "rightIR.png"}) {
        mpr::fuzz::WriteScratchFile(std::string(p) + suffix, reinterpret_cast<const uint8_t*>("x"),
                                    1);
      }
    }
    return true;
  }();
  (void)init;
  const std::string path = mpr::fuzz::WriteScratchFile("of.txt", data, size);
  (void)mpr::map::internal::ReadOfTxt(path);
  mpr::map::LoadOptions options;
  options.check_images = false;
  (void)mpr::map::ImportOpenMpr(mpr::fuzz::ScratchDir(), options);
  (void)mpr::map::ReadGroundTruth(path);
  return 0;
}
