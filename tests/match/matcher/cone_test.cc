// The interval-form cone scorer against the dense query-by-database formula of algorithm.md
// section 3 (a straightforward reference over a full matrix), on random inputs.
#include "mpr/match/matcher/cone.h"

#include <algorithm>
#include <cstdlib>
#include <random>
#include <tuple>
#include <vector>

#include <catch2/catch.hpp>

namespace mpr::match {
namespace {

// The highest score of `runs` (0 for none).
double BestScore(const std::vector<ScoreRun>& runs) {
  double best = 0.0;
  for (const ScoreRun& r : runs) best = std::max(best, r.score);
  return best;
}

// Dense reference: the whole score matrix S(i, j) for every query i of one walk, straight from
// the formula. best[i][c] = b_c(i) or -1.
struct DenseReference {
  int n_q;
  double v_min, v_max;
  std::vector<double> weights;
  std::vector<int> segment_of;  // Per database frame.
  // The reverse cone (ConeScorer::ReverseScoreRuns): the same formula on the frames of each
  // segment mirrored, f -> first + last - f.
  bool reverse = false;

  // conf[k][c]: vote weight of b_c(k) (empty = every vote weighs 1, the paper's cone).
  std::vector<std::vector<double>> Matrix(const std::vector<std::vector<int64_t>>& best,
                                          const std::vector<std::vector<double>>& conf = {}) const {
    const int num_db = static_cast<int>(segment_of.size());
    std::vector<std::vector<double>> s(best.size(), std::vector<double>(num_db, 0.0));
    double lambda_sum = 0;
    for (double l : weights) lambda_sum += l;
    for (int i = 0; i < static_cast<int>(best.size()); ++i) {
      const int k0 = std::max(0, i - n_q + 1);
      const int w = i - k0 + 1;
      for (int j = 0; j < num_db; ++j) {
        double num = 0;
        for (size_t c = 0; c < weights.size(); ++c) {
          double count = 0;
          for (int k = k0; k <= i; ++k) {
            const int64_t b = best[k][c];
            if (b < 0) continue;
            if (segment_of[b] != segment_of[j]) continue;
            int64_t first = j, last = j;
            while (first > 0 && segment_of[first - 1] == segment_of[j]) --first;
            while (last + 1 < num_db && segment_of[last + 1] == segment_of[j]) ++last;
            const int64_t mj = reverse ? first + last - j : j;
            const int64_t mb = reverse ? first + last - b : b;
            const double dj = static_cast<double>(mj), db = static_cast<double>(mb), dk = i - k;
            if (dj - dk * v_max <= db && db <= dj - dk * v_min)
              count += conf.empty() ? 1.0 : conf[k][c];
          }
          num += weights[c] * (count / w);
        }
        s[i][j] = num / lambda_sum;
      }
    }
    return s;
  }
};

struct Scenario {
  ConeOptions options;
  std::vector<int> segment_of;
  std::vector<std::vector<int64_t>> best;  // One walk.
};

Scenario RandomScenario(std::mt19937_64& rng) {
  Scenario sc;
  std::uniform_int_distribution<int> frames_d(1, 160), channels_d(1, 5), nq_d(1, 14);
  const int num_db = frames_d(rng);
  const int num_ch = channels_d(rng);
  // Velocity limits: "nice" values that hit interval end points exactly, and random ones.
  static const double kNice[] = {0.0, 0.1, 0.25, 0.4, 0.5, 1.0 / 3.0, 0.75, 1.0};
  std::uniform_int_distribution<int> nice_d(0, 7), mode_d(0, 3);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  double v_min = mode_d(rng) < 2 ? kNice[nice_d(rng)] : u01(rng);
  double v_max;
  switch (mode_d(rng)) {
    case 0:
      v_max = v_min > 0 ? 1.0 / v_min : 2.5;
      break;
    case 1:
      v_max = v_min;
      break;
    case 2:
      v_max = v_min + 3.0 * u01(rng);
      break;
    default:
      v_max = v_min + std::floor(4.0 * u01(rng)) * 0.5;
      break;
  }
  sc.options.n_q = nq_d(rng);
  sc.options.v_min = v_min;
  sc.options.v_max = v_max;
  for (int c = 0; c < num_ch; ++c) {
    // Some zero weights, some integers (exact ties), some arbitrary.
    const int m = mode_d(rng);
    sc.options.weights.push_back(m == 0 ? 0.0 : m == 1 ? 1.0 : 0.05 + 2.0 * u01(rng));
  }
  if (sc.options.weights[0] == 0.0) sc.options.weights[0] = 0.7;
  // Segments: up to 4 random cut points.
  std::vector<int64_t> starts = {0};
  const int cuts = std::uniform_int_distribution<int>(0, std::min(3, num_db - 1))(rng);
  for (int s = 0; s < cuts; ++s) {
    starts.push_back(std::uniform_int_distribution<int64_t>(1, num_db - 1)(rng));
  }
  std::sort(starts.begin(), starts.end());
  starts.erase(std::unique(starts.begin(), starts.end()), starts.end());
  sc.options.segment_starts = starts;
  sc.options.num_frames = num_db;
  sc.segment_of.resize(num_db);
  for (int j = 0; j < num_db; ++j) {
    sc.segment_of[j] =
        static_cast<int>(std::upper_bound(starts.begin(), starts.end(), j) - starts.begin() - 1);
  }
  // Best matches: a noisy walk along the database plus random jumps and undefined entries.
  const int num_q = std::uniform_int_distribution<int>(1, 40)(rng);
  std::uniform_int_distribution<int64_t> frame_d(0, num_db - 1);
  std::vector<double> pos(num_ch);
  for (int c = 0; c < num_ch; ++c) pos[c] = static_cast<double>(frame_d(rng));
  const double speed = 0.3 + 2.0 * u01(rng);
  for (int q = 0; q < num_q; ++q) {
    std::vector<int64_t> row(num_ch);
    const bool abstain_all = u01(rng) < 0.08;  // An empty GNSS gate.
    for (int c = 0; c < num_ch; ++c) {
      pos[c] += speed;
      if (pos[c] >= num_db) pos[c] = 0;
      const double r = u01(rng);
      if (abstain_all || r < 0.15) {
        row[c] = kNoMatch;
      } else if (r < 0.45) {
        row[c] = frame_d(rng);
      } else {
        row[c] = std::min<int64_t>(num_db - 1, static_cast<int64_t>(pos[c]));
      }
    }
    sc.best.push_back(row);
  }
  return sc;
}

// Vote weights in multiples of 1/1024 (exact sums), one per query and channel of `sc`.
std::vector<std::vector<double>> RandomVoteWeights(std::mt19937_64& rng,
                                                   std::uniform_int_distribution<int>& step,
                                                   const Scenario& sc) {
  std::vector<std::vector<double>> conf(sc.best.size());
  for (auto& row : conf) {
    for (size_t c = 0; c < sc.options.weights.size(); ++c) row.push_back(step(rng) / 1024.0);
  }
  return conf;
}

// Expands runs into a dense vector, checking the runs' own invariants on the way.
std::vector<double> Expand(const std::vector<ScoreRun>& runs, const Scenario& sc) {
  std::vector<double> v(sc.segment_of.size(), 0.0);
  int64_t prev_last = -1;
  for (const ScoreRun& r : runs) {
    REQUIRE(r.first > prev_last);
    REQUIRE(r.first <= r.last);
    REQUIRE(r.last < static_cast<int64_t>(v.size()));
    REQUIRE(r.score > 0);
    REQUIRE(sc.segment_of[r.first] == r.segment);
    REQUIRE(sc.segment_of[r.last] == r.segment);
    for (int64_t j = r.first; j <= r.last; ++j) v[j] = r.score;
    prev_last = r.last;
  }
  return v;
}

}  // namespace

TEST_CASE("interval cone scores equal the dense formula on random inputs", "[cone]") {
  std::mt19937_64 rng(20191);
  int queries_checked = 0, matched = 0;
  for (int trial = 0; trial < 600; ++trial) {
    const Scenario sc = RandomScenario(rng);
    DenseReference ref{sc.options.n_q, sc.options.v_min, sc.options.v_max, sc.options.weights,
                       sc.segment_of};
    const auto dense = ref.Matrix(sc.best);
    auto scorer = ConeScorer::Create(sc.options);
    REQUIRE(scorer.ok());
    const int top_k = 1 + trial % 7;
    const int64_t radius = trial % 6;
    for (size_t i = 0; i < sc.best.size(); ++i) {
      REQUIRE(scorer->Push(sc.best[i]).ok());
      const std::vector<double> got = Expand(scorer->ScoreRuns(), sc);
      const std::vector<double>& want = dense[i];
      for (size_t j = 0; j < want.size(); ++j) {
        INFO("trial " << trial << " query " << i << " frame " << j);
        REQUIRE(std::abs(got[j] - want[j]) <= 1e-12);
        REQUIRE(got[j] == want[j]);  // Same arithmetic: bit-for-bit.
      }
      // Decision: argmax with the lowest j winning ties, nothing when S == 0 everywhere.
      int64_t want_best = kNoMatch;
      double want_score = 0;
      for (size_t j = 0; j < want.size(); ++j) {
        if (want[j] > want_score) {
          want_score = want[j];
          want_best = static_cast<int64_t>(j);
        }
      }
      const ConeDecision d = scorer->Decide(top_k, radius);
      INFO("trial " << trial << " query " << i);
      REQUIRE(d.best_frame == want_best);
      REQUIRE(d.best_score == want_score);
      // Runner-up outside the winner's neighbourhood: its plateau (the frames around it of the
      // same segment and score) widened by the radius.
      double want_runner = 0;
      if (want_best != kNoMatch) {
        int64_t p_lo = want_best, p_hi = want_best;
        const int seg = sc.segment_of[want_best];
        while (p_lo > 0 && sc.segment_of[p_lo - 1] == seg && want[p_lo - 1] == want_score) --p_lo;
        while (p_hi + 1 < static_cast<int64_t>(want.size()) && sc.segment_of[p_hi + 1] == seg &&
               want[p_hi + 1] == want_score) {
          ++p_hi;
        }
        for (size_t j = 0; j < want.size(); ++j) {
          const int64_t jj = static_cast<int64_t>(j);
          const bool outside = sc.segment_of[j] != seg || jj < p_lo - radius || jj > p_hi + radius;
          if (outside) want_runner = std::max(want_runner, want[j]);
        }
      }
      REQUIRE(d.runner_up_score == want_runner);
      // Top-K: frames with score > 0 by (score desc, frame asc).
      std::vector<int64_t> order;
      for (size_t j = 0; j < want.size(); ++j) {
        if (want[j] > 0) order.push_back(static_cast<int64_t>(j));
      }
      std::stable_sort(order.begin(), order.end(),
                       [&](int64_t a, int64_t b) { return want[a] > want[b]; });
      order.resize(std::min<size_t>(order.size(), top_k));
      REQUIRE(d.top.size() == order.size());
      for (size_t r = 0; r < order.size(); ++r) {
        REQUIRE(d.top[r].frame == order[r]);
        REQUIRE(d.top[r].score == want[order[r]]);
      }
      if (d.best_frame != kNoMatch) ++matched;
      ++queries_checked;
    }
  }
  CHECK(queries_checked > 5000);
  CHECK(matched > queries_checked / 2);
}

TEST_CASE("confidence-weighted votes equal the dense formula, and weight 1 is the paper's cone",
          "[cone]") {
  std::mt19937_64 rng(77);
  std::uniform_int_distribution<int> step(0, 1024);
  for (int trial = 0; trial < 300; ++trial) {
    const Scenario sc = RandomScenario(rng);
    const std::vector<std::vector<double>> conf = RandomVoteWeights(rng, step, sc);
    DenseReference ref{sc.options.n_q, sc.options.v_min, sc.options.v_max, sc.options.weights,
                       sc.segment_of};
    const auto dense = ref.Matrix(sc.best, conf);
    auto soft = ConeScorer::Create(sc.options);
    auto ones = ConeScorer::Create(sc.options);
    auto paper = ConeScorer::Create(sc.options);
    REQUIRE((soft.ok() && ones.ok() && paper.ok()));
    const std::vector<double> unit(sc.options.weights.size(), 1.0);
    for (size_t i = 0; i < sc.best.size(); ++i) {
      REQUIRE(soft->Push(sc.best[i], &conf[i]).ok());
      REQUIRE(ones->Push(sc.best[i], &unit).ok());
      REQUIRE(paper->Push(sc.best[i]).ok());
      const std::vector<double> got = Expand(soft->ScoreRuns(), sc);
      for (size_t j = 0; j < got.size(); ++j) {
        INFO("trial " << trial << " query " << i << " frame " << j);
        REQUIRE(got[j] == dense[i][j]);  // Multiples of 1/1024: exact sums.
      }
      REQUIRE(Expand(ones->ScoreRuns(), sc) == Expand(paper->ScoreRuns(), sc));
    }
  }
  auto s = ConeScorer::Create(ConeOptions{3, 0.4, 2.5, {1.0}, {0}, 10});
  REQUIRE(s.ok());
  const std::vector<double> bad = {1.5};
  CHECK(!s->Push({2}, &bad).ok());
  const std::vector<double> two = {0.5, 0.5};
  CHECK(!s->Push({2}, &two).ok());
}

TEST_CASE("reverse cone scores equal the mirrored dense formula on random inputs", "[cone]") {
  std::mt19937_64 rng(78);
  std::uniform_int_distribution<int> step(0, 1024);
  for (int trial = 0; trial < 300; ++trial) {
    const Scenario sc = RandomScenario(rng);
    const std::vector<std::vector<double>> conf = RandomVoteWeights(rng, step, sc);
    DenseReference ref{sc.options.n_q,     sc.options.v_min, sc.options.v_max,
                       sc.options.weights, sc.segment_of,    true};
    const auto dense = ref.Matrix(sc.best, conf);
    auto s = ConeScorer::Create(sc.options);
    REQUIRE(s.ok());
    for (size_t i = 0; i < sc.best.size(); ++i) {
      REQUIRE(s->Push(sc.best[i], &conf[i]).ok());
      const std::vector<ScoreRun> runs = s->ReverseScoreRuns();
      const std::vector<double> got = Expand(runs, sc);
      double best = 0;
      for (size_t j = 0; j < got.size(); ++j) {
        INFO("trial " << trial << " query " << i << " frame " << j);
        REQUIRE(got[j] == dense[i][j]);
        best = std::max(best, got[j]);
      }
      REQUIRE(BestScore(runs) == best);
    }
  }
}

TEST_CASE("a walk against the frame order scores in the reverse cone, not the forward one",
          "[cone]") {
  auto s = ConeScorer::Create(ConeOptions{10, 0.4, 2.5, {1.0, 1.0}, {0, 100}, 200});
  REQUIRE(s.ok());
  // Frames 90, 89, .., 81 of segment 0: every vote lies in the reverse cone of frame 81.
  for (int k = 0; k < 10; ++k) REQUIRE(s->Push({90 - k, 90 - k}).ok());
  const std::vector<ScoreRun> rev = s->ReverseScoreRuns();
  CHECK(BestScore(rev) == 1.0);
  const ConeDecision rd = ConeScorer::DecideFromRuns(rev, 0, 0);
  CHECK(rd.best_frame == 81);
  // Forward, the same votes line up only a few at a time (behind the walker, at a higher frame).
  const ConeDecision fd = s->Decide(0, 0);
  CHECK(fd.best_score <= 0.6);
  CHECK(fd.best_frame > 85);
  CHECK(AgainstDirection(fd.best_score, BestScore(rev)));
  // The mirror is per segment: the same walk in segment 1 (frames 190 .. 181).
  s->Reset();
  for (int k = 0; k < 10; ++k) REQUIRE(s->Push({190 - k, 190 - k}).ok());
  CHECK(ConeScorer::DecideFromRuns(s->ReverseScoreRuns(), 0, 0).best_frame == 181);
  // Forward along the order it is the other way round; a tie within the margin is no direction.
  s->Reset();
  for (int k = 0; k < 10; ++k) REQUIRE(s->Push({81 + k, 81 + k}).ok());
  CHECK(s->Decide(0, 0).best_score == 1.0);
  CHECK_FALSE(AgainstDirection(1.0, BestScore(s->ReverseScoreRuns())));
  // Only the reverse runs near the forward winner, in its segment and gate, are compared.
  s->Reset();
  for (int k = 0; k < 10; ++k) REQUIRE(s->Push({90 - k, 90 - k}).ok());
  const int64_t behind = s->Decide(0, 0).best_frame;
  CHECK(s->ReverseBestNear(behind, nullptr) == 1.0);  // The walker's place, 81, is near.
  CHECK(s->ReverseBestNear(199, nullptr) == 0.0);     // Another segment.
  const std::vector<int64_t> gate = {88, 89, 90};
  CHECK(s->ReverseBestNear(behind, &gate) < 1.0);  // 81 lies outside the gate.
  CHECK(s->ReverseBestNear(kNoMatch, nullptr) == 0.0);
  CHECK_FALSE(AgainstDirection(0.5, 0.5 * kReverseMargin));
  CHECK(AgainstDirection(0.5, 0.5 * kReverseMargin + 1e-9));
  CHECK_FALSE(AgainstDirection(0.0, 0.0));
}

TEST_CASE("a map surveyed both ways: the way back's segment does not count against a walk out",
          "[cone]") {
  // Segment 0 = places 0..99 in walking order, segment 1 = the same places walked back (frame
  // 100 + k shows place 99 - k). A walker going out sees each place once; each channel's match
  // falls in either survey at random. The forward line lies in segment 0, the reverse one in
  // segment 1. A winner in segment 0 is the walker's place: the reverse line in the other
  // segment does not count against it. A winner in segment 1 is the forward cone's place
  // behind the walker (the way back walked out): refused.
  std::mt19937_64 rng(5);
  std::bernoulli_distribution second(0.5);
  auto s = ConeScorer::Create(ConeOptions{10, 0.4, 2.5, {1.0, 1.0, 1.0}, {0, 100}, 200});
  REQUIRE(s.ok());
  int full = 0, right_refused = 0, right = 0, behind = 0, behind_refused = 0;
  int whole_map_against = 0;
  for (int64_t p = 0; p < 100; ++p) {
    std::vector<int64_t> votes;
    for (int c = 0; c < 3; ++c) votes.push_back(second(rng) ? 199 - p : p);
    REQUIRE(s->Push(votes).ok());
    if (p < 9) continue;
    ++full;
    const ConeDecision d = s->Decide(0, 0);
    const bool against = AgainstDirection(d.best_score, s->ReverseBestNear(d.best_frame, nullptr));
    if (d.best_frame < 100) {
      ++right;
      right_refused += against;
    } else {
      ++behind;
      behind_refused += against;
    }
    whole_map_against += AgainstDirection(d.best_score, BestScore(s->ReverseScoreRuns()));
  }
  CHECK(right >= full / 3);
  CHECK(right_refused == 0);
  CHECK(behind_refused == behind);
  // Compared over the whole map, right winners would be refused too.
  CHECK(whole_map_against > behind);
}

// Per-channel supports S_c(i, j) of the dense formula (before fusion).
std::vector<double> DenseSupport(const Scenario& sc, const std::vector<std::vector<double>>& conf,
                                 int i, int j) {
  const ConeOptions& o = sc.options;
  const int k0 = std::max(0, i - o.n_q + 1);
  const int w = i - k0 + 1;
  std::vector<double> out;
  for (size_t c = 0; c < o.weights.size(); ++c) {
    double count = 0;
    for (int k = k0; k <= i; ++k) {
      const int64_t b = sc.best[k][c];
      if (b < 0 || sc.segment_of[b] != sc.segment_of[j]) continue;
      const double dj = j, db = static_cast<double>(b), dk = i - k;
      if (dj - dk * o.v_max <= db && db <= dj - dk * o.v_min) count += conf[k][c];
    }
    out.push_back(count / w);
  }
  return out;
}

TEST_CASE("channel supports and the consensus score equal their dense definitions", "[cone]") {
  std::mt19937_64 rng(91);
  std::uniform_int_distribution<int> step(0, 1024);
  for (int trial = 0; trial < 200; ++trial) {
    Scenario sc = RandomScenario(rng);
    if (trial % 4 == 0) sc.options.weights[0] = 0.0;  // A channel that does not count.
    double wsum = 0;
    for (double w : sc.options.weights) wsum += w;
    if (!(wsum > 0)) sc.options.weights.back() = 1.0;
    const std::vector<std::vector<double>> conf = RandomVoteWeights(rng, step, sc);
    auto scorer = ConeScorer::Create(sc.options);
    REQUIRE(scorer.ok());
    const std::vector<double>& lambda = sc.options.weights;
    double lambda_sum = 0;
    for (double l : lambda) lambda_sum += l;
    for (size_t i = 0; i < sc.best.size(); ++i) {
      REQUIRE(scorer->Push(sc.best[i], &conf[i]).ok());
      const std::vector<double> fused = Expand(scorer->ScoreRuns(), sc);
      for (int j = 0; j < static_cast<int>(sc.segment_of.size()); ++j) {
        INFO("trial " << trial << " query " << i << " frame " << j);
        const std::vector<double> want = DenseSupport(sc, conf, static_cast<int>(i), j);
        REQUIRE(scorer->ChannelSupport(j) == want);
        // The cap: the (floor(m/2)+1)-th highest support among the m channels of positive
        // weight (a strict majority: the second of two or three, the third of four or five,
        // the only one's own support when a single channel counts).
        std::vector<double> counted;
        for (size_t c = 0; c < want.size(); ++c) {
          if (lambda[c] > 0) counted.push_back(want[c]);
        }
        std::sort(counted.rbegin(), counted.rend());
        const double cap = counted[counted.size() / 2];
        double num = 0;
        for (size_t c = 0; c < want.size(); ++c) num += lambda[c] * std::min(want[c], cap);
        const double consensus = scorer->ConsensusScore(j);
        REQUIRE(consensus == num / lambda_sum);
        REQUIRE(consensus <= fused[static_cast<size_t>(j)] + 1e-12);
        if (counted.size() == 1) REQUIRE(consensus == Approx(fused[static_cast<size_t>(j)]));
      }
    }
    CHECK(scorer->ConsensusScore(kNoMatch) == 0.0);
    CHECK(scorer->ChannelSupport(sc.options.num_frames) == std::vector<double>(lambda.size(), 0.0));
  }
}

TEST_CASE("runs restricted to a frame set equal the dense score on those frames", "[cone]") {
  std::mt19937_64 rng(93);
  for (int trial = 0; trial < 200; ++trial) {
    const Scenario sc = RandomScenario(rng);
    auto scorer = ConeScorer::Create(sc.options);
    REQUIRE(scorer.ok());
    const int64_t n = sc.options.num_frames;
    for (size_t i = 0; i < sc.best.size(); ++i) {
      REQUIRE(scorer->Push(sc.best[i]).ok());
      // A random sorted subset of the frames (a "gate"), sometimes empty or everything.
      std::vector<int64_t> frames;
      const double keep = std::uniform_real_distribution<double>(0.0, 1.0)(rng);
      for (int64_t j = 0; j < n; ++j) {
        if (std::uniform_real_distribution<double>(0.0, 1.0)(rng) < keep) frames.push_back(j);
      }
      const std::vector<ScoreRun> runs = scorer->ScoreRuns();
      const std::vector<double> dense = Expand(runs, sc);
      const std::vector<ScoreRun> within = ConeScorer::RestrictRuns(runs, frames);
      std::vector<double> want(static_cast<size_t>(n), 0.0), got(static_cast<size_t>(n), 0.0);
      for (int64_t j : frames) want[static_cast<size_t>(j)] = dense[static_cast<size_t>(j)];
      for (size_t r = 0; r < within.size(); ++r) {
        const ScoreRun& x = within[r];
        REQUIRE(x.first <= x.last);
        REQUIRE(x.score > 0);
        if (r > 0) {  // Maximal and ordered.
          const ScoreRun& p = within[r - 1];
          REQUIRE(p.last < x.first);
          REQUIRE_FALSE((p.last + 1 == x.first && p.segment == x.segment && p.score == x.score));
        }
        for (int64_t j = x.first; j <= x.last; ++j) {
          REQUIRE(std::binary_search(frames.begin(), frames.end(), j));
          got[static_cast<size_t>(j)] = x.score;
        }
      }
      REQUIRE(got == want);
      // The decision over the restricted runs: the best frame of the set, lowest on ties.
      const ConeDecision d = ConeScorer::DecideFromRuns(within, 0, 0);
      int64_t best = kNoMatch;
      for (int64_t j : frames) {
        if (want[static_cast<size_t>(j)] > 0 &&
            (best == kNoMatch || want[static_cast<size_t>(j)] > want[static_cast<size_t>(best)]))
          best = j;
      }
      REQUIRE(d.best_frame == best);
    }
  }
}

TEST_CASE("one channel alone cannot make a consensus", "[cone]") {
  // Three channels; only the first keeps voting for frame 20 (a look-alike), the other two
  // vote elsewhere: the fused score at 20 is the first channel's share, the consensus 0.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {2.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(s.ok());
  for (int k = 0; k < 4; ++k) REQUIRE(s->Push({20, 60 + 7 * k, 90 - 9 * k}).ok());
  const ConeDecision d = s->Decide(0, 0);
  REQUIRE(d.best_frame >= 20);
  CHECK(d.best_score > 0.2);
  CHECK(s->ConsensusScore(d.best_frame) < d.best_score / 4);
  // Two channels agreeing keep their evidence.
  auto t = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {2.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(t.ok());
  for (int k = 0; k < 4; ++k) REQUIRE(t->Push({20 + k, 20 + k, 90 - 9 * k}).ok());
  const ConeDecision e = t->Decide(0, 0);
  CHECK(t->ConsensusScore(e.best_frame) == Approx(e.best_score));
}

TEST_CASE("of four channels, two agreeing are no consensus and three are", "[cone]") {
  // Channels 0 and 1 keep voting for the look-alike run 20, 21, ..; the other two vote
  // elsewhere: half of the channels is no majority, the consensus at the winner is 0.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(s.ok());
  for (int k = 0; k < 4; ++k) REQUIRE(s->Push({20 + k, 20 + k, 60 + 7 * k, 95 - 9 * k}).ok());
  const ConeDecision d = s->Decide(0, 0);
  REQUIRE(d.best_frame >= 20);
  CHECK(d.best_score == Approx(0.5));
  CHECK(s->ConsensusScore(d.best_frame) == 0.0);
  // A third channel joins: every agreeing channel keeps its support, the fourth adds nothing.
  auto t = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(t.ok());
  for (int k = 0; k < 4; ++k) REQUIRE(t->Push({20 + k, 20 + k, 20 + k, 95 - 9 * k}).ok());
  const ConeDecision e = t->Decide(0, 0);
  CHECK(e.best_score == Approx(0.75));
  CHECK(t->ConsensusScore(e.best_frame) == Approx(0.75));
}

TEST_CASE("current support: some channel of the latest query votes near the frame", "[cone]") {
  // Two segments: [0, 50) and [50, 100). Channel 2 has weight 0.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 0.0}, {0, 50}, 100});
  REQUIRE(s.ok());
  CHECK_FALSE(s->CurrentSupport(20, 5));  // Before the first query.
  // A walker that went along 10, 11, 12 and now sees nothing near the line's end.
  for (int k = 0; k < 3; ++k) REQUIRE(s->Push({10 + k, 10 + k, 10 + k}).ok());
  const std::vector<double> full = {1.0, 1.0, 1.0};
  const std::vector<double> weights = {1.0, 0.0, 1.0};
  REQUIRE(s->Push({30, 40, 14}, &weights).ok());
  const ConeDecision d = s->Decide(0, 0);
  REQUIRE(d.best_frame >= 12);
  REQUIRE(d.best_frame <= 16);
  // Only channel 1 (vote weight 0) and channel 2 (fusion weight 0) vote near the winner: the
  // older votes alone carry it.
  CHECK(d.best_score > 0);
  CHECK_FALSE(s->CurrentSupport(d.best_frame, 5));
  CHECK(s->CurrentSupport(30, 0));        // Channel 0's own vote.
  CHECK(s->CurrentSupport(35, 5));        // At the tolerance...
  CHECK_FALSE(s->CurrentSupport(36, 5));  // ...and beyond it.
  CHECK_FALSE(s->CurrentSupport(40, 5));  // Channel 1's vote weighs 0.
  CHECK_FALSE(s->CurrentSupport(-1, 5));  // Outside the map.
  CHECK_FALSE(s->CurrentSupport(100, 5));
  // A vote supports its place only if it weighs at least kMinSupportVoteWeight (0.1): one
  // that 90% of the null's votes beat is no sign that the walker sees the place. Weights are
  // multiples of 1/1024 (the decision's rounding): 102/1024 < 0.1 <= 103/1024.
  for (const auto& [w, supports] : {std::pair{102.0 / 1024, false}, std::pair{103.0 / 1024, true},
                                    std::pair{kMinSupportVoteWeight, true}}) {
    INFO("vote weight " << w);
    const std::vector<double> one = {w, 0.0, 1.0};
    REQUIRE(s->Push({30, 40, 14}, &one).ok());
    CHECK(s->CurrentSupport(30, 0) == supports);
  }
  // A vote never supports a frame of another segment, however near.
  auto t = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0, 50}, 100});
  REQUIRE(t.ok());
  REQUIRE(t->Push({48, 48, 48}, &full).ok());
  CHECK(t->CurrentSupport(45, 5));
  CHECK_FALSE(t->CurrentSupport(51, 5));
  // ...unless the vote shows one of the frame's places (another survey of it): the test is
  // asked about the frame's neighbourhood clamped to its segment.
  std::vector<std::tuple<int64_t, int64_t, int64_t>> asked;
  auto shows = [&](int64_t shown_lo, int64_t shown_hi) {
    return [&asked, shown_lo, shown_hi](int64_t b, int64_t lo, int64_t hi) {
      asked.emplace_back(b, lo, hi);
      return b == 48 && shown_lo <= hi && shown_hi >= lo;
    };
  };
  CHECK(t->CurrentSupport(60, 5, shows(58, 58)));
  CHECK(asked == std::vector<std::tuple<int64_t, int64_t, int64_t>>{{48, 55, 65}});
  asked.clear();
  CHECK(t->CurrentSupport(52, 5, shows(50, 50)));  // Clamped to the segment [50, 100).
  CHECK(asked == std::vector<std::tuple<int64_t, int64_t, int64_t>>{{48, 50, 57}});
  CHECK_FALSE(t->CurrentSupport(60, 5, shows(70, 80)));
  CHECK_FALSE(t->CurrentSupport(60, 5, {}));
  // SupportWeight: the heaviest such vote (CurrentSupport compares it with the least weight).
  CHECK(s->SupportWeight(30, 0) == kMinSupportVoteWeight);
  CHECK(s->SupportWeight(40, 5) == 0.0);  // Channel 1's vote weighs 0.
  CHECK(s->SupportWeight(14, 5) == 0.0);  // Channel 2 has fusion weight 0.
  CHECK(t->SupportWeight(45, 5) == 1.0);
  CHECK(t->SupportWeight(60, 5, shows(58, 58)) == 1.0);
  // The heaviest of several supporting votes, whatever their order; a heavier vote elsewhere
  // does not count; a vote below kMinSupportVoteWeight has a weight but no support.
  auto u = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(u.ok());
  const std::vector<double> mixed = {0.25, 0.75, 0.9};
  REQUIRE(u->Push({20, 22, 60}, &mixed).ok());
  CHECK(u->SupportWeight(21, 5) == 0.75);
  CHECK(u->SupportWeight(60, 5) == 0.9);
  const std::vector<double> light = {0.05, 0.9, 0.0};
  REQUIRE(u->Push({20, 60, 21}, &light).ok());
  CHECK(u->SupportWeight(21, 5) == 0.05);
  CHECK_FALSE(u->CurrentSupport(21, 5));
  // Only votes of positive weight in channels of positive weight are asked about.
  asked.clear();
  CHECK_FALSE(s->CurrentSupport(80, 5, [&](int64_t b, int64_t lo, int64_t hi) {
    asked.emplace_back(b, lo, hi);
    return b == 14 || b == 40;
  }));
  CHECK(asked == std::vector<std::tuple<int64_t, int64_t, int64_t>>{{30, 75, 85}});
  CHECK(s->CurrentSupport(80, 5, [](int64_t b, int64_t, int64_t) { return b == 30; }));
  // Reset starts a new walk.
  t->Reset();
  CHECK_FALSE(t->CurrentSupport(48, 5));
}

TEST_CASE("a walker is lost after two unsupported queries, until the window renews", "[cone]") {
  auto window = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0}, {0}, 100});
  REQUIRE(window.ok());
  SinceLost lost(*window);
  const std::vector<double> full = {1.0, 1.0};
  // Each step: the query enters the window (Push of both), then its decision is recorded.
  auto step = [&](int64_t frame, bool supported) {
    const std::vector<int64_t> best = {frame, frame};
    REQUIRE(window->Push(best, &full).ok());
    REQUIRE(lost.Push(best, &full).ok());
    return lost.Record(supported);
  };
  CHECK(lost.queries() == 0);
  CHECK_FALSE(step(10, true));
  CHECK_FALSE(step(11, false));  // One unsupported query is not lost...
  CHECK_FALSE(step(12, true));   // ...and a supported one ends the run.
  CHECK_FALSE(step(13, false));
  CHECK(lost.queries() == 0);
  CHECK(step(70, false));      // The second in a row: lost...
  CHECK(lost.queries() == 0);  // ...judged, as it was, on the window alone.
  CHECK_FALSE(step(71, true));
  REQUIRE(lost.queries() == 1);  // The queries since the loss, and only they.
  CHECK(lost.window().window_length() == 1);
  CHECK(lost.window().ConsensusScore(71) == 1.0);
  CHECK(window->ConsensusScore(71) < 1.0);
  CHECK_FALSE(step(72, true));
  CHECK_FALSE(step(73, true));
  CHECK(lost.queries() == 3);
  CHECK(lost.window().window_length() == 3);
  CHECK_FALSE(step(74, true));  // The 4th (n_q) since: the window holds only them.
  CHECK(lost.queries() == 0);
  // A new loss starts the count over, also while the walker is still lost.
  CHECK_FALSE(step(20, false));
  CHECK(step(21, false));  // Lost (not lost before: the window had renewed).
  CHECK_FALSE(step(22, false));
  CHECK(lost.queries() == 1);
  CHECK(step(23, false));  // Lost again while lost...
  CHECK(lost.queries() == 0);
  CHECK_FALSE(step(24, true));
  CHECK(lost.queries() == 1);  // ...the second window holds query 24 alone.
  CHECK(lost.window().window_length() == 1);
  // Reset: a new walk, not lost, no run.
  lost.Reset();
  CHECK(lost.queries() == 0);
  CHECK_FALSE(step(30, false));
  CHECK(step(31, false));
  // A bad push leaves it unchanged (the window's own error).
  CHECK_FALSE(lost.Push({200, 1}, &full).ok());
  CHECK(lost.queries() == 0);
  REQUIRE(lost.Push({32, 32}, &full).ok());
  CHECK(lost.queries() == 1);
}

namespace {

// Weights of `nc` channels for the random walks: some 0, at least one positive.
std::vector<double> RandomWeights(std::mt19937& rng, int nc) {
  std::vector<double> lambda(static_cast<size_t>(nc));
  for (double& l : lambda) l = rng() % 4 == 0 ? 0.0 : 1.0 + static_cast<double>(rng() % 3);
  if (std::none_of(lambda.begin(), lambda.end(), [](double l) { return l > 0; })) lambda[0] = 1;
  return lambda;
}

}  // namespace

TEST_CASE("majority near: most channels of positive weight match near the frame", "[cone]") {
  // Random walks of 1-5 channels (some of weight 0, some abstaining) on two segments, against
  // the definition: a strict majority of the m channels of positive weight have the latest
  // query's best match in the frame's segment within the tolerance, whatever its vote weight.
  std::mt19937 rng(20261224);
  for (int trial = 0; trial < 300; ++trial) {
    const int nc = 1 + static_cast<int>(rng() % 5);
    const std::vector<double> lambda = RandomWeights(rng, nc);
    auto s = ConeScorer::Create(ConeOptions{3, 0.4, 2.5, lambda, {0, 40}, 80});
    REQUIRE(s.ok());
    CHECK_FALSE(s->MajorityNear(10, 5));  // Before the first query.
    std::vector<int64_t> best;
    std::vector<double> conf;
    for (int k = 0; k < 1 + static_cast<int>(rng() % 4); ++k) {
      best.assign(static_cast<size_t>(nc), kNoMatch);
      conf.assign(static_cast<size_t>(nc), 0.0);
      for (int c = 0; c < nc; ++c) {
        if (rng() % 6 != 0) best[static_cast<size_t>(c)] = static_cast<int64_t>(rng() % 80);
        conf[static_cast<size_t>(c)] = static_cast<double>(rng() % 3) / 2.0;  // 0 counts too.
      }
      REQUIRE(s->Push(best, &conf).ok());
    }
    const int64_t tol = static_cast<int64_t>(rng() % 8);
    for (int64_t f = -1; f <= 80; ++f) {
      int m = 0, near = 0;
      for (int c = 0; c < nc; ++c) {
        if (!(lambda[static_cast<size_t>(c)] > 0)) continue;
        ++m;
        const int64_t b = best[static_cast<size_t>(c)];
        if (f >= 0 && f < 80 && b != kNoMatch && (b < 40) == (f < 40) && std::abs(b - f) <= tol)
          ++near;
      }
      INFO("trial " << trial << " frame " << f);
      CHECK(s->MajorityNear(f, tol) == (m > 0 && near >= m / 2 + 1));
    }
  }
}

TEST_CASE("the place told: one frame behind the winner where most channels see it so", "[cone]") {
  // Three channels of weight 1 on segments [0, 50) and [50, 100); radius 5.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0, 50}, 100});
  REQUIRE(s.ok());
  CHECK(s->ReportedPlace(20, 5, nullptr) == 20);  // Before the first query.
  REQUIRE(s->Push({19, 19, 21}).ok());
  CHECK(s->ReportedPlace(20, 5, nullptr) == 19);  // Median 19 <= 19.
  CHECK(s->ReportedPlace(19, 5, nullptr) == 19);  // Median 19 is not behind 19.
  CHECK(s->ReportedPlace(21, 5, nullptr) == 20);  // Median 19 <= 20: one frame only.
  CHECK(s->ReportedPlace(20, 0, nullptr) == 20);  // No channel within 0 frames.
  CHECK(s->ReportedPlace(kNoMatch, 5, nullptr) == kNoMatch);
  const std::vector<int64_t> gate = {18, 20, 21};
  CHECK(s->ReportedPlace(20, 5, &gate) == 20);  // Frame 19 lies outside the gate.
  const std::vector<int64_t> gate19 = {19, 20};
  CHECK(s->ReportedPlace(20, 5, &gate19) == 19);
  // Only one channel near: no majority.
  REQUIRE(s->Push({19, 70, kNoMatch}).ok());
  CHECK(s->ReportedPlace(20, 5, nullptr) == 20);
  // The winner at a segment's first frame stays (the frame before is another segment's): the
  // matches counted lie in its segment, none behind it.
  REQUIRE(s->Push({49, 50, 50}).ok());
  CHECK(s->ReportedPlace(50, 5, nullptr) == 50);
  CHECK(s->ReportedPlace(51, 5, nullptr) == 50);
  // Two channels near of an even count: the mean of the middle two decides.
  auto four = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(four.ok());
  REQUIRE(four->Push({29, 30, 31, 30}).ok());  // Median 30 of 29, 30, 30, 31.
  CHECK(four->ReportedPlace(31, 5, nullptr) == 30);
  CHECK(four->ReportedPlace(30, 5, nullptr) == 30);
  REQUIRE(four->Push({28, 30, 31, 29}).ok());  // Median 29.5 of 28, 29, 30, 31.
  CHECK(four->ReportedPlace(30, 5, nullptr) == 30);
  CHECK(four->ReportedPlace(31, 5, nullptr) == 30);
  // A channel of weight 0 neither counts toward the majority nor the median.
  auto weighted = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 0.0, 1.0}, {0}, 100});
  REQUIRE(weighted.ok());
  REQUIRE(weighted->Push({40, 10, 40}).ok());
  CHECK(weighted->ReportedPlace(41, 5, nullptr) == 40);
}

TEST_CASE("the place told equals its definition on random walks", "[cone]") {
  // Random walks of 1-5 channels (some of weight 0, some abstaining) on two segments and random
  // gates, against the definition written out directly.
  std::mt19937 rng(20261225);
  int stepped = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int nc = 1 + static_cast<int>(rng() % 5);
    const std::vector<double> lambda = RandomWeights(rng, nc);
    auto s = ConeScorer::Create(ConeOptions{3, 0.4, 2.5, lambda, {0, 40}, 80});
    REQUIRE(s.ok());
    std::vector<int64_t> best;
    const int64_t centre = static_cast<int64_t>(rng() % 80);
    for (int k = 0; k < 1 + static_cast<int>(rng() % 4); ++k) {
      best.assign(static_cast<size_t>(nc), kNoMatch);
      for (int c = 0; c < nc; ++c) {
        // Mostly near one place, so that majorities occur.
        const int64_t b = centre + static_cast<int64_t>(rng() % 9) - 4;
        if (rng() % 6 != 0 && b >= 0 && b < 80) best[static_cast<size_t>(c)] = b;
      }
      REQUIRE(s->Push(best).ok());
    }
    std::vector<int64_t> gate;
    for (int64_t f = 0; f < 80; ++f) {
      if (rng() % 3 != 0) gate.push_back(f);
    }
    const int64_t tol = static_cast<int64_t>(rng() % 8);
    for (int64_t f = -1; f <= 80; ++f) {
      std::vector<int64_t> near;
      for (int c = 0; c < nc; ++c) {
        const int64_t b = best[static_cast<size_t>(c)];
        if (lambda[static_cast<size_t>(c)] > 0 && f >= 0 && f < 80 && b != kNoMatch &&
            (b < 40) == (f < 40) && std::abs(b - f) <= tol) {
          near.push_back(b);
        }
      }
      const auto m = std::count_if(lambda.begin(), lambda.end(), [](double l) { return l > 0; });
      const bool majority = static_cast<int64_t>(near.size()) >= m / 2 + 1;
      std::sort(near.begin(), near.end());
      const double median = near.empty() ? 0.0
                                         : (static_cast<double>(near[(near.size() - 1) / 2]) +
                                            static_cast<double>(near[near.size() / 2])) /
                                               2.0;
      const bool before_in_segment = f >= 1 && f < 80 && ((f - 1) < 40) == (f < 40);
      for (const std::vector<int64_t>* g : {static_cast<const std::vector<int64_t>*>(nullptr),
                                            static_cast<const std::vector<int64_t>*>(&gate)}) {
        const bool in_gate = g == nullptr || std::find(g->begin(), g->end(), f - 1) != g->end();
        const bool step =
            majority && before_in_segment && in_gate && median <= static_cast<double>(f - 1);
        INFO("trial " << trial << " frame " << f << (g ? " gated" : ""));
        CHECK(s->ReportedPlace(f, tol, g) == (step ? f - 1 : f));
        stepped += step;
      }
    }
  }
  CHECK(stepped > 100);  // The walks exercise the step, not only its refusal.
}

// TrackConfidence with a previous track that is its own source (the query just before the
// latest one of `scorer`, certified by its own window).
double Continue(const ConeScorer& scorer, int64_t previous_frame, double previous_confidence,
                int64_t frame, double own, int64_t tolerance, bool* continued = nullptr) {
  const Track previous{previous_frame, previous_confidence, previous_frame,
                       scorer.queries_since_reset() - 1};
  Track next;
  return TrackConfidence(scorer, previous, frame, own, tolerance, &next, continued);
}

TEST_CASE("a query continues the previous query's track only going on from its place", "[cone]") {
  // Three channels of positive weight on two segments [0, 50) and [50, 100); v_max 2.5: the
  // winner may lie 0 .. 2.5 frames ahead of the previous one.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0, 50}, 100});
  REQUIRE(s.ok());
  const std::vector<double> full = {1.0, 1.0, 1.0};
  REQUIRE(s->Push({20, 21, 70}, &full).ok());  // Two of three channels match near 20.
  bool continued = true;
  // Going on from the previous winner: the previous confidence, if higher.
  CHECK(Continue(*s, 18, 0.99, 20, 0.3, 5, &continued) == 0.99);
  CHECK(continued);
  CHECK(Continue(*s, 20, 0.99, 20, 0.3, 5) == 0.99);
  CHECK(Continue(*s, 18, 0.99, 20, 0.3, 1) == 0.99);            // 2 <= 2.5, channels within 1.
  CHECK(Continue(*s, 18, 0.1, 20, 0.3, 5, &continued) == 0.3);  // Its own is higher.
  CHECK(continued);
  // Farther ahead than v_max, or any step back: no track.
  CHECK(Continue(*s, 17, 0.99, 20, 0.3, 5, &continued) == 0.3);
  CHECK_FALSE(continued);
  CHECK(Continue(*s, 21, 0.99, 20, 0.3, 5, &continued) == 0.3);
  CHECK_FALSE(continued);
  // The channels must lie within the tolerance too: within 0 of 20 only channel 0 does,
  // within 1 channels 0 and 1.
  CHECK(Continue(*s, 18, 0.99, 20, 0.3, 0) == 0.3);
  CHECK(Continue(*s, 19, 0.99, 20, 0.3, 1) == 0.99);
  // A query refused by its own tests (confidence 0) continues nothing; nor does one after a
  // query without a winner, or from another segment.
  CHECK(Continue(*s, 18, 0.99, 20, 0.0, 5, &continued) == 0.0);
  CHECK_FALSE(continued);
  CHECK(Continue(*s, kNoMatch, 0.99, 20, 0.3, 5) == 0.3);
  CHECK(Continue(*s, 18, 0.99, kNoMatch, 0.3, 5) == 0.3);
  auto t = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0, 50}, 100});
  REQUIRE(t.ok());
  REQUIRE(t->Push({50, 51, 52}, &full).ok());
  CHECK(Continue(*t, 49, 0.99, 50, 0.3, 5) == 0.3);  // 49 ends segment 0.
  CHECK(Continue(*t, 50, 0.99, 51, 0.3, 5) == 0.99);
  // Most channels must match near the winner, whatever the older votes say.
  CHECK(Continue(*s, 24, 0.99, 28, 0.3, 5, &continued) == 0.3);  // 20, 21: 8, 7 away.
  CHECK_FALSE(continued);
  REQUIRE(s->Push({20, 80, 70}, &full).ok());  // One of three near 20 now.
  CHECK(Continue(*s, 19, 0.99, 20, 0.3, 5, &continued) == 0.3);
  CHECK_FALSE(continued);
  // Two channels of positive weight must both match; one alone is no second look (its match
  // near the place is what the query's current support already asked).
  auto two = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 0.0, 1.0}, {0, 50}, 100});
  REQUIRE(two.ok());
  REQUIRE(two->Push({20, 90, 22}, &full).ok());
  CHECK(Continue(*two, 19, 0.99, 20, 0.3, 5) == 0.99);
  REQUIRE(two->Push({20, 20, 40}, &full).ok());  // The weight-0 channel does not count.
  CHECK(Continue(*two, 19, 0.99, 20, 0.3, 5) == 0.3);
  auto one = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 0.0}, {0, 50}, 100});
  REQUIRE(one.ok());
  const std::vector<double> full2 = {1.0, 1.0};
  REQUIRE(one->Push({20, 20}, &full2).ok());
  CHECK(one->MajorityNear(20, 5));
  CHECK(Continue(*one, 19, 0.99, 20, 0.3, 5, &continued) == 0.3);
  CHECK_FALSE(continued);
}

TEST_CASE("a track keeps up with the cone's slowest walk from its source", "[cone]") {
  // Three channels, one segment of 100 frames, v_min 0.4, v_max 2.5. Query 0 is certified by
  // its own window at frame 20 (confidence 0.99); later queries see little of their own (0.3)
  // and carry it while their winners go on at >= v_min frames per query from frame 20, within
  // kTrackProgressSlackFrames (1).
  const std::vector<double> full = {1.0, 1.0, 1.0};
  auto walk = [&](const std::vector<int64_t>& winners, std::vector<double>* values,
                  std::vector<bool>* continued) {
    auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0}, 100});
    REQUIRE(s.ok());
    Track track;
    for (size_t i = 0; i < winners.size(); ++i) {
      const int64_t f = winners[i];
      REQUIRE(s->Push({f, f, f}, &full).ok());  // Every channel matches the winner.
      const double own = i == 0 ? 0.99 : 0.3;
      Track next;
      bool c = false;
      values->push_back(TrackConfidence(*s, track, f, own, 5, &next, &c));
      continued->push_back(c);
      track = next;
    }
  };
  std::vector<double> v;
  std::vector<bool> c;
  // Standing on one frame: the chain may lie v_min * k - 1 behind its source after k queries,
  // so queries 1 and 2 (0.4, 0.8 <= 1) carry it and query 3 (1.2 > 1) breaks it; query 4 then
  // continues query 3's own value, 0.3.
  walk({20, 20, 20, 20, 20}, &v, &c);
  CHECK(v == std::vector<double>{0.99, 0.99, 0.99, 0.3, 0.3});
  CHECK(c == std::vector<bool>{false, true, true, false, true});
  // Walking at 0.5 frames per query (above v_min): carried for as long as the walk goes on.
  v.clear();
  c.clear();
  walk({20, 20, 21, 21, 22, 22, 23, 23, 24, 24, 25}, &v, &c);
  CHECK(std::count(v.begin(), v.end(), 0.99) == 11);
  // Creeping, 2 frames in 8 queries (below v_min): the chain ends where it falls more than a
  // frame behind the slowest line, at query 8 (2 < 0.4 * 8 - 1).
  v.clear();
  c.clear();
  walk({20, 20, 20, 21, 21, 22, 22, 22, 22, 22}, &v, &c);
  CHECK(v == std::vector<double>{0.99, 0.99, 0.99, 0.99, 0.99, 0.99, 0.99, 0.99, 0.3, 0.3});
  CHECK_FALSE(c[8]);
  // The track a query passes on: its own source where its own value is at least the carried
  // one, the previous source where the previous value was carried.
  auto s = ConeScorer::Create(ConeOptions{4, 0.4, 2.5, {1.0, 1.0, 1.0}, {0}, 100});
  REQUIRE(s.ok());
  REQUIRE(s->Push({30, 30, 30}, &full).ok());
  REQUIRE(s->Push({31, 31, 31}, &full).ok());
  const Track previous{30, 0.99, 28, 0};
  Track next;
  CHECK(TrackConfidence(*s, previous, 31, 0.3, 5, &next) == 0.99);
  CHECK(next.frame == 31);
  CHECK(next.confidence == 0.99);
  CHECK(next.source_frame == 28);
  CHECK(next.source_query == 0);
  CHECK(TrackConfidence(*s, previous, 31, 0.995, 5, &next) == 0.995);
  CHECK(next.confidence == 0.995);
  CHECK(next.source_frame == 31);
  CHECK(next.source_query == 2);
  CHECK(TrackConfidence(*s, previous, 31, 0.0, 5, &next) == 0.0);  // Refused: its own.
  CHECK(next.confidence == 0.0);
  CHECK(next.source_frame == 31);
}

TEST_CASE("the margin's rival lies outside the whole winning plateau", "[cone]") {
  // A plateau of 12 equal frames (wider than the radius 5) and a lower rival run far away:
  // the runner-up is the rival, not another frame of the winning plateau.
  std::vector<ScoreRun> runs = {{10, 21, 0, 0.8}, {40, 42, 0, 0.3}};
  const ConeDecision d = ConeScorer::DecideFromRuns(runs, 3, 5);
  CHECK(d.best_frame == 10);
  CHECK(d.runner_up_score == 0.3);
  // A run touching the plateau's widened neighbourhood only is not a rival; one reaching
  // beyond it is.
  runs = {{10, 21, 0, 0.8}, {22, 26, 0, 0.5}};
  CHECK(ConeScorer::DecideFromRuns(runs, 1, 5).runner_up_score == 0.0);
  runs = {{10, 21, 0, 0.8}, {22, 27, 0, 0.5}};
  CHECK(ConeScorer::DecideFromRuns(runs, 1, 5).runner_up_score == 0.5);
}

TEST_CASE("cone votes never cross a segment boundary", "[cone]") {
  ConeOptions o;
  o.n_q = 3;
  o.v_min = 1.0;
  o.v_max = 1.0;
  o.weights = {1.0};
  o.segment_starts = {0, 10};
  o.num_frames = 20;
  auto scorer = ConeScorer::Create(o);
  REQUIRE(scorer.ok());
  // Walk 7, 8, 9 at one frame per query: the next frame would be 10, the first frame of the
  // next segment. Query 3 matches nothing: the past votes would point at 10 and 11.
  REQUIRE(scorer->Push({7}).ok());
  REQUIRE(scorer->Push({8}).ok());
  REQUIRE(scorer->Push({9}).ok());
  ConeDecision d = scorer->Decide(5, 0);
  CHECK(d.best_frame == 9);
  CHECK(d.best_score == Approx(1.0));
  REQUIRE(scorer->Push({kNoMatch}).ok());
  d = scorer->Decide(5, 0);
  // Votes of 8 (d=2 -> 10) and 9 (d=1 -> 10) stop at frame 9, the end of segment 0: nothing.
  CHECK(d.best_frame == kNoMatch);
  CHECK(d.top.empty());
  CHECK(scorer->ScoreRuns().empty());
}

TEST_CASE("cone window is divided by w = min(n_q, i+1) and reset starts a new walk", "[cone]") {
  ConeOptions o;
  o.n_q = 4;
  o.v_min = 0.5;
  o.v_max = 2.0;
  o.weights = {1.0, 3.0};
  o.num_frames = 100;
  auto scorer = ConeScorer::Create(o);
  REQUIRE(scorer.ok());
  REQUIRE(scorer->Push({50, kNoMatch}).ok());
  // i = 0, w = 1: S(50) = (1 * 1/1 + 3 * 0) / 4.
  ConeDecision d = scorer->Decide(1, 0);
  CHECK(d.best_frame == 50);
  CHECK(d.best_score == Approx(0.25));
  REQUIRE(scorer->Push({51, 51}).ok());
  // i = 1, w = 2: j = 51 gets the vote of 51 (both channels) and of 50 (d=1: [50.5, 52]).
  d = scorer->Decide(1, 0);
  CHECK(d.best_frame == 51);
  CHECK(d.best_score == Approx((1.0 * 2.0 / 2 + 3.0 * 1.0 / 2) / 4.0));
  scorer->Reset();
  CHECK(scorer->queries_since_reset() == 0);
  CHECK(scorer->window_length() == 0);
  CHECK(scorer->ScoreRuns().empty());
  REQUIRE(scorer->Push({kNoMatch, 10}).ok());
  d = scorer->Decide(1, 0);
  CHECK(d.best_frame == 10);
  CHECK(d.best_score == Approx(0.75));  // w = 1 again; the old walk does not vote.
}

TEST_CASE("an all-abstaining window reports no frame, never frame 0", "[cone]") {
  ConeOptions o;
  o.weights = {1.0, 1.0};
  o.num_frames = 30;
  auto scorer = ConeScorer::Create(o);
  REQUIRE(scorer.ok());
  for (int q = 0; q < 12; ++q) REQUIRE(scorer->Push({kNoMatch, kNoMatch}).ok());
  const ConeDecision d = scorer->Decide(5, 3);
  CHECK(d.best_frame == kNoMatch);
  CHECK(d.best_score == 0.0);
  CHECK(d.runner_up_score == 0.0);
  CHECK(d.top.empty());
}

TEST_CASE("cone options are validated with the field named", "[cone]") {
  auto message = [](ConeOptions o) { return o.Validate().message(); };
  ConeOptions ok;
  ok.weights = {1.0};
  ok.num_frames = 5;
  REQUIRE(ok.Validate().ok());
  ConeOptions o = ok;
  o.n_q = 0;
  CHECK_THAT(message(o), Catch::Contains("n_q"));
  o = ok;
  o.v_min = -0.1;
  CHECK_THAT(message(o), Catch::Contains("v_min"));
  o = ok;
  o.v_max = 0.3;
  CHECK_THAT(message(o), Catch::Contains("v_max"));
  o = ok;
  o.weights = {-1.0};
  CHECK_THAT(message(o), Catch::Contains("weights[0]"));
  o = ok;
  o.weights = {0.0, 0.0};
  CHECK_THAT(message(o), Catch::Contains("sum"));
  o = ok;
  o.segment_starts = {0, 3, 3};
  CHECK_THAT(message(o), Catch::Contains("segment_starts[2]"));
  auto scorer = ConeScorer::Create(ok);
  REQUIRE(scorer.ok());
  CHECK_THAT(scorer->Push({7}).message(), Catch::Contains("outside [0, 5)"));
  CHECK_THAT(scorer->Push({1, 2}).message(), Catch::Contains("expected 1"));
  CHECK(scorer->queries_since_reset() == 0);
}

}  // namespace mpr::match
