// One thread-pool helper for every parallel loop of libmatch (map building, descriptor and
// matcher evaluation, the genetic search and the tuning sweeps). Lives in match_descriptors,
// the lowest libmatch layer, so that every other layer can use it.
//
// Thread safety: ParallelFor itself keeps no state between calls; `body` is called from several
// threads at once and must be thread-safe. `progress` is only ever called on the calling thread.
#pragma once

#include <cstddef>
#include <functional>

#include "mpr/map/core/status.h"

namespace mpr::match {

/// The number of threads `requested` means: itself when > 0, else
/// std::thread::hardware_concurrency() (at least 1).
int ResolveThreadCount(int requested);

struct ParallelForOptions {
  int threads = 0;   ///< Threads to use, ResolveThreadCount semantics, never more than n.
  size_t block = 1;  ///< Indices handed out together (>= 1; 0 is read as 1). Larger blocks cut
                     ///< the counter traffic of many tiny bodies.
  /// Called on the calling thread (which works too) after each index it finishes, with the
  /// number of indices finished by all threads so far and n; and once more with (n, n) when
  /// everything succeeded. Empty = no reports.
  std::function<void(size_t done, size_t n)> progress;
};

/// Calls body(i, worker) for every i in [0, n) on min(threads, n) threads; `worker` in
/// [0, threads) names the thread (the calling thread is worker 0), e.g. for per-thread scratch.
/// Indices are handed out in increasing order from a shared counter, each runs at most once.
/// After the first failure no new index is started; the result is OK or the error of the
/// *lowest* failing index, which does not depend on the thread count (every lower index had
/// already been started). body must not throw.
map::Status ParallelFor(size_t n, const ParallelForOptions& options,
                        const std::function<map::Status(size_t i, int worker)>& body);

/// Convenience: ParallelFor with `threads` and no progress.
map::Status ParallelFor(size_t n, int threads,
                        const std::function<map::Status(size_t i, int worker)>& body);

}  // namespace mpr::match
