// Helpers shared by the fuzz targets: write the fuzz input to a per-process temporary file.
// Used by both the libFuzzer binaries and the plain corpus-replay executables.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace mpr::fuzz {

/// A per-process scratch folder (created on first use under $TMPDIR or /tmp, removed at exit).
const std::string& ScratchDir();

/// Writes `size` bytes to ScratchDir()/name (truncating) and returns the full path. Aborts if the
/// file cannot be written (a broken environment, not a finding).
std::string WriteScratchFile(const std::string& name, const uint8_t* data, size_t size);

}  // namespace mpr::fuzz

/// The libFuzzer entry point every target defines.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
