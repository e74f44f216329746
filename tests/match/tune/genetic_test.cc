// The genetic algorithm: known optima of synthetic fitness functions (interior and on the box
// boundary), determinism across thread counts and seeds, evaluation counts, cancellation,
// option validation, and the random streams it is built on (ParallelFor: parallel_test.cc).
#include "mpr/match/tune/genetic.h"

#include <atomic>
#include <cmath>
#include <functional>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

namespace mpr::match {
namespace {

GeneticOptions Small(uint64_t seed, int threads) {
  GeneticOptions o;
  o.population = 80;
  o.generations = 40;
  o.elite_count = 4;
  o.restarts = 3;
  o.seed = seed;
  o.threads = threads;
  return o;
}

TEST_CASE("the GA finds the optimum of a smooth fitness inside the box", "[genetic]") {
  const std::vector<double> target = {0.2, 0.7, 0.9, 0.35, 0.55};
  const GeneticFitness f = [&](const std::vector<double>& x) {
    double s = 0.0;
    for (size_t i = 0; i < x.size(); ++i) s -= (x[i] - target[i]) * (x[i] - target[i]);
    return s;
  };
  auto r = RunGenetic(5, f, Small(7, 2));
  REQUIRE(r.ok());
  REQUIRE(r->runs.size() == 3);
  for (const auto& run : r->runs) {
    for (size_t i = 0; i < target.size(); ++i)
      CHECK(run.best_genes[i] == Approx(target[i]).margin(0.02));
    // Elitism: the best fitness never decreases from one generation to the next.
    for (size_t g = 1; g < run.best_per_generation.size(); ++g) {
      CHECK(run.best_per_generation[g] >= run.best_per_generation[g - 1]);
    }
    CHECK(run.best_per_generation.size() == 40);
    CHECK(run.best_fitness == run.best_per_generation.back());
  }
}

TEST_CASE("the GA reaches optima on the boundary of [0,1]^D and never leaves the box",
          "[genetic]") {
  std::atomic<bool> outside{false};
  const GeneticFitness f = [&](const std::vector<double>& x) {
    for (double v : x) {
      if (v < 0 || v > 1) outside = true;
    }
    return x[0] - x[1] + 0.5 * x[2];  // Optimum (1, 0, 1), a corner.
  };
  auto r = RunGenetic(3, f, Small(3, 2));
  REQUIRE(r.ok());
  CHECK_FALSE(outside.load());
  const auto& best = r->runs[r->best_run].best_genes;
  CHECK(best[0] == Approx(1.0).margin(1e-3));
  CHECK(best[1] == Approx(0.0).margin(1e-3));
  CHECK(best[2] == Approx(1.0).margin(1e-3));
}

TEST_CASE("the GA is deterministic for a seed whatever the thread count",
          "[genetic][determinism]") {
  // A rugged fitness, so that any difference in the random streams shows.
  const GeneticFitness f = [](const std::vector<double>& x) {
    double s = 0.0;
    for (size_t i = 0; i < x.size(); ++i)
      s += std::sin(13.0 * x[i] * (i + 1)) * x[(i + 1) % x.size()];
    return s;
  };
  auto a = RunGenetic(4, f, Small(11, 1));
  auto b = RunGenetic(4, f, Small(11, 2));
  auto c = RunGenetic(4, f, Small(11, 5));
  auto d = RunGenetic(4, f, Small(12, 2));
  REQUIRE((a.ok() && b.ok() && c.ok() && d.ok()));
  for (const auto* other : {&b, &c}) {
    REQUIRE((*other)->runs.size() == a->runs.size());
    for (size_t r = 0; r < a->runs.size(); ++r) {
      CHECK((*other)->runs[r].best_genes == a->runs[r].best_genes);
      CHECK((*other)->runs[r].best_fitness == a->runs[r].best_fitness);
      CHECK((*other)->runs[r].mean_per_generation == a->runs[r].mean_per_generation);
    }
    CHECK((*other)->best_run == a->best_run);
  }
  bool differs = false;
  for (size_t r = 0; r < a->runs.size(); ++r)
    differs |= d->runs[r].best_genes != a->runs[r].best_genes;
  CHECK(differs);
  // Restarts start from independent populations.
  CHECK(a->runs[0].best_genes != a->runs[1].best_genes);
}

TEST_CASE("evaluation count: elites are carried with their fitness", "[genetic]") {
  std::atomic<int64_t> calls{0};
  const GeneticFitness f = [&](const std::vector<double>& x) {
    ++calls;
    return x[0];
  };
  GeneticOptions o = Small(1, 2);
  auto r = RunGenetic(2, f, o);
  REQUIRE(r.ok());
  const int64_t per_run =
      o.population + int64_t{o.generations - 1} * (o.population - o.elite_count);
  CHECK(r->evaluations == per_run * o.restarts);
  CHECK(calls.load() == r->evaluations);
}

TEST_CASE("NaN fitness ranks last, and progress can cancel", "[genetic]") {
  const GeneticFitness f = [](const std::vector<double>& x) {
    return x[0] > 0.5 ? std::nan("") : x[0];
  };
  auto r = RunGenetic(1, f, Small(5, 1));
  REQUIRE(r.ok());
  for (const auto& run : r->runs) {
    CHECK(run.best_genes[0] <= 0.5);
    CHECK(run.best_genes[0] == Approx(0.5).margin(0.01));
  }
  int calls = 0;
  auto c = RunGenetic(1, f, Small(5, 1), [&](int restart, int generation) {
    ++calls;
    return !(restart == 1 && generation == 3);
  });
  REQUIRE_FALSE(c.ok());
  CHECK(c.status().code() == map::StatusCode::kCancelled);
  CHECK(calls == 40 + 4);
}

TEST_CASE("genetic options are validated, naming the field", "[genetic][options]") {
  CHECK(GeneticOptions().Validate().ok());
  // One bad field each, and the name the message must give.
  const std::vector<std::pair<std::function<void(GeneticOptions&)>, const char*>> bad = {
      {[](GeneticOptions& o) { o.population = 1; }, "population"},
      {[](GeneticOptions& o) { o.elite_count = 500; }, "elite_count"},
      {[](GeneticOptions& o) { o.mutation_rate = 1.5; }, "mutation_rate"},
      {[](GeneticOptions& o) { o.crossover_rate = -0.1; }, "crossover_rate"},
      {[](GeneticOptions& o) { o.tournament_size = 0; }, "tournament_size"},
      {[](GeneticOptions& o) { o.restarts = 0; }, "restarts"},
      {[](GeneticOptions& o) { o.generations = 0; }, "generations"},
  };
  for (const auto& [change, field] : bad) {
    GeneticOptions o;
    change(o);
    CHECK_THAT(o.Validate().message(), Catch::Contains(field));
  }
  auto bad_dim = RunGenetic(0, [](const std::vector<double>&) { return 0.0; }, {});
  CHECK_FALSE(bad_dim.ok());
  CHECK_THAT(bad_dim.status().message(), Catch::Contains("dimension"));
}

TEST_CASE("random streams: ranges, moments, independence of tuples", "[genetic][rng]") {
  GeneticRng rng(42, 1, 2, 3);
  double sum = 0, sum2 = 0, nsum = 0, nsum2 = 0;
  std::vector<int> hist(7, 0);
  const int n = 200000;
  for (int k = 0; k < n; ++k) {
    const double u = rng.Uniform();
    REQUIRE(u >= 0.0);
    REQUIRE(u < 1.0);
    sum += u;
    sum2 += u * u;
    const int64_t i = rng.UniformInt(7);
    REQUIRE(i >= 0);
    REQUIRE(i < 7);
    ++hist[i];
    const double z = rng.Normal();
    nsum += z;
    nsum2 += z * z;
  }
  CHECK(sum / n == Approx(0.5).margin(0.005));
  CHECK(sum2 / n - (sum / n) * (sum / n) == Approx(1.0 / 12).margin(0.002));
  for (int h : hist) CHECK(h == Approx(n / 7.0).epsilon(0.03));
  CHECK(nsum / n == Approx(0.0).margin(0.01));
  CHECK(nsum2 / n == Approx(1.0).margin(0.02));
  GeneticRng a(42, 1, 2, 3), b(42, 1, 2, 4), c(42, 1, 2, 3);
  const uint64_t xa = a.Next();
  CHECK(xa != b.Next());
  CHECK(xa == c.Next());
}

}  // namespace
}  // namespace mpr::match
