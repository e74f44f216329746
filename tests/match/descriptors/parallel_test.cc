// ParallelFor (parallel.h): every index once, worker ids, the lowest failing index whatever the
// thread count, progress on the calling thread, ResolveThreadCount.
#include "mpr/match/descriptors/parallel.h"

#include <atomic>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

namespace mpr::match {
namespace {

using map::Status;

TEST_CASE("ParallelFor visits every index exactly once", "[parallel]") {
  for (int threads : {0, 1, 2, 7}) {
    for (size_t block : {size_t{0}, size_t{1}, size_t{3}, size_t{64}}) {
      for (size_t n : {size_t{0}, size_t{1}, size_t{5}, size_t{1000}}) {
        std::vector<std::atomic<int>> seen(n);
        std::atomic<int> max_worker{-1};
        ParallelForOptions o;
        o.threads = threads;
        o.block = block;
        const Status s = ParallelFor(n, o, [&](size_t i, int worker) {
          ++seen[i];
          int m = max_worker.load();
          while (worker > m && !max_worker.compare_exchange_weak(m, worker)) {
          }
          return Status::Ok();
        });
        INFO("threads " << threads << " block " << block << " n " << n);
        REQUIRE(s.ok());
        for (size_t i = 0; i < n; ++i) CHECK(seen[i].load() == 1);
        CHECK(max_worker.load() < ResolveThreadCount(threads));
      }
    }
  }
  CHECK(ResolveThreadCount(3) == 3);
  CHECK(ResolveThreadCount(0) >= 1);
  CHECK(ResolveThreadCount(-2) == ResolveThreadCount(0));
}

TEST_CASE("ParallelFor returns the error of the lowest failing index", "[parallel]") {
  // Indices 37, 400 and 901 fail; whatever the threads and blocks, the answer is index 37's.
  for (int threads : {1, 2, 4, 8}) {
    for (size_t block : {size_t{1}, size_t{16}}) {
      ParallelForOptions o;
      o.threads = threads;
      o.block = block;
      bool final_report = false;
      o.progress = [&](size_t done, size_t n) { final_report = final_report || done == n; };
      std::atomic<size_t> ran{0};
      const Status s = ParallelFor(1000, o, [&](size_t i, int) {
        ++ran;
        if (i == 37 || i == 400 || i == 901) {
          return Status::InvalidArgument("bad " + std::to_string(i));
        }
        return Status::Ok();
      });
      INFO("threads " << threads << " block " << block);
      REQUIRE_FALSE(s.ok());
      CHECK(s.message() == "bad 37");
      CHECK_FALSE(final_report);                  // No "all done" report after a failure.
      if (threads == 1) CHECK(ran.load() == 38);  // Nothing after the failure is started.
    }
  }
}

TEST_CASE("ParallelFor reports progress on the calling thread, ending with n of n", "[parallel]") {
  const std::thread::id caller = std::this_thread::get_id();
  ParallelForOptions o;
  o.threads = 3;
  std::vector<size_t> reports;
  bool all_on_caller = true;
  o.progress = [&](size_t done, size_t n) {
    all_on_caller = all_on_caller && std::this_thread::get_id() == caller;
    CHECK(n == 200);
    reports.push_back(done);
  };
  std::mutex mu;
  std::set<std::thread::id> ids;
  REQUIRE(ParallelFor(200, o, [&](size_t, int) {
            std::lock_guard<std::mutex> lock(mu);
            ids.insert(std::this_thread::get_id());
            return Status::Ok();
          }).ok());
  CHECK(all_on_caller);
  REQUIRE_FALSE(reports.empty());
  CHECK(reports.back() == 200);
  for (size_t k = 1; k < reports.size(); ++k) CHECK(reports[k] >= reports[k - 1]);
  CHECK(ids.size() <= 3);
}

}  // namespace
}  // namespace mpr::match
