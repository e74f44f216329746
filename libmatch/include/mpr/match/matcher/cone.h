// The online cone score of OpenMPR in interval form (algorithm.md section 3, steps 3-5;
// Cheng et al. 2019, Section 3.3 and Figure 3).
//
// The dense formula: for query i (counted from the last Reset) with window k = max(0, i-n_q+1)
// .. i of length w = min(n_q, i+1), and per-channel best matches b_c(k) (or "undefined"),
//   S_c(i, j) = #{k in window : b_c(k) defined, seg(b_c(k)) == seg(j),
//                               j - (i-k)*v_max <= b_c(k) <= j - (i-k)*v_min} / w
//   S(i, j)   = (sum_c lambda_c * S_c(i, j)) / (sum_c lambda_c).
// Each defined b = b_c(k) thus votes for the integer interval of j (within b's segment) where
//   b <= j - d*v_min   and   j - d*v_max <= b,     d = i - k,
// both comparisons evaluated exactly as written, in IEEE double (j, d, b converted to double,
// products rounded once, then the difference rounded once). Both predicates are monotone in j
// (rounding is monotone), so the interval ends are found exactly by binary search inside the
// segment: the interval form gives bit-for-bit the same scores as the dense formula, not an
// approximation of it. The scorer keeps only the last n_q best matches per channel, and scores
// only the union of the vote intervals (a sweep over their end points): per-query cost is
// O(C * n_q * (log C*n_q + log segment_length)), independent of the number of map frames.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::match {

using map::Result;
using map::Status;

/// "No best match" in a channel for one query (the channel abstained, e.g. an empty GNSS gate).
inline constexpr int64_t kNoMatch = -1;

/// The dense predicate of algorithm.md section 3.3, in the exact floating-point form the scorer
/// uses: true iff j - d*v_max <= b <= j - d*v_min (d = i - k >= 0). Segments are not checked
/// here. Exposed so that reference implementations (tests, tuning) use the very same arithmetic.
inline bool ConeContains(int64_t j, int64_t b, int64_t d, double v_min, double v_max) {
  const double dj = static_cast<double>(j);
  const double db = static_cast<double>(b);
  const double dd = static_cast<double>(d);
  return dj - dd * v_max <= db && db <= dj - dd * v_min;
}

/// How much better the reverse cone must score than the forward one before a window counts as
/// a walk against the map's direction (AgainstDirection): votes stuck on one frame (a slow
/// walker, a camera that sees little change) score alike both ways, and a tie is no direction.
inline constexpr double kReverseMargin = 1.05;

/// Whether a window's best reverse score (ConeScorer::ReverseScoreRuns) says the walk goes
/// against the map's frame order rather than along it (best forward score): reverse_best >
/// kReverseMargin * forward_best. Scores in [0, 1].
inline bool AgainstDirection(double forward_best, double reverse_best) {
  return reverse_best > kReverseMargin * forward_best;
}

class ConeScorer;

/// A placed walker's track: what the next query may continue (TrackConfidence). The default
/// is no track.
struct Track {
  int64_t frame = kNoMatch;  ///< The previous query's winner; kNoMatch = no track.
  double confidence = 0.0;   ///< Its confidence, in [0, 1].
  /// The winner of the query whose own window gave `confidence` (the chain's source), and the
  /// scorer's queries_since_reset() when it was pushed.
  int64_t source_frame = kNoMatch;
  int64_t source_query = 0;
};

/// Frames a continued track's winner may lie behind the slowest walk from its source: the
/// winner is a whole frame, the line v_min * queries is not.
inline constexpr double kTrackProgressSlackFrames = 1.0;

/// The confidence of the latest query of `scorer` (pushed, winner `frame`, own confidence
/// `own`) when it may continue `previous`: max(own, previous.confidence) if all of
///   - own > 0 (the query passed the calibrated decision's own tests and beat some null window),
///   - at least two channels have positive weight (with one, "most of the channels" is the
///     current-support test the query already passed: no second look),
///   - the previous query had a winner, previous.frame != kNoMatch, in the segment of `frame`,
///   - 0 <= frame - previous.frame <= v_max: ahead along the map's order by at most the cone's
///     fastest walk in one query (exact in double arithmetic); a step back or a jump breaks
///     the track,
///   - the chain keeps up with the cone's slowest walk from its source: frame -
///     previous.source_frame >= v_min * (queries since the source) - kTrackProgressSlackFrames
///     (a chain that stands on one frame or creeps is no walk the cone describes: a look-alike
///     the channels keep agreeing on after the walker left would otherwise be carried on for
///     as long as it lasts),
///   - scorer.MajorityNear(frame, tolerance_frames): most of the query's own channels match
///     within the tolerance of the place;
/// else `own`. `*next` becomes the track this query passes on: its winner and returned
/// confidence, with the previous source where the previous confidence was carried and this
/// query as its own source otherwise (no track if `frame` is kNoMatch). The caller decides only
/// ungated queries this way and passes a track on only from an ungated query (a GNSS gate puts
/// every best match near the fix, so "most channels match near the place" is no visual evidence
/// there, and a gated confidence is ranked against another null). With the previous query's
/// confidence itself continued, "confidence > t" then holds iff the query is certified at t or
/// continues, through an unbroken chain of such queries, the chain's source, which was: the
/// threshold stays the one number compared (and the tuner's curves stay exact). `continued`, if
/// given, says whether the conditions held.
double TrackConfidence(const ConeScorer& scorer, const Track& previous, int64_t frame, double own,
                       int64_t tolerance_frames, Track* next, bool* continued = nullptr);

/// The least vote weight with which the latest query's vote supports a place
/// (ConeScorer::CurrentSupport). A calibrated vote weighs the share of the map's off-map
/// pseudo-queries whose ratio its own beats (uniform on [0, 1] for a place not in the map), so
/// a vote that 90% of them beat is no sign that the walker sees the place: it is where a
/// walker who just left the route has one of their chance matches. The paper's votes weigh 1.
inline constexpr double kMinSupportVoteWeight = 0.1;

/// Options of a ConeScorer.
struct ConeOptions {
  int n_q = 10;                 ///< Window length, queries, 1 .. map::kMaxWindowQueries.
  double v_min = 0.4;           ///< Minimum velocity ratio (database frames per query), >= 0.
  double v_max = 2.5;           ///< Maximum velocity ratio, finite, >= v_min.
  std::vector<double> weights;  ///< lambda_c per channel, each finite and >= 0, sum > 0.
  /// First frame of each segment, strictly increasing, starting at 0; segment s covers
  /// [segment_starts[s], segment_starts[s+1]) and the last one ends at num_frames.
  std::vector<int64_t> segment_starts = {0};
  int64_t num_frames = 0;  ///< Database frames, >= 1.

  /// OK, or an InvalidArgument naming the bad field.
  Status Validate() const;
};

/// A maximal run of consecutive database frames [first, last] of one segment with the same
/// fused score > 0. Frames outside every run have score exactly 0.
struct ScoreRun {
  int64_t first = 0;
  int64_t last = 0;
  int32_t segment = 0;
  double score = 0.0;
};

/// One database frame and its fused score.
struct ScoredFrame {
  int64_t frame = -1;
  double score = 0.0;
};

/// The decision for one query.
struct ConeDecision {
  /// argmax_j S(i, j), ties broken by the lowest j; kNoMatch if S is 0 everywhere (no votes at
  /// all: then no frame is a candidate and nothing can be reported, never frame 0).
  int64_t best_frame = kNoMatch;
  double best_score = 0.0;  ///< S(i, best_frame), in [0, 1]; 0 if best_frame == kNoMatch.
  /// Highest S(i, j) over frames j outside the winner's neighbourhood: j in another segment or
  /// more than margin_radius_frames from the winning plateau (the run of equal score that
  /// holds best_frame). 0 if there is none (or no winner).
  double runner_up_score = 0.0;
  /// The up-to-top_k frames with the highest scores > 0, ordered by (score desc, frame asc).
  std::vector<ScoredFrame> top;
};

/// Online cone scorer for C channels. Push the best matches of each query in order, then
/// Score(). Not thread-safe (it holds the walk's history); copyable and movable.
class ConeScorer {
 public:
  /// Fails with the options' validation error.
  static Result<ConeScorer> Create(ConeOptions options);

  /// Starts a new walk: the next Push is query i = 0 again.
  void Reset();

  /// Appends query i's best matches, one per channel (size == weights.size()), each kNoMatch or
  /// a frame index in [0, num_frames). `confidence` (optional, one per channel, in [0, 1])
  /// weighs each vote: S_c then counts sum of confidences instead of votes. nullptr = every
  /// vote weighs 1 (the paper's cone, bit for bit). Use multiples of 1/1024 for exact sums.
  /// Fails (state unchanged) on a wrong size, index or confidence.
  Status Push(const std::vector<int64_t>& best, const std::vector<double>* confidence = nullptr);

  /// Queries pushed since the last Reset (the current query is number count-1).
  int64_t queries_since_reset() const { return count_; }
  /// Current window length w = min(n_q, i+1); 0 before the first Push.
  int64_t window_length() const;

  /// The score function S(i, .) of the latest query as maximal runs of equal positive score,
  /// in increasing frame order. Empty before the first Push.
  std::vector<ScoreRun> ScoreRuns() const;
  /// The same for a walk going along the segments against their frame order (a walker on the
  /// way back): S_rev(i, j) counts the votes with j + d*v_min <= b <= j + d*v_max, i.e. the
  /// cone mirrored within each vote's segment (frame f -> first + last - f).
  std::vector<ScoreRun> ReverseScoreRuns() const;
  /// The highest reverse score (ReverseScoreRuns) near `frame`: in its segment, within
  /// 2 (w - 1) v_max frames of it (as far as a walk against the frame order can put the
  /// forward winner from the walker's place), and among `gate` (sorted; nullptr = every
  /// frame). 0 for kNoMatch. Another segment is left out: a map surveyed both ways holds the
  /// way back as a segment of its own, where a walker going out lines up in reverse.
  double ReverseBestNear(int64_t frame, const std::vector<int64_t>* gate) const;

  /// The decision for the latest query (see ConeDecision). top_k >= 0;
  /// margin_radius_frames >= 0.
  ConeDecision Decide(int top_k, int64_t margin_radius_frames) const;
  /// The same, from runs already computed by ScoreRuns() (or restricted by RestrictRuns).
  static ConeDecision DecideFromRuns(const std::vector<ScoreRun>& runs, int top_k,
                                     int64_t margin_radius_frames);
  /// The score function of `runs` restricted to `frames` (sorted ascending, unique): the
  /// frames of `frames` that lie in a run, as maximal runs of consecutive frames of equal score
  /// and segment. With a GNSS gate's candidates this keeps the decision inside the gate: the
  /// cone window may still hold votes from earlier queries elsewhere on the route, but a place
  /// the query's own fix rules out is never the answer.
  static std::vector<ScoreRun> RestrictRuns(const std::vector<ScoreRun>& runs,
                                            const std::vector<int64_t>& frames);

  /// S_c(i, frame) of every channel for the latest query (the per-channel cone sums of vote
  /// weights / w, parallel to the weights), with the same arithmetic as ScoreRuns. All 0 before
  /// the first Push, for kNoMatch or a frame outside [0, num_frames).
  std::vector<double> ChannelSupport(int64_t frame) const;

  /// The consensus score of `frame` for the latest query: the fused score with every channel's
  /// support capped at the support that completes a strict majority of the m channels of
  /// positive weight, the (floor(m/2)+1)-th highest,
  ///   S'(i, j) = sum_c lambda_c * min(S_c(i, j), S_(floor(m/2)+1)(i, j)) / sum_c lambda_c,
  /// so that a minority of channels cannot make a place convincing (a look-alike scene that
  /// one or two descriptors keep matching while the others disagree). For m = 2 and 3 the cap
  /// is the second-highest support; with m = 1, S' = S. In [0, S(i, j)]; 0 where ChannelSupport
  /// is 0.
  double ConsensusScore(int64_t frame) const;

  /// Whether the latest query itself sees `frame`: true iff some channel of positive weight
  /// has a vote from the latest query weighing at least kMinSupportVoteWeight in frame's
  /// segment within `tolerance_frames` of it (|b_c(i) - frame| <= tolerance). The cone's winner can
  /// be carried by older votes alone, extrapolated along the walk: after the walker left the route
  /// in the middle of a segment, turned back, was carried elsewhere, or walks faster than v_max,
  /// the window's earlier queries still line up ahead of them while nothing the walker sees now
  /// points there. A vote b elsewhere counts as well if `shows_place(b, lo, hi)` is true:
  /// whether b shows one of the places of frames [lo, hi] = frame - tolerance .. frame +
  /// tolerance clamped to frame's segment (a frame of another survey, or of another pass of
  /// the same walk: SamePlaceFrames, calibration.h), so that a query matched in one survey
  /// supports the same place where the window's line runs in another. Empty = no such test.
  /// False before the first Push and for a frame outside [0, num_frames); tolerance >= 0.
  bool CurrentSupport(
      int64_t frame, int64_t tolerance_frames,
      const std::function<bool(int64_t vote, int64_t lo, int64_t hi)>& shows_place = {}) const;

  /// The greatest vote weight among the latest query's votes that CurrentSupport would count
  /// for `frame` at any least weight (channels of positive weight, votes of positive weight in
  /// frame's segment within `tolerance_frames`, or showing one of those places); 0 when there
  /// is none. CurrentSupport is SupportWeight(...) >= kMinSupportVoteWeight.
  double SupportWeight(
      int64_t frame, int64_t tolerance_frames,
      const std::function<bool(int64_t vote, int64_t lo, int64_t hi)>& shows_place = {}) const;

  /// Whether the latest query's own best matches place it at `frame`: true iff a strict
  /// majority (floor(m/2) + 1) of the m channels of positive weight have the latest query's
  /// best match in frame's segment within `tolerance_frames` of it, whatever their vote
  /// weights (the paper's hard votes). False before the first Push, for a frame outside
  /// [0, num_frames) and when no channel has positive weight; tolerance >= 0.
  bool MajorityNear(int64_t frame, int64_t tolerance_frames) const;

  /// The place the calibrated decision reports for the window's winner `frame`: frame - 1 when
  /// the latest query's own best matches of the channels of positive weight put a strict
  /// majority within `tolerance_frames` of `frame` in its segment (MajorityNear), the median of
  /// those matches (of an even number, the mean of the middle two) lies at least one frame
  /// behind `frame` (so frame - 1 lies in frame's segment), and frame - 1 lies in `gate`
  /// (sorted ascending; nullptr = every frame); else `frame` (also for kNoMatch and a frame
  /// outside [0, num_frames)). Why: a vote from d queries back counts for d v_min .. d v_max
  /// frames ahead of its match, so along a walk of one frame per query the frame one ahead of
  /// the place collects every vote the place does but the latest query's own; one vote of the
  /// latest query a frame ahead, or older votes a little fast, put the winner ahead of the
  /// walker, and the cone's winner leans ahead of the channels' own matches on every measured
  /// survey (docs/decision.md, step 16). The step is one frame, backwards only, and only toward
  /// where most of the query's own channels place it; the window's winner itself (confidence,
  /// support, track) is unchanged.
  int64_t ReportedPlace(int64_t frame, int64_t tolerance_frames,
                        const std::vector<int64_t>* gate) const;

  const ConeOptions& options() const { return options_; }
  /// The segment of a frame in [0, num_frames) (options().segment_starts).
  int32_t SegmentOf(int64_t frame) const;

 private:
  explicit ConeScorer(ConeOptions options);
  std::vector<ScoreRun> DirectionRuns(bool reverse) const;

  ConeOptions options_;
  double weight_sum_ = 0.0;
  int64_t count_ = 0;  // Queries since Reset.
  // history_[c][slot]: best match of query q in slot q % n_q.
  std::vector<std::vector<int64_t>> history_;
  std::vector<std::vector<double>> confidence_;  // Vote weight of each history_ entry.
};

/// Queries in a row that enter the window with a winner none of their own votes supports
/// (ConeScorer::CurrentSupport false) after which the walker counts as lost (SinceLost). One
/// such query is common on the route (a frame where no channel matches well); two in a row
/// are where a walker who left it is, while the window's older votes still line up ahead.
inline constexpr int64_t kLostAfterUnsupported = 2;

/// The calibrated decision's view of a walker who was lost: after kLostAfterUnsupported
/// unsupported queries in a row, the window's votes from before say where the walker was, not
/// where they are, and a window of n_q that is part on the map, part off it is a transition
/// the map's null (windows wholly off it) does not price. So until the window holds only
/// queries that came after the loss (n_q of them), a second window of those queries alone is
/// kept, and a query's own window confidence (before any track it continues, TrackConfidence)
/// is at most the rank of that window's consensus score at the query's winner
/// (ConeScorer::ConsensusScore) among the null windows of its length: the walker must be found
/// again from what they saw since. Fed the same votes as the window, in order: Push after the
/// window's Push of each query that enters it, Record after the query's decision. Not
/// thread-safe; copyable (a member of a matcher or of a scoring loop, one per walk).
class SinceLost {
 public:
  /// For walks scored by `window`: the second window takes its options (n_q, velocities,
  /// weights, segments), not its history. Allocates once, here.
  explicit SinceLost(const ConeScorer& window);

  /// Starts a new walk: not lost, no unsupported query counted.
  void Reset();

  /// A query entered the window with these votes (the arguments of the window's Push, after
  /// it succeeded): counted into the second window if the walker is lost; the n_q-th such
  /// query ends the loss (the window then holds no older vote). Checks the votes only while
  /// lost, and then fails only where the window's Push of the same arguments fails (the same
  /// options check them): after the window's succeeded it does not. Nothing changes on
  /// failure.
  Status Push(const std::vector<int64_t>& best, const std::vector<double>* vote_weight);

  /// A query that entered the window with a winner was decided, its winner `supported` by its
  /// own votes or not (ConeScorer::CurrentSupport): the kLostAfterUnsupported-th unsupported
  /// one in a row makes the walker lost, or lost again (returns true: the caller ends the
  /// walker's track, TrackConfidence, as the query belongs to no placed walk). Allocates
  /// nothing.
  bool Record(bool supported);

  /// Queries since the loss that entered the window while it still holds older ones, 1 ..
  /// n_q - 1; 0 when the walker is not lost (or was lost at the latest query).
  int64_t queries() const { return lost_ ? queries_ : 0; }
  /// The window of the queries since the loss (meaningful when queries() > 0).
  const ConeScorer& window() const { return since_; }

 private:
  bool lost_ = false;
  int64_t unsupported_ = 0;  // Unsupported queries in a row.
  int64_t queries_ = 0;      // Queries since the loss.
  ConeScorer since_;
};

}  // namespace mpr::match
