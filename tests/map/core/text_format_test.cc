#include "mpr/map/core/text_format.h"

#include <clocale>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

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

TEST_CASE("Num and FixedNum write what printf writes in the C locale", "[text_format]") {
  // The reference: printf's %.*g / %.*f, in the "C" locale (the tests never set another).
  REQUIRE(std::string(std::setlocale(LC_NUMERIC, nullptr)) == "C");
  auto printf_g = [](double v, int d) {
    char b[64];
    std::snprintf(b, sizeof b, "%.*g", d, v);
    return std::string(b);
  };
  auto printf_f = [](double v, int d) {
    char b[512];
    std::snprintf(b, sizeof b, "%.*f", d, v);
    return std::string(b);
  };
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> values = {0.0,   -0.0,    1.0,          -1.0,          0.16,
                                0.5,   2.5,     1e-5,         123456789.0,   0.1 + 0.2,
                                1e300, -1e-300, 5e-324,       59.3312345678, -179.99999999,
                                inf,   -inf,    std::nan(""), -std::nan("")};
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> mantissa(-10.0, 10.0);
  std::uniform_int_distribution<int> exponent(-30, 30);
  for (int i = 0; i < 3000; ++i) values.push_back(mantissa(rng) * std::pow(10.0, exponent(rng)));
  for (double v : values) {
    for (int d = 1; d <= 17; ++d) {
      INFO(printf_g(v, 17) << " at " << d << " digits");
      CHECK(Num(v, d) == printf_g(v, d));
    }
    if (std::fabs(v) < 1e30) {
      for (int d = 0; d <= 17; ++d) CHECK(FixedNum(v, d) == printf_f(v, d));
    }
  }
  // Out-of-range digit counts are clamped, as before.
  CHECK(Num(0.123456, 0) == printf_g(0.123456, 1));
  CHECK(Num(0.1, 40) == printf_g(0.1, 17));
  CHECK(FixedNum(0.5, -3) == "0");
}
