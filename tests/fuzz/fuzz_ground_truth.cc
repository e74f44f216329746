// Fuzz target: the ground-truth reader (mpr::map::ReadGroundTruth), CSV form, with the query
// count taken from the file and with fixed query/database counts (5 queries, 10 frames).
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/import/ground_truth.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = mpr::fuzz::WriteScratchFile("gt.csv", data, size);
  (void)mpr::map::ReadGroundTruth(path);
  (void)mpr::map::ReadGroundTruth(path, 5, 10);
  return 0;
}
