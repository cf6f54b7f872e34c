#include "lapose/synth/generator.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

std::string TempDir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("lapose_test_" + name);
  fs::remove_all(p);
  return p.string();
}

GeneratorOptions Small() {
  GeneratorOptions o;
  o.frames = 6;
  o.sequence_frames = 3;
  o.image_width = 320;
  o.image_height = 180;
  o.scopes.resize(2);
  o.seed = 77;
  return o;
}

std::string ReadAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(Generator, SameSeedGivesAByteIdenticalDataset) {
  const std::string a = TempDir("same_a"), b = TempDir("same_b");
  const auto ra = GenerateDataset(Small(), a, false, false);
  const auto rb = GenerateDataset(Small(), b, false, false);
  ASSERT_TRUE(ra.complete && rb.complete);
  EXPECT_EQ(ra.images, 12);
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(a)) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), a);
    ASSERT_TRUE(fs::exists(fs::path(b) / rel)) << rel;
    EXPECT_EQ(ReadAll(e.path()), ReadAll(fs::path(b) / rel)) << rel << " differs";
    ++files;
  }
  EXPECT_GT(files, 30);
  GeneratorOptions other = Small();
  other.seed = 78;
  const std::string c = TempDir("same_c");
  GenerateDataset(other, c, false, false);
  EXPECT_NE(ReadAll(fs::path(a) / "ground_truth.csv"), ReadAll(fs::path(c) / "ground_truth.csv"));
}

// Columns 0..15 of ground_truth.csv: frame .. roll_deg, the pose itself.
std::vector<std::string> PoseColumns(const std::string& csv) {
  std::vector<std::string> out;
  std::istringstream in(csv);
  std::string line;
  while (std::getline(in, line)) {
    std::string keep;
    int commas = 0;
    for (char c : line) {
      if (c == ',' && ++commas == 16) break;
      keep += c;
    }
    out.push_back(keep);
  }
  return out;
}

// Small() into `name`_0 and `changed` into `name`_1, for an option that must
// change the look and leave the poses: both complete, the same pose columns.
void GenerateBaseAndChanged(const std::string& name, const GeneratorOptions& changed, std::string* base_dir,
                            std::string* changed_dir) {
  *base_dir = TempDir(name + "_0");
  *changed_dir = TempDir(name + "_1");
  ASSERT_TRUE(GenerateDataset(Small(), *base_dir, false, false).complete);
  ASSERT_TRUE(GenerateDataset(changed, *changed_dir, false, false).complete);
  const auto base = PoseColumns(ReadAll(fs::path(*base_dir) / "ground_truth.csv"));
  ASSERT_EQ(base.size(), 13u);  // header + 12 images
  EXPECT_EQ(base, PoseColumns(ReadAll(fs::path(*changed_dir) / "ground_truth.csv")));
}

TEST(Generator, InstrumentVarietyChangesTheLookNotThePoses) {
  GeneratorOptions varied = Small();
  varied.appearance.instrument_variety = 1.0;
  std::string a, b;
  ASSERT_NO_FATAL_FAILURE(GenerateBaseAndChanged("variety", varied, &a, &b));
  // The head is drawn per sequence: its pixel count relative to the
  // configured head's changes, differently in the two sequences.
  auto head_px = [](const std::string& dir, int frame) {
    const cv::Mat lab = cv::imread((fs::path(dir) / "masks/cam0" / cv::format("%06d.png", frame)).string(),
                                   cv::IMREAD_UNCHANGED);
    return cv::countNonZero(lab == 2);
  };
  int differ = 0;
  std::vector<double> ratio;
  for (int f : {0, 3}) {  // one frame of each sequence
    const int h0 = head_px(a, f), h1 = head_px(b, f);
    ASSERT_GT(h0, 20) << "frame " << f << ": the head should be in view of scope 0";
    ratio.push_back(static_cast<double>(h1) / h0);
    differ += std::abs(ratio.back() - 1) > 0.05;
  }
  EXPECT_EQ(differ, 2);
  EXPECT_GT(std::abs(ratio[0] - ratio[1]), 0.02);
  // The manifest says what each sequence's instrument was.
  const Json m = Json::parse(ReadAll(fs::path(b) / "manifest.json"));
  ASSERT_EQ(m.at("instruments").size(), 2u);
  EXPECT_EQ(m["instruments"][1]["sequence"], 1);
  EXPECT_NE(m["instruments"][0]["jaw_length_mm"], m["instruments"][1]["jaw_length_mm"]);
  EXPECT_FALSE(Json::parse(ReadAll(fs::path(a) / "manifest.json")).contains("instruments"));
  varied.appearance.instrument_variety = 1.5;
  EXPECT_THROW(varied.Check(), InputError);
}

TEST(Generator, LightJitterMovesEachSequencesLightNotThePoses) {
  GeneratorOptions jittered = Small();
  jittered.appearance.light_offset_jitter_mm = 8.0;
  std::string a, b;
  ASSERT_NO_FATAL_FAILURE(GenerateBaseAndChanged("light", jittered, &a, &b));
  // The manifest says where each sequence's light was: within the disc about
  // the configured offset, its distance along the optical axis kept, a
  // different place per sequence.
  const Json m = Json::parse(ReadAll(fs::path(b) / "manifest.json"));
  ASSERT_EQ(m.at("lights").size(), 2u);
  const auto& base = jittered.render.light_offset_mm;
  std::vector<std::array<double, 3>> at;
  for (const Json& l : m["lights"]) {
    at.push_back(l.at("light_offset_mm").get<std::array<double, 3>>());
    EXPECT_LE(std::hypot(at.back()[0] - base[0], at.back()[1] - base[1]), 8.0 + 1e-9);
    EXPECT_EQ(at.back()[2], base[2]);
  }
  EXPECT_GT(std::hypot(at[0][0] - at[1][0], at[0][1] - at[1][1]), 0.1);
  EXPECT_FALSE(Json::parse(ReadAll(fs::path(a) / "manifest.json")).contains("lights"));
  // The light moved, so the floor's lighting and the tool's shading did:
  // the frames differ, by more than the JPEG's noise.
  for (int f : {0, 3}) {
    const cv::Mat ia = cv::imread((fs::path(a) / "images/cam0" / cv::format("%06d.jpg", f)).string());
    const cv::Mat ib = cv::imread((fs::path(b) / "images/cam0" / cv::format("%06d.jpg", f)).string());
    ASSERT_FALSE(ia.empty());
    ASSERT_FALSE(ib.empty());
    EXPECT_GT(cv::norm(ia, ib, cv::NORM_L1) / ia.total(), 1.0) << "frame " << f;
  }
  jittered.appearance.light_offset_jitter_mm = -1;
  EXPECT_THROW(jittered.Check(), InputError);
}

TEST(Generator, LabelsRoundTripAndAgreeWithTheGroundTruth) {
  const std::string dir = TempDir("labels");
  GenerateDataset(Small(), dir, false, false);
  const Dataset ds = Dataset::Open(dir);
  ASSERT_EQ(ds.rows().size(), 12u);
  ASSERT_EQ(ds.cameras().size(), 2u);
  EXPECT_DOUBLE_EQ(ds.point_spacing_mm(), 10.0);
  int visible = 0;
  for (const auto& row : ds.rows()) {
    // The shaft's axis passes through the incision point in every frame.
    const Eigen::Vector3d v = row.incision_in_cam_mm - row.tip_in_cam_mm;
    EXPECT_LT((v - v.dot(row.axis_in_cam) * row.axis_in_cam).norm(), 1e-4);  // CSV keeps 6 decimals
    EXPECT_NEAR(row.axis_in_cam.norm(), 1.0, 1e-8);
    // Point 1 is the tip's projection.
    if (row.points[0].present) {
      const cv::Point2d p = ds.cameras()[row.camera].Project(row.tip_in_cam_mm);
      EXPECT_NEAR(p.x, row.points[0].u_px, 1e-3);
      EXPECT_NEAR(p.y, row.points[0].v_px, 1e-3);
      ++visible;
    }
    const std::string label_path =
        (fs::path(dir) / "labels" / ("cam" + std::to_string(row.camera)) / (fs::path(row.image).stem().string() + ".txt")).string();
    const auto boxes = ReadYolo(label_path);
    const auto expect = MakeYoloBoxes(row, 320, 180, 12.0);
    ASSERT_EQ(boxes.size(), expect.size());
    ASSERT_EQ(static_cast<int>(boxes.size()), row.NumPointsPresent());
    for (size_t i = 0; i < boxes.size(); ++i) {
      EXPECT_EQ(boxes[i].cls, expect[i].cls);
      EXPECT_NEAR(boxes[i].cx, expect[i].cx, 1e-6);
      EXPECT_NEAR(boxes[i].w, expect[i].w, 1e-6);
      // Box centre is the point.
      const auto& p = row.points[boxes[i].cls];
      EXPECT_NEAR(boxes[i].cx * 320 - 0.5, p.u_px, 1e-3);
    }
    const cv::Mat mask = cv::imread((fs::path(dir) / row.mask).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(mask.type(), CV_8U);
    double mx;
    cv::minMaxLoc(mask, nullptr, &mx);
    EXPECT_LE(mx, 2);
  }
  EXPECT_GT(visible, 6);
}

TEST(Generator, UserBackgroundFolderIsUsed) {
  const std::string bgdir = TempDir("bg");
  fs::create_directories(bgdir);
  cv::imwrite((fs::path(bgdir) / "box.png").string(), cv::Mat(90, 160, CV_8UC3, cv::Scalar(230, 20, 220)));
  GeneratorOptions o = Small();
  o.frames = 2;
  o.appearance.backgrounds = {"user_images"};
  o.appearance.background_dir = bgdir;
  for (auto& s : o.scopes) s.circular_field_probability = 0;
  const std::string dir = TempDir("userbg");
  ASSERT_TRUE(GenerateDataset(o, dir, false, false).complete);
  const Dataset ds = Dataset::Open(dir);
  const cv::Mat img = cv::imread((fs::path(dir) / ds.rows()[0].image).string());
  const cv::Mat mask = cv::imread((fs::path(dir) / ds.rows()[0].mask).string(), cv::IMREAD_UNCHANGED);
  const cv::Scalar mean = cv::mean(img, mask == 0);
  EXPECT_GT(mean[0], 120);  // magenta: blue and red high, green low
  EXPECT_GT(mean[2], 120);
  EXPECT_LT(mean[1], 60);
  EXPECT_EQ(ds.rows()[0].background, "user_images");
}

TEST(Generator, BadInputIsRefusedWithAClearMessage) {
  auto expect_error = [](GeneratorOptions o, const std::string& needle) {
    try {
      o.Check();
      ADD_FAILURE() << "accepted; expected an error mentioning " << needle;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  GeneratorOptions o = Small();
  o.workspace.cube_center_mm = {0, 0, 20};
  expect_error(o, "does not fit inside the box");
  o = Small();
  o.scopes[0].distance_mm = 15;  // the cube reaches behind the scope
  expect_error(o, "behind the scope");
  o = Small();
  o.appearance.backgrounds = {"user_images"};
  expect_error(o, "background_dir");
  o.appearance.background_dir = TempDir("empty_bg");
  fs::create_directories(o.appearance.background_dir);
  expect_error(o, "has no images");
  o = Small();
  o.appearance.paths = {"zigzag"};
  expect_error(o, "zigzag");
  o = Small();
  o.scopes[0].calibration_file = "/nonexistent/cam.yaml";
  expect_error(o, "cannot open calibration file");
  // Unknown keys in a config are named.
  GeneratorOptions u;
  try {
    u.UpdateFromJson(Json{{"tool", {{"shaft_radius", 2.0}}}}, "config");
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("shaft_radius"), std::string::npos);
  }
  // A non-empty folder is not overwritten by accident.
  const std::string dir = TempDir("nonempty");
  fs::create_directories(dir);
  std::ofstream(fs::path(dir) / "precious.txt") << "x";
  EXPECT_THROW(GenerateDataset(Small(), dir, false, false), InputError);
  EXPECT_TRUE(fs::exists(fs::path(dir) / "precious.txt"));
}

TEST(Generator, AnInterruptedDatasetNeverClaimsToBeComplete) {
  const std::string dir = TempDir("cancel");
  GenerateDataset(Small(), dir, false, false);
  ASSERT_NO_THROW(Dataset::Open(dir));
  std::atomic<bool> cancel{true};
  const auto r = GenerateDataset(Small(), dir, true, false, &cancel);
  EXPECT_FALSE(r.complete);
  EXPECT_FALSE(fs::exists(fs::path(dir) / "manifest.json"));
  EXPECT_THROW(Dataset::Open(dir), InputError);
}

TEST(Generator, PrintedConfigReadsBackToTheSameOptions) {
  const GeneratorOptions o;
  GeneratorOptions back;
  back.scopes.clear();
  back.UpdateFromJson(o.ToJson(), "roundtrip");
  EXPECT_EQ(back.ToJson(), o.ToJson());
  const fs::path yaml = fs::temp_directory_path() / "lapose_gen.yaml";
  std::ofstream(yaml) << ToYaml(o.ToJson());
  GeneratorOptions from_yaml;
  from_yaml.UpdateFromJson(LoadConfigFile(yaml.string()), "yaml");
  EXPECT_EQ(from_yaml.ToJson(), o.ToJson());
}

}  // namespace
}  // namespace lapose
