// The whole `mapimport` job as one library call: import a traversal from one layout, optionally
// lay a real GNSS track along it and/or add seeded GNSS noise, and write a manifest.
#pragma once

#include <string>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/import/derived_appearance.h"
#include "mpr/map/import/derived_gnss.h"
#include "mpr/map/import/import.h"
#include "mpr/map/import/video_import.h"

namespace mpr::map {

struct ImportJobOptions {
  /// Exactly one input: an OpenMPR folder, an image import, or any traversal LoadTraversal
  /// accepts (e.g. an existing manifest to re-derive).
  std::string openmpr;        ///< OpenMPR folder (ImportOpenMpr); empty = not this input.
  ImageImportOptions images;  ///< Used when images.images is non-empty.
  std::string traversal;      ///< Any layout (LoadTraversal); empty = not this input.
  VideoImportOptions video;   ///< Used when video.video is non-empty (ImportVideo).
  LoadOptions load;           ///< Image checks for the openmpr / traversal inputs.

  /// GNSS track CSV to lay along the traversal (DeriveGnssFromTrack); empty = none.
  std::string derive_track;
  DeriveTrackOptions derive;  ///< Derivation parameters.
  bool add_noise = false;     ///< Add seeded GNSS noise (AddGnssNoise) after any derivation.
  GnssNoiseOptions noise;     ///< Noise parameters.
  bool derive_night = false;  ///< Replace the color images by derived night versions.
  DerivedNightOptions night;  ///< Their parameters and folder (DeriveNightTraversal).

  std::string output;  ///< Manifest path to write (atomically); empty = do not write.

  /// Names the bad field: not exactly one input, invalid sub-options.
  Status Validate() const;
};

/// What a job produced (for the one-line summary).
struct ImportSummary {
  size_t frames = 0;
  size_t fixes = 0;
  bool depth = false;                ///< Every frame has depth.
  bool infrared = false;             ///< Every frame has infrared.
  std::vector<std::string> derived;  ///< DerivedNotes of the result.
  std::string details;               ///< Input-specific facts (VideoImportSummary::ToString).
  VideoImportSummary video;          ///< For a video input.

  /// "200 frames, 0 GNSS fixes, modalities color+depth" (+ "; derived GNSS" when derived,
  /// + "; <details>" when there are details).
  std::string ToString() const;
};

/// Runs the job. On success returns the traversal (warnings inside) after writing `output`.
Result<Traversal> RunImportJob(const ImportJobOptions& options, ImportSummary* summary = nullptr);

}  // namespace mpr::map
