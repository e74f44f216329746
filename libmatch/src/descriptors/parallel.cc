#include "mpr/match/descriptors/parallel.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

namespace mpr::match {

int ResolveThreadCount(int requested) {
  if (requested > 0) return requested;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

map::Status ParallelFor(size_t n, const ParallelForOptions& options,
                        const std::function<map::Status(size_t i, int worker)>& body) {
  if (n == 0) return map::Status::Ok();
  const size_t block = std::max<size_t>(1, options.block);
  const int threads = static_cast<int>(std::min<size_t>(
      static_cast<size_t>(ResolveThreadCount(options.threads)), (n + block - 1) / block));
  std::atomic<size_t> next{0};
  std::atomic<size_t> done{0};
  std::atomic<bool> failed{false};
  std::mutex mu;
  size_t first_bad = n;
  map::Status first_status;
  auto work = [&](int worker) {
    for (;;) {
      if (failed.load(std::memory_order_relaxed)) return;
      const size_t begin = next.fetch_add(block);
      if (begin >= n) return;
      const size_t end = std::min(n, begin + block);
      for (size_t i = begin; i < end; ++i) {
        map::Status s = body(i, worker);
        if (!s.ok()) {
          std::lock_guard<std::mutex> lock(mu);
          if (i < first_bad) {
            first_bad = i;
            first_status = std::move(s);
          }
          failed.store(true);
          return;
        }
        const size_t finished = done.fetch_add(1) + 1;
        if (worker == 0 && options.progress) options.progress(finished, n);
      }
    }
  };
  std::vector<std::thread> pool;
  map::Status spawn_status;
  try {
    pool.reserve(static_cast<size_t>(threads > 0 ? threads - 1 : 0));
    for (int w = 1; w < threads; ++w) pool.emplace_back(work, w);
  } catch (const std::exception& e) {
    // No thread to be had (a memory or process limit): the threads started stop at their next
    // item and are joined; the work is not done.
    spawn_status = map::Status::Internal(
        std::string("cannot start worker thread ") + std::to_string(pool.size() + 1) + " of " +
        std::to_string(threads) + ": " + e.what() + " (fewer threads)");
    failed.store(true);
  }
  if (spawn_status.ok()) work(0);
  for (std::thread& t : pool) t.join();
  if (!spawn_status.ok()) return spawn_status;
  if (failed.load()) return first_status;
  if (options.progress) options.progress(n, n);
  return map::Status::Ok();
}

map::Status ParallelFor(size_t n, int threads,
                        const std::function<map::Status(size_t i, int worker)>& body) {
  ParallelForOptions options;
  options.threads = threads;
  return ParallelFor(n, options, body);
}

}  // namespace mpr::match
