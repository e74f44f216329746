#include "mapeval_matcher.h"

#include <algorithm>
#include <cstdio>
#include <memory>

#include "eval_datasets_builtin.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/cnn/cnn.h"
#include "tool_common.h"

namespace mpr::tools {

MapevalMatcherCommand::MapevalMatcherCommand(CLI::App* app) {
  command_ = app->add_subcommand(
      "matcher",
      "The online matcher on the datasets of a description file (built in: Gardens Point "
      "day_left->day_right, Corridor ref->query and Nordland summer->winter) with the paper's "
      "default parameters: fused vs each channel vs n_q = 1 vs a SeqSLAM-style SAD baseline "
      "(same cone), with GNSS-gated rows where there is GNSS (real on Nordland, derived on "
      "Gardens Point); prints one table");
  command_
      ->add_option("--datasets", datasets_.datasets_dir,
                   "The shared datasets folder; every path of the description file is relative "
                   "to it")
      ->required()
      ->check(CLI::ExistingDirectory);
  command_
      ->add_option("--datasets-file", datasets_file_,
                   "Dataset descriptions (JSON, format mpr_eval_datasets; see "
                   "mpr/match/eval/eval_datasets.h). Default: the built-in copy of "
                   "tools/eval_datasets.json, installed as share/mpr/eval_datasets.json")
      ->check(CLI::ExistingFile);
  command_
      ->add_option("--only", datasets_.only,
                   "Datasets to run, comma-separated names of the description file (built in: "
                   "gardens_point, corridor, nordland)")
      ->delimiter(',');
  command_
      ->add_option("--add-channels", extra_channels_,
                   "Channels added to every dataset's own, comma-separated (e.g. cnn/color: the "
                   "shipped network)")
      ->delimiter(',');
  command_->add_option("--cnn-options", cnn_options_,
                       "JSON object of cnn/color params over the shipped network's options "
                       "(with --add-channels cnn/color), e.g. '{\"pooling\":\"flatten\"}'");
  command_->add_option("--tolerance", datasets_.tolerance, "Ground-truth tolerance, frames")
      ->capture_default_str();
  command_
      ->add_option("--max-frames", datasets_.max_frames,
                   "Use only the first N frames of each traversal (0 = all)")
      ->capture_default_str();
  command_->add_option("--seed", datasets_.seed, "Base seed of the derived GNSS and noise")
      ->capture_default_str();
  command_->add_option("--work-dir", work_dir_,
                       "Directory for the derived manifests (default: a temporary one, removed)");
  command_->add_option("--threads", threads_, "Worker threads (0 = all cores)")
      ->capture_default_str();
  command_->add_flag("--json", json_, "Print the result as JSON instead of the table");
  command_->add_flag("-q,--quiet", quiet_, "No progress on stderr");
  command_
      ->add_option("--storage", storage_,
                   "Storage of the maps' float (l2) channels, as mapbuild --storage: float32 "
                   "(default), q8, q4 or CHANNEL=STORAGE (measures the accuracy cost)")
      ->delimiter(',');
}

int MapevalMatcherCommand::Run() {
  // Without --datasets-file: the copy of tools/eval_datasets.json built into the tool.
  auto datasets = datasets_file_.empty() ? mpr::match::ParseEvalDatasets(
                                               nlohmann::json::parse(kBuiltinEvalDatasets),
                                               "eval_datasets.json (built into mapeval)", datasets_)
                                         : mpr::match::ReadEvalDatasets(datasets_file_, datasets_);
  if (datasets.ok()) {
    for (auto& d : *datasets) {
      for (const std::string& c : extra_channels_) {
        if (std::find(d.channels.begin(), d.channels.end(), c) == d.channels.end()) {
          d.channels.push_back(c);
        }
      }
    }
  }
  if (datasets.ok() && !cnn_options_.empty()) {
    // cnn channels: the shipped network's options with these keys over them.
    const nlohmann::json extra = nlohmann::json::parse(cnn_options_, nullptr, false);
    if (!extra.is_object()) return mpr::tools::Fail("--cnn-options: not a JSON object");
    auto cnn = mpr::match::ApplyCnnOverrides(mpr::match::ShippedCnnOptions(), extra);
    if (!cnn.ok()) return mpr::tools::Fail("--cnn-options: " + cnn.status().message());
    for (auto& d : *datasets) d.cnn = *cnn;
  }
  if (!datasets.ok()) return Fail(datasets.status());
  mpr::map::StorageSpec storage;
  if (!storage_.empty()) {
    auto spec = mpr::map::ParseStorageSpec(storage_);
    if (!spec.ok()) return Fail(spec.status().WithContext("--storage"));
    storage = std::move(spec).value();
  }
  mpr::match::MatcherEvalOptions o;
  o.datasets = std::move(*datasets);
  o.work_dir = work_dir_;
  o.threads = threads_;
  std::unique_ptr<Progress> bar;
  std::string stage;
  auto r = mpr::match::EvaluateMatchers(
      o,
      [&](const mpr::match::BuildOptions& b) {
        mpr::match::BuildOptions with_storage = b;
        with_storage.storage = storage;
        return mpr::match::BuildRouteMap(with_storage, nullptr);
      },
      [&](const std::string& s, size_t done, size_t total) {
        if (s != stage) {
          if (bar) bar->Finish();
          stage = s;
          bar = std::make_unique<Progress>("mapeval: " + s, total, quiet_);
        }
        bar->Update(done, total);
      });
  if (bar) bar->Finish();
  if (!r.ok()) return Fail(r.status());
  if (json_) {
    std::printf("%s\n", mpr::map::JsonText(r->ToJson(), 2).c_str());
    return kExitOk;
  }
  for (const auto& d : r->datasets) {
    std::printf(
        "%s: database %lld frames (%lld fixes), query %lld frames (%lld fixes), "
        "tolerance %d, channels",
        d.name.c_str(), static_cast<long long>(d.database_frames),
        static_cast<long long>(d.database_fixes), static_cast<long long>(d.query_frames),
        static_cast<long long>(d.query_fixes), d.tolerance);
    for (const auto& c : d.channels) {
      std::printf(" %s(%.3f)", c.c_str(), d.params.weights.count(c) ? d.params.weights.at(c) : 0.0);
    }
    std::printf(
        "; n_q %d, v_min %.2f, v_max %.2f, t %.2f; map built in %.1f s, query "
        "load+extract %.1f ms/frame\n",
        d.params.n_q, d.params.v_min, d.params.v_max, d.params.threshold, d.build_seconds,
        d.query_extraction_ms);
    for (const auto& n : d.notes) std::printf("  note: %s\n", n.c_str());
  }
  std::printf("\n%s", r->ToTable().c_str());
  return kExitOk;
}

}  // namespace mpr::tools
