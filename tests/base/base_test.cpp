// The base layer: what every module's errors and readers rest on.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "gonio/base/config_table.h"
#include "gonio/base/errors.h"
#include "gonio/base/names.h"

namespace gonio::base {

enum class Colour { red, green, blue };
inline constexpr std::pair<Colour, std::string_view> kColourNames[] = {
    {Colour::red, "red"}, {Colour::green, "green"}, {Colour::blue, "blue"}};
constexpr const auto& enum_names(Colour) {
  return kColourNames;
}

namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(EnumNaming, ParsesEachNameAndNamesEachValue) {
  EXPECT_EQ(parse_enum<Colour>("green"), Colour::green);
  EXPECT_EQ(enum_name(Colour::blue), "blue");
}

TEST(EnumNaming, AnUnknownNameListsTheChoices) {
  EXPECT_EQ(error_of([] { parse_enum<Colour>("mauve"); }), "must be red, green or blue, not 'mauve'");
}

TEST(Visible, WritesControlBytesOut) {
  EXPECT_EQ(visible(std::string("a\nb\tc\0d\x1b", 8)), "a\\nb\\tc\\0d\\x1b");
  EXPECT_EQ(visible("plain text, ünïcode"), "plain text, ünïcode");
}

TEST(ConfigTable, NamesTheFileLineAndKeyOfAValueOutOfRange) {
  const toml::table doc = config::parse("[rig]\nradius = 7\n", "rig.toml");
  config::Table rig(*doc["rig"].as_table(), "rig", "rig.toml");
  EXPECT_EQ(error_of([&] { rig.number("radius", 0, 0, 5); }), "rig.toml:2: rig.radius: 7 is out of range [0, 5]");
}

TEST(ConfigTable, AKeyNeverReadIsUnknown) {
  const toml::table doc = config::parse("name = 'x'\nspeling = 1\n", "a.toml");
  config::Table top(doc, "", "a.toml");
  EXPECT_EQ(top.text("name", ""), "x");
  EXPECT_EQ(error_of([&] { top.no_unknown_keys(); }), "a.toml:2: speling: unknown key");
}

TEST(ConfigTable, InvalidUtf8IsRefusedWithItsLine) {
  const std::string err = error_of([] { config::parse("a = 1\nb = \"\xff\"\n", "bad.toml"); });
  EXPECT_NE(err.find("bad.toml:2"), std::string::npos) << err;
  EXPECT_THROW(config::parse("a = \n", "broken.toml"), ConfigError);
}

}  // namespace
}  // namespace gonio::base
