// mapimport: turn an OpenMPR folder or an image list/folder (+ GNSS CSV, depth, infrared) into
// a traversal manifest (schemas/traversal_manifest.md), optionally with derived GNSS.
//
//   mapimport --openmpr DIR -o traversal.csv
//   mapimport --images LIST_OR_DIR [--gnss GNSS.csv] [--depth LIST] [--infrared LIST]
//             -o traversal.csv
//   mapimport --traversal ANY -o traversal.csv        (re-import, e.g. to add derived GNSS)
//   mapimport --video FILE --gnss-log FILE [--gnss-format auto|gpx|nmea|csv|gpsbabel:FMT]
//             [--video-start-utc ISO8601] [--time-offset-s X]
//             (--every-s S [--keyframes [--keyframe-tolerance-s T]] | --every-m M)
//             --frames-dir DIR -o traversal.csv
//   ... [--derive-gnss-track TRACK.csv [--derive-seed N] [--derive-speed-mps 1.4]
//        [--derive-fit-track]] [--gnss-noise-m SIGMA [--noise-seed N]
//        [--noise-correlation-s 30]] [--frame-interval-s 1]
//        [--derive-night --derived-images-dir DIR [--night-seed N] [--night-exposure X]] [--json]
#include <cstdio>

#include <nlohmann/json.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/gnss_log.h"
#include "mpr/map/import/import_job.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  mpr::map::ImportJobOptions job;
  CLI::App app{
      "Import a traversal (OpenMPR folder, image list or folder with optional GNSS CSV) and "
      "write a traversal manifest. Warnings go to stderr, a one-line summary to stdout."};
  app.set_help_flag("-h,--help", "Print this help and exit");
  auto* openmpr = app.add_option("--openmpr", job.openmpr,
                                 "OpenMPR traversal folder (<prefix>color.png, depth.png, "
                                 "rightIR.png, of.txt)");
  auto* images = app.add_option("--images", job.images.images,
                                "Color images: a list file (one path per line) or a folder");
  auto* traversal = app.add_option("--traversal", job.traversal,
                                   "Any traversal (manifest, OpenMPR folder, image list/folder)");
  auto* video = app.add_option("--video", job.video.video,
                               "Video file (decoded with OpenCV/FFmpeg); needs --gnss-log, "
                               "--every-s or --every-m, and --frames-dir");
  openmpr->excludes(images)->excludes(traversal)->excludes(video);
  images->excludes(traversal)->excludes(video);
  traversal->excludes(video);
  auto* gnss_log = app.add_option("--gnss-log", job.video.gnss_log,
                                  "GNSS log of the video: GPX, NMEA 0183, our track CSV, or any "
                                  "format gpsbabel reads (FIT, KML, TCX, ...); with --images, "
                                  "photos are matched to it by EXIF capture time");
  app.add_flag("--gnss-from-exif", job.images.gnss_from_exif,
               "Photos' fixes and capture times from their EXIF geotags "
               "(ordered by capture time)")
      ->needs(images)
      ->excludes(gnss_log);
  std::string gnss_format = "auto";
  app.add_option("--gnss-format", gnss_format,
                 "Log format: auto, gpx, nmea, csv or gpsbabel:FMT (e.g. gpsbabel:garmin_fit)")
      ->needs(gnss_log);
  std::string start_utc;
  app.add_option("--video-start-utc", start_utc,
                 "UTC time of the first frame, ISO 8601 (default: the MP4/MOV creation time)")
      ->needs(video);
  auto* time_offset = app.add_option("--time-offset-s", job.video.time_offset_s,
                                     "Seconds added to the camera clock's times: every "
                                     "video frame's, and a photo's EXIF DateTimeOriginal (with "
                                     "or without an offset tag; a GPS time stamp is satellite "
                                     "time and is not shifted)");
  auto* every_s = app.add_option("--every-s", job.video.every_s,
                                 "Keep one frame per this many seconds of video")
                      ->check(mpr::tools::FinitePositive())
                      ->needs(video);
  auto* every_m = app.add_option("--every-m", job.video.every_m,
                                 "Keep one frame per this many metres walked (from the fixes; "
                                 "time fallback where there is none)")
                      ->check(mpr::tools::FinitePositive())
                      ->needs(video);
  every_s->excludes(every_m);
  auto* keyframes = app.add_flag("--keyframes", job.video.at_keyframes,
                                 "With --every-s: take the keyframe nearest each S-second mark "
                                 "(within --keyframe-tolerance-s; else the exact frame) and decode "
                                 "only keyframes and those exact frames (faster)")
                        ->needs(every_s);
  app.add_option("--keyframe-tolerance-s", job.video.keyframe_tolerance_s,
                 "With --keyframes: farthest a keyframe may be from its mark, seconds, in (0, S/2] "
                 "(default S/2)")
      ->check(mpr::tools::FinitePositive())
      ->needs(keyframes);
  app.add_option("--fallback-every-s", job.video.fallback_every_s,
                 "With --every-m: seconds between kept frames where there is no fix")
      ->check(mpr::tools::FinitePositive())
      ->needs(every_m);
  app.add_option("--max-gap-s", job.video.interpolation.max_gap_s,
                 "Longest log gap, seconds, across which a fix is interpolated (default 10)")
      ->check(mpr::tools::FinitePositive())
      ->needs(gnss_log);
  app.add_option("--hdop-uere-m", job.video.log.uere_m,
                 "accuracy_m = HDOP * this (metres, default 5) when the log has no GST")
      ->check(CLI::Range(1e-3, 100.0))
      ->needs(gnss_log);
  app.add_option("--max-speed-mps", job.video.log.max_speed_mps,
                 "A log point farther from both neighbours than this speed allows (they agreeing "
                 "with each other) is a glitch and skipped; a jump the log stays at is kept, "
                 "with a warning (m/s, default 150)")
      ->check(CLI::Range(1e-3, 1e4))
      ->needs(gnss_log);
  app.add_option("--nmea-date", job.video.log.nmea_date,
                 "UTC date YYYY-MM-DD for NMEA logs without RMC sentences")
      ->needs(gnss_log);
  app.add_option("--frames-dir", job.video.frames_dir,
                 "Folder for the kept frames (created; files named by frame time)")
      ->needs(video);
  app.add_option("--frame-format", job.video.image_format, "Frame image format: jpg or png")
      ->check(CLI::IsMember({"jpg", "png"}))
      ->needs(video);
  app.add_option("--jpeg-quality", job.video.jpeg_quality, "JPEG quality of the frames, 1-100")
      ->check(CLI::Range(1, 100))
      ->needs(video);
  app.add_option("--derived-note", job.video.derived_note,
                 "Label the import as derived (e.g. a made-up video): the text goes into the "
                 "manifest's '# derived:' line")
      ->needs(video);
  app.add_flag("--skip-bad-frames", job.video.skip_bad_frames,
               "Keep the frames before the damage of a truncated or damaged video")
      ->needs(video);
  app.add_option("--gnss", job.images.gnss_csv,
                 "GNSS CSV naming each image (frame_file,lat_deg,lon_deg[,alt_m,accuracy_m,"
                 "timestamp_s])")
      ->needs(images);
  app.add_option("--depth", job.images.depth, "Depth images (list or folder), paired by order")
      ->needs(images);
  app.add_option("--infrared", job.images.infrared,
                 "Infrared images (list or folder), paired by order")
      ->needs(images);
  app.add_option("--frame-interval-s", job.images.frame_interval_s,
                 "Seconds between frames (timestamps when none; derived-GNSS spacing)")
      ->check(mpr::tools::FinitePositive());
  app.add_option("--name", job.images.name,
                 "Traversal name in the manifest's first line (default: list/folder name); a "
                 "label: mapbuild names a segment by the manifest's file name, so choose -o");
  app.add_option("-o,--output", job.output, "Manifest to write (.csv)")->required();
  bool no_check = false, decode = false;
  app.add_flag("--no-check-images", no_check, "Only check that image files exist");
  app.add_flag("--decode-images", decode, "Fully decode every image (slow; catches truncation)");
  auto* track = app.add_option("--derive-gnss-track", job.derive_track,
                               "Lay this real GNSS track (utc_unix_s,lat,lon,alt_m,speed_mps) "
                               "along the traversal; labelled as derived");
  app.add_option("--derive-seed", job.derive.seed,
                 "Start point on the track: 0 = its beginning, else a seeded random offset")
      ->needs(track);
  app.add_option("--derive-speed-mps", job.derive.speed_mps,
                 "Walking speed along the track, m/s (spacing = speed * frame interval)")
      ->check(mpr::tools::FinitePositive())
      ->needs(track);
  app.add_flag("--derive-fit-track", job.derive.fit_to_track,
               "Spread the traversal over the whole track instead of using the speed")
      ->needs(track);
  auto* noise = app.add_option("--gnss-noise-m", job.noise.sigma_m,
                               "Add seeded Gauss-Markov GNSS noise with this per-axis 1-sigma, "
                               "metres (see schemas/traversal_manifest.md)")
                    ->check(mpr::tools::FiniteNonNegative());
  app.add_option("--noise-seed", job.noise.seed, "Noise seed")->needs(noise);
  app.add_option("--noise-correlation-s", job.noise.correlation_time_s,
                 "Noise correlation time, seconds")
      ->check(mpr::tools::FinitePositive())
      ->needs(noise);
  auto* night = app.add_flag("--derive-night", job.derive_night,
                             "Replace the color images by a seeded low-light model of the same "
                             "camera at night (darker, orange light, sensor noise, auto gain), "
                             "written to --derived-images-dir; labelled as derived");
  app.add_option("--derived-images-dir", job.night.frames_dir,
                 "Folder for the derived night images")
      ->needs(night);
  app.add_option("--night-seed", job.night.seed, "Night noise seed (frame k uses seed + k)")
      ->needs(night);
  app.add_option("--night-exposure", job.night.exposure,
                 "Scene light relative to the day images, (0, 1]")
      ->needs(night);
  bool json = false;
  app.add_flag("--json", json,
               "Print the summary as one JSON object on stdout (output, frames, fixes, depth, "
               "infrared, derived, warnings) instead of the one-line summary");
  return mpr::tools::RunTool(app, argc, argv, [&]() {
    // The manifest must not replace a file this run reads (the video, a log, a list, a track).
    if (mpr::map::Status s = mpr::tools::CheckOutputs(
            {{"-o", job.output}},
            {job.openmpr, job.traversal, job.images.images, job.images.gnss_csv, job.images.depth,
             job.images.infrared, job.video.video, job.video.gnss_log, job.derive_track});
        !s.ok()) {
      return mpr::tools::Fail(s);
    }
    if (job.openmpr.empty() && job.images.images.empty() && job.traversal.empty() &&
        job.video.video.empty()) {
      return mpr::tools::Fail(
          "give an input: --openmpr DIR, --images LIST_OR_DIR, --traversal PATH or "
          "--video FILE --gnss-log FILE (see --help)");
    }
    if (!job.video.video.empty()) {
      if (job.video.gnss_log.empty()) return mpr::tools::Fail("--video needs --gnss-log FILE");
      if (every_s->count() + every_m->count() != 1) {
        return mpr::tools::Fail("--video needs one of --every-s S or --every-m M");
      }
      if (job.video.frames_dir.empty()) return mpr::tools::Fail("--video needs --frames-dir DIR");
      mpr::map::Status f = mpr::map::ParseGnssLogFormat(gnss_format, &job.video.log.format,
                                                        &job.video.log.gpsbabel_format);
      if (!f.ok()) return mpr::tools::Fail(f);
      if (!start_utc.empty() &&
          !mpr::map::ParseIso8601Utc(start_utc, &job.video.video_start_utc_s)) {
        return mpr::tools::Fail("--video-start-utc " + mpr::map::Quote(start_utc) +
                                " is not an ISO 8601 time (e.g. 2024-05-01T09:30:00Z)");
      }
      if (job.video.name.empty()) job.video.name = job.images.name;
    } else if (!job.video.gnss_log.empty()) {
      if (job.images.images.empty())
        return mpr::tools::Fail("--gnss-log needs --video or --images");
      if (!job.images.gnss_csv.empty()) {
        return mpr::tools::Fail("--gnss-log and --gnss are alternatives: give one");
      }
      mpr::map::Status f = mpr::map::ParseGnssLogFormat(gnss_format, &job.video.log.format,
                                                        &job.video.log.gpsbabel_format);
      if (!f.ok()) return mpr::tools::Fail(f);
      job.images.gnss_log = job.video.gnss_log;
      job.images.log = job.video.log;
      job.images.interpolation = job.video.interpolation;
      job.images.time_offset_s = job.video.time_offset_s;  // the photos' camera clock
      job.video = mpr::map::VideoImportOptions();
    }
    if (time_offset->count() > 0) {
      if (job.video.video.empty() && job.images.gnss_log.empty() && !job.images.gnss_from_exif) {
        return mpr::tools::Fail(
            "--time-offset-s goes with --video, --gnss-log or --gnss-from-exif");
      }
      if (job.images.gnss_from_exif) job.images.time_offset_s = job.video.time_offset_s;
    }
    if (job.images.gnss_from_exif && !job.images.gnss_csv.empty()) {
      return mpr::tools::Fail("--gnss-from-exif and --gnss are alternatives: give one");
    }
    job.load.check_images = !no_check;
    job.load.decode_images = decode;
    job.images.load = job.load;
    job.derive.frame_interval_s = job.images.frame_interval_s;
    job.noise.frame_interval_s = job.images.frame_interval_s;
    job.add_noise = noise->count() > 0;
    if (job.derive_night && job.night.frames_dir.empty()) {
      return mpr::tools::Fail("--derive-night needs --derived-images-dir DIR");
    }
    mpr::map::ImportSummary summary;
    mpr::map::Result<mpr::map::Traversal> t = mpr::map::RunImportJob(job, &summary);
    if (!t.ok()) return mpr::tools::Fail(t.status());
    for (const std::string& w : t->warnings) mpr::tools::Warn(w);
    for (const std::string& d : summary.derived) std::fprintf(stderr, "note: %s\n", d.c_str());
    if (json) {
      const nlohmann::json j = {{"output", job.output},         {"frames", summary.frames},
                                {"fixes", summary.fixes},       {"depth", summary.depth},
                                {"infrared", summary.infrared}, {"derived", summary.derived},
                                {"warnings", t->warnings}};
      nlohmann::json out = j;
      if (!job.video.video.empty()) {
        const mpr::map::VideoImportSummary& v = summary.video;
        out["video"] = {{"start_utc", mpr::map::FormatIso8601Utc(v.video_start_utc_s)},
                        {"start_from", v.start_from},
                        {"fps", mpr::map::NumOrNull(v.fps)},
                        {"width", v.width},
                        {"height", v.height},
                        {"container_frames", v.container_frames},
                        {"container_frames_exact", v.container_frames_exact},
                        {"video_frames", v.video_frames},
                        {"decoded", v.decoded},
                        {"frame_choice", v.frame_choice},
                        {"keyframes", v.keyframes},
                        {"exact_marks", v.exact_marks},
                        {"kept", v.kept},
                        {"with_fix", v.with_fix},
                        {"outside_log", v.outside_log},
                        {"in_gap", v.in_gap},
                        {"truncated", v.truncated},
                        {"log_format", v.log_format},
                        {"log_points", v.log_points},
                        {"log_details", v.log_details}};
      }
      std::printf("%s\n", mpr::map::JsonText(out).c_str());
    } else {
      std::printf("wrote %s: %s\n", job.output.c_str(), summary.ToString().c_str());
    }
    return mpr::tools::kExitOk;
  });
}
