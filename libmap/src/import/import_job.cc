#include "mpr/map/import/import_job.h"

namespace mpr::map {

Status ImportJobOptions::Validate() const {
  const int inputs =
      !openmpr.empty() + !images.images.empty() + !traversal.empty() + !video.video.empty();
  if (inputs != 1) {
    return Status::InvalidArgument(
        "input: give exactly one of an OpenMPR folder, an image list/folder, a traversal or a "
        "video (" +
        std::to_string(inputs) + " given)");
  }
  if (images.images.empty() &&
      (!images.gnss_csv.empty() || !images.depth.empty() || !images.infrared.empty())) {
    return Status::InvalidArgument(
        "images: GNSS CSV, depth and infrared lists go with an image list/folder input");
  }
  if (!images.images.empty()) MPR_RETURN_IF_ERROR(images.Validate());
  if (!video.video.empty()) {
    Status s = video.Validate();
    if (!s.ok()) return s.WithContext("video");
  }
  MPR_RETURN_IF_ERROR(load.Validate());
  if (!derive_track.empty()) {
    Status s = derive.Validate();
    if (!s.ok()) return s.WithContext("derive");
  }
  if (add_noise) {
    Status s = noise.Validate();
    if (!s.ok()) return s.WithContext("noise");
  }
  if (derive_night) MPR_RETURN_IF_ERROR(night.Validate());
  return Status::Ok();
}

std::string ImportSummary::ToString() const {
  std::string s = std::to_string(frames) + " frames, " + std::to_string(fixes) +
                  " GNSS fixes, modalities color";
  if (depth) s += "+depth";
  if (infrared) s += "+infrared";
  if (!derived.empty()) s += "; derived data (" + std::to_string(derived.size()) + " step(s))";
  if (!details.empty()) s += "; " + details;
  return s;
}

Result<Traversal> RunImportJob(const ImportJobOptions& options, ImportSummary* summary) {
  MPR_RETURN_IF_ERROR(options.Validate());
  VideoImportSummary video_summary;
  Result<Traversal> loaded = !options.openmpr.empty() ? ImportOpenMpr(options.openmpr, options.load)
                             : !options.images.images.empty() ? ImportImages(options.images)
                             : !options.video.video.empty()
                                 ? ImportVideo(options.video, &video_summary)
                                 : LoadTraversal(options.traversal, options.load);
  if (!loaded.ok()) return loaded.status();
  Traversal t = std::move(loaded).value();
  if (!options.derive_track.empty()) {
    MPR_ASSIGN_OR_RETURN(GnssTrack track, ReadGnssTrack(options.derive_track));
    MPR_RETURN_IF_ERROR(DeriveGnssFromTrack(track, options.derive, &t));
  }
  if (options.add_noise) MPR_RETURN_IF_ERROR(AddGnssNoise(options.noise, &t));
  if (options.derive_night) MPR_RETURN_IF_ERROR(DeriveNightTraversal(options.night, &t));
  if (!options.output.empty()) MPR_RETURN_IF_ERROR(WriteManifest(t, options.output));
  if (summary) {
    summary->frames = t.frames.size();
    summary->fixes = t.NumFixes();
    summary->depth = t.HasDepth();
    summary->infrared = t.HasInfrared();
    summary->derived = DerivedNotes(t);
    if (options.images.gnss_from_exif || !options.images.gnss_log.empty()) {
      summary->details = std::to_string(t.frames.size() - t.NumFixes()) +
                         " photo(s) without a fix (" +
                         (options.images.gnss_from_exif ? "no EXIF GPS position"
                                                        : "outside the log or in its gaps") +
                         ")";
    }
    if (!options.video.video.empty()) {
      summary->details = video_summary.ToString();
      summary->video = video_summary;
    }
  }
  return t;
}

}  // namespace mpr::map
