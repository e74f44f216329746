#include "mpr/match/eval/descriptor_eval.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <deque>
#include <map>
#include <memory>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "mpr/map/core/text_format.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/orb_bow.h"
#include "mpr/match/descriptors/parallel.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {

// ----------------------------------------------------------------------------------------------
// Baseline

Status SadBaselineOptions::Validate() const {
  if (width < 4 || width > 1024) {
    return Status::InvalidArgument("sad.width must be in [4, 1024], got " + std::to_string(width));
  }
  if (height < 4 || height > 1024) {
    return Status::InvalidArgument("sad.height must be in [4, 1024], got " +
                                   std::to_string(height));
  }
  if (patch < 0 || patch > std::min(width, height)) {
    return Status::InvalidArgument("sad.patch must be in [0, min(width, height)], got " +
                                   std::to_string(patch));
  }
  return Status::Ok();
}

nlohmann::json SadBaselineOptions::ToJson() const {
  return {{"width", width}, {"height", height}, {"patch", patch}};
}

cv::Mat SadBaselineImage(const cv::Mat& image, const SadBaselineOptions& options) {
  cv::Mat grey = ToGrey(image), f, small;
  grey.convertTo(f, CV_32F);
  const bool shrink = options.width <= f.cols && options.height <= f.rows;
  cv::resize(f, small, cv::Size(options.width, options.height), 0, 0,
             shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int p = options.patch;
  if (p <= 0) return small;
  for (int y0 = 0; y0 < small.rows; y0 += p) {
    for (int x0 = 0; x0 < small.cols; x0 += p) {
      cv::Mat block =
          small(cv::Rect(x0, y0, std::min(p, small.cols - x0), std::min(p, small.rows - y0)));
      cv::Scalar mean, stddev;
      cv::meanStdDev(block, mean, stddev);
      if (stddev[0] > 1e-6) {
        block = (block - mean[0]) / stddev[0];
      } else {
        block.setTo(0.0f);
      }
    }
  }
  return small;
}

float SadDistance(const cv::Mat& a, const cv::Mat& b) {
  return static_cast<float>(cv::norm(a, b, cv::NORM_L1) / static_cast<double>(a.total()));
}

// ----------------------------------------------------------------------------------------------
// Options and results

Status DescriptorEvalOptions::Validate() const {
  if (database.empty()) return Status::InvalidArgument("database: no traversal given");
  if (query.empty()) return Status::InvalidArgument("query: no traversal given");
  if (ground_truth.empty()) return Status::InvalidArgument("ground_truth: no file given");
  if (tolerance < 0) {
    return Status::InvalidArgument("tolerance must be >= 0, got " + std::to_string(tolerance));
  }
  if (image_width < 8 || image_height < 8 || image_width > 8192 || image_height > 8192) {
    return Status::InvalidArgument("image size " + std::to_string(image_width) + "x" +
                                   std::to_string(image_height) + " is outside [8, 8192] px");
  }
  if (threads < 0 || threads > 256) {
    return Status::InvalidArgument("threads must be in [0, 256], got " + std::to_string(threads));
  }
  if (!channel_params.is_object()) {
    return Status::InvalidArgument("channel_params must be a JSON object keyed by channel");
  }
  for (const std::string& c : channels) {
    auto parsed = ParseChannelName(c);
    if (!parsed.ok()) return parsed.status().WithContext("channels");
  }
  for (auto it = channel_params.begin(); it != channel_params.end(); ++it) {
    auto parsed = ParseChannelName(it.key());
    if (!parsed.ok()) return parsed.status().WithContext("channel_params");
    bool listed = false;
    for (const std::string& c : channels) {
      listed = listed || ParseChannelName(c)->ToString() == parsed->ToString();
    }
    if (!listed) {
      return Status::InvalidArgument("channel_params: channel " + it.key() +
                                     " is not among the evaluated channels");
    }
  }
  MPR_RETURN_IF_ERROR(sad.Validate());
  return vocabulary.Validate();
}

nlohmann::json DescriptorEvalResult::ToJson() const {
  nlohmann::json rows = nlohmann::json::array();
  for (const ChannelRetrieval& c : channels) {
    rows.push_back({{"channel", c.channel},
                    {"queries", c.queries},
                    {"correct", c.correct},
                    {"recall_at_1", c.recall_at_1},
                    {"mean_error_frames", c.mean_error_frames},
                    {"extract_ms_per_frame", c.extract_ms_per_frame},
                    {"params", c.params}});
  }
  return {{"database", database_source},
          {"query", query_source},
          {"ground_truth", ground_truth},
          {"database_frames", database_frames},
          {"query_frames", query_frames},
          {"tolerance_frames", tolerance},
          {"channels", rows},
          {"notes", notes}};
}

std::string DescriptorEvalResult::ToTable() const {
  std::string out;
  char line[256];
  std::snprintf(line, sizeof(line), "%-14s %9s %11s %12s %12s\n", "channel", "recall@1", "correct",
                "mean_err_fr", "ms/frame");
  out += line;
  for (const ChannelRetrieval& c : channels) {
    const std::string frac = std::to_string(c.correct) + "/" + std::to_string(c.queries);
    // Numbers through FixedNum: printf's %f would follow an embedding app's LC_NUMERIC.
    std::snprintf(line, sizeof(line), "%-14s %9s %11s %12s %12s\n", c.channel.c_str(),
                  map::FixedNum(c.recall_at_1, 3).c_str(), frac.c_str(),
                  map::FixedNum(c.mean_error_frames, 1).c_str(),
                  map::FixedNum(c.extract_ms_per_frame, 2).c_str());
    out += line;
  }
  return out;
}

// ----------------------------------------------------------------------------------------------
// Evaluation

namespace {

const std::string& PathOf(const map::TraversalFrame& f, Modality m, bool ir_from_color) {
  switch (m) {
    case Modality::kDepth:
      return f.depth_path;
    case Modality::kInfrared:
      if (ir_from_color) break;
      return f.infrared_path;
    case Modality::kColor:
      break;
  }
  return f.color_path;
}

struct ChannelState {
  std::string name;
  Modality modality = Modality::kColor;
  std::unique_ptr<Extractor> extractor;  // Null for the baseline.
  Metric metric = Metric::kL2;
  bool higher_is_closer = false;
  std::vector<Descriptor> db, query;
  std::vector<cv::Mat> db_sad, query_sad;  // Baseline only.
  std::atomic<int64_t> extract_ns{0};
  int64_t extract_calls = 0;
};

// Distance (or similarity) between descriptor rows of a channel.
double Compare(const ChannelState& c, size_t q, size_t d) {
  if (!c.extractor) return SadDistance(c.query_sad[q], c.db_sad[d]);
  const Descriptor& a = c.query[q];
  const Descriptor& b = c.db[d];
  switch (c.metric) {
    case Metric::kL2:
      return L2Distance(a.f32.data(), b.f32.data(), a.f32.size());
    case Metric::kHamming:
      return HammingDistance(a.u8.data(), b.u8.data(), a.u8.size());
    case Metric::kBowL1:
      return BowSimilarity(a.bow, b.bow);
  }
  return 0.0;
}

// CPU time of the calling thread: extraction times stay meaningful when other processes
// share the cores (wall time would count the time spent waiting for a core).
int64_t NowNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace

Result<DescriptorEvalResult> EvaluateDescriptors(const DescriptorEvalOptions& options,
                                                 const EvalProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  const int threads = ResolveThreadCount(options.threads);
  map::LoadOptions load;
  load.check_images = false;  // Every image is decoded below anyway; errors name the file.
  auto db_t = map::LoadTraversal(options.database, load);
  if (!db_t.ok()) return db_t.status().WithContext("database");
  auto q_t = map::LoadTraversal(options.query, load);
  if (!q_t.ok()) return q_t.status().WithContext("query");
  auto gt = map::ReadGroundTruth(options.ground_truth, q_t->frames.size());
  if (!gt.ok()) return gt.status();

  std::mutex progress_mutex;
  auto report = [&](const std::string& stage, size_t done, size_t total) {
    if (!progress) return;
    std::lock_guard<std::mutex> lock(progress_mutex);
    progress(stage, done, total);
  };

  DescriptorEvalResult result;
  result.database_source = db_t->source;
  result.query_source = q_t->source;
  result.ground_truth = options.ground_truth;
  result.database_frames = static_cast<int64_t>(db_t->frames.size());
  result.query_frames = static_cast<int64_t>(q_t->frames.size());
  result.tolerance = options.tolerance;

  // Channels, in the requested order (duplicates refused), then the baseline.
  std::deque<ChannelState> channels;
  std::deque<map::VocabularyData> vocabularies;  // Borrowed by BoW extractors: stable addresses.
  ExtractorContext context;
  context.image_width = options.image_width;
  context.image_height = options.image_height;
  for (const std::string& requested : options.channels) {
    const ChannelName name = *ParseChannelName(requested);
    const std::string canonical = name.ToString();
    for (const ChannelState& c : channels) {
      if (c.name == canonical) {
        return Status::InvalidArgument("channels: " + canonical + " is listed twice");
      }
    }
    for (const map::Traversal* t : {&*db_t, &*q_t}) {
      for (const map::TraversalFrame& f : t->frames) {
        if (PathOf(f, name.modality, options.infrared_from_color).empty()) {
          return Status::InvalidArgument("channel " + canonical + ": traversal " + t->source +
                                         " has no " + ModalityName(name.modality) +
                                         " image for frame " + f.id);
        }
      }
    }
    nlohmann::json params = nlohmann::json::object();
    for (auto it = options.channel_params.begin(); it != options.channel_params.end(); ++it) {
      if (ParseChannelName(it.key())->ToString() == canonical) params = *it;
    }
    ExtractorContext ctx = context;
    if (name.kind == "bow") {
      // Train the vocabulary from the database images of this modality only.
      nlohmann::json orb_json = params;
      orb_json.erase("vocabulary_fingerprint");
      MPR_ASSIGN_OR_RETURN(OrbOptions orb, OrbOptions::FromJson(orb_json));
      std::vector<cv::Mat> per_image(db_t->frames.size());
      std::atomic<size_t> done{0};
      MPR_RETURN_IF_ERROR(ParallelFor(per_image.size(), threads, [&](size_t i, int) -> Status {
        const std::string& path =
            PathOf(db_t->frames[i], name.modality, options.infrared_from_color);
        MPR_ASSIGN_OR_RETURN(cv::Mat raw, LoadImage(path, name.modality));
        MPR_ASSIGN_OR_RETURN(
            cv::Mat pre, Preprocess(raw, name.modality, options.image_width, options.image_height));
        auto d = ExtractOrbDescriptors(pre, orb);
        if (!d.ok()) return d.status().WithContext(path);
        per_image[i] = *d;
        report("ORB for the " + canonical + " vocabulary", ++done, per_image.size());
        return Status::Ok();
      }));
      VocabularyOptions vo = options.vocabulary;
      vo.threads = std::max(vo.threads, threads);
      auto vocab = TrainVocabulary(per_image, vo);
      if (!vocab.ok()) return vocab.status().WithContext("channel " + canonical + " vocabulary");
      vocabularies.push_back(std::move(vocab).value());
      ctx.vocabulary = &vocabularies.back();
      result.notes.push_back(canonical + ": vocabulary trained from the " +
                             std::to_string(per_image.size()) + " database images (" +
                             std::to_string(vocabularies.back().num_words()) + " words, " +
                             vocabularies.back().params.dump() + ")");
    }
    auto extractor = CreateExtractor(canonical, params, ctx);
    if (!extractor.ok()) return extractor.status();
    ChannelState& c = channels.emplace_back();
    c.name = canonical;
    c.modality = name.modality;
    c.metric = (*extractor)->facts().metric;
    c.higher_is_closer = (*extractor)->facts().higher_is_closer;
    c.extractor = std::move(extractor).value();
  }
  ChannelState& sad = channels.emplace_back();
  sad.name = "sad";
  sad.modality = Modality::kColor;

  // Extraction: each frame's images are loaded once and described by every channel.
  for (const auto& [t, is_db] : {std::pair<const map::Traversal*, bool>{&*db_t, true},
                                 std::pair<const map::Traversal*, bool>{&*q_t, false}}) {
    const size_t n = t->frames.size();
    for (ChannelState& c : channels) {
      if (c.extractor) {
        (is_db ? c.db : c.query).resize(n);
      } else {
        (is_db ? c.db_sad : c.query_sad).resize(n);
      }
    }
    std::atomic<size_t> done{0};
    const std::string stage =
        std::string("describing ") + (is_db ? "database " : "query ") + t->source;
    MPR_RETURN_IF_ERROR(ParallelFor(n, threads, [&, t = t, is_db = is_db](size_t i, int) -> Status {
      std::map<Modality, cv::Mat> images;
      for (ChannelState& c : channels) {
        auto it = images.find(c.modality);
        if (it == images.end()) {
          const std::string& path = PathOf(t->frames[i], c.modality, options.infrared_from_color);
          // LoadImage turns a color file read as infrared into grey (the derived infrared).
          MPR_ASSIGN_OR_RETURN(cv::Mat raw, LoadImage(path, c.modality));
          auto pre = Preprocess(raw, c.modality, options.image_width, options.image_height);
          if (!pre.ok()) return pre.status().WithContext(path);
          it = images.emplace(c.modality, *pre).first;
        }
        const int64_t t0 = NowNs();
        if (c.extractor) {
          Status s = c.extractor->Extract(it->second, &(is_db ? c.db : c.query)[i]);
          if (!s.ok())
            return s.WithContext(PathOf(t->frames[i], c.modality, options.infrared_from_color));
        } else {
          (is_db ? c.db_sad : c.query_sad)[i] = SadBaselineImage(it->second, options.sad);
        }
        c.extract_ns += NowNs() - t0;
      }
      report(stage, ++done, n);
      return Status::Ok();
    }));
    for (ChannelState& c : channels) c.extract_calls += static_cast<int64_t>(n);
  }

  // Retrieval: best database frame per query and channel (ties: lowest database index).
  const size_t nq = q_t->frames.size(), nd = db_t->frames.size();
  std::vector<std::vector<int64_t>> best(channels.size(), std::vector<int64_t>(nq, -1));
  std::atomic<size_t> done{0};
  MPR_RETURN_IF_ERROR(ParallelFor(nq, threads, [&](size_t q, int) -> Status {
    for (size_t ci = 0; ci < channels.size(); ++ci) {
      const ChannelState& c = channels[ci];
      int64_t arg = -1;
      double best_v = 0.0;
      for (size_t d = 0; d < nd; ++d) {
        const double v = Compare(c, q, d);
        if (arg < 0 || (c.higher_is_closer ? v > best_v : v < best_v)) arg = int64_t(d), best_v = v;
      }
      best[ci][q] = arg;
    }
    report("matching queries", ++done, nq);
    return Status::Ok();
  }));

  for (size_t ci = 0; ci < channels.size(); ++ci) {
    const ChannelState& c = channels[ci];
    ChannelRetrieval r;
    r.channel = c.name;
    r.params = c.extractor ? c.extractor->params() : options.sad.ToJson();
    double err = 0.0;
    for (size_t q = 0; q < nq; ++q) {
      if (!gt->InMap(q)) continue;
      ++r.queries;
      if (gt->Accepts(q, best[ci][q], options.tolerance)) ++r.correct;
      err += static_cast<double>(gt->Distance(q, best[ci][q]));
    }
    if (r.queries > 0) {
      r.recall_at_1 = static_cast<double>(r.correct) / r.queries;
      r.mean_error_frames = err / r.queries;
    }
    r.extract_ms_per_frame = c.extract_calls > 0
                                 ? c.extract_ns.load() / 1e6 / static_cast<double>(c.extract_calls)
                                 : 0.0;
    result.channels.push_back(std::move(r));
  }
  result.notes.push_back("ms/frame: mean thread CPU time of one extraction call (" +
                         std::to_string(threads) + " worker threads)");
  if (options.infrared_from_color) {
    result.notes.push_back(
        "infrared channels: infrared derived as the grey of the color image "
        "(cv::COLOR_BGR2GRAY); the traversals have no infrared");
  }
  return result;
}

}  // namespace mpr::match
