// Extractor parameter reading: typed fields, absent keys, wrong types, unknown keys, and the
// extractors' FromJson going through it.
#include "mpr/match/descriptors/json_params.h"

#include <catch2/catch.hpp>

#include "mpr/match/descriptors/gist.h"
#include "mpr/match/descriptors/ldb.h"
#include "mpr/match/descriptors/orb_bow.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

using Catch::Matchers::Contains;

TEST_CASE("ParamReader reads present keys and leaves absent ones", "[json_params]") {
  const nlohmann::json j = {{"i", 7},         {"big", 5000000000LL}, {"d", 2.5},
                            {"b", true},      {"s", "text"},         {"vi", {1, 2, 3}},
                            {"vd", {0.5, 1}}, {"vs", {"a", "b"}}};
  const ParamReader r(j, "thing");
  int i = -1, absent = 42;
  int64_t big = 0;
  double d = 0;
  float f = 0;
  bool b = false;
  std::string s;
  std::vector<int> vi;
  std::vector<double> vd;
  std::vector<std::string> vs;
  REQUIRE(r.Read("i", &i).ok());
  REQUIRE(r.Read("absent", &absent).ok());
  REQUIRE(r.Read("big", &big).ok());
  REQUIRE(r.Read("d", &d).ok());
  REQUIRE(r.Read("i", &f).ok());  // an integer is a number
  REQUIRE(r.Read("b", &b).ok());
  REQUIRE(r.Read("s", &s).ok());
  REQUIRE(r.Read("vi", &vi).ok());
  REQUIRE(r.Read("vd", &vd).ok());
  REQUIRE(r.Read("vs", &vs).ok());
  CHECK(i == 7);
  CHECK(absent == 42);
  CHECK(big == 5000000000LL);
  CHECK(d == 2.5);
  CHECK(f == 7.0f);
  CHECK(b);
  CHECK(s == "text");
  CHECK(vi == std::vector<int>{1, 2, 3});
  CHECK(vd == std::vector<double>{0.5, 1.0});
  CHECK(vs == std::vector<std::string>{"a", "b"});
  CHECK(r.Has("i"));
  CHECK_FALSE(r.Has("absent"));
}

TEST_CASE("ParamReader names the object and key of a bad field", "[json_params]") {
  const nlohmann::json j = {{"i", 2.5}, {"big", 5000000000LL}, {"b", 1}, {"vi", {1, "x"}}};
  const ParamReader r(j, "thing");
  int i = 3;
  Status st = r.Read("i", &i);
  REQUIRE_FALSE(st.ok());
  CHECK(st.message() == "thing.i must be a 32-bit integer, got 2.5");
  CHECK(i == 3);  // untouched on error
  CHECK_THAT(r.Read("big", &i).message(), Contains("thing.big must be a 32-bit integer"));
  bool b = false;
  CHECK_THAT(r.Read("b", &b).message(), Contains("thing.b must be true or false, got 1"));
  std::vector<int> vi = {9};
  CHECK_THAT(r.Read("vi", &vi).message(),
             Contains("thing.vi must be an array of 32-bit integers: element 1 is \"x\""));
  CHECK(vi == std::vector<int>{9});
  CHECK(r.CheckKeys({"i", "big", "b", "vi"}).ok());
  CHECK(r.CheckKeys({"i", "big", "b"}).message() == "thing: unknown parameter \"vi\"");

  const nlohmann::json array = nlohmann::json::array();
  CHECK_THAT(ParamReader(array, "thing").CheckObject().message(),
             Contains("thing params must be a JSON object, got []"));
  const nlohmann::json null;
  CHECK_FALSE(ParamReader(null, "thing").CheckObject().ok());
  CHECK(ParamReader(null, "thing").CheckObject(/*null_is_empty=*/true).ok());
}

TEST_CASE("Extractor options read through ParamReader", "[json_params]") {
  Result<GistOptions> g = GistOptions::FromJson({{"num_scales", 3}, {"decimate", false}});
  REQUIRE(g.ok());
  CHECK(g->num_scales == 3);
  CHECK_FALSE(g->decimate);
  CHECK_THAT(GistOptions::FromJson({{"padding", "wide"}}).status().message(),
             Contains("gist.padding must be a 32-bit integer"));
  CHECK_THAT(GistOptions::FromJson({{"paddin", 3}}).status().message(),
             Contains("gist: unknown parameter \"paddin\""));

  Result<LdbOptions> l = LdbOptions::FromJson({{"planes", {"gradient"}}, {"alpha", 0.3}});
  REQUIRE(l.ok());
  CHECK(l->planes == std::vector<LdbPlane>{LdbPlane::kGradient});
  CHECK(l->alpha == 0.3);
  Result<LdbOptions> old = LdbOptions::FromJson({{"color_transform", "grey"}});
  REQUIRE(old.ok());
  CHECK(old->planes == std::vector<LdbPlane>{LdbPlane::kIntensity});
  CHECK_THAT(LdbOptions::FromJson({{"planes", {"hue"}}}).status().message(),
             Contains("ldb.planes: unknown plane \"hue\" (expected intensity, gradient or"));
  CHECK_THAT(LdbOptions::FromJson({{"planes", nlohmann::json::array()}}).status().message(),
             Contains("ldb.planes must be a non-empty array"));
  CHECK_THAT(LdbOptions::FromJson({{"grids", {2, 3.5}}}).status().message(),
             Contains("ldb.grids must be an array of 32-bit integers"));

  Result<OrbOptions> o = OrbOptions::FromJson(nlohmann::json());
  REQUIRE(o.ok());
  CHECK_THAT(OrbOptions::FromJson({{"scale_factor", "x"}}).status().message(),
             Contains("orb.scale_factor must be a number"));
  CHECK_THAT(OrbOptions::FromJson({{"nfeatures", 10}}).status().message(),
             Contains("orb: unknown parameter \"nfeatures\""));

  Result<DepthConversion> dc = DepthConversion::FromJson({{"scale", "inverse"}});
  REQUIRE(dc.ok());
  CHECK(dc->scale == DepthConversion::Scale::kInverse);
  CHECK_THAT(DepthConversion::FromJson({{"scale", "log"}}).status().message(),
             Contains("depth_conversion.scale must be \"linear\" or \"inverse\", got \"log\""));
}

}  // namespace
}  // namespace mpr::match
