#include "mpr/map/import/gnss_log.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "csv.h"
#include "gnss_log_internal.h"
#include "import_common.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

constexpr int64_t kDayMs = 86400000;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool AllDigits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// "YYYY-MM-DD" -> days since 1970; false when malformed.
bool ParseDate(const std::string& s, int64_t* days) {
  if (s.size() != 10 || s[4] != '-' || s[7] != '-') return false;
  if (!AllDigits(std::string_view(s).substr(0, 4)) ||
      !AllDigits(std::string_view(s).substr(5, 2)) ||
      !AllDigits(std::string_view(s).substr(8, 2))) {
    return false;
  }
  const int y = std::stoi(s.substr(0, 4)), m = std::stoi(s.substr(5, 2)),
            d = std::stoi(s.substr(8, 2));
  if (m < 1 || m > 12 || d < 1 || d > internal::DaysInMonth(y, m)) return false;
  *days = internal::DaysFromCivil(y, m, d);
  return true;
}

std::vector<std::string_view> SplitFields(std::string_view s) {
  std::vector<std::string_view> out;
  size_t start = 0;
  for (;;) {
    const size_t comma = s.find(',', start);
    if (comma == std::string_view::npos) {
      out.push_back(s.substr(start));
      return out;
    }
    out.push_back(s.substr(start, comma - start));
    start = comma + 1;
  }
}

bool ToDouble(std::string_view s, double* out) {
  return !s.empty() && internal::ParseDouble(std::string(s), out);
}

// "hhmmss[.sss]" -> milliseconds of the day.
bool ParseTimeOfDay(std::string_view s, int64_t* tod_ms) {
  if (s.size() < 6 || !AllDigits(s.substr(0, 6))) return false;
  const int h = (s[0] - '0') * 10 + (s[1] - '0'), m = (s[2] - '0') * 10 + (s[3] - '0');
  double sec = 0;
  if (!ToDouble(s.substr(4), &sec)) return false;
  if (h > 23 || m > 59 || !(sec >= 0 && sec < 61)) return false;
  *tod_ms = (h * 3600 + m * 60) * int64_t{1000} + std::llround(sec * 1000);
  return true;
}

// ddmm.mmmm + hemisphere letter -> degrees; false when malformed or out of range.
bool ParseCoordinate(std::string_view value, std::string_view hemi, bool latitude, double* deg) {
  double v = 0;
  if (!ToDouble(value, &v) || v < 0) return false;
  const char pos = latitude ? 'N' : 'E', neg = latitude ? 'S' : 'W';
  if (hemi.size() != 1 || (hemi[0] != pos && hemi[0] != neg)) return false;
  Result<double> d = ParseNmeaCoordinate(v, latitude ? 90.0 : 180.0, "");
  if (!d.ok()) return false;
  *deg = hemi[0] == neg ? -*d : *d;
  return true;
}

bool KnownTalker(std::string_view t) {
  // GPS, multi-GNSS, GLONASS, Galileo, BeiDou (GB; BD on older receivers), QZSS.
  return t == "GP" || t == "GN" || t == "GL" || t == "GA" || t == "GB" || t == "BD" || t == "GQ";
}

int HexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

}  // namespace

namespace internal {

int DaysInMonth(int y, int m) {
  static const int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
  return m == 2 && leap ? 29 : kDays[m - 1];
}

int64_t DaysFromCivil(int64_t y, int m, int d) {
  // H. Hinnant's days_from_civil (proleptic Gregorian calendar).
  y -= m <= 2;
  const int64_t era = (y >= 0 ? y : y - 399) / 400;
  const int64_t yoe = y - era * 400;
  const int64_t doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const int64_t doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + doe - 719468;
}

void CivilFromDays(int64_t z, int* y, int* m, int* d) {
  z += 719468;
  const int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const int64_t doe = z - era * 146097;
  const int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const int64_t mp = (5 * doy + 2) / 153;
  *d = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  *m = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  *y = static_cast<int>(yoe + era * 400 + (*m <= 2));
}

namespace {

// True if going from a to b needs more than max_speed_mps (with kGlitchSlackM of noise).
bool TooFast(const GnssLogPoint& a, const GnssLogPoint& b, double max_speed_mps, double* speed) {
  const double d = GeodesicDistanceM(a.fix.lat_deg, a.fix.lon_deg, b.fix.lat_deg, b.fix.lon_deg);
  const double dt = b.utc_unix_s - a.utc_unix_s;
  *speed = d / dt;
  return d > max_speed_mps * dt + kGlitchSlackM;
}

}  // namespace

Status FinishLog(GnssLog* log, const GnssLogOptions& options) {
  std::vector<GnssLogPoint> kept;
  kept.reserve(log->points.size());
  int warned = 0;
  auto warn = [&](const std::string& w) {
    if (warned++ < 5) log->warnings.push_back(log->source + ": " + w);
  };
  // A fix at exactly 0, 0 is a receiver's placeholder for "no position" (some loggers write it
  // before the first lock or after losing it), never a surveyed place: dropped, however many
  // in a row (as a run they would agree with each other and pass for a jump that stays).
  // Dropped first, so that a real fix logged at a placeholder's time is not taken for a
  // repeat of it.
  int64_t zeros = 0;
  {
    std::vector<GnssLogPoint> nonzero;
    nonzero.reserve(log->points.size());
    for (const GnssLogPoint& p : log->points) {
      if (p.fix.lat_deg == 0 && p.fix.lon_deg == 0) {
        if (zeros++ == 0) {
          warn("point at " + FormatIso8601Utc(p.utc_unix_s) +
               " is at 0, 0 (a receiver's no-position placeholder); every such point skipped");
        }
        continue;
      }
      nonzero.push_back(p);
    }
    log->points = std::move(nonzero);
  }
  // A lone time glitch: a point later than the one after it, where the points around it are
  // in order (a clock that jumped ahead for one point). Compared only with the last point
  // kept, it would make every later point look earlier and be dropped.
  int64_t time_glitches = 0;
  {
    // Compacted in place: points [0, w) are those kept, and i >= w reads ahead unchanged.
    std::vector<GnssLogPoint>& pts = log->points;
    size_t w = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      // (A log in reverse order has no such point: there the next point is ahead of its next.)
      const bool glitch = i + 1 < pts.size() && pts[i].utc_unix_s > pts[i + 1].utc_unix_s &&
                          (i + 2 >= pts.size() || pts[i + 1].utc_unix_s < pts[i + 2].utc_unix_s) &&
                          (w == 0 || pts[w - 1].utc_unix_s < pts[i + 1].utc_unix_s);
      if (glitch) {
        warn("point at " + FormatIso8601Utc(pts[i].utc_unix_s) +
             " is later than the one after it (" + FormatIso8601Utc(pts[i + 1].utc_unix_s) +
             ") while the points around it are in order: "
             "a time glitch, skipped");
        ++time_glitches;
        continue;
      }
      if (w != i) pts[w] = std::move(pts[i]);
      ++w;
    }
    pts.resize(w);
  }
  int64_t dropped = 0, went_back = 0;
  std::string first_back;
  for (GnssLogPoint& p : log->points) {
    if (!kept.empty() && !(p.utc_unix_s > kept.back().utc_unix_s)) {
      ++dropped;
      const bool back = p.utc_unix_s < kept.back().utc_unix_s;  // equal: a repeated time
      const std::string what = "point at " + FormatIso8601Utc(p.utc_unix_s) +
                               (back ? " is earlier than the one before it ("
                                     : " repeats the time of the one before it (") +
                               FormatIso8601Utc(kept.back().utc_unix_s) + ")";
      if (back && first_back.empty()) first_back = what;
      went_back += back ? 1 : 0;
      warn(what + "; skipped");
      continue;
    }
    kept.push_back(p);
  }
  // A log whose time goes back for most of its points is not in time order (a log with
  // repeated times, as a 5 Hz logger writing whole seconds makes, is: its repeats are dropped).
  const int64_t total = static_cast<int64_t>(log->points.size());
  if (went_back > 0 && 2 * went_back > total) {
    return Status::InvalidArgument(log->source + ": " + std::to_string(went_back) + " of " +
                                   std::to_string(total) +
                                   " points are earlier than the point before them, so the log "
                                   "is not in time order (the first: " +
                                   first_back + ")");
  }
  // Glitches (GnssLogOptions::max_speed_mps). From the last point kept, P, a point q that P
  // cannot reach starts either a glitch burst, if a later point within kGlitchWindowS can be
  // reached from P again (the burst is dropped), or a jump, if not: kept when the log stays at
  // the new place for kGlitchWindowS and goes on, else q alone is a glitch. The first point P
  // is the first of three points in a row that agree (within kGlitchWindowS of the start; the
  // points before it are kept if they agree with it, else dropped as glitches). A log of two
  // points is kept as it is.
  const double vmax = options.max_speed_mps;
  double speed = 0;
  auto reach = [&](const GnssLogPoint& a, const GnssLogPoint& b) {
    return !TooFast(a, b, vmax, &speed);
  };
  int64_t glitches = 0, jumps = 0;
  auto glitch = [&](const GnssLogPoint& q, const GnssLogPoint& from) {
    ++glitches;
    double v = 0;
    TooFast(from, q, vmax, &v);
    warn("point at " + FormatIso8601Utc(q.utc_unix_s) + " (" + FixedNum(q.fix.lat_deg, 7) + ", " +
         FixedNum(q.fix.lon_deg, 7) + ") would need " + FixedNum(v, 0) +
         " m/s, more than max_speed_mps " + Num(vmax) + ": a glitch, skipped");
  };
  // Two points cannot say which of them is wrong: such a log is kept as it is.
  const size_t n = kept.size() >= 3 ? kept.size() : 0;
  size_t start = 0;
  // (At least the first two candidates, however far apart a sparse log's fixes are.)
  for (size_t s = 0;
       s + 2 < n && (s < 2 || kept[s].utc_unix_s - kept[0].utc_unix_s <= kGlitchWindowS); ++s) {
    if (reach(kept[s], kept[s + 1]) && reach(kept[s + 1], kept[s + 2])) {
      start = s;
      break;
    }
  }
  std::vector<GnssLogPoint> clean;
  if (n == 0) clean = kept;
  clean.reserve(n);
  for (size_t i = 0; i < start; ++i) {
    if (reach(kept[i], kept[start])) {
      clean.push_back(kept[i]);
    } else {
      glitch(kept[i], kept[start]);
    }
  }
  for (size_t i = start; i < n;) {
    const GnssLogPoint& q = kept[i];
    if (clean.empty() || reach(clean.back(), q)) {
      clean.push_back(q);
      ++i;
      continue;
    }
    const GnssLogPoint& from = clean.back();
    // The first point after q that P reaches again, within the window (the very next point
    // always counts, however far apart a sparse log's fixes are).
    auto in_window = [&](size_t k) {
      return k == i + 1 || kept[k].utc_unix_s - q.utc_unix_s <= kGlitchWindowS;
    };
    size_t back = i + 1;
    while (back < n && in_window(back) && !reach(from, kept[back])) ++back;
    if (back < n && in_window(back)) {
      for (size_t k = i; k < back; ++k) glitch(kept[k], from);
      i = back;
      continue;
    }
    // A jump stays if the log holds the new place, each point agreeing with the one before, for
    // kGlitchWindowS and goes on past it (at least one more point there); a departure the log
    // ends in is not known to stay.
    size_t end = i + 1;
    while (end < n && in_window(end) && reach(kept[end - 1], kept[end])) ++end;
    // Held: every point after q within the window agrees (the run ended at the window's end,
    // not at a disagreement; a glitch just past the window does not undo it), and the log goes
    // on past it.
    const bool stays =
        end > i + 1 && end < n &&
        (!in_window(end) || kept[end - 1].utc_unix_s - q.utc_unix_s >= kGlitchWindowS);
    if (stays) {
      ++jumps;
      double v = 0;
      TooFast(from, q, vmax, &v);
      warn("the position jumps at " + FormatIso8601Utc(q.utc_unix_s) + " (" + FixedNum(v, 0) +
           " m/s from the point before, more than max_speed_mps " + Num(vmax) +
           ") and stays there; kept");
      clean.push_back(q);
    } else {
      glitch(q, from);
    }
    ++i;
  }
  log->points = std::move(clean);
  log->skipped += dropped + glitches + zeros + time_glitches;
  // Counts of what was skipped or kept despite the speed limit, "; "-separated.
  for (const auto& [count, what] : {std::pair{zeros, " point(s) at 0, 0 skipped"},
                                    {time_glitches, " time glitch point(s) skipped"},
                                    {dropped, " point(s) not later than their predecessor skipped"},
                                    {glitches, " glitch point(s) skipped"},
                                    {jumps, " jump(s) faster than max_speed_mps kept"}}) {
    if (count > 0)
      log->details += (log->details.empty() ? "" : "; ") + std::to_string(count) + what;
  }
  if (log->points.empty()) {
    return Status::InvalidArgument(log->source + ": no usable fix" +
                                   (log->details.empty() ? "" : " (" + log->details + ")"));
  }
  return Status::Ok();
}

}  // namespace internal

Status ParseGnssLogFormat(const std::string& text, GnssLogFormat* format,
                          std::string* gpsbabel_format) {
  gpsbabel_format->clear();
  if (text == "auto")
    *format = GnssLogFormat::kAuto;
  else if (text == "gpx")
    *format = GnssLogFormat::kGpx;
  else if (text == "nmea")
    *format = GnssLogFormat::kNmea;
  else if (text == "csv")
    *format = GnssLogFormat::kCsv;
  else if (text.rfind("gpsbabel:", 0) == 0 && text.size() > 9) {
    *format = GnssLogFormat::kGpsbabel;
    *gpsbabel_format = text.substr(9);
  } else {
    return Status::InvalidArgument("gnss log format " + Quote(text) +
                                   " is not one of auto, gpx, nmea, csv, gpsbabel:FMT");
  }
  return Status::Ok();
}

Status GnssLogOptions::Validate() const {
  if (format == GnssLogFormat::kGpsbabel && gpsbabel_format.empty()) {
    return Status::InvalidArgument(
        "gpsbabel_format: empty (give gpsbabel:FMT, e.g. gpsbabel:garmin_fit)");
  }
  if (!gpsbabel_format.empty()) {
    for (char c : gpsbabel_format) {
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ',' || c == '=')) {
        return Status::InvalidArgument("gpsbabel_format: " + Quote(gpsbabel_format) +
                                       " has a character other than letters, digits, _ , =");
      }
    }
  }
  if (gpsbabel_program.empty()) return Status::InvalidArgument("gpsbabel_program: empty");
  if (!(std::isfinite(max_speed_mps) && max_speed_mps > 0 && max_speed_mps <= 1e4)) {
    return Status::InvalidArgument("max_speed_mps: " + Num(max_speed_mps) +
                                   " is outside (0, 10000] m/s");
  }
  if (!(std::isfinite(uere_m) && uere_m > 0 && uere_m <= 100)) {
    return Status::InvalidArgument("uere_m: " + Num(uere_m) + " is outside (0, 100] m");
  }
  int64_t days = 0;
  if (!nmea_date.empty() && !ParseDate(nmea_date, &days)) {
    return Status::InvalidArgument("nmea_date: " + Quote(nmea_date) + " is not a YYYY-MM-DD date");
  }
  return Status::Ok();
}

// ---- NMEA ----------------------------------------------------------------------------------

std::string NmeaCounts::ToString() const {
  std::string s = std::to_string(fixes) + " fixes from " + std::to_string(lines) + " lines";
  std::string skipped;
  auto add = [&skipped](int64_t n, const char* what) {
    if (n == 0) return;
    skipped += (skipped.empty() ? "" : ", ") + std::to_string(n) + " " + what;
  };
  add(bad_checksum, "bad checksum");
  add(no_checksum, "without checksum");
  add(malformed, "malformed");
  add(other_talker, "from another talker");
  add(void_fix, "void/no-fix epoch(s)");
  add(no_date, "epoch(s) before any date");
  add(backwards, "epoch(s) not later than the previous");
  if (!skipped.empty()) s += "; skipped: " + skipped;
  if (stepped_back > 0) {
    s += "; " + std::to_string(stepped_back) + " epoch(s) kept after the UTC time stepped back";
  }
  if (other_sentence > 0) s += "; " + std::to_string(other_sentence) + " other sentences ignored";
  return s;
}

Status NmeaParserOptions::Validate() const {
  if (!(std::isfinite(uere_m) && uere_m > 0 && uere_m <= 100)) {
    return Status::InvalidArgument("uere_m: " + Num(uere_m) + " is outside (0, 100] m");
  }
  int64_t days = 0;
  if (!date.empty() && !ParseDate(date, &days)) {
    return Status::InvalidArgument("date: " + Quote(date) + " is not a YYYY-MM-DD date");
  }
  if (max_warnings < 0) return Status::InvalidArgument("max_warnings: negative");
  return Status::Ok();
}

NmeaParser::NmeaParser(const NmeaParserOptions& options) : options_(options) {
  int64_t days = 0;
  if (!options_.date.empty() && ParseDate(options_.date, &days)) day_ = days;
}

void NmeaParser::Skip(int64_t* counter, int64_t line_number, const std::string& why) {
  ++*counter;
  if (static_cast<int>(warnings_.size()) < options_.max_warnings) {
    warnings_.push_back((line_number > 0 ? "line " + std::to_string(line_number) + ": " : "") +
                        why);
  }
}

void NmeaParser::FeedLine(std::string_view line, std::vector<GnssLogPoint>* out,
                          int64_t line_number) {
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n' || line.back() == ' ')) {
    line.remove_suffix(1);
  }
  if (line.empty()) return;
  ++counts_.lines;
  if (line[0] != '$' && line[0] != '!') {
    Skip(&counts_.malformed, line_number, "does not start with '$'");
    return;
  }
  const size_t star = line.rfind('*');
  if (star == std::string_view::npos) {
    Skip(&counts_.no_checksum, line_number, "no checksum ('*hh')");
    return;
  }
  const int hi = star + 3 == line.size() ? HexDigit(line[star + 1]) : -1;
  const int lo = star + 3 == line.size() ? HexDigit(line[star + 2]) : -1;
  if (hi < 0 || lo < 0) {
    Skip(&counts_.malformed, line_number, "checksum is not two hex digits after '*'");
    return;
  }
  unsigned sum = 0;
  for (size_t i = 1; i < star; ++i) sum ^= static_cast<unsigned char>(line[i]);
  if (sum != static_cast<unsigned>(hi * 16 + lo)) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "bad checksum (computed %02X, sentence says %c%c)", sum,
                  line[star + 1], line[star + 2]);
    Skip(&counts_.bad_checksum, line_number, buf);
    return;
  }
  const std::vector<std::string_view> f = SplitFields(line.substr(1, star - 1));
  const std::string_view address = f[0];
  if (address.size() != 5 || address[0] == 'P') {
    ++counts_.other_sentence;  // proprietary or unusual address: not ours
    return;
  }
  const std::string_view talker = address.substr(0, 2), type = address.substr(2);
  if (type != "GGA" && type != "RMC" && type != "GST") {
    ++counts_.other_sentence;
    return;
  }
  if (!KnownTalker(talker)) {
    Skip(&counts_.other_talker, line_number,
         "talker " + std::string(talker) + " is not GP/GN/GL/GA/GB/BD/GQ");
    return;
  }
  const std::string name(address);
  int64_t tod = 0;
  if (f.size() >= 2 && f[1].empty()) {
    // A receiver before its first lock sends sentences without a time (RMC status V, GGA
    // quality 0 or empty): a void epoch, not a malformed line.
    // (An empty GST before lock has no time either: no error model to give.)
    const bool no_fix = type == "RMC"   ? f.size() > 2 && f[2] == "V"
                        : type == "GGA" ? f.size() > 6 && (f[6].empty() || f[6] == "0")
                                        : type == "GST";
    if (no_fix) {
      ++counts_.void_fix;
      return;
    }
  }
  if (f.size() < 2 || !ParseTimeOfDay(f[1], &tod)) {
    Skip(&counts_.malformed, line_number, name + ": time of day missing or malformed");
    return;
  }
  auto begin_epoch = [&]() {
    if (epoch_.active && epoch_.tod_ms != tod) Complete(out);
    if (!epoch_.active) {
      epoch_ = Epoch();
      epoch_.active = true;
      epoch_.tod_ms = tod;
    }
  };
  if (type == "GGA") {
    if (f.size() < 10) {
      Skip(&counts_.malformed, line_number,
           name + ": " + std::to_string(f.size()) + " fields, at least 10 expected");
      return;
    }
    int64_t quality = 0;
    if (!internal::ParseInt64(std::string(f[6]), &quality) || quality < 0) {
      Skip(&counts_.malformed, line_number,
           name + ": fix quality '" + std::string(f[6]) + "' is not a number");
      return;
    }
    GnssLogPoint p;
    p.fix_quality = static_cast<int>(quality);
    if (quality > 0) {
      if (!ParseCoordinate(f[2], f[3], true, &p.fix.lat_deg) ||
          !ParseCoordinate(f[4], f[5], false, &p.fix.lon_deg)) {
        Skip(&counts_.malformed, line_number, name + ": malformed position");
        return;
      }
      double v = 0;
      if (ToDouble(f[8], &v) && v > 0) p.hdop = v;
      double alt = 0, sep = 0;
      if (ToDouble(f[9], &alt)) {
        p.fix.alt_m = alt;
        if (f.size() > 11 && ToDouble(f[11], &sep)) p.fix.alt_m = alt + sep;
      }
    }
    begin_epoch();
    epoch_.has_gga = true;
    epoch_.gga = p;
    // 0: no fix; 6: estimated (dead reckoning), 7: manual input, 8: simulator: no position the
    // receiver measured, so no place a frame may be tied to (9, some receivers' SBAS, is one).
    if (quality == 0 || (quality >= 6 && quality <= 8)) epoch_.void_fix = true;
  } else if (type == "RMC") {
    if (f.size() < 10) {
      Skip(&counts_.malformed, line_number,
           name + ": " + std::to_string(f.size()) + " fields, at least 10 expected");
      return;
    }
    const bool valid = f[2] == "A";
    if (!valid && f[2] != "V") {
      Skip(&counts_.malformed, line_number,
           name + ": status '" + std::string(f[2]) + "' is neither A nor V");
      return;
    }
    int64_t day = -1;
    const std::string_view d = f[9];
    if (!d.empty()) {
      if (d.size() != 6 || !AllDigits(d)) {
        Skip(&counts_.malformed, line_number,
             name + ": date '" + std::string(d) + "' is not ddmmyy");
        return;
      }
      const int dd = (d[0] - '0') * 10 + (d[1] - '0'), mm = (d[2] - '0') * 10 + (d[3] - '0');
      const int yy = (d[4] - '0') * 10 + (d[5] - '0');
      const int year = yy < 80 ? 2000 + yy : 1900 + yy;
      if (mm < 1 || mm > 12 || dd < 1 || dd > internal::DaysInMonth(year, mm)) {
        Skip(&counts_.malformed, line_number,
             name + ": date '" + std::string(d) + "' is not a calendar date");
        return;
      }
      day = internal::DaysFromCivil(year, mm, dd);
    }
    GnssLogPoint p;
    if (valid && (!ParseCoordinate(f[3], f[4], true, &p.fix.lat_deg) ||
                  !ParseCoordinate(f[5], f[6], false, &p.fix.lon_deg))) {
      Skip(&counts_.malformed, line_number, name + ": malformed position");
      return;
    }
    begin_epoch();
    epoch_.has_rmc = true;
    epoch_.rmc = p;
    if (day >= 0) epoch_.rmc_day = day;
    // NMEA 2.3's mode indicator: N (not valid), E (estimated), M (manual), S (simulator) are no
    // measured fix whatever the status says (A autonomous, D differential, F/R RTK, P precise).
    const bool unmeasured_mode = f.size() > 12 && f[12].size() == 1 &&
                                 std::string_view("NEMS").find(f[12][0]) != std::string_view::npos;
    if (!valid || unmeasured_mode) epoch_.void_fix = true;
  } else {  // GST
    double sd_lat = kNaN, sd_lon = kNaN;
    if (f.size() < 8 || !ToDouble(f[6], &sd_lat) || !ToDouble(f[7], &sd_lon)) {
      // An empty GST (receiver without an error model) is legal; it gives nothing.
      begin_epoch();
      ++counts_.used;
      ++epoch_.sentences;
      return;
    }
    begin_epoch();
    epoch_.has_gst = true;
    epoch_.sd_lat_m = sd_lat;
    epoch_.sd_lon_m = sd_lon;
  }
  ++counts_.used;
  ++epoch_.sentences;
}

void NmeaParser::Flush(std::vector<GnssLogPoint>* out) {
  if (epoch_.active) Complete(out);
}

void NmeaParser::Complete(std::vector<GnssLogPoint>* out) {
  const Epoch e = epoch_;
  epoch_ = Epoch();
  if (!e.has_gga && !e.has_rmc) return;  // a lone GST: no position to give
  {                                      // dated epochs only, fixes or not
    const int64_t day = e.rmc_day >= 0 ? e.rmc_day : day_;
    if (day >= 0) {
      const double t = static_cast<double>(day * kDayMs + e.tod_ms) / 1000.0;
      if (!std::isfinite(run_start_utc_s_) || t < last_epoch_utc_s_ ||
          t - last_epoch_utc_s_ > kMaxEpochJumpS) {
        run_start_utc_s_ = t;
      }
      last_epoch_utc_s_ = t;
    }
  }
  if (e.void_fix) {
    ++counts_.void_fix;
    return;
  }
  if (e.rmc_day >= 0) {
    day_ = e.rmc_day;
  } else if (day_ >= 0 && last_tod_ms_ >= 0 && e.tod_ms < last_tod_ms_ - kDayMs / 2) {
    ++day_;  // midnight passed between RMC sentences
  }
  if (day_ < 0) {
    ++counts_.no_date;
    return;
  }
  GnssLogPoint p = e.has_gga ? e.gga : e.rmc;
  p.utc_unix_s = static_cast<double>(day_ * kDayMs + e.tod_ms) / 1000.0;
  if (std::isfinite(last_time_s_) && !(p.utc_unix_s > last_time_s_)) {
    // An equal time is the same epoch again (split by a live caller's Flush): never kept.
    if (!options_.live || p.utc_unix_s == last_time_s_) {
      ++counts_.backwards;
      return;
    }
    ++counts_.stepped_back;
    if (static_cast<int>(warnings_.size()) < options_.max_warnings) {
      warnings_.push_back("UTC time stepped back from " + FormatIso8601Utc(last_time_s_) + " to " +
                          FormatIso8601Utc(p.utc_unix_s) +
                          " (receiver restarted?): the fix is kept");
    }
  }
  if (e.has_gst && e.sd_lat_m > 0 && e.sd_lon_m > 0) {
    p.fix.accuracy_m = std::hypot(e.sd_lat_m, e.sd_lon_m);
  } else if (std::isfinite(p.hdop)) {
    p.fix.accuracy_m = p.hdop * options_.uere_m;
  }
  last_tod_ms_ = e.tod_ms;
  last_time_s_ = p.utc_unix_s;
  ++counts_.fixes;
  out->push_back(p);
}

Result<GnssLog> ReadNmeaLog(const std::string& path, const GnssLogOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  NmeaParserOptions po;
  po.uere_m = options.uere_m;
  po.date = options.nmea_date;
  NmeaParser parser(po);
  GnssLog log;
  log.source = internal::AbsolutePath(path, ".");
  log.format = "nmea";
  // A byte-order mark (a log re-saved by an editor) is not part of the first sentence.
  size_t start = text.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0;
  int64_t line = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    ++line;
    parser.FeedLine(std::string_view(text).substr(start, end - start), &log.points, line);
    start = end + 1;
  }
  parser.Flush(&log.points);
  const NmeaCounts& c = parser.counts();
  log.skipped = c.bad_checksum + c.no_checksum + c.malformed + c.other_talker + c.void_fix +
                c.no_date + c.backwards;
  log.details = c.ToString();
  for (const std::string& w : parser.warnings()) {
    // "line N: ..." -> "<path>:N: ..."
    if (w.rfind("line ", 0) == 0) {
      const size_t colon = w.find(':');
      log.warnings.push_back(path + ":" + w.substr(5, colon - 5) + w.substr(colon));
    } else {
      log.warnings.push_back(path + ": " + w);
    }
  }
  if (log.points.empty() && c.no_date > 0 && c.used > 0) {
    return Status::InvalidArgument(path + ": no usable fix (" + log.details +
                                   "); the log has no RMC date: give the date (nmea_date)");
  }
  MPR_RETURN_IF_ERROR(internal::FinishLog(&log, options));
  return log;
}

// ---- CSV -----------------------------------------------------------------------------------

Result<GnssLog> ReadCsvLog(const std::string& path, const GnssLogOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_ASSIGN_OR_RETURN(std::vector<internal::CsvRecord> records, internal::ReadCsvFile(path));
  if (records.empty()) return Status::ParseError(path + ": empty GNSS log (no header)");
  const internal::CsvRecord& h = records[0];
  int t_c = -1, t_ms_c = -1, lat_c = -1, lon_c = -1, alt_c = -1, acc_c = -1, hdop_c = -1;
  for (size_t i = 0; i < h.fields.size(); ++i) {
    const std::string& f = h.fields[i];
    const int c = static_cast<int>(i);
    if (f == "utc_unix_s" || f == "timestamp_s")
      t_c = c;
    else if (f == "utc_ms" || f == "utc_unix_ms")  // A u-blox receiver's log: UTC milliseconds.
      t_ms_c = c;
    else if (f == "lat" || f == "lat_deg")
      lat_c = c;
    else if (f == "lon" || f == "lon_deg")
      lon_c = c;
    else if (f == "alt_m")
      alt_c = c;
    else if (f == "accuracy_m")
      acc_c = c;
    else if (f == "hdop")
      hdop_c = c;
  }
  const std::string w0 = path + ":" + std::to_string(h.line);
  if (lat_c < 0 || lon_c < 0) {
    return Status::ParseError(w0 + ": header lacks lat/lat_deg and lon/lon_deg columns");
  }
  // Seconds win over milliseconds when a log has both.
  const bool millis = t_c < 0 && t_ms_c >= 0;
  if (millis) t_c = t_ms_c;
  if (t_c < 0) {
    return Status::ParseError(
        w0 + ": header lacks a time column (utc_unix_s, timestamp_s, utc_ms or utc_unix_ms)");
  }
  GnssLog log;
  log.source = internal::AbsolutePath(path, ".");
  log.format = "csv";
  int64_t no_position = 0, no_time = 0;
  for (size_t r = 1; r < records.size(); ++r) {
    const internal::CsvRecord& rec = records[r];
    const std::string w = path + ":" + std::to_string(rec.line);
    MPR_RETURN_IF_ERROR(internal::CheckFieldCount(path, rec, h));
    auto number = [&](int c, const char* what, double* v) -> Status {
      if (c < 0 || rec.fields[c].empty()) return Status::Ok();
      if (!internal::ParseDouble(rec.fields[c], v)) {
        return Status::ParseError(w + ": " + what + " " + Quote(rec.fields[c]) +
                                  " is not a finite number");
      }
      return Status::Ok();
    };
    if (rec.fields[lat_c].empty() && rec.fields[lon_c].empty()) {
      ++no_position;
      continue;
    }
    GnssLogPoint p;
    MPR_RETURN_IF_ERROR(number(lat_c, h.fields[lat_c].c_str(), &p.fix.lat_deg));
    MPR_RETURN_IF_ERROR(number(lon_c, h.fields[lon_c].c_str(), &p.fix.lon_deg));
    MPR_RETURN_IF_ERROR(number(alt_c, "alt_m", &p.fix.alt_m));
    MPR_RETURN_IF_ERROR(number(acc_c, "accuracy_m", &p.fix.accuracy_m));
    MPR_RETURN_IF_ERROR(number(hdop_c, "hdop", &p.hdop));
    MPR_RETURN_IF_ERROR(number(t_c, h.fields[t_c].c_str(), &p.utc_unix_s));
    if (millis) p.utc_unix_s /= 1000.0;
    MPR_RETURN_IF_ERROR(CheckFix(p.fix, w));
    if (!std::isfinite(p.utc_unix_s)) {
      ++no_time;
      continue;
    }
    if (!std::isfinite(p.fix.accuracy_m) && std::isfinite(p.hdop) && p.hdop > 0) {
      p.fix.accuracy_m = p.hdop * options.uere_m;
    }
    log.points.push_back(p);
  }
  log.skipped = no_position + no_time;
  if (no_position + no_time > 0) {
    log.details = std::to_string(no_position) + " row(s) without position, " +
                  std::to_string(no_time) + " without time skipped";
  }
  MPR_RETURN_IF_ERROR(internal::FinishLog(&log, options));
  return log;
}

// ---- dispatch ------------------------------------------------------------------------------

Result<GnssLog> ReadGnssLog(const std::string& path, const GnssLogOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  switch (options.format) {
    case GnssLogFormat::kGpx:
      return ReadGpxLog(path, options);
    case GnssLogFormat::kNmea:
      return ReadNmeaLog(path, options);
    case GnssLogFormat::kCsv:
      return ReadCsvLog(path, options);
    case GnssLogFormat::kGpsbabel:
      return ReadGpsbabelLog(path, options.gpsbabel_format, options);
    case GnssLogFormat::kAuto:
      break;
  }
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  size_t i = 0;
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) i = 3;
  while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  const std::string head = text.substr(0, std::min<size_t>(text.size(), 1 << 16));
  if (i < text.size() && text[i] == '<' && head.find("<gpx") != std::string::npos) {
    return ReadGpxLog(path, options);
  }
  // NMEA: a GGA or RMC sentence among the first 50 lines.
  {
    size_t start = 0;
    for (int line = 0; line < 50 && start < head.size(); ++line) {
      size_t end = head.find('\n', start);
      if (end == std::string::npos) end = head.size();
      const std::string l = head.substr(start, end - start);
      if (l.size() > 7 && l[0] == '$' &&
          (l.compare(3, 4, "GGA,") == 0 || l.compare(3, 4, "RMC,") == 0)) {
        return ReadNmeaLog(path, options);
      }
      start = end + 1;
    }
  }
  const bool binary = head.find('\0') != std::string::npos;
  if (!binary) {
    const size_t last_newline = head.rfind('\n');
    const std::string lines =
        last_newline == std::string::npos ? head : head.substr(0, last_newline + 1);
    Result<std::vector<internal::CsvRecord>> csv = internal::ParseCsv(lines, path);
    if (csv.ok() && !csv->empty()) {
      for (const std::string& f : (*csv)[0].fields) {
        if (f == "lat" || f == "lat_deg") return ReadCsvLog(path, options);
      }
    }
  }
  const std::string ext = Lower(std::filesystem::path(path).extension().string());
  static const std::pair<const char*, const char*> kByExtension[] = {
      {".fit", "garmin_fit"}, {".kml", "kml"}, {".tcx", "gtrnctr"}, {".ubx", "ubx"},
      {".gdb", "gdb"},        {".igc", "igc"}, {".sbp", "sbp"},     {".nvm", "nvm"}};
  for (const auto& [e, fmt] : kByExtension) {
    if (ext == e) return ReadGpsbabelLog(path, fmt, options);
  }
  return Status::InvalidArgument(
      path +
      ": unknown GNSS log format (not GPX, no NMEA GGA/RMC sentence in the first 50 "
      "lines, not a CSV with a lat column, and the extension " +
      Quote(ext) + " names no gpsbabel format); give the format (gpx, nmea, csv or gpsbabel:FMT)");
}

// ---- time ----------------------------------------------------------------------------------

bool ParseIso8601Utc(const std::string& text, double* unix_s) {
  const std::string& s = text;
  // YYYY-MM-DD[T| ]hh:mm:ss[.fff][Z|+hh:mm|-hh:mm|+hhmm]
  if (s.size() < 19 || s[4] != '-' || s[7] != '-' ||
      (s[10] != 'T' && s[10] != 't' && s[10] != ' ') || s[13] != ':' || s[16] != ':') {
    return false;
  }
  int64_t days = 0;
  if (!ParseDate(s.substr(0, 10), &days)) return false;
  const std::string_view sv(s);
  if (!AllDigits(sv.substr(11, 2)) || !AllDigits(sv.substr(14, 2)) ||
      !AllDigits(sv.substr(17, 2))) {
    return false;
  }
  const int h = std::stoi(s.substr(11, 2)), mi = std::stoi(s.substr(14, 2));
  double sec = std::stoi(s.substr(17, 2));
  size_t i = 19;
  if (i < s.size() && (s[i] == '.' || s[i] == ',')) {
    size_t j = i + 1;
    while (j < s.size() && std::isdigit(static_cast<unsigned char>(s[j]))) ++j;
    if (j == i + 1) return false;
    sec += StrtodC(("0." + s.substr(i + 1, j - i - 1)).c_str(), nullptr);
    i = j;
  }
  if (h > 23 || mi > 59 || sec >= 61) return false;
  double offset_s = 0;
  if (i < s.size()) {
    if ((s[i] == 'Z' || s[i] == 'z') && i + 1 == s.size()) {
      i = s.size();
    } else if (s[i] == '+' || s[i] == '-') {
      const std::string z = s.substr(i + 1);
      int oh = 0, om = 0;
      if (z.size() == 5 && z[2] == ':' && AllDigits(std::string_view(z).substr(0, 2)) &&
          AllDigits(std::string_view(z).substr(3, 2))) {
        oh = std::stoi(z.substr(0, 2));
        om = std::stoi(z.substr(3, 2));
      } else if ((z.size() == 4 || z.size() == 2) && AllDigits(z)) {
        oh = std::stoi(z.substr(0, 2));
        om = z.size() == 4 ? std::stoi(z.substr(2, 2)) : 0;
      } else {
        return false;
      }
      if (oh > 23 || om > 59) return false;
      offset_s = (s[i] == '+' ? 1 : -1) * (oh * 3600.0 + om * 60.0);
    } else {
      return false;
    }
  }
  *unix_s = static_cast<double>(days) * 86400.0 + h * 3600.0 + mi * 60.0 + sec - offset_s;
  return true;
}

std::string FormatIso8601Utc(double unix_s) {
  if (!std::isfinite(unix_s)) return "nan";
  const int64_t ms = std::llround(unix_s * 1000.0);
  int64_t days = ms / kDayMs;
  int64_t rem = ms % kDayMs;
  if (rem < 0) {
    rem += kDayMs;
    --days;
  }
  int y = 0, m = 0, d = 0;
  internal::CivilFromDays(days, &y, &m, &d);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", y, m, d,
                static_cast<int>(rem / 3600000), static_cast<int>(rem / 60000 % 60),
                static_cast<int>(rem / 1000 % 60), static_cast<int>(rem % 1000));
  return buf;
}

// ---- interpolation -------------------------------------------------------------------------

Status FixInterpolationOptions::Validate() const {
  if (!(std::isfinite(max_gap_s) && max_gap_s > 0)) {
    return Status::InvalidArgument("max_gap_s: " + Num(max_gap_s) + " must be finite and > 0");
  }
  return Status::Ok();
}

GnssFix InterpolateFix(const GnssLog& log, double t_s, const FixInterpolationOptions& options) {
  const std::vector<GnssLogPoint>& p = log.points;
  if (p.empty() || !std::isfinite(t_s) || t_s < p.front().utc_unix_s || t_s > p.back().utc_unix_s) {
    return GnssFix();
  }
  // First point later than t_s; t_s lies in [p[k-1], p[k]).
  const auto it = std::upper_bound(
      p.begin(), p.end(), t_s, [](double t, const GnssLogPoint& q) { return t < q.utc_unix_s; });
  if (it == p.end()) return p.back().fix;  // t_s == end
  const GnssLogPoint& b = *it;
  const GnssLogPoint& a = *(it - 1);
  if (t_s == a.utc_unix_s) return a.fix;
  if (b.utc_unix_s - a.utc_unix_s > options.max_gap_s) return GnssFix();
  const double u = (t_s - a.utc_unix_s) / (b.utc_unix_s - a.utc_unix_s);
  GnssFix f;
  f.lat_deg = a.fix.lat_deg + u * (b.fix.lat_deg - a.fix.lat_deg);
  double dlon = b.fix.lon_deg - a.fix.lon_deg;  // across the antimeridian the short way
  if (dlon > 180) dlon -= 360;
  if (dlon < -180) dlon += 360;
  f.lon_deg = a.fix.lon_deg + u * dlon;
  if (f.lon_deg >= 180) f.lon_deg -= 360;
  if (f.lon_deg < -180) f.lon_deg += 360;
  if (std::isfinite(a.fix.alt_m) && std::isfinite(b.fix.alt_m)) {
    f.alt_m = a.fix.alt_m + u * (b.fix.alt_m - a.fix.alt_m);
  }
  if (std::isfinite(a.fix.accuracy_m) && std::isfinite(b.fix.accuracy_m)) {
    f.accuracy_m = std::max(a.fix.accuracy_m, b.fix.accuracy_m);
  }
  return f;
}

}  // namespace mpr::map
