// mapimport: turn an OpenMPR folder or an image list/folder (+ GNSS CSV, depth, infrared) into
// a traversal manifest (schemas/traversal_manifest.md), optionally with derived GNSS.
//
//   mapimport --openmpr DIR -o traversal.csv
//   mapimport --images LIST_OR_DIR [--gnss GNSS.csv] [--depth LIST] [--infrared LIST]
//             -o traversal.csv
//   mapimport --traversal ANY -o traversal.csv        (re-import, e.g. to add derived GNSS)
//   ... [--derive-gnss-track TRACK.csv [--derive-seed N] [--derive-speed-mps 1.4]
//        [--derive-fit-track]] [--gnss-noise-m SIGMA [--noise-seed N]
//        [--noise-correlation-s 30]] [--frame-interval-s 1] [--json]
#include <cstdio>

#include <nlohmann/json.hpp>

#include "mpr/map/core/file_util.h"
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
  openmpr->excludes(images)->excludes(traversal);
  images->excludes(traversal);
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
      ->check(CLI::PositiveNumber);
  app.add_option("--name", job.images.name, "Traversal name (default: list/folder name)");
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
      ->check(CLI::PositiveNumber)
      ->needs(track);
  app.add_flag("--derive-fit-track", job.derive.fit_to_track,
               "Spread the traversal over the whole track instead of using the speed")
      ->needs(track);
  auto* noise = app.add_option("--gnss-noise-m", job.noise.sigma_m,
                               "Add seeded Gauss-Markov GNSS noise with this per-axis 1-sigma, "
                               "metres (see schemas/traversal_manifest.md)")
                    ->check(CLI::NonNegativeNumber);
  app.add_option("--noise-seed", job.noise.seed, "Noise seed")->needs(noise);
  app.add_option("--noise-correlation-s", job.noise.correlation_time_s,
                 "Noise correlation time, seconds")
      ->check(CLI::PositiveNumber)
      ->needs(noise);
  bool json = false;
  app.add_flag("--json", json,
               "Print the summary as one JSON object on stdout (output, frames, fixes, depth, "
               "infrared, derived, warnings) instead of the one-line summary");
  return mpr::tools::RunTool(app, argc, argv, [&]() {
    if (job.openmpr.empty() && job.images.images.empty() && job.traversal.empty()) {
      return mpr::tools::Fail(
          "give an input: --openmpr DIR, --images LIST_OR_DIR or "
          "--traversal PATH (see --help)");
    }
    job.load.check_images = !no_check;
    job.load.decode_images = decode;
    job.images.load = job.load;
    job.derive.frame_interval_s = job.images.frame_interval_s;
    job.noise.frame_interval_s = job.images.frame_interval_s;
    job.add_noise = noise->count() > 0;
    mpr::map::InstallCleanupSignalHandlers();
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
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("wrote %s: %s\n", job.output.c_str(), summary.ToString().c_str());
    }
    return mpr::tools::kExitOk;
  });
}
