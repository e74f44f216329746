// mapmatch: runs query frames against a route map with the online matcher (libmatch matcher.h)
// and evaluates the results against ground truth (evaluation.h), draws the query-by-database
// picture and the precision-recall curve (plots.h). With --stdin, answers manifest rows as they
// arrive (query_stream.h).
#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <sstream>
#include <string>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/sign/map_signature.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/eval/evaluation.h"
#include "mpr/match/eval/plots.h"
#include "mpr/match/eval/query_stream.h"
#include "mpr/match/live/live_input.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"
#include "mpr/match/tune/params_file.h"
#include "tool_common.h"

namespace {

using mpr::map::Status;

struct Args {
  std::string map_path, query, ground_truth, output, plot, pr_curve, weights, channels;
  std::string params;  // Parameter file (maptune --params-out); explicit options win.
  int tolerance = 5;
  bool json = false, stdin_mode = false, quiet = false, no_gnss = false, no_verify = false;
  bool null_summary = false;
  // The matcher options the command line sets as they are (--n-q, --v-min, ..., --top-k);
  // Run adds the ones parsed from text (weights, decision, search) and the parameter file.
  mpr::match::MatcherOptions matcher;
  std::string decision = "calibrated";
  std::string search = "auto";  // Ungated search of dense channels: auto, exact, ann.
  std::string stdin_base = ".";
  std::vector<std::string> trusted_keys;  // PEM public keys; non-empty = signed maps only
  // Live input (live_input.h): a video file or camera, fixes from NMEA or gpsd.
  std::string video, gnss_nmea, gpsd;
  int camera = -1;
  double every_s = 0, max_fix_age_s = 2.0;
  double stall_timeout_s = mpr::match::FrameSourceOptions().stall_timeout_s;
  bool realtime = false;
  std::vector<std::string> trust_network;  // --trust-network FILE|SHA256, repeatable.
};

// Warns when a calibrated threshold was chosen under another revision of the calibrated
// decision than this matcher's (kCalibratedDecisionRevision): the decision may report other
// queries, or tell other places, at the same threshold. `what` begins the message ("X was tuned
// under "); `revision` is the recorded one; `unrecorded` says what no record means (parameter files
// have recorded it since revision 12, thresholds stored in maps since late in revision 13).
void WarnOfRevision(const std::string& what, std::optional<int32_t> revision,
                    const std::string& unrecorded) {
  const int current = mpr::match::kCalibratedDecisionRevision;
  if (revision && *revision == current) return;
  std::string under = unrecorded;
  if (revision && *revision > current) {
    under = "a later calibrated decision (revision " + std::to_string(*revision) +
            ") than this matcher's";
  } else if (revision) {
    under = "an earlier calibrated decision (revision " + std::to_string(*revision) + ")";
  }
  mpr::tools::Warn(what + under + "; this one is revision " + std::to_string(current) +
                   ", which may report other queries at the same threshold (docs/decision.md, "
                   "the steps after the threshold's revision): tune again with maptune, or "
                   "give --confidence-threshold");
}

// A matcher option error names the field ("confidence_threshold = 1.5 must be ..."); say which
// command-line option sets it, too.
std::string WithOptionName(const std::string& message) {
  static const char* const kFields[] = {"confidence_threshold",
                                        "threshold",
                                        "n_q",
                                        "v_min",
                                        "v_max",
                                        "gnss_radius_m",
                                        "top_k",
                                        "ann_ef_search",
                                        "ann_min_frames",
                                        "gnss_accuracy_sigma"};
  for (const char* f : kFields) {
    const std::string field = f;
    if (message.compare(0, field.size() + 1, field + " ") != 0) continue;
    std::string flag = "--" + field;
    std::replace(flag.begin(), flag.end(), '_', '-');
    return message + " (option " + flag + ")";
  }
  return message;
}

// Writes `line` (ending in '\n') in one write, flushed, so that a reader of the pipe or file
// never sees half a line from a split write. "" if it went through, else "<name>: write
// failed[: reason]": a full disk or a reader gone (SIGPIPE ignored, as under systemd) stops a
// stream at once, not after the camera has run for hours.
std::string WriteLine(std::ostream& out, const std::string& name, const std::string& line) {
  errno = 0;
  out.write(line.data(), static_cast<std::streamsize>(line.size()));
  out.flush();
  if (out) return "";
  return name + ": write failed" + (errno != 0 ? std::string(": ") + std::strerror(errno) : "");
}

// A live stream has no end of its own (a camera): SIGINT (Ctrl-C), SIGTERM (systemd stop) and
// SIGHUP stop it between two frames, so the last line is whole and the summary is printed; a
// second signal ends the process at once (the handler resets itself).
std::atomic<bool> g_live_stop{false};
volatile std::sig_atomic_t g_live_stop_signal = 0;
static_assert(std::atomic<bool>::is_always_lock_free, "set from a signal handler");

constexpr int kLiveStopSignals[] = {SIGINT, SIGTERM, SIGHUP};
constexpr int kNumLiveStopSignals = static_cast<int>(std::size(kLiveStopSignals));
// What each stop signal did before the stop handler took it over (the cleanup handlers that
// remove temporary outputs, or the default action), and whether it was taken over.
struct sigaction g_live_previous[kNumLiveStopSignals];
bool g_live_handled[kNumLiveStopSignals] = {};

extern "C" void LiveStopHandler(int sig) {
  if (g_live_stop_signal == 0) g_live_stop_signal = sig;  // The first one is the reason.
  g_live_stop.store(true);
  // A second signal does what it did before at once: the cleanup handlers remove the
  // temporary --output and end the process (sigaction is async-signal-safe).
  for (int i = 0; i < kNumLiveStopSignals; ++i) {
    if (g_live_handled[i]) sigaction(kLiveStopSignals[i], &g_live_previous[i], nullptr);
  }
}

// `restart`: blocked system calls go on after the signal (a frame source polls the flag);
// without it a blocking read returns (EINTR), as the --stdin loop needs to see the stop.
// A signal the process was started ignoring (nohup's SIGHUP, SIGINT of a background job) stays
// ignored: its caller meant the run to survive it.
void InstallLiveStopHandlers(bool restart = true) {
  struct sigaction sa {};
  sa.sa_handler = LiveStopHandler;
  sigemptyset(&sa.sa_mask);
  for (int s : kLiveStopSignals) sigaddset(&sa.sa_mask, s);
  sa.sa_flags = restart ? SA_RESTART : 0;
  for (int i = 0; i < kNumLiveStopSignals; ++i) {
    struct sigaction old {};
    if (sigaction(kLiveStopSignals[i], nullptr, &old) != 0 || old.sa_handler == SIG_IGN) continue;
    g_live_previous[i] = old;
    g_live_handled[i] = true;
    sigaction(kLiveStopSignals[i], &sa, nullptr);
  }
}

const char* LiveStopSignalName(int sig) {
  return sig == SIGINT    ? "SIGINT"
         : sig == SIGTERM ? "SIGTERM"
         : sig == SIGHUP  ? "SIGHUP"
                          : "a signal";
}

// --video / --camera: one JSON line per processed frame on stdout (and --output), flushed.
int RunLive(mpr::match::Matcher& matcher, const Args& a) {
  mpr::match::FrameSourceOptions fo;
  fo.video_path = a.video;
  fo.camera_index = a.camera;
  fo.every_s = a.every_s;
  fo.realtime = a.realtime;
  fo.stall_timeout_s = a.stall_timeout_s;
  if (!a.video.empty() && !a.realtime && (!a.gnss_nmea.empty() || !a.gpsd.empty())) {
    // Fixes arrive in real time, a recorded video is read as fast as it decodes: every frame
    // would be gated by the fixes of the first second. A recorded walk is matched by time
    // through its manifest (mapimport --video --gnss-log, then --query).
    return mpr::tools::Fail(
        std::string(a.gpsd.empty() ? "--gnss-nmea" : "--gpsd") +
        " with --video needs --realtime (fixes arrive in real time); to match a recorded "
        "video with its recorded log by time, import them (mapimport --video FILE --gnss-log "
        "LOG) and match the manifest with --query");
  }
  auto frames = mpr::match::FrameSource::Open(fo);
  if (!frames.ok()) return mpr::tools::Fail(frames.status());
  std::unique_ptr<mpr::match::FixSource> fixes;
  if (!a.gnss_nmea.empty() || !a.gpsd.empty()) {
    auto f = a.gpsd.empty() ? mpr::match::OpenNmeaFixSource(a.gnss_nmea)
                            : mpr::match::OpenGpsdFixSource(a.gpsd);
    if (!f.ok()) return mpr::tools::Fail(f.status());
    fixes = std::move(f).value();
  }
  // --output streams (a device, a pipe or a file a reader follows): it is opened, replacing
  // what it held, with the first frame's line, so a run refused before its first frame (a
  // map channel the camera cannot feed) leaves an earlier file as it was.
  std::ofstream out;
  auto open_output = [&]() -> std::string {
    if (a.output.empty() || out.is_open()) return "";
    out.open(a.output);
    return out ? "" : a.output + ": cannot be written";
  };
  mpr::match::LiveMatchOptions lo;
  lo.max_fix_age_s = a.max_fix_age_s;
  lo.stop = &g_live_stop;
  InstallLiveStopHandlers();
  int64_t processed = 0, errors = 0;
  std::string write_error;  // the first failed write: the stream stops there
  mpr::map::Status s = mpr::match::RunLiveMatching(
      matcher, **frames, fixes.get(), lo,
      [&](const mpr::match::LiveResult& r) {
        ++processed;
        if (r.result.status == mpr::match::MatchStatus::kError) {
          ++errors;
          mpr::tools::Warn(r.result.error.message());
        }
        const std::string line = mpr::map::JsonText(mpr::match::LiveResultToJson(r)) + "\n";
        // --output first: a reader gone from standard output does not cost the file the line.
        write_error = open_output();
        if (write_error.empty() && out.is_open()) write_error = WriteLine(out, a.output, line);
        if (write_error.empty()) write_error = WriteLine(std::cout, "standard output", line);
        return write_error.empty();
      },
      [](const std::string& notice) { mpr::tools::Warn(notice); });
  if (s.ok() && write_error.empty()) write_error = open_output();  // a stream without frames
  if (out.is_open()) {
    out.close();
    if (!out && write_error.empty()) {
      s = mpr::map::Status::IoError(a.output + ": write failed on closing, after " +
                                    std::to_string(processed) + " lines");
    }
  }
  if (!write_error.empty()) {
    std::cout.clear();  // reported here, not again by the tool's exit check
    s = mpr::map::Status::IoError(write_error + " after " + std::to_string(processed - 1) +
                                  " complete lines; the stream was stopped");
  }
  const int stop_signal = g_live_stop_signal;
  if (!a.quiet) {
    std::fprintf(stderr,
                 "%s: %lld frames processed, %lld dropped (newest-frame policy), %lld skipped "
                 "(--every-s)%s%s\n",
                 (*frames)->name().c_str(), static_cast<long long>(processed),
                 static_cast<long long>((*frames)->dropped()),
                 static_cast<long long>((*frames)->skipped()),
                 stop_signal != 0 ? "; stopped by " : "",
                 stop_signal != 0 ? LiveStopSignalName(stop_signal) : "");
  }
  if (!s.ok()) return mpr::tools::Fail(s);
  if (errors > 0) return mpr::tools::Fail(std::to_string(errors) + " frames failed");
  return mpr::tools::kExitOk;
}

// "gist/color=1.5,ldb/ir=0.8" -> map. Error text for CLI11's validator ("" = ok).
std::string ParseWeights(const std::string& text, std::map<std::string, double>* out) {
  for (const std::string& item : mpr::tools::SplitList(text)) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size()) {
      return "expected CHANNEL=WEIGHT, got '" + item + "'";
    }
    const std::string name = item.substr(0, eq), value = item.substr(eq + 1);
    char* end = nullptr;
    const double w = std::strtod(value.c_str(), &end);
    if (end != value.c_str() + value.size())
      return "'" + value + "' is not a number in '" + item + "'";
    if (out) (*out)[name] = w;
  }
  return "";
}

std::string Fmt(double v, int decimals = 4) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Per-query results named *.csv are CSV, anything else JSON lines.
bool IsCsvPath(const std::string& path) {
  return path.size() >= 4 && path.compare(path.size() - 4, 4, ".csv") == 0;
}

// With ground truth each row also says whether the query is in the map, its outcome at the
// threshold (OffRouteOutcomeName) and, for a report on an in-map query, how many frames it lies
// from the nearest accepted one.
int WriteResults(const std::string& path, const std::vector<mpr::match::MatchResult>& results,
                 const mpr::map::GroundTruth* gt = nullptr,
                 const mpr::match::Evaluation* eval = nullptr) {
  const bool csv = IsCsvPath(path);
  const bool truth = gt != nullptr && eval != nullptr;
  std::string text;
  if (csv) {
    text = mpr::match::MatchResultCsvHeader() + (truth ? ",gt_in_map,outcome,error_frames" : "");
    text += "\n";
  }
  for (size_t q = 0; q < results.size(); ++q) {
    const mpr::match::MatchResult& r = results[q];
    std::string outcome;
    bool in_map = false;
    std::optional<int64_t> error_frames;
    if (truth) {
      in_map = gt->InMap(q);
      outcome = mpr::match::OffRouteOutcomeName(in_map, eval->classes[q]);
      if (in_map && r.matched() && r.best_frame >= 0) error_frames = gt->Distance(q, r.best_frame);
    }
    if (csv) {
      text += mpr::match::MatchResultToCsvRow(r);
      if (truth) {
        text += std::string(in_map ? ",1," : ",0,") + outcome + "," +
                (error_frames ? std::to_string(*error_frames) : "");
      }
    } else {
      nlohmann::json j = mpr::match::MatchResultToJson(r);
      if (truth) {
        j["gt_in_map"] = in_map;
        j["outcome"] = outcome;
        j["error_frames"] = error_frames ? nlohmann::json(*error_frames) : nlohmann::json(nullptr);
      }
      text += mpr::map::JsonText(j);
    }
    text += "\n";
  }
  Status s = mpr::map::WriteFileAtomically(path, text);
  return s.ok() ? mpr::tools::kExitOk : mpr::tools::Fail(s);
}

// `threshold_option`: the option the evaluated decision thresholds (--confidence-threshold or
// --threshold), so the hindsight threshold says its scale.
void PrintEvaluation(const mpr::match::Evaluation& e, const char* threshold_option) {
  std::printf("queries          %lld (in map: %lld), tolerance +-%d frames\n",
              static_cast<long long>(e.num_queries), static_cast<long long>(e.num_in_map),
              e.tolerance);
  std::printf("off-route safety (queries not in the map: %lld)\n",
              static_cast<long long>(e.num_not_in_map));
  std::printf("  false alarms   %lld (rate %s)\n", static_cast<long long>(e.false_alarms),
              Fmt(e.false_alarm_rate).c_str());
  std::printf("  in-map precision %s, in-map recall %s\n", Fmt(e.inmap_precision).c_str(),
              Fmt(e.inmap_recall).c_str());
  std::printf(
      "  with hindsight (this walk's best threshold, FA <= %s, in-map precision >= %s):"
      " in-map recall %s at %s %s\n",
      Fmt(e.goal_max_false_alarm_rate).c_str(), Fmt(e.goal_min_inmap_precision).c_str(),
      Fmt(e.hindsight_inmap_recall).c_str(), threshold_option,
      Fmt(e.hindsight_threshold, 6).c_str());
  // Per transition of the ground truth, in walk order ("+": the walk ended first).
  auto delays = [](const std::vector<mpr::match::TransitionDelay>& v) {
    std::string s;
    for (const mpr::match::TransitionDelay& d : v) {
      s += (s.empty() ? "" : ", ") + std::to_string(d.frames) + (d.censored ? "+" : "");
    }
    return s.empty() ? std::string("none in this walk") : s;
  };
  std::printf("  frames from leaving the map until \"not in map\": %s\n",
              delays(e.frames_to_not_in_map).c_str());
  std::printf("  frames from rejoining the map until a correct report: %s\n",
              delays(e.frames_to_relocalise).c_str());
  std::printf("literature (a wrong in-map report is an FP and a miss)\n");
  std::printf("  precision %s, recall %s, f1 %s, AP %s, recall@100%%P %s\n",
              Fmt(e.lit_precision).c_str(), Fmt(e.lit_recall).c_str(), Fmt(e.lit_f1).c_str(),
              Fmt(e.lit_average_precision).c_str(), Fmt(e.lit_recall_at_100p).c_str());
  std::printf("paper (a wrong in-map report is an FP only)\n");
  std::printf("  precision      %s\n", Fmt(e.precision).c_str());
  std::printf("  recall         %s\n", Fmt(e.recall).c_str());
  std::printf("  f1             %s\n", Fmt(e.f1).c_str());
  std::printf("  tp / fp / fn / tn  %lld / %lld / %lld / %lld\n", static_cast<long long>(e.tp),
              static_cast<long long>(e.fp), static_cast<long long>(e.fn),
              static_cast<long long>(e.tn));
  std::printf("  auc (PR)       %s\n", Fmt(e.auc_pr).c_str());
  std::printf("  recall@100%%P   %s\n", Fmt(e.recall_at_100p).c_str());
  std::printf("retrieval (top frames, whatever the threshold), localisation (reports)\n");
  for (const auto& [k, recall] : e.recall_at_k) {
    std::printf("  recall@%-7d %s\n", k, Fmt(recall).c_str());
  }
  std::printf("  mean error     %s frames (over %lld reported in-map queries)\n",
              Fmt(e.mean_error, 2).c_str(), static_cast<long long>(e.num_error_samples));
}

int RunStdin(mpr::match::Matcher& matcher, const Args& a) {
  std::string line;
  int64_t line_no = 0, answered = 0;
  std::optional<mpr::match::ManifestRowParser> parser;
  // --output: each answered row is appended under a temporary name as it is answered (a stream
  // that runs for hours keeps no rows in memory) and the file is put in place when the stream
  // ends, is stopped, or its standard output fails; a run that fails before (a bad header, a
  // row naming the --output as an image) leaves an earlier file as it was.
  std::optional<mpr::map::AtomicOutput> out_file;
  std::ofstream out;
  const bool out_csv = !a.output.empty() && IsCsvPath(a.output);
  if (!a.output.empty()) {
    out_file.emplace(a.output);
    out.open(out_file->temp_path(), std::ios::binary | std::ios::trunc);
    if (!out) return mpr::tools::Fail(a.output + ": cannot be written");
    if (out_csv) {
      const std::string e = WriteLine(out, a.output, mpr::match::MatchResultCsvHeader() + "\n");
      if (!e.empty()) return mpr::tools::Fail(e);
    }
  }
  auto finish_output = [&]() -> int {
    if (!out_file) return mpr::tools::kExitOk;
    out.close();
    if (!out) return mpr::tools::Fail(a.output + ": write failed on closing");
    const Status c = out_file->Commit();
    return c.ok() ? mpr::tools::kExitOk : mpr::tools::Fail(c);
  };
  int64_t failed = 0;
  std::string first_error;
  const auto needed = mpr::match::NeededModalities(matcher);
  // A stream that does not end (a pipe from a camera script) is stopped by SIGINT / SIGTERM /
  // SIGHUP between two rows: the rows answered so far are written to --output as a finished
  // stream's would be (a second signal ends the process at once).
  InstallLiveStopHandlers(false);
  while (!g_live_stop.load() && std::getline(std::cin, line)) {
    ++line_no;
    if (!parser) {
      const size_t t = line.find_first_not_of(" \t\r");
      if (t == std::string::npos || line[t] == '#') continue;
      auto p = mpr::match::ManifestRowParser::Create(line, line_no, a.stdin_base);
      if (!p.ok()) return mpr::tools::Fail(p.status());
      parser.emplace(std::move(p).value());
      continue;
    }
    auto row = parser->ParseRow(line, line_no);
    mpr::match::MatchResult r;
    if (!row.ok()) {
      r.status = mpr::match::MatchStatus::kError;
      r.error = row.status();
    } else if (!row->has_value()) {
      continue;
    } else {
      // A row's images are inputs too: --output is written when the stream ends and must not
      // replace one of them.
      if (!a.output.empty()) {
        const Status s = mpr::tools::CheckOutputs(
            {{"--output", a.output}},
            {(*row)->color_path, (*row)->depth_path, (*row)->infrared_path});
        if (!s.ok()) {
          return mpr::tools::Fail(
              s.WithContext("stdin line " + std::to_string(line_no) + " (nothing was written)"));
        }
      }
      auto q = mpr::match::LoadQueryFrame(**row, needed);
      if (q.ok()) {
        r = matcher.Push(*q);
      } else {
        r.status = mpr::match::MatchStatus::kError;
        r.error = q.status();
        r.query_id = (*row)->id;
      }
    }
    if (r.status == mpr::match::MatchStatus::kError) {
      mpr::tools::Warn(r.error.message());
      if (failed++ == 0) first_error = r.error.message();
    }
    const std::string json_line = mpr::map::JsonText(mpr::match::MatchResultToJson(r)) + "\n";
    const std::string failed_write = WriteLine(std::cout, "standard output", json_line);
    ++answered;
    if (out_file) {
      const std::string out_error =
          WriteLine(out, a.output, out_csv ? mpr::match::MatchResultToCsvRow(r) + "\n" : json_line);
      if (!out_error.empty()) {
        return mpr::tools::Fail(out_error + " at stdin line " + std::to_string(line_no) +
                                "; the stream was stopped (nothing was written)");
      }
    }
    if (!failed_write.empty()) {
      std::cout.clear();  // reported here, not again by the tool's exit check
      // The rows answered, this one too, still go to --output.
      const int rc = finish_output();
      return mpr::tools::Fail(
          failed_write + " at stdin line " + std::to_string(line_no) + "; the stream was stopped" +
          (a.output.empty() || rc != mpr::tools::kExitOk ? ""
                                                         : "; --output holds the rows answered"));
    }
  }
  if (const int sig = g_live_stop_signal; sig != 0) {
    std::cin.clear();
    std::fprintf(stderr, "mapmatch: stdin stream stopped by %s after %lld rows answered\n",
                 LiveStopSignalName(sig), static_cast<long long>(answered));
  }
  if (!parser) return mpr::tools::Fail("stdin: no manifest header line was read");
  if (const int rc = finish_output(); rc != mpr::tools::kExitOk) return rc;
  // As for a query list and a video: rows that failed make the run fail, after every row was
  // answered (each error row is on standard output where it came).
  if (failed > 0) {
    return mpr::tools::Fail(std::to_string(failed) + " stdin rows failed; first: " + first_error);
  }
  return mpr::tools::kExitOk;
}

// The null an ungated query is ranked against, per window length w: its size n, quantiles
// (the value below which the fraction p of the windows lie, sorted[floor(p (n - 1))]) and the
// bar: a window's own consensus score passes the threshold iff it exceeds the bar
// (PassingBar; window_confidence), none when no score can pass. A query that continues a
// track may be reported below it (continues_track).
int PrintNullSummary(const mpr::match::Matcher& matcher, bool json) {
  const mpr::match::MatcherOptions& o = matcher.options();
  if (o.decision != mpr::match::DecisionRule::kCalibrated) {
    return mpr::tools::Fail(mpr::map::Status::InvalidArgument(
        "--null-summary: the paper's decision has no null sample (use --decision calibrated)"));
  }
  const double t = *o.confidence_threshold;
  auto at = [](const std::vector<double>& v, double p) {
    return v[static_cast<size_t>(std::floor(p * static_cast<double>(v.size() - 1)))];
  };
  nlohmann::json rows = nlohmann::json::array();
  if (!json) {
    std::printf("null of the ungated consensus score (threshold %.3f)\n", t);
    std::printf("%3s %7s %8s %8s %8s %8s %8s\n", "w", "windows", "median", "q90", "q97", "max",
                "bar");
  }
  for (int64_t w = 1; w <= *o.n_q; ++w) {
    const std::vector<double>& v = matcher.ungated_null_scores(w);
    nlohmann::json row = {{"window", w}, {"windows", v.size()}};
    for (const auto& [name, p] : {std::pair{"median", 0.5}, {"q90", 0.9}, {"q97", 0.97}}) {
      row[name] = v.empty() ? nlohmann::json(nullptr) : nlohmann::json(at(v, p));
    }
    row["max"] = v.empty() ? nlohmann::json(nullptr) : nlohmann::json(v.back());
    const std::optional<double> bar = mpr::match::PassingBar(v, t);
    row["bar"] = bar ? nlohmann::json(*bar) : nlohmann::json(nullptr);
    if (!json) {
      auto f = [&](const char* name) {
        return row[name].is_null() ? std::string("       -")
                                   : mpr::map::FixedNum(row[name].get<double>(), 4);
      };
      std::printf("%3lld %7zu %8s %8s %8s %8s %8s\n", static_cast<long long>(w), v.size(),
                  f("median").c_str(), f("q90").c_str(), f("q97").c_str(), f("max").c_str(),
                  f("bar").c_str());
    }
    rows.push_back(std::move(row));
  }
  if (json) {
    nlohmann::json j = {{"map", matcher.view().source()},
                        {"confidence_threshold", t},
                        {"n_q", *o.n_q},
                        {"ungated", rows}};
    std::printf("%s\n", mpr::map::JsonText(j).c_str());
  }
  return 0;
}

int Run(const Args& a) {
  using namespace mpr::match;
  // Outputs first: a bad folder fails now, not after the whole walk, and no output may
  // replace an input.
  // Live results stream into --output line by line (a pipe is fine there); batch ones are
  // written atomically.
  const bool live = !a.video.empty() || a.camera >= 0;
  const std::vector<mpr::tools::OutputFile> outputs = {
      {"--output", a.output, false, live}, {"--plot", a.plot}, {"--pr-curve", a.pr_curve}};
  {
    std::vector<std::string> inputs = {a.map_path,
                                       a.map_path + ".sig",
                                       a.query,
                                       a.ground_truth,
                                       a.params,
                                       a.video,
                                       a.gnss_nmea == "-" ? "" : a.gnss_nmea};
    inputs.insert(inputs.end(), a.trusted_keys.begin(), a.trusted_keys.end());
    inputs.insert(inputs.end(), a.trust_network.begin(), a.trust_network.end());
    if (Status s = mpr::tools::CheckOutputs(outputs, inputs); !s.ok()) return mpr::tools::Fail(s);
  }
  // Live results stream as JSON lines (the batch CSV form is not written there).
  if (live && IsCsvPath(a.output)) {
    return mpr::tools::Fail("--output " + a.output +
                            ": live results are JSON lines; name the file *.jsonl");
  }
  for (const auto& [option, path] :
       {std::pair<const char*, const std::string&>{"--plot", a.plot}, {"--pr-curve", a.pr_curve}}) {
    std::string ext = std::filesystem::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (!path.empty() && ext != ".png") {
      return mpr::tools::Fail(std::string(option) + " " + path +
                              ": pictures are written as PNG; name the file *.png");
    }
  }
  std::map<std::string, double> weights;
  ParseWeights(a.weights, &weights);
  MapViewOptions vo;
  vo.channels = mpr::tools::SplitList(a.channels);
  vo.verify_checksums = !a.no_verify;
  if (!a.trusted_keys.empty()) {
    auto keys = mpr::map::ReadTrustedKeys(a.trusted_keys);
    if (!keys.ok()) return mpr::tools::Fail(keys.status().WithContext("--trusted-keys"));
    vo.trusted_keys = std::move(keys).value();
  }
  auto view = MapView::Open(a.map_path, vo);
  if (!view.ok()) return mpr::tools::Fail(view.status());
  MatcherOptions mo = a.matcher;
  mo.weights = weights;
  {
    auto rule = mpr::match::ParseDecisionRule(a.decision);
    if (!rule.ok()) return mpr::tools::Fail(rule.status());
    mo.decision = *rule;
  }
  // Each decision thresholds its own score; the other's threshold would be silently unused.
  if (mo.decision == DecisionRule::kCalibrated && a.matcher.threshold) {
    mpr::tools::Warn(
        "--threshold is the paper decision's; the calibrated decision (the default) "
        "reports by --confidence-threshold");
  }
  if (mo.decision == DecisionRule::kPaper && a.matcher.confidence_threshold) {
    mpr::tools::Warn(
        "--confidence-threshold is the calibrated decision's; --decision paper "
        "reports by --threshold");
  }
  {
    auto search = mpr::match::ParseSearchMode(a.search);
    if (!search.ok()) return mpr::tools::Fail(search.status().WithContext("--search"));
    mo.search = *search;
  }
  mo.gnss_gating = !a.no_gnss;
  if (!a.ground_truth.empty()) mo.top_k = std::max(mo.top_k, 10);  // For recall@10.
  if (!a.params.empty()) {
    auto file = ReadMatcherParamsFile(a.params);
    if (!file.ok()) return mpr::tools::Fail(file.status());
    mo.channels = (*view)->ChannelNames();  // Only the loaded channels take file weights.
    // A file weight for a channel the map lacks is refused; one for a channel of the map left
    // out by --channels is ignored, as documented.
    std::vector<std::string> in_map = mo.channels;
    if (!a.channels.empty()) {
      auto extents = mpr::map::ReadChannelExtents(a.map_path);
      if (!extents.ok()) return mpr::tools::Fail(extents.status());
      in_map.clear();
      for (const auto& e : *extents) in_map.push_back(e.name);
    }
    const Status channels_ok = CheckParamsFileChannels(*file, in_map, a.params, a.map_path);
    if (!channels_ok.ok()) return mpr::tools::Fail(channels_ok);
    ApplyMatcherParamsFile(*file, &mo);
    // maptune records the decision it tuned; its threshold means nothing under the other one.
    const auto tuned_entry = file->provenance.find("decision");
    const std::string tuned = tuned_entry != file->provenance.end() && tuned_entry->is_string()
                                  ? tuned_entry->get<std::string>()
                                  : std::string();
    // Whether this run uses the file's calibrated threshold (a file tuned for the paper
    // decision carries its map's).
    const bool file_threshold_used = mo.decision == DecisionRule::kCalibrated &&
                                     !a.matcher.confidence_threshold &&
                                     file->confidence_threshold.has_value();
    if (!tuned.empty() && tuned != DecisionRuleName(mo.decision)) {
      mpr::tools::Warn(a.params + " was tuned for the " + tuned +
                       " decision, but this run uses the " + DecisionRuleName(mo.decision) +
                       " one (--decision " + tuned + " applies its tuned threshold" +
                       (file_threshold_used
                            ? "; this run uses the calibrated threshold it carries from its map"
                            : "") +
                       ")");
    }
    // ...for the calibrated one, when the file's calibrated threshold is used, the revision of
    // the decision it was chosen under: maptune's files since the track of step 12 record it
    // (older ones were tuned without the track), and a file tuned for the paper decision
    // carries the map's calibrated threshold with the revision the map recorded for it...
    if (file_threshold_used) {
      const std::optional<int32_t> revision = mpr::match::ProvenanceDecisionRevision(*file);
      if (tuned == "calibrated") {
        WarnOfRevision(a.params + " was tuned under ", revision,
                       "an earlier calibrated decision (before revision 12)");
      } else if (tuned == "paper") {
        WarnOfRevision(a.params + "'s confidence threshold (its map's) was chosen under ", revision,
                       "an unrecorded revision of the calibrated decision");
      }
    }
    // ...and, for the calibrated one, the stationary test it tuned with (not a map parameter).
    const auto fraction = file->provenance.find("stationary_fraction");
    if (mo.decision == DecisionRule::kCalibrated && fraction != file->provenance.end() &&
        fraction->is_number() && fraction->get<double>() != mo.stationary_fraction) {
      mpr::tools::Warn(a.params + " was tuned with --stationary-fraction " +
                       mpr::map::Num(fraction->get<double>()) + ", but this run uses " +
                       mpr::map::Num(mo.stationary_fraction) + " (pass the same to decide alike)");
    }
  }
  // A calibrated threshold stored in the map (maptune --write), used when neither the command
  // line nor a parameter file gives one: the revision it was chosen under.
  if (const mpr::map::MatcherParams& stored = (*view)->stored_params();
      mo.decision == DecisionRule::kCalibrated && !mo.confidence_threshold &&
      stored.confidence_threshold) {
    WarnOfRevision(
        "the confidence threshold stored in " + a.map_path + " was chosen under ",
        stored.decision_revision,
        "an earlier calibrated decision (revision 13 or earlier: maps stored no revision "
        "then)");
  }
  for (const std::string& t : a.trust_network) {
    auto sha = ParseTrustedNetwork(t);
    if (!sha.ok()) return mpr::tools::Fail(sha.status());
    mo.trusted_network_sha256.push_back(*sha);
  }
  RegisterCnnExtractor();
  auto matcher = Matcher::Create(*view, mo);
  if (!matcher.ok()) return mpr::tools::Fail(WithOptionName(matcher.status().message()));
  if (const double top = matcher->max_full_window_confidence();
      top <= *matcher->options().confidence_threshold) {  // False for NaN (paper rule).
    mpr::tools::Warn("the map's null sample allows a confidence of at most " +
                     mpr::map::FixedNum(top, 3) + " for a full window of " +
                     std::to_string(*matcher->options().n_q) +
                     " queries, not above the threshold " +
                     mpr::map::FixedNum(*matcher->options().confidence_threshold, 3) +
                     ": ungated queries will be reported as not in the map (the map is too short "
                     "for its window; mapinfo shows its null windows)");
  }

  if (a.null_summary) return PrintNullSummary(*matcher, a.json);
  if (a.stdin_mode) return RunStdin(*matcher, a);
  if (!a.video.empty() || a.camera >= 0) return RunLive(*matcher, a);

  auto traversal = mpr::map::LoadTraversal(a.query);
  if (!traversal.ok()) return mpr::tools::Fail(traversal.status());
  for (const std::string& w : traversal->warnings) mpr::tools::Warn(w);
  {
    // The images the walk names are inputs too (an output inside an image folder).
    std::vector<std::string> images;
    for (const auto& f : traversal->frames) {
      for (const std::string* p : {&f.color_path, &f.depth_path, &f.infrared_path}) {
        if (!p->empty()) images.push_back(*p);
      }
    }
    if (Status s = mpr::tools::CheckOutputs(outputs, images); !s.ok()) return mpr::tools::Fail(s);
  }
  std::optional<mpr::map::GroundTruth> gt;
  if (!a.ground_truth.empty()) {
    // Map frames beyond the map are an error, not silently "in map" (a ground truth of the
    // whole database traversal against a map of part of it would hide every off-route query).
    auto g = mpr::map::ReadGroundTruth(a.ground_truth, traversal->frames.size(),
                                       static_cast<size_t>((*view)->num_frames()));
    if (!g.ok()) return mpr::tools::Fail(g.status());
    gt = std::move(g).value();
  }
  mpr::tools::Progress progress("matching", traversal->frames.size(), a.quiet);
  const std::vector<MatchResult> results =
      MatchTraversal(*matcher, *traversal, [&](size_t done, size_t) { progress.Update(done); });
  progress.Finish();
  size_t errors = 0, matched = 0;
  double match_us = 0, extract_us = 0;
  std::string first_error;
  for (const MatchResult& r : results) {
    if (r.status == MatchStatus::kError) {
      if (errors++ == 0) first_error = r.error.message();
    }
    matched += r.matched();
    match_us += r.matching_us;
    extract_us += r.extraction_us;
  }
  std::vector<QueryOutcome> outcomes;
  for (const MatchResult& r : results) outcomes.push_back(OutcomeOf(r));
  std::optional<Evaluation> eval;
  if (gt) {
    EvaluationOptions eo;
    eo.tolerance = a.tolerance;
    eo.recall_at = {1, 5, 10};
    auto e = Evaluate(outcomes, *gt, eo);
    if (!e.ok()) return mpr::tools::Fail(e.status());
    eval = std::move(e).value();
  }
  if (!a.output.empty()) {
    const int rc = WriteResults(a.output, results, gt ? &*gt : nullptr, eval ? &*eval : nullptr);
    if (rc != mpr::tools::kExitOk) return rc;
  }
  if (!a.plot.empty()) {
    MatrixPlotOptions po;
    po.tolerance = a.tolerance;
    po.title = "mapmatch: " + traversal->name + " against " + a.map_path;
    if (po.title.size() > 90) po.title = "mapmatch: " + traversal->name;
    Status s =
        WriteMatchMatrixPlot(a.plot, outcomes, gt ? &*gt : nullptr, (*view)->num_frames(), po);
    if (!s.ok()) return mpr::tools::Fail(s);
  }
  if (!a.pr_curve.empty()) {
    Status s = WritePrCurvePlot(a.pr_curve, *eval);
    if (!s.ok()) return mpr::tools::Fail(s);
  }
  const double n = results.empty() ? 1.0 : static_cast<double>(results.size());
  if (a.json) {
    nlohmann::json j = eval ? EvaluationToJson(*eval) : nlohmann::json::object();
    j["queries"] = results.size();
    j["matched"] = matched;
    j["errors"] = errors;
    j["mean_matching_us"] = match_us / n;
    j["mean_extraction_us"] = extract_us / n;
    std::cout << mpr::map::JsonText(j) << std::endl;
  } else {
    std::printf(
        "matched %zu of %zu query frames against %lld map frames; mean time per query: "
        "extraction %.1f ms, matching %.3f ms\n",
        matched, results.size(), static_cast<long long>((*view)->num_frames()),
        extract_us / n / 1000.0, match_us / n / 1000.0);
    if (eval) {
      PrintEvaluation(*eval, mo.decision == DecisionRule::kCalibrated ? "--confidence-threshold"
                                                                      : "--threshold");
    }
    if (!a.output.empty()) std::printf("results: %s\n", a.output.c_str());
    if (!a.plot.empty()) std::printf("query-by-database picture: %s\n", a.plot.c_str());
    if (!a.pr_curve.empty()) std::printf("precision-recall curve: %s\n", a.pr_curve.c_str());
  }
  if (errors > 0) {
    return mpr::tools::Fail(std::to_string(errors) + " of " + std::to_string(results.size()) +
                            " query frames failed; first: " + first_error);
  }
  return mpr::tools::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "mapmatch: match query frames against a route map with the online OpenMPR matcher "
      "(GNSS gate, per-channel best match, cone sequence score, weighted fusion, threshold), "
      "and evaluate the results against ground truth."};
  Args a;
  app.add_option("--map", a.map_path, "Route map file (.h5)")->required();
  auto* query =
      app.add_option("--query", a.query,
                     "Query traversal: manifest .csv, OpenMPR folder, image folder or image list");
  auto* gt = app.add_option("--ground-truth", a.ground_truth,
                            "Ground truth (query_index,db_index... CSV or OpenMPR of.txt)");
  app.add_option("--tolerance", a.tolerance, "Accepted frames: true index +- this, frames")
      ->check(mpr::tools::FiniteNonNegative())
      ->capture_default_str();
  auto* output =
      app.add_option("--output", a.output,
                     "Per-query results: one JSON line each (.jsonl), or CSV if the "
                     "name ends in .csv; written atomically. With --ground-truth each row "
                     "also has gt_in_map, outcome (correct, wrong_place, missed, "
                     "false_alarm, correct_rejection) and error_frames");
  auto* plot = app.add_option("--plot", a.plot, "Query-by-database picture (PNG)");
  auto* pr = app.add_option("--pr-curve", a.pr_curve, "Precision-recall curve (PNG)");
  auto* json = app.add_flag("--json", a.json, "Print the evaluation as one JSON object on stdout");
  // It matches nothing, so every input and output of a walk is refused beside it.
  auto* null_summary =
      app.add_flag(
             "--null-summary", a.null_summary,
             "Calibrated decision: print the null of the ungated consensus score per window length "
             "(windows, quantiles, the score a query's own window must beat to pass the "
             "threshold; a query that continues a track may be reported below it) for the "
             "options given, and exit without matching (--json: one JSON object)")
          ->excludes(query)
          ->excludes(gt)
          ->excludes(output)
          ->excludes(plot)
          ->excludes(pr);
  auto* stdin_flag = app.add_flag(
      "--stdin", a.stdin_mode,
      "Streaming: read a manifest header line then rows from stdin, answer each row with one "
      "JSON line on stdout (flushed) before reading the next; SIGINT/SIGTERM/SIGHUP stop it "
      "between rows (the rows answered go to --output, which is written as they are answered "
      "under a temporary name and put in place when the stream ends)");
  app.add_option("--stdin-base", a.stdin_base,
                 "Folder that relative image paths of --stdin rows are relative to")
      ->capture_default_str();
  app.add_option("--weights", a.weights,
                 "Channel weights overriding the map's, e.g. \"gist/color=1.5,ldb/ir=0.8\"")
      ->check(CLI::Validator([](std::string& s) { return ParseWeights(s, nullptr); },
                             "CHANNEL=W,...", "weights"));
  app.add_option("--channels", a.channels,
                 "Comma-separated channels to load and match (default: all in the map)");
  app.add_option("--params", a.params,
                 "Matcher parameter file (maptune --params-out); explicit options override it");
  app.add_option("--n-q", a.matcher.n_q, "Sequence window length, queries (>= 1)");
  app.add_option("--v-min", a.matcher.v_min, "Minimum velocity ratio (>= 0)");
  app.add_option("--v-max", a.matcher.v_max, "Maximum velocity ratio (>= v-min)");
  app.add_option("--threshold", a.matcher.threshold,
                 "Fused score threshold in [0, 1) of the paper's decision (--decision paper)");
  app.add_option("--decision", a.decision,
                 "calibrated (default: votes weighed by distinctiveness against the map's own "
                 "null sample, report when the confidence exceeds --confidence-threshold) or "
                 "paper (fused score > --threshold)")
      ->check(CLI::IsMember({"calibrated", "paper"}));
  app.add_option("--calibration-walk-length", a.matcher.calibration.walk_length,
                 "Calibrated decision, when the map carries no null sample: frames per pseudo "
                 "walk (>= 1)");
  app.add_option("--calibration-exclusion-frames", a.matcher.calibration.exclusion_radius_frames,
                 "... frames removed on each side of each pseudo-query (>= 0)");
  app.add_option("--calibration-rival-radius-frames", a.matcher.calibration.rival_radius_frames,
                 "... neighbourhood of a best match without rivals, frames (>= 0)");
  app.add_option("--calibration-same-place-radius-m", a.matcher.calibration.same_place_radius_m,
                 "... frames of two segments this close (metres, plus half a frame step) show "
                 "one place (>= 0; 0 = by frames alone)");
  app.add_option("--confidence-threshold", a.matcher.confidence_threshold,
                 "Calibrated decision: report when the consensus score's conformal rank among the "
                 "map's off-map pseudo walk windows (below / (windows + 1)), or that of the "
                 "track an ungated query continues (continues_track), exceeds this, in [0, 1) "
                 "(default 0.97)");
  app.add_option("--stationary-fraction", a.matcher.stationary_fraction,
                 "Calibrated decision: a query whose dense channels all lie within this fraction "
                 "of the map's typical frame step of the last query that entered the window (fix "
                 "within the gate radius) is stationary: not entered, not reported; in [0, 1), "
                 "0 = off")
      ->capture_default_str();
  app.add_option("--gnss-radius-m", a.matcher.gnss_radius_m, "GNSS gate radius, metres (> 0)");
  app.add_option("--gnss-accuracy-sigma", a.matcher.gnss_accuracy_sigma,
                 "Widen the gate to this many times a fix's accuracy_m (0 = fixed radius)")
      ->capture_default_str();
  app.add_flag("--no-gnss", a.no_gnss, "Ignore query GNSS fixes (match ungated)");
  app.add_option("--search", a.search,
                 "Ungated queries: auto (the map's graphs when it has them and at least "
                 "--ann-min-frames frames), exact (every frame) or ann (the graphs; mapindex "
                 "adds them). Gated queries are always exact; each result's 'search' says which")
      ->capture_default_str();
  app.add_option("--ann-ef-search", a.matcher.ann_ef_search,
                 "Graph search: candidates kept and re-ranked exactly (1..4096)")
      ->capture_default_str();
  app.add_option("--ann-min-frames", a.matcher.ann_min_frames,
                 "--search auto: use the graphs only for maps with at least this many frames")
      ->capture_default_str();
  app.add_option("--top-k", a.matcher.top_k,
                 "Candidates kept per query (with --ground-truth at least 10, for recall@10)")
      ->capture_default_str();
  app.add_flag("--no-verify-checksums", a.no_verify, "Skip the map's HDF5 checksum checks");
  app.add_option("--trusted-keys", a.trusted_keys,
                 "PEM Ed25519 public keys (files, comma-separated): refuse, before parsing it, a "
                 "map not signed by one of them (mapsign)")
      ->delimiter(',');
  app.add_option("--trust-network", a.trust_network,
                 "Trust a CNN network embedded in the map: its file, or its SHA-256 (repeatable; "
                 "the shipped networks are always trusted, others are refused)");
  app.add_flag("-q,--quiet", a.quiet, "No progress on stderr");
  auto* video = app.add_option("--video", a.video,
                               "Live input: a video file; every kept frame is matched, one JSON "
                               "line each (with frame_time_s, dropped_frames, fix) on stdout");
  auto* camera = app.add_option("--camera", a.camera,
                                "Live input: camera index (V4L2); the newest frame is matched, "
                                "older ones are dropped and counted")
                     ->check(mpr::tools::FiniteNonNegative());
  app.add_option("--every-s", a.every_s, "Match one frame per this many seconds of video time")
      ->check(mpr::tools::FiniteNonNegative());
  app.add_flag("--realtime", a.realtime,
               "Play --video at its frame rate as a camera would (newest-frame policy)")
      ->needs(video);
  app.add_option("--stall-timeout-s", a.stall_timeout_s,
                 "A camera (or --realtime video) that delivers no frame for this long ends the "
                 "run with an error (at most a week)")
      ->check(mpr::tools::FinitePositive())
      ->check(CLI::Range(0.0, mpr::match::FrameSourceOptions::kMaxStallTimeoutS))
      ->capture_default_str();
  auto* nmea = app.add_option("--gnss-nmea", a.gnss_nmea,
                              "Live fixes: NMEA 0183 stream (serial device, pipe, - for stdin, or "
                              "a log, replayed in real time)");
  auto* gpsd = app.add_option("--gpsd", a.gpsd, "Live fixes from gpsd at HOST:PORT (libgps)")
                   ->excludes(nmea);
  app.add_option("--max-fix-age-s", a.max_fix_age_s,
                 "A live fix older than this gates nothing (the frame is matched ungated)")
      ->check(mpr::tools::FinitePositive())
      ->capture_default_str();
  video->excludes(camera)->excludes(query)->excludes(gt)->excludes(stdin_flag)->excludes(plot);
  camera->excludes(plot);  // The pictures need a whole walk (and ground truth for the curve).
  // --null-summary matches nothing: a live source or stream beside it would be ignored.
  for (CLI::Option* o : {video, camera, stdin_flag, nmea, gpsd}) {
    null_summary->excludes(o);
  }
  camera->excludes(query)->excludes(gt)->excludes(stdin_flag);
  stdin_flag->excludes(query)->excludes(gt)->excludes(json)->excludes(plot)->excludes(pr);
  pr->needs(gt);
  (void)output;
  app.callback([&]() {
    if (!a.null_summary && !a.stdin_mode && a.query.empty() && a.video.empty() && a.camera < 0) {
      throw CLI::RequiredError("--query (or --stdin, --video, --camera)");
    }
    if ((!a.gnss_nmea.empty() || !a.gpsd.empty()) && a.video.empty() && a.camera < 0) {
      throw CLI::ValidationError("--gnss-nmea/--gpsd need --video or --camera");
    }
  });
  return mpr::tools::RunTool(app, argc, argv, [&]() { return Run(a); });
}
