#include "mpr/match/tune/genetic.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace mpr::match {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

uint64_t SplitMix64(uint64_t* x) {
  uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

double Clip01(double v) { return v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v); }

double Sanitize(double f) { return std::isnan(f) ? kNegInf : f; }

struct Individual {
  std::vector<double> genes;
  double fitness = kNegInf;
};

// Indices sorted by fitness descending, ties by index ascending (deterministic ranking).
std::vector<int> Rank(const std::vector<Individual>& pop) {
  std::vector<int> order(pop.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    if (pop[a].fitness != pop[b].fitness) return pop[a].fitness > pop[b].fitness;
    return a < b;
  });
  return order;
}

int Tournament(const std::vector<Individual>& pop, int size, GeneticRng* rng) {
  int best = static_cast<int>(rng->UniformInt(static_cast<int64_t>(pop.size())));
  for (int t = 1; t < size; ++t) {
    const int c = static_cast<int>(rng->UniformInt(static_cast<int64_t>(pop.size())));
    if (pop[c].fitness > pop[best].fitness || (pop[c].fitness == pop[best].fitness && c < best)) {
      best = c;
    }
  }
  return best;
}

}  // namespace

Status GeneticOptions::Validate() const {
  auto bad = [](const std::string& field, const std::string& value, const std::string& why) {
    return Status::InvalidArgument("genetic options: " + field + " = " + value + " " + why);
  };
  if (population < 2) return bad("population", std::to_string(population), "must be >= 2");
  if (generations < 1) return bad("generations", std::to_string(generations), "must be >= 1");
  if (elite_count < 0 || elite_count >= population) {
    return bad("elite_count", std::to_string(elite_count),
               "must be in [0, population = " + std::to_string(population) + ")");
  }
  if (tournament_size < 1 || tournament_size > population) {
    return bad("tournament_size", std::to_string(tournament_size),
               "must be in [1, population = " + std::to_string(population) + "]");
  }
  if (!(crossover_rate >= 0 && crossover_rate <= 1)) {
    return bad("crossover_rate", std::to_string(crossover_rate), "must be in [0, 1]");
  }
  if (!(blend_alpha >= 0 && blend_alpha <= 2)) {
    return bad("blend_alpha", std::to_string(blend_alpha), "must be in [0, 2]");
  }
  if (!(mutation_rate >= 0 && mutation_rate <= 1)) {
    return bad("mutation_rate", std::to_string(mutation_rate), "must be in [0, 1]");
  }
  if (!(mutation_sigma >= 0 && mutation_sigma <= 1)) {
    return bad("mutation_sigma", std::to_string(mutation_sigma), "must be in [0, 1]");
  }
  if (restarts < 1) return bad("restarts", std::to_string(restarts), "must be >= 1");
  if (threads < 0) return bad("threads", std::to_string(threads), "must be >= 0");
  return Status::Ok();
}

GeneticRng::GeneticRng(uint64_t seed, uint64_t a, uint64_t b, uint64_t c) {
  uint64_t x = seed;
  // Fold the tuple in through SplitMix64 so that nearby tuples give unrelated streams.
  x = SplitMix64(&x) ^ a;
  x = SplitMix64(&x) ^ b;
  x = SplitMix64(&x) ^ c;
  for (auto& s : s_) s = SplitMix64(&x);
  if ((s_[0] | s_[1] | s_[2] | s_[3]) == 0) s_[0] = 1;  // xoshiro must not be all zero.
}

uint64_t GeneticRng::Next() {
  const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = Rotl(s_[3], 45);
  return result;
}

double GeneticRng::Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

int64_t GeneticRng::UniformInt(int64_t n) {
  const uint64_t un = static_cast<uint64_t>(n);
  const uint64_t limit =
      std::numeric_limits<uint64_t>::max() - (std::numeric_limits<uint64_t>::max() % un);
  uint64_t v;
  do {
    v = Next();
  } while (v >= limit);
  return static_cast<int64_t>(v % un);
}

double GeneticRng::Normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u1;
  do {
    u1 = Uniform();
  } while (u1 <= 0.0);
  const double u2 = Uniform();
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double a = 2.0 * M_PI * u2;
  spare_ = r * std::sin(a);
  has_spare_ = true;
  return r * std::cos(a);
}

Result<GeneticSummary> RunGenetic(int dimension, const GeneticFitness& fitness,
                                  const GeneticOptions& options, const GeneticProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (dimension < 1) {
    return Status::InvalidArgument("genetic: dimension = " + std::to_string(dimension) +
                                   " must be >= 1");
  }
  if (!fitness) return Status::InvalidArgument("genetic: no fitness function");
  const int n = options.population;
  const int d = dimension;
  GeneticSummary summary;
  summary.runs.resize(options.restarts);
  std::atomic<int64_t> evaluations{0};

  for (int r = 0; r < options.restarts; ++r) {
    GeneticRun& run = summary.runs[r];
    std::vector<Individual> pop(n), next(n);
    for (auto& ind : pop) ind.genes.resize(d);
    for (auto& ind : next) ind.genes.resize(d);

    for (int g = 0; g < options.generations; ++g) {
      // Breed generation g into `next` (generation 0: uniform). Slot k's draws come from its own
      // stream, so slots can be filled in any order on any thread.
      std::vector<int> order;
      if (g > 0) order = Rank(pop);
      const int elites = g > 0 ? options.elite_count : 0;
      ParallelForOptions each;
      each.threads = options.threads;
      // Small blocks from the shared counter balance uneven fitness costs.
      each.block = static_cast<size_t>(std::max<int64_t>(
          1, n / (static_cast<int64_t>(ResolveThreadCount(options.threads)) * 16)));
      const Status bred = ParallelFor(static_cast<size_t>(n), each, [&](size_t slot, int) {
        const int64_t k = static_cast<int64_t>(slot);
        Individual& child = next[k];
        if (k < elites) {
          child = pop[order[k]];
          return Status::Ok();
        }
        GeneticRng rng(options.seed, static_cast<uint64_t>(r), static_cast<uint64_t>(g),
                       static_cast<uint64_t>(k));
        if (g == 0) {
          for (int i = 0; i < d; ++i) child.genes[i] = rng.Uniform();
        } else {
          const Individual& a = pop[Tournament(pop, options.tournament_size, &rng)];
          const Individual& b = pop[Tournament(pop, options.tournament_size, &rng)];
          if (rng.Uniform() < options.crossover_rate) {
            for (int i = 0; i < d; ++i) {
              const double lo = std::min(a.genes[i], b.genes[i]);
              const double hi = std::max(a.genes[i], b.genes[i]);
              const double ext = options.blend_alpha * (hi - lo);
              child.genes[i] = Clip01(lo - ext + rng.Uniform() * (hi - lo + 2 * ext));
            }
          } else {
            child.genes = a.genes;
          }
          for (int i = 0; i < d; ++i) {
            if (rng.Uniform() < options.mutation_rate) {
              child.genes[i] = Clip01(child.genes[i] + options.mutation_sigma * rng.Normal());
            }
          }
        }
        child.fitness = Sanitize(fitness(child.genes));
        evaluations.fetch_add(1, std::memory_order_relaxed);
        return Status::Ok();
      });
      MPR_RETURN_IF_ERROR(bred);
      std::swap(pop, next);

      double best = kNegInf, lowest_finite = std::numeric_limits<double>::infinity();
      for (const auto& ind : pop) {
        best = std::max(best, ind.fitness);
        if (std::isfinite(ind.fitness)) lowest_finite = std::min(lowest_finite, ind.fitness);
      }
      double sum = 0.0;
      for (const auto& ind : pop) {
        sum += std::isfinite(ind.fitness) ? ind.fitness
                                          : (std::isfinite(lowest_finite) ? lowest_finite : 0.0);
      }
      run.best_per_generation.push_back(best);
      run.mean_per_generation.push_back(sum / n);
      if (progress && !progress(r, g)) {
        return Status::Cancelled("genetic: cancelled at restart " + std::to_string(r) +
                                 ", generation " + std::to_string(g));
      }
    }
    const std::vector<int> order = Rank(pop);
    run.best_genes = pop[order[0]].genes;
    run.best_fitness = pop[order[0]].fitness;
    if (run.best_fitness > summary.runs[summary.best_run].best_fitness) summary.best_run = r;
  }
  summary.evaluations = evaluations.load();
  return summary;
}

}  // namespace mpr::match
