#include "mpr/map/core/text_format.h"

#include "common/test_support.h"

using namespace mpr::map;

TEST_CASE("UTF-8 is told from other encodings, and JSON text never fails on them",
          "[text_format]") {
  CHECK(IsValidUtf8(""));
  CHECK(IsValidUtf8("day_left/Image000.jpg"));
  CHECK(IsValidUtf8("caf\xc3\xa9/\xe2\x82\xac/\xf0\x9f\x9a\xb6"));  // é, €, a walker (U+1F6B6).
  CHECK_FALSE(IsValidUtf8("caf\xe9_0.png"));                        // Latin-1 é.
  CHECK_FALSE(IsValidUtf8("\xc3"));                                 // Cut short.
  CHECK_FALSE(IsValidUtf8("\xc0\xaf"));                             // Overlong '/'.
  CHECK_FALSE(IsValidUtf8("\xed\xa0\x80"));                         // A surrogate.
  CHECK_FALSE(IsValidUtf8("\xf4\x90\x80\x80"));                     // Beyond U+10FFFF.
  CHECK_FALSE(IsValidUtf8("\xff"));
  const nlohmann::json j = {{"query_id", "caf\xe9_0.png"}, {"n", 1}};
  CHECK_THROWS(j.dump());  // What every report did before.
  const std::string text = JsonText(j);
  CHECK(text == "{\"n\":1,\"query_id\":\"caf\xef\xbf\xbd_0.png\"}");  // U+FFFD in its place.
  CHECK(nlohmann::json::parse(text)["n"] == 1);
}
