// A real-coded genetic algorithm over the unit box [0,1]^D, used to search the fusion weights
// lambda of OpenMPR (Cheng et al. 2019, Section 4.2; algorithm.md section 5, step 1). Our own
// implementation of the textbook operators (no third-party GA source):
//  - generation 0: `population` individuals drawn uniformly in [0,1]^D;
//  - each later generation: the `elite_count` fittest individuals are copied unchanged; every
//    other child picks two parents by tournament selection (the fittest of `tournament_size`
//    individuals drawn uniformly with replacement), with probability `crossover_rate` becomes
//    their BLX-alpha blend (each gene uniform in [lo - a*d, hi + a*d], d = hi - lo, of the
//    parents' genes lo <= hi) and otherwise a copy of the first parent, then each gene is, with
//    probability `mutation_rate`, moved by a Gaussian step of std dev `mutation_sigma`. Genes
//    are clipped to [0, 1] after both operators.
//  - `generations` populations in all are evaluated per restart (generation 0 included), so a
//    run is population * generations fitness calls, less the elites that are carried over with
//    their known fitness and not evaluated again;
//  - `restarts` independent runs from independent random starts.
//
// Determinism: every random draw of individual k of generation g in restart r comes from its
// own generator seeded from (seed, r, g, k) (SplitMix64 mixing, xoshiro256** stream, our own
// Box-Muller normals), fitness values are evaluated in parallel into fixed slots, and ranking
// breaks fitness ties by index. The result is therefore bit-identical for a seed whatever the
// thread count, provided the fitness function is a pure function of the genes.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/parallel.h"  // ParallelFor, ResolveThreadCount (the GA's thread pool)

namespace mpr::match {

using map::Result;
using map::Status;

/// Options of RunGenetic. Defaults are the paper's sizes (population 500, 80 generations, 15
/// restarts); the operator rates are ours (the paper does not give its library's settings).
struct GeneticOptions {
  int population = 500;         ///< Individuals per generation, >= 2.
  int generations = 80;         ///< Populations evaluated per restart (incl. the initial), >= 1.
  int elite_count = 10;         ///< Fittest individuals copied unchanged, in [0, population).
  int tournament_size = 3;      ///< Individuals per tournament, in [1, population].
  double crossover_rate = 0.9;  ///< Probability a child is a BLX-alpha blend, [0, 1].
  double blend_alpha = 0.3;     ///< BLX-alpha extension factor, finite, in [0, 2].
  double mutation_rate = 0.15;  ///< Per-gene probability of a Gaussian step, [0, 1].
  double mutation_sigma = 0.1;  ///< Std dev of the Gaussian step, gene units, finite, [0, 1].
  int restarts = 15;            ///< Independent runs, >= 1.
  uint64_t seed = 1;            ///< Seed of every random stream.
  int threads = 0;              ///< Worker threads for fitness calls, >= 0 (0 = all cores).

  /// OK, or an InvalidArgument naming the bad field.
  Status Validate() const;
};

/// Fitness of one individual (to be maximised): genes.size() == dimension, each in [0, 1].
/// Called concurrently from several threads: it must be thread-safe and should be a pure
/// function of the genes (determinism depends on it). NaN counts as -infinity.
using GeneticFitness = std::function<double(const std::vector<double>& genes)>;

/// Called on the calling thread after each evaluated generation (restart and generation
/// 0-based). Return false to cancel (RunGenetic then returns kCancelled).
using GeneticProgress = std::function<bool(int restart, int generation)>;

/// One restart's outcome.
struct GeneticRun {
  std::vector<double> best_genes;  ///< Fittest individual of the last generation (in [0,1]^D).
  double best_fitness = 0.0;       ///< Its fitness.
  /// Per generation: the best and the mean fitness of its population (-inf entries count as
  /// the lowest finite fitness of that population for the mean).
  std::vector<double> best_per_generation;
  std::vector<double> mean_per_generation;
};

/// All restarts.
struct GeneticSummary {
  std::vector<GeneticRun> runs;  ///< One per restart, in restart order.
  int64_t evaluations = 0;       ///< Fitness calls made.
  int best_run = 0;  ///< Index of the run with the highest best_fitness (lowest wins ties).
};

/// Runs the algorithm (see the file comment) in `dimension` >= 1 genes. Fails on invalid options
/// or dimension, or kCancelled from the progress callback. Thread-safe (no shared state).
Result<GeneticSummary> RunGenetic(int dimension, const GeneticFitness& fitness,
                                  const GeneticOptions& options,
                                  const GeneticProgress& progress = {});

/// Deterministic random stream of the GA (xoshiro256**), seeded from a tuple of integers.
/// Exposed for tests and for reproducible helpers. Not thread-safe per object.
class GeneticRng {
 public:
  GeneticRng(uint64_t seed, uint64_t a, uint64_t b, uint64_t c);
  uint64_t Next();
  double Uniform();               ///< [0, 1) with 53 random bits.
  int64_t UniformInt(int64_t n);  ///< [0, n), n >= 1 (rejection sampling, unbiased).
  double Normal();                ///< Standard normal (Box-Muller).

 private:
  uint64_t s_[4];
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace mpr::match
