// Enum name tables: printing and parsing read the same table.
#include "mpr/map/core/enum_names.h"

#include <catch2/catch.hpp>

namespace mpr::map {
namespace {

enum class Fruit { kApple, kPear, kPlum };

constexpr EnumName<Fruit> kFruitNames[] = {
    {Fruit::kApple, "apple"}, {Fruit::kPear, "pear"}, {Fruit::kPlum, "plum"}, {Fruit::kPlum, "p"}};

TEST_CASE("NameOf prints the first name of a value", "[enum_names]") {
  CHECK(std::string(NameOf(kFruitNames, Fruit::kApple, "?")) == "apple");
  CHECK(std::string(NameOf(kFruitNames, Fruit::kPlum, "?")) == "plum");  // not the alias "p"
  CHECK(std::string(NameOf(kFruitNames, static_cast<Fruit>(17), "?")) == "?");
}

TEST_CASE("ParseName accepts every name, aliases included, and lists them when it fails",
          "[enum_names]") {
  for (const EnumName<Fruit>& e : kFruitNames) {
    Result<Fruit> f = ParseName(kFruitNames, e.name, "fruit");
    REQUIRE(f.ok());
    CHECK(*f == e.value);
  }
  Result<Fruit> bad = ParseName(kFruitNames, "Apple", "fruit");
  REQUIRE_FALSE(bad.ok());
  CHECK(bad.status().code() == StatusCode::kInvalidArgument);
  CHECK(bad.status().message() == "unknown fruit \"Apple\" (expected apple, pear, plum or p)");
  CHECK(NameList(kFruitNames) == "apple, pear, plum or p");
  CHECK(std::string(StatusCodeName(StatusCode::kIoError)) == "I/O error");
  CHECK(std::string(StatusCodeName(static_cast<StatusCode>(999))) == "unknown");
}

}  // namespace
}  // namespace mpr::map
