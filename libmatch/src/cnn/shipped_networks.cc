// The networks compiled into mpr::match_cnn (libmatch/src/cnn/networks/README.md says where
// each came from and how it was converted). The bytes are put into .rodata with the
// assembler's .incbin, so the library needs no data file at run time; CMake passes the file's
// path and its SHA-256 (computed at configure time, so that a changed file changes the
// compile command and no compiler cache serves a stale object).
#include <mutex>
#include <string>
#include <vector>

#include "mpr/map/core/file_util.h"
#include "mpr/match/cnn/cnn.h"

#ifndef MPR_SHIPPED_MOBILENET_FILE
#error "MPR_SHIPPED_MOBILENET_FILE (path of networks/mobilenet_v1_0.5_trunk.onnx) is not set"
#endif

__asm__(
    ".pushsection .rodata\n"
    ".balign 16\n"
    ".hidden mpr_shipped_mobilenet_v1_trunk\n"
    ".global mpr_shipped_mobilenet_v1_trunk\n"
    "mpr_shipped_mobilenet_v1_trunk:\n"
    ".incbin \"" MPR_SHIPPED_MOBILENET_FILE "\"\n"
    ".hidden mpr_shipped_mobilenet_v1_trunk_end\n"
    ".global mpr_shipped_mobilenet_v1_trunk_end\n"
    "mpr_shipped_mobilenet_v1_trunk_end:\n"
    ".popsection\n");

extern "C" const unsigned char mpr_shipped_mobilenet_v1_trunk[];
extern "C" const unsigned char mpr_shipped_mobilenet_v1_trunk_end[];

namespace mpr::match {

const std::vector<ShippedNetwork>& ShippedNetworks() {
  static const std::vector<ShippedNetwork>* networks = [] {
    auto* list = new std::vector<ShippedNetwork>();
    ShippedNetwork n;
    n.name = "mobilenet_v1_0.5_trunk";
    n.bytes = mpr_shipped_mobilenet_v1_trunk;
    n.size = static_cast<size_t>(mpr_shipped_mobilenet_v1_trunk_end -
                                 mpr_shipped_mobilenet_v1_trunk);
    // Hash the bytes actually linked in; the configure-time hash must agree (a stale object
    // or a truncated file would otherwise go unnoticed).
    n.sha256 = map::Sha256Hex(n.bytes, n.size);
    if (n.sha256 != MPR_SHIPPED_MOBILENET_SHA256) n.sha256 = "corrupt:" + n.sha256;
    list->push_back(n);
    return list;
  }();
  return *networks;
}

}  // namespace mpr::match
