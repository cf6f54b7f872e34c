#include "lapose/util/config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "lapose/util/error.h"

namespace lapose {
namespace {

std::string WriteTemp(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() / name;
  std::ofstream(path) << text;
  return path.string();
}

TEST(Config, YamlAndJsonGiveTheSameTree) {
  const Json from_yaml = LoadConfigFile(WriteTemp("lapose_cfg.yaml", "a: 1\nb:\n  c: [1.5, 2]\n  d: \"x\"\n  e: true\n"));
  const Json from_json =
      LoadConfigFile(WriteTemp("lapose_cfg.json", R"({"a": 1, "b": {"c": [1.5, 2], "d": "x", "e": true}})"));
  EXPECT_EQ(from_yaml, from_json);
  EXPECT_EQ(from_yaml["b"]["c"][0].get<double>(), 1.5);
}

TEST(Config, ToYamlRoundTrips) {
  Json j = {{"seed", 7},
            {"name", "a: b"},
            {"list", {1, 2, 3}},
            {"nested", {{"x", 0.25}, {"flag", false}}},
            {"objs", {{{"k", 1}, {"m", "q"}}, {{"k", 2}, {"m", "r"}}}}};
  const Json back = LoadConfigFile(WriteTemp("lapose_rt.yaml", ToYaml(j)));
  EXPECT_EQ(back, j) << ToYaml(j);
}

TEST(Config, UnknownKeyIsRefusedByName) {
  Json j = {{"radius_mm", 2.0}, {"raduis_mm", 3.0}};
  double r = 0;
  JsonFields f(j, "tool");
  f.Get("radius_mm", &r);
  EXPECT_EQ(r, 2.0);
  try {
    f.Finish();
    FAIL() << "unknown key accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("raduis_mm"), std::string::npos);
  }
}

TEST(Config, WrongTypeAndBadFilesAreInputErrors) {
  Json j = {{"radius_mm", "big"}};
  double r = 0;
  JsonFields f(j, "tool");
  EXPECT_THROW(f.Get("radius_mm", &r), InputError);
  EXPECT_THROW(LoadConfigFile("/nonexistent/lapose.yaml"), InputError);
  EXPECT_THROW(LoadConfigFile(WriteTemp("lapose_bad.yaml", "a: [1,\n b")), InputError);
  EXPECT_THROW(LoadConfigFile(WriteTemp("lapose_bad.json", "{\"a\": ")), InputError);
}

}  // namespace
}  // namespace lapose
