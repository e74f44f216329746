// GNSS receiver logs as surveyors record them: GPX 1.0/1.1, NMEA 0183 (GGA, RMC, GST), our own
// track CSV, and every format the `gpsbabel` program reads (FIT, KML, TCX, u-blox, ...), all
// read into one time-ordered list of fixes; plus time interpolation of a fix between log points.
//
// Thread-safety: the free functions are stateless and thread-safe; an NmeaParser object is not
// (use one per stream). Nothing here prints. Errors name the file and the line (NMEA, CSV) or
// XML element (GPX).
//
// Accuracy. GnssFix::accuracy_m is a 1-sigma horizontal accuracy. Logs rarely carry one:
//  - NMEA GST gives the 1-sigma latitude and longitude errors (metres); accuracy_m =
//    sqrt(sd_lat^2 + sd_lon^2) (the horizontal RMS, "DRMS").
//  - Otherwise an HDOP (NMEA GGA field 8, GPX <hdop>) is converted as
//    accuracy_m = HDOP * uere_m (GnssLogOptions::uere_m, default 5 m): the horizontal RMS error
//    is the HDOP times the 1-sigma user-equivalent range error. 5 m is a textbook value for a
//    single-frequency code receiver (a modelling choice, not a measurement of any log here); an
//    RTK or SBAS receiver is much better, so prefer GST when the receiver writes it.
//  - Without either, accuracy_m is NaN (unknown). Nothing is invented.
// Altitude. NMEA GGA: altitude above mean sea level + geoid separation = height above the
// WGS84 ellipsoid (GnssFix's datum). GPX: <ele> (+ <geoidheight> when present, which makes it
// ellipsoidal); without <geoidheight> the value is as written (GPX does not fix the datum; most
// loggers write height above sea level, which differs from the ellipsoid by up to ~100 m).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

/// One time-stamped position of a log.
struct GnssLogPoint {
  double utc_unix_s = kNaN;  ///< UTC, seconds since 1970-01-01 (leap seconds not counted).
  GnssFix fix;               ///< Valid lat/lon; alt_m / accuracy_m NaN when unknown.
  double hdop = kNaN;        ///< Horizontal dilution of precision, NaN when the log has none.
  /// NMEA GGA fix quality (1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, ...), GPX <fix> mapped
  /// to 1 (2d/3d), 2 (dgps); -1 when the log does not say.
  int fix_quality = -1;
};

/// Formats a log may be read as.
enum class GnssLogFormat {
  kAuto,      ///< Decided from the content (ReadGnssLog documents the rules).
  kGpx,       ///< GPX 1.0 / 1.1 track points.
  kNmea,      ///< NMEA 0183 text.
  kCsv,       ///< Our track CSV (utc_unix_s,lat,lon[,alt_m,accuracy_m,hdop,...]).
  kGpsbabel,  ///< Converted by the gpsbabel program (GnssLogOptions::gpsbabel_format).
};

/// Parses "auto", "gpx", "nmea", "csv" or "gpsbabel:FMT" (FMT = a gpsbabel input format name,
/// e.g. garmin_fit, kml, gtrnctr, ubx). `gpsbabel_format` receives FMT. Error names the text.
Status ParseGnssLogFormat(const std::string& text, GnssLogFormat* format,
                          std::string* gpsbabel_format);

/// How to read a log.
struct GnssLogOptions {
  GnssLogFormat format = GnssLogFormat::kAuto;  ///< kAuto = detect from the content.
  /// gpsbabel input format for kGpsbabel (e.g. "garmin_fit"); for kAuto it is chosen from the
  /// file extension (.fit garmin_fit, .kml kml, .tcx gtrnctr, .ubx ubx, .gdb gdb, .igc igc,
  /// .sbp sbp, .nvm nvm).
  std::string gpsbabel_format;
  /// The gpsbabel program: a path, or a name looked up in PATH. Default is Debian's package.
  std::string gpsbabel_program = "gpsbabel";
  /// 1-sigma user-equivalent range error, metres, in (0, 100]: accuracy_m = HDOP * uere_m
  /// when the log has an HDOP but no GST (see the file comment).
  double uere_m = 5.0;
  /// UTC date "YYYY-MM-DD" for NMEA logs without RMC sentences (GGA carries only the time of
  /// day); empty = take dates from RMC only (GGA epochs before the first RMC are skipped).
  std::string nmea_date;
  /// Glitches: from the last point kept, a point the log could not reach at this speed (plus
  /// kGlitchSlackM) starts a glitch burst if a later point within kGlitchWindowS is reachable
  /// again (the burst is dropped, counted and warned about: a lost lock, a 0,0 position), or a
  /// jump the log stays at for kGlitchWindowS and goes on past (kept, with a warning; one the
  /// log ends in is dropped). The first point kept is the first of three in a row that agree.
  /// This catches errors of hundreds of metres and more; smaller multipath errors are within
  /// what GNSS noise between close epochs can be and are left to the fixes' accuracy. Metres
  /// per second, in (0, 10000]; the default is above any surveying vehicle (a high-speed train
  /// runs at 83 m/s).
  double max_speed_mps = 150.0;

  /// Names the bad field.
  Status Validate() const;
};

/// Distance a point may lie beyond what max_speed_mps allows before it counts as a glitch,
/// metres: GNSS noise between close epochs (10 Hz) looks like a high speed.
inline constexpr double kGlitchSlackM = 100.0;
/// Longest glitch burst, seconds: a receiver without a lock for longer gives no fixes rather
/// than wrong ones, so a longer departure that comes back is taken as the walk's.
inline constexpr double kGlitchWindowS = 10.0;

/// Why NMEA lines were not used (NmeaParser::counts()).
struct NmeaCounts {
  int64_t lines = 0;           ///< Lines fed (blank lines not counted).
  int64_t used = 0;            ///< GGA / RMC / GST sentences that went into an epoch.
  int64_t bad_checksum = 0;    ///< '*hh' present but wrong: skipped.
  int64_t no_checksum = 0;     ///< No '*hh' (required for GGA/RMC/GST): skipped.
  int64_t malformed = 0;       ///< Not '$'/'!'..., bad fields, bad coordinates: skipped.
  int64_t other_talker = 0;    ///< GGA/RMC/GST from a talker other than GP/GN/GL/GA/GB/BD/GQ.
  int64_t other_sentence = 0;  ///< Well-formed sentences of other types (GSA, GSV, VTG, ...).
  /// Epochs with no measured fix: RMC status V or mode N/E/M/S (not valid, estimated, manual,
  /// simulator), GGA fix quality 0, 6 (dead reckoning), 7 (manual) or 8 (simulator); also
  /// sentences without a time before a first lock. Skipped.
  int64_t void_fix = 0;
  int64_t no_date = 0;    ///< Epochs before any date was known: skipped.
  int64_t backwards = 0;  ///< Epochs not later than the previous fix: skipped.
  /// Live streams (NmeaParserOptions::live): epochs earlier than the previous fix, kept.
  int64_t stepped_back = 0;
  int64_t fixes = 0;  ///< Fixes produced.

  /// "3413 fixes from 10241 lines; skipped: 2 bad checksum, 1 malformed, ..." (zero counts
  /// left out).
  std::string ToString() const;
};

/// Incremental NMEA 0183 reader, one line at a time (files and live serial streams alike).
///
/// Sentences: GGA (position, fix quality, HDOP, altitude + geoid separation), RMC (position,
/// status, date), GST (position error sigmas), from talkers GP, GN, GL, GA, GB. The checksum
/// ('*' + two hex digits, XOR of the characters between '$' and '*') is required and verified.
/// Coordinates are `ddmm.mmmm` / `dddmm.mmmm` with N/S/E/W (NmeaToDegrees, algorithm.md
/// section 1). Sentences with the same time of day form one epoch; an epoch is complete (and
/// its fix emitted) when a sentence with another time of day arrives, or on Flush(). Position,
/// altitude and HDOP come from GGA when the epoch has one, else from RMC. An epoch is skipped
/// (and counted) when any of its sentences says "no fix" (RMC status V, GGA quality 0), when no
/// UTC date is known yet (dates come from RMC, or NmeaParserOptions::date; the time of day
/// rolling back by more than 12 h advances the date by one day), or when it is not later than
/// the previous fix. Not thread-safe; one object per stream.
struct NmeaParserOptions {
  double uere_m = 5.0;  ///< HDOP -> accuracy_m factor, metres, in (0, 100] (see the file comment).
  std::string date;     ///< "YYYY-MM-DD" before any RMC date arrives; empty = none.
  /// Keep the text of the first few skipped lines (reason and line number) in warnings().
  int max_warnings = 5;
  /// A live receiver rather than a log: an epoch whose UTC time is before the previous fix's
  /// (the receiver restarted, or corrected a wrong clock) is kept, counted in
  /// NmeaCounts::stepped_back with a warning, where a log skips it (a log's times increase).
  /// An epoch at the same time as the previous fix is skipped either way.
  bool live = false;

  Status Validate() const;
};

class NmeaParser {
 public:
  /// Precondition: options.Validate().ok() (an invalid date is treated as none).
  explicit NmeaParser(const NmeaParserOptions& options = {});

  /// Feeds one line (trailing CR/LF allowed; leading garbage before '$' is malformed). Fixes of
  /// epochs completed by this line are appended to *out. `line_number` (1-based, 0 = unknown)
  /// is used in warnings only.
  void FeedLine(std::string_view line, std::vector<GnssLogPoint>* out, int64_t line_number = 0);
  /// Completes the pending epoch (end of file, or a live caller that wants the latest fix now).
  void Flush(std::vector<GnssLogPoint>* out);

  const NmeaCounts& counts() const { return counts_; }
  /// UTC of the first epoch of the latest run of dated epochs (with a fix or void: a receiver
  /// before lock) in which no epoch is more than kMaxEpochJumpS later or at all earlier than
  /// the one before; NaN before a dated epoch. Where a recorded log's current stretch starts:
  /// void epochs a receiver dates with a placeholder before lock (many send 1980-01-06) start
  /// a run of their own, which the first correctly dated epoch ends.
  double run_start_utc_s() const { return run_start_utc_s_; }
  static constexpr double kMaxEpochJumpS = 600.0;
  /// "line N: <reason>" for the first options.max_warnings skipped lines.
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  struct Epoch {
    bool active = false;
    int64_t tod_ms = 0;  // time of day, milliseconds
    bool has_gga = false, has_rmc = false, has_gst = false, void_fix = false;
    GnssLogPoint gga, rmc;
    int64_t rmc_day = -1;  // days since 1970 from RMC
    double sd_lat_m = kNaN, sd_lon_m = kNaN;
    int64_t sentences = 0;
  };
  void Skip(int64_t* counter, int64_t line_number, const std::string& why);
  void Complete(std::vector<GnssLogPoint>* out);

  NmeaParserOptions options_;
  NmeaCounts counts_;
  std::vector<std::string> warnings_;
  Epoch epoch_;
  int64_t day_ = -1;          // current UTC day (days since 1970), -1 = unknown
  int64_t last_tod_ms_ = -1;  // time of day of the last completed epoch
  double last_time_s_ = kNaN;
  double run_start_utc_s_ = kNaN;
  double last_epoch_utc_s_ = kNaN;  // the latest dated epoch, fix or void
};

/// A whole log, time-ordered.
struct GnssLog {
  std::string source;  ///< Absolute path of the file read.
  std::string format;  ///< "gpx", "nmea", "csv" or "gpsbabel:<fmt>".
  /// Strictly increasing utc_unix_s, each with a valid fix. Points without a time, time
  /// glitches (a point later than the one after it while the points around it are in order:
  /// a clock that jumped ahead once), points not later than their predecessor, or position
  /// glitches (GnssLogOptions::max_speed_mps) are dropped and counted (skipped). A log of
  /// which more than half the points are earlier than their predecessor is an error (it is
  /// not in time order); repeated times are only dropped. (NMEA: the parser drops an epoch
  /// not later than the fix before it, NmeaCounts::backwards.)
  std::vector<GnssLogPoint> points;
  int64_t skipped = 0;                ///< Points / sentences / rows not used, all reasons.
  std::string details;                ///< Per-format counts (NmeaCounts::ToString for NMEA).
  std::vector<std::string> warnings;  ///< "<file>:<line>: <text>" for the first few skips.

  double start_s() const { return points.empty() ? kNaN : points.front().utc_unix_s; }
  double end_s() const { return points.empty() ? kNaN : points.back().utc_unix_s; }
};

/// Reads a log. kAuto decides from the content: text starting (after a byte-order mark and
/// white space) with '<' and holding "<gpx" -> GPX; one of the first 50 lines holding a '$'
/// sentence "$..GGA," / "$..RMC," -> NMEA; a first non-comment line that is a CSV header with a
/// lat/lat_deg column -> CSV; otherwise the extension chooses a gpsbabel format (see
/// GnssLogOptions::gpsbabel_format), else an error naming the file and the formats tried.
/// Errors: unreadable file, no usable point ("<file>: no usable fix (<counts>)"), malformed
/// XML/CSV (file:line / element), gpsbabel missing or failing (its stderr is quoted).
Result<GnssLog> ReadGnssLog(const std::string& path, const GnssLogOptions& options = {});

/// GPX 1.0 / 1.1 (pugixml): every <trkpt> of every <trk>/<trkseg>, the segments in the order of
/// their first times (devices that list the newest track first), points in document order (GPX
/// without track points but with <rtept>/<wpt> is an error saying so; routes and waypoints are
/// plans, not recordings). Reads lat/lon attributes, <ele>, <geoidheight>, <time> (ISO 8601,
/// 'Z' or +hh:mm offset, fractions allowed), <hdop>, <fix> (none -> point skipped as no fix).
/// A point without <time> is skipped and counted. Errors name the element by its path and
/// index ("trk[1]/trkseg[2]/trkpt[17]": lat 'x' is not a number).
Result<GnssLog> ReadGpxLog(const std::string& path, const GnssLogOptions& options = {});

/// NMEA 0183 text read through NmeaParser line by line.
Result<GnssLog> ReadNmeaLog(const std::string& path, const GnssLogOptions& options = {});

/// Our CSV: a header with utc_unix_s (or timestamp_s; or, in milliseconds, utc_ms or utc_unix_ms
/// as a u-blox receiver's CSV log has it: seconds win where both are present), lat (or
/// lat_deg), lon (or lon_deg), and optionally alt_m, accuracy_m, hdop; other columns
/// (speed_mps, t_boot_s, ...) are ignored. This is the layout of datasets/gnss_tracks/*/
/// track.csv. Rows with empty lat/lon are skipped.
Result<GnssLog> ReadCsvLog(const std::string& path, const GnssLogOptions& options = {});

/// Runs `gpsbabel -i <fmt> -f <path> -o gpx,gpxver=1.1 -F <tmp>/log.gpx` in a temporary folder
/// (removed afterwards) and reads the GPX. Errors: gpsbabel not installed ("gpsbabel not found:
/// install the Debian package gpsbabel"), non-zero exit (its stderr quoted).
Result<GnssLog> ReadGpsbabelLog(const std::string& path, const std::string& gpsbabel_format,
                                const GnssLogOptions& options = {});

/// Parses an ISO 8601 UTC time ("2020-10-07T12:46:37.7Z", "...+02:00", "... 12:46:37" with a
/// space, no zone = UTC) to Unix seconds. False on malformed text or out-of-range fields.
bool ParseIso8601Utc(const std::string& text, double* unix_s);
/// Unix seconds -> "2020-10-07T12:46:37.700Z" (milliseconds).
std::string FormatIso8601Utc(double unix_s);

/// How a fix is interpolated in time.
struct FixInterpolationOptions {
  /// The longest gap between two log points, seconds, > 0, across which a position is
  /// interpolated; inside a longer gap (tunnel, indoors, receiver off) a frame gets no fix.
  /// Default 10 s: longer than the 1-8 s of "smart recording" loggers on a straight stretch,
  /// short enough that a walker (1.4 m/s) moves at most 14 m, inside the matcher's 15 m gate.
  double max_gap_s = 10.0;

  Status Validate() const;
};

/// The fix at time `t_s` (UTC Unix seconds): linear in time between the two log points around
/// it (lat/lon linear in degrees, which over one gap of metres is exact to well under a
/// millimetre; altitude linear when both ends have one; accuracy the larger of the two, NaN
/// when either is unknown). A time equal to a point gives that point. No fix (invalid GnssFix)
/// outside [log.start_s(), log.end_s()] or inside a gap longer than options.max_gap_s.
/// Thread-safe; O(log n).
GnssFix InterpolateFix(const GnssLog& log, double t_s, const FixInterpolationOptions& options);

}  // namespace mpr::map
