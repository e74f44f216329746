// `mapeval matcher`: the matcher evaluation table (mpr::match::EvaluateMatchers) over the
// datasets of a description file (mpr::match::ReadEvalDatasets; by default the built-in copy of
// tools/eval_datasets.json). Registered on mapeval's CLI11 app by mapeval.cc.
#pragma once

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "mpr/match/eval/eval_datasets.h"

namespace mpr::tools {

/// Adds the `matcher` subcommand to `app` (which must outlive this object).
class MapevalMatcherCommand {
 public:
  explicit MapevalMatcherCommand(CLI::App* app);
  /// True when the subcommand was given on the command line.
  bool parsed() const { return command_->parsed(); }
  /// Runs it (after parsing); returns the exit code.
  int Run();

 private:
  CLI::App* command_ = nullptr;
  mpr::match::EvalDatasetsOptions datasets_;
  std::string datasets_file_;  ///< "" = the built-in descriptions.
  std::string work_dir_;
  std::string cnn_options_;                  // --cnn-options JSON (over the shipped CNN options).
  std::vector<std::string> extra_channels_;  // --add-channels: added to every dataset.
  std::vector<std::string> storage_;         // --storage: the maps' l2 channel storage.
  int threads_ = 0;
  bool json_ = false;
  bool quiet_ = false;
};

}  // namespace mpr::tools
