// Dataset description files (eval_datasets.h): paths, seeds, receiver noise and note templates
// become MatcherEvalDataset fields; every error names the file and the key. Made-up files in a
// temporary folder (no dataset needed), plus the tool's own file against the shared datasets.
#include "mpr/match/eval/eval_datasets.h"

#include <fstream>
#include <functional>

#include "common/test_support.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/derived_gnss.h"

namespace mpr::match {
namespace {

using nlohmann::json;

void Touch(const std::string& path, const std::string& text = "x\n") {
  std::ofstream(path) << text;
}

// A folder with every file the description below names.
struct Folder {
  mpr::test::TempDir dir;
  Folder() {
    for (const char* f : {"db.txt", "q.txt", "gt.csv", "track.csv", "gps.csv"}) {
      Touch(dir.File(f));
    }
    Touch(dir.File("summary.json"),
          R"([{"name": "watch", "median_cross_pass_dist_m": 4.0},
              {"name": "phone", "median_cross_pass_dist_m": 9.0},
              {"name": "no_median"}])");
  }
  EvalDatasetsOptions Options() const {
    EvalDatasetsOptions o;
    o.datasets_dir = dir.path();
    return o;
  }
};

json Description() {
  return json::parse(R"({
    "format": "mpr_eval_datasets", "version": 1, "receiver_summary": "summary.json",
    "datasets": [
      {"name": "walk", "comment": "ignored", "channels": ["gist/color", "ldb/color"],
       "ground_truth": "gt.csv", "ground_truth_listed_within": 2, "gnss_radius_m": 15,
       "image_width": 128, "image_height": 64, "gist": {"internal_width": 64},
       "database": {"images": "db.txt", "frame_interval_s": 2.0,
                    "derive_track": {"track": "track.csv", "speed_mps": 1.5,
                                     "frame_interval_s": 2.0, "seed_offset": 3},
                    "noise": {"receiver": "watch", "frame_interval_s": 2.0,
                              "seed_multiplier": 2, "seed_offset": 1}},
       "query": {"images": "q.txt", "gnss_csv": "gps.csv",
                 "noise": {"seed_multiplier": 2, "seed_offset": 7}},
       "notes": ["track {track} at {speed_mps} m/s, {frame_interval_s} s; sigma {sigma_m} from {median_m} of {receiver}; gate {gnss_radius_m} m; +-{listed_within} + {tolerance} = +-{accepted_within}",
                 "plain"]},
      {"name": "indoor", "channels": ["gist/color"], "ground_truth": "gt.csv",
       "database": {"images": "db.txt"}, "query": {"images": "q.txt"}}
    ]})");
}

TEST_CASE("a dataset description becomes evaluation datasets", "[eval_datasets]") {
  Folder f;
  EvalDatasetsOptions o = f.Options();
  o.seed = 10;
  o.tolerance = 4;
  o.max_frames = 50;
  auto r = ParseEvalDatasets(Description(), "d.json", o);
  REQUIRE(r.ok());
  REQUIRE(r->size() == 2);
  const MatcherEvalDataset& d = (*r)[0];
  CHECK(d.name == "walk");
  CHECK(d.channels == std::vector<std::string>{"gist/color", "ldb/color"});
  CHECK(d.ground_truth == f.dir.File("gt.csv"));
  CHECK(d.tolerance == 4);
  CHECK(d.max_frames == 50);
  CHECK(d.gnss_radius_m == 15.0);
  CHECK(d.image_width == 128);
  CHECK(d.image_height == 64);
  CHECK(d.gist.internal_width == 64);
  CHECK(d.gist.internal_height == GistOptions().internal_height);
  CHECK(d.database.images.images == f.dir.File("db.txt"));
  CHECK(d.database.images.frame_interval_s == 2.0);
  CHECK(d.database.derive_track == f.dir.File("track.csv"));
  CHECK(d.database.derive.speed_mps == 1.5);
  CHECK(d.database.derive.seed == 10 + 3);
  CHECK(d.database.add_noise);
  CHECK(d.database.noise.sigma_m == map::SigmaFromCrossPassMedian(4.0));
  CHECK(d.database.noise.seed == 2 * 10 + 1);
  CHECK(d.query.images.gnss_csv == f.dir.File("gps.csv"));
  CHECK(d.query.images.frame_interval_s == 1.0);
  CHECK(d.query.derive_track.empty());
  // Without "receiver": the entry with the largest median.
  CHECK(d.query.noise.sigma_m == map::SigmaFromCrossPassMedian(9.0));
  CHECK(d.query.noise.seed == 2 * 10 + 7);
  REQUIRE(d.notes.size() == 2);
  CHECK(d.notes[0] == "track track.csv at 1.5 m/s, 2.0 s; sigma " +
                          map::FixedNum(map::SigmaFromCrossPassMedian(4.0), 2) +
                          " from 4.00 of watch; gate 15 m; +-2 + 4 = +-6");
  CHECK(d.notes[1] == "plain");
  const MatcherEvalDataset& indoor = (*r)[1];
  CHECK(indoor.gnss_radius_m == 0.0);
  CHECK_FALSE(indoor.database.add_noise);
  CHECK(indoor.image_width == 320);

  o.only = {"indoor"};
  auto one = ParseEvalDatasets(Description(), "d.json", o);
  REQUIRE(one.ok());
  REQUIRE(one->size() == 1);
  CHECK(one->front().name == "indoor");
}

// The error of parsing Description() after `edit`.
std::string ErrorAfter(const Folder& f, const std::function<void(json&)>& edit,
                       const EvalDatasetsOptions* options = nullptr) {
  json j = Description();
  edit(j);
  auto r = ParseEvalDatasets(j, "d.json", options ? *options : f.Options());
  REQUIRE_FALSE(r.ok());
  return r.status().message();
}

TEST_CASE("dataset description errors name the file and the key", "[eval_datasets]") {
  Folder f;
  using Catch::Matchers::Contains;
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][0]["databse"] = json::object(); }),
             Contains("d.json: datasets[0].databse: unknown key"));
  CHECK_THAT(ErrorAfter(f,
                        [](json& j) {
                          j["datasets"][1]["query"]["noise"] = {{"sigma", 1}};
                        }),
             Contains("d.json: datasets[1].query.noise.sigma: unknown key"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][0]["gnss_radius_m"] = "far"; }),
             Contains("d.json: datasets[0].gnss_radius_m: must be a number"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][0]["channels"] = {"gist/colour"}; }),
             Contains("d.json"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][1].erase("query"); }),
             Contains("d.json: datasets[1].query: required"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][1]["database"]["images"] = "gone.txt"; }),
             Contains("gone.txt: not found"));
  CHECK_THAT(
      ErrorAfter(f, [](json& j) { j["datasets"][0]["database"]["noise"]["receiver"] = "car"; }),
      Contains("d.json: datasets[0].database.noise.receiver"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][1]["notes"] = {"gate {gnss_radius}"}; }),
             Contains("d.json: datasets[1].notes[0]: placeholder {gnss_radius}"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][1]["notes"] = {"sigma {sigma_m}"}; }),
             Contains("{sigma_m} is unknown or has no value"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][1]["name"] = "walk"; }),
             Contains("d.json: datasets[1].name: 'walk' appears twice"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["format"] = "other"; }), Contains("d.json: format"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["version"] = 2; }),
             Contains("d.json: version: 2 is not supported"));
  // Integers wider than their field are refused, not wrapped (2^32 + 1 would read as 1).
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["version"] = 4294967297LL; }),
             Contains("d.json: version: must be an integer in -2147483648 .. 2147483647"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j["datasets"][0]["image_width"] = 4294967616LL; }),
             Contains("d.json: datasets[0].image_width: must be an integer in"));
  CHECK_THAT(
      ErrorAfter(f, [](json& j) { j["datasets"][0]["image_width"] = 18446744073709551615ULL; }),
      Contains("got 18446744073709551615"));
  CHECK_THAT(ErrorAfter(f, [](json& j) { j.erase("receiver_summary"); }),
             Contains("d.json: receiver_summary: required when a side has noise"));
  EvalDatasetsOptions only = f.Options();
  only.only = {"kitti"};
  CHECK_THAT(ErrorAfter(
                 f, [](json&) {}, &only),
             Contains("only: unknown dataset 'kitti' (d.json has: walk, indoor)"));

  Touch(f.dir.File("bad.json"), "{");
  auto bad = ReadEvalDatasets(f.dir.File("bad.json"), f.Options());
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Contains("bad.json: not valid JSON"));
}

TEST_CASE("the datasets of mapeval matcher are described completely", "[eval_datasets][data]") {
  for (const char* f : {"gnss_tracks/summary.json", "gardens_point/day_left.txt",
                        "corridor/ref.txt", "nordland_64x32/summer.txt"}) {
    if (!mpr::test::HaveDataset(f)) return;
  }
  EvalDatasetsOptions o;
  o.datasets_dir = mpr::test::DatasetsDir();
  auto r = ReadEvalDatasets(mpr::test::SourcePath("tools/eval_datasets.json"), o);
  REQUIRE(r.ok());
  std::vector<std::string> names;
  for (const auto& d : *r) {
    names.push_back(d.name);
    CHECK(d.Validate().ok());
    CHECK_FALSE(d.notes.empty());
  }
  CHECK(names == std::vector<std::string>{"gardens_point", "corridor", "nordland"});
}

}  // namespace
}  // namespace mpr::match
