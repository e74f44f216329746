// mapeval: evaluation commands. `mapeval descriptors` prints the single-frame recall@1 of
// descriptor channels and of the SeqSLAM-style SAD baseline (mpr::match::EvaluateDescriptors).
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>

#include "mapeval_matcher.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/eval/descriptor_eval.h"
#include "tool_common.h"

namespace {

int ParseSize(const std::string& text, const char* option, int* w, int* h) {
  char x = 0;
  std::istringstream in(text);
  if (!(in >> *w >> x >> *h) || x != 'x' || !in.eof()) {
    return mpr::tools::Fail(std::string(option) + ": expected WxH such as 320x240, got '" + text +
                            "'");
  }
  return mpr::tools::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"mapeval: evaluate place-recognition components on real traversals"};
  app.require_subcommand(1);

  // ---- mapeval descriptors
  mpr::match::DescriptorEvalOptions d;
  std::string image_size = "320x240", sad_size = "64x32", params_json, params_file;
  bool json = false, quiet = false;
  CLI::App* desc = app.add_subcommand(
      "descriptors",
      "Single-frame recall@1 per descriptor channel (best database match within +-tolerance "
      "frames of the ground truth), with a down-sampled SAD baseline (SeqSLAM-style) in the "
      "same run");
  desc->add_option("--database", d.database, "Database traversal (manifest, folder or list)")
      ->required();
  desc->add_option("--query", d.query, "Query traversal")->required();
  desc->add_option("--ground-truth", d.ground_truth,
                   "Ground truth (query_index,db_index... CSV, or OpenMPR of.txt)")
      ->required();
  desc->add_option("--tolerance", d.tolerance, "Accepted distance to the ground truth, frames")
      ->capture_default_str();
  desc->add_option("--channels", d.channels,
                   "Channels <kind>/<modality>, comma-separated (the baseline 'sad' is always "
                   "added)")
      ->delimiter(',')
      ->capture_default_str();
  desc->add_option("--image-size", image_size, "Working image size WxH, pixels")
      ->capture_default_str();
  desc->add_option("--channel-params", params_json,
                   "Extractor params as JSON keyed by channel, e.g. "
                   "'{\"gist/color\":{\"internal_width\":64}}'; cnn/color params without "
                   "model_path apply over the shipped network's options");
  desc->add_option("--channel-params-file", params_file, "Same, read from a JSON file")
      ->check(CLI::ExistingFile);
  desc->add_option("--sad-size", sad_size, "Baseline down-sampled size WxH")->capture_default_str();
  desc->add_option("--sad-patch", d.sad.patch, "Baseline patch-normalisation block, px (0 = off)")
      ->capture_default_str();
  desc->add_option("--vocab-branching", d.vocabulary.branching,
                   "BoW vocabulary (trained from the database) branching factor")
      ->capture_default_str();
  desc->add_option("--vocab-depth", d.vocabulary.depth, "BoW vocabulary depth")
      ->capture_default_str();
  desc->add_option("--vocab-seed", d.vocabulary.seed, "BoW vocabulary seed")->capture_default_str();
  desc->add_flag("--infrared-from-color", d.infrared_from_color,
                 "Derive infrared as the grey of the color image (labelled in the output)");
  desc->add_option("--threads", d.threads, "Worker threads (0 = all cores)")->capture_default_str();
  desc->add_flag("--json", json, "Print the result as JSON instead of a table");
  desc->add_flag("-q,--quiet", quiet, "No progress on stderr");

  mpr::tools::MapevalMatcherCommand matcher(&app);  // `mapeval matcher` (mapeval_matcher.cc)

  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    if (matcher.parsed()) return matcher.Run();
    if (!desc->parsed()) return mpr::tools::Fail("unknown subcommand");
    mpr::match::RegisterCnnExtractor();
    if (int rc = ParseSize(image_size, "--image-size", &d.image_width, &d.image_height)) return rc;
    if (int rc = ParseSize(sad_size, "--sad-size", &d.sad.width, &d.sad.height)) return rc;
    if (!params_json.empty() && !params_file.empty()) {
      return mpr::tools::Fail("--channel-params and --channel-params-file are exclusive");
    }
    if (!params_file.empty()) {
      std::ifstream in(params_file);
      std::stringstream ss;
      ss << in.rdbuf();
      params_json = ss.str();
    }
    if (!params_json.empty()) {
      d.channel_params = nlohmann::json::parse(params_json, nullptr, false);
      if (d.channel_params.is_discarded()) {
        return mpr::tools::Fail(
            std::string(params_file.empty() ? "--channel-params" : params_file) +
            ": not valid JSON");
      }
    }
    // cnn/color: user keys over the shipped network's options (or over the defaults, with a
    // model of the user's), subsample_count drawn as mapbuild draws it.
    if (std::find(d.channels.begin(), d.channels.end(), "cnn/color") != d.channels.end()) {
      if (d.channel_params.is_null()) d.channel_params = nlohmann::json::object();
      if (!d.channel_params.is_object()) {
        return mpr::tools::Fail("--channel-params: expected a JSON object keyed by channel");
      }
      const nlohmann::json user = d.channel_params.value("cnn/color", nlohmann::json::object());
      {
        auto cnn = mpr::match::ApplyCnnOverrides(user.is_object() && user.contains("model_path")
                                                     ? mpr::match::CnnOptions{}
                                                     : mpr::match::ShippedCnnOptions(),
                                                 user);
        if (!cnn.ok()) {
          return mpr::tools::Fail(cnn.status().WithContext("--channel-params cnn/color"));
        }
        d.channel_params["cnn/color"] = cnn->ToJson();
      }
    }
    std::unique_ptr<mpr::tools::Progress> bar;
    std::string stage;
    auto r =
        mpr::match::EvaluateDescriptors(d, [&](const std::string& s, size_t done, size_t total) {
          if (s != stage) {
            if (bar) bar->Finish();
            stage = s;
            bar = std::make_unique<mpr::tools::Progress>("mapeval: " + s, total, quiet);
          }
          bar->Update(done, total);
        });
    if (bar) bar->Finish();
    if (!r.ok()) return mpr::tools::Fail(r.status());
    if (json) {
      std::printf("%s\n", mpr::map::JsonText(r->ToJson(), 2).c_str());
    } else {
      std::printf("database %s (%lld frames), query %s (%lld frames), tolerance %d frames\n",
                  r->database_source.c_str(), static_cast<long long>(r->database_frames),
                  r->query_source.c_str(), static_cast<long long>(r->query_frames), r->tolerance);
      std::printf("%s", r->ToTable().c_str());
      for (const std::string& n : r->notes) std::printf("note: %s\n", n.c_str());
    }
    return mpr::tools::kExitOk;
  });
}
