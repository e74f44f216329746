// Private to the descriptor library: what its extractors (gist, ldb, bow) share.
#pragma once

#include <string>

#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {

/// An extractor of one channel at the working image size: holds the channel's canonical name,
/// its modality and its kind's facts (what Extractor's accessors return) and checks each input
/// image against them. Subclasses compute the descriptor. Immutable; thread-safe.
class ChannelExtractor : public Extractor {
 public:
  const std::string& channel() const final { return name_; }
  const KindFacts& facts() const final { return facts_; }
  Modality modality() const final { return modality_; }

 protected:
  /// `facts` is borrowed: an entry of the kind table, which lives as long as the program.
  ChannelExtractor(const ChannelName& channel, const KindFacts& facts,
                   const ExtractorContext& context)
      : name_(channel.ToString()),
        modality_(channel.modality),
        facts_(facts),
        width_(context.image_width),
        height_(context.image_height) {}

  /// CheckExtractorInput for this channel: the modality's image type at the working size.
  Status CheckInput(const cv::Mat& image) const {
    return CheckExtractorInput(name_, image, modality_, width_, height_);
  }

 private:
  std::string name_;
  Modality modality_;
  const KindFacts& facts_;
  int width_, height_;  // Working image size, px.
};

}  // namespace mpr::match
