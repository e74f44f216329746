// Benchmark of the tuner: the paper-size weight search (15 restarts x population 500 x 80
// generations) on a 200-query x 200-frame problem with the paper's nine channels, then the
// v_min and n_q sweeps and the threshold. The best matches are synthetic (each channel follows
// the true frame with its own probability, else a random frame), so the figure measures the
// search alone. Prints wall-clock times.
//
// Usage: bench_tune [--threads N] [--queries Q] [--frames F]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <random>
#include <string>
#include <thread>

#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/tune/tuning.h"

int main(int argc, char** argv) {
  using namespace mpr::match;
  int threads = 0, queries = 200, frames = 200;
  for (int k = 1; k + 1 < argc; k += 2) {
    if (!std::strcmp(argv[k], "--threads")) threads = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--queries")) queries = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--frames")) frames = std::atoi(argv[k + 1]);
  }
  TuningProblem p;
  p.channels = PaperChannels();
  p.num_frames = frames;
  std::mt19937_64 rng(2019);
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int64_t> any(0, frames - 1), jitter(-2, 2);
  const double p_good[9] = {0.55, 0.6, 0.65, 0.5, 0.45, 0.35, 0.3, 0.4, 0.6};
  QueryMatches q;
  q.name = "synthetic";
  for (int i = 0; i < queries; ++i) {
    const int64_t truth = static_cast<int64_t>(i) * frames / queries;
    q.ground_truth.true_db.push_back({truth});
    std::vector<int64_t> b;
    for (int c = 0; c < 9; ++c) {
      b.push_back(u(rng) < p_good[c] ? std::clamp<int64_t>(truth + jitter(rng), 0, frames - 1)
                                     : any(rng));
    }
    q.best.push_back(b);
  }
  p.queries.push_back(q);

  TuneOptions o;  // Paper sizes: 15 x 500 x 80; sweeps 0.10..0.75 and 3..79.
  o.threads = threads;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  auto r = Tune(p, o);
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Process CPU time of all threads: on a shared, loaded machine wall time includes waiting for
  // a core; CPU time / threads is what the run costs on an idle machine (close to it).
  const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  if (!r.ok()) {
    std::fprintf(stderr, "error: %s\n", r.status().ToString().c_str());
    return 1;
  }
  std::printf("bench_tune: %d queries x %d frames, %zu channels, threads %d (of %u cores)\n",
              queries, frames, p.channels.size(), ResolveThreadCount(threads),
              std::thread::hardware_concurrency());
  std::printf(
      "  weight search: %d restarts x %d population x %d generations = %lld nominal, "
      "%lld fitness evaluations (elites not re-evaluated): %.2f s (%.2f us/evaluation)\n",
      o.genetic.restarts, o.genetic.population, o.genetic.generations,
      static_cast<long long>(o.genetic.restarts) * o.genetic.population * o.genetic.generations,
      static_cast<long long>(r->genetic.evaluations), r->seconds_weights,
      1e6 * r->seconds_weights / r->genetic.evaluations);
  std::printf("  sweeps (%zu v_min + %zu n_q points) and threshold: %.2f s\n", r->v_sweep.size(),
              r->n_q_sweep.size(), r->seconds_sweeps);
  double load[1] = {0.0};
  if (getloadavg(load, 1) != 1) load[0] = -1;
  std::printf("  process CPU time (all threads): %.2f s; 1-minute load average at the end %.1f\n",
              cpu, load[0]);
  std::printf("  total wall: %.2f s; train F1 %.3f at n_q %d, v_min %.2f, t %.4f\n", total,
              r->chosen.f1, r->params.n_q, r->params.v_min, r->threshold);
  return 0;
}
