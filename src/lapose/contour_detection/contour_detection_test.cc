#include "lapose/contour_detection/contour_detection.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"

namespace lapose {
namespace {

cv::Mat ShaftFrame() {
  cv::Mat img(1080, 1920, CV_8UC3);
  cv::randu(img, cv::Scalar(120, 110, 150), cv::Scalar(180, 170, 210));
  cv::GaussianBlur(img, img, cv::Size(0, 0), 4);
  cv::line(img, {600, 800}, {1200, 300}, cv::Scalar(20, 20, 22), 60, cv::LINE_AA);
  return img;
}

TEST(ContourDetection, FastVariantFindsThePaperVariantsEdgesInItsBox) {
  const cv::Mat img = ShaftFrame();
  const std::vector<cv::Point2d> pts = {{700, 717}, {800, 633}, {900, 550}, {1000, 467}, {1100, 383}};
  ContourOptions o;
  o.variant = ContourVariant::kCannyPaper;
  const ContourResult paper = ContourDetector(o).Process(img, pts);
  o.variant = ContourVariant::kCannyFast;
  const ContourResult fast = ContourDetector(o).Process(img, pts);
  EXPECT_EQ(paper.roi, cv::Rect(0, 0, 1920, 1080));
  EXPECT_LT(fast.roi.area(), paper.roi.area() / 4);
  EXPECT_EQ(cv::countNonZero(fast.edges(cv::Rect(0, 0, 1920, 1080)) & ~[&] {
              cv::Mat m(img.size(), CV_8U, cv::Scalar(0));
              m(fast.roi).setTo(255);
              return m;
            }()),
            0);  // nothing outside the box
  // Inside the box, nearly every paper edge pixel has a fast edge pixel within 1 px.
  cv::Mat near;
  cv::dilate(fast.edges, near, cv::Mat::ones(3, 3, CV_8U));
  const cv::Mat paper_in = paper.edges(fast.roi);
  const int total = cv::countNonZero(paper_in);
  const int matched = cv::countNonZero(paper_in & near(fast.roi));
  ASSERT_GT(total, 500);
  EXPECT_GT(static_cast<double>(matched) / total, 0.95) << matched << " of " << total;
}

// The brightness (kCannyFast) and colour (kCannyChroma) edges of `img`
// around `pts`, and how many edge pixels each has in rows y0..y1, columns
// 300..500.
std::pair<cv::Mat, cv::Mat> FastAndChromaEdges(const cv::Mat& img, const std::vector<cv::Point2d>& pts) {
  ContourOptions o;
  o.variant = ContourVariant::kCannyFast;
  const cv::Mat fast = ContourDetector(o).Process(img, pts).edges;
  o.variant = ContourVariant::kCannyChroma;
  return {fast, ContourDetector(o).Process(img, pts).edges};
}
int EdgesIn(const cv::Mat& e, int y0, int y1) { return cv::countNonZero(e.rowRange(y0, y1).colRange(300, 500)); }

TEST(ContourDetection, ChromaVariantIgnoresTheSpecularStripe) {
  // A dark achromatic shaft with a bright stripe along its middle, on red tissue.
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(40, 40, 170));
  cv::rectangle(img, cv::Rect(0, 250, 800, 100), cv::Scalar(25, 25, 25), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 290, 800, 20), cv::Scalar(235, 235, 235), cv::FILLED);
  const auto [fast, chroma] = FastAndChromaEdges(img, {{200, 300}, {600, 300}});
  EXPECT_GT(EdgesIn(fast, 280, 320), 100);    // brightness sees the stripe
  EXPECT_EQ(EdgesIn(chroma, 280, 320), 0);    // colour does not
  EXPECT_GT(EdgesIn(chroma, 245, 255), 100);  // but finds the shaft's outline
  EXPECT_GT(EdgesIn(chroma, 345, 355), 100);
}

TEST(ContourDetection, ChromaVariantSeesTheShaftsBorderInsideItsShadow) {
  // Pink tissue; the tool's shadow (same hue, a tenth of the light) runs
  // beside the shaft, touching its upper side: rows 170-250 shadow, shaft 250-350.
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(150, 160, 225));
  cv::rectangle(img, cv::Rect(0, 170, 800, 80), cv::Scalar(12, 13, 21), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 250, 800, 100), cv::Scalar(30, 30, 30), cv::FILLED);
  const std::vector<cv::Point2d> pts = {{200, 300}, {600, 300}};
  ContourOptions o;
  o.variant = ContourVariant::kCannyChroma;
  o.roi_margin_px = 200;  // mostly tissue in the box: the colour maps are used
  const cv::Mat chroma = ContourDetector(o).Process(img, pts).edges;
  auto edges_in = [&](int y0, int y1) { return cv::countNonZero(chroma.rowRange(y0, y1).colRange(300, 500)); };
  // The shaft's border inside the shadow: chroma drops with the light, the
  // saturation map does not (Lab chroma alone: no edge at rows 245-256, the
  // shadow's outer border instead), and it does not change at the shaft's edge.
  EXPECT_GT(edges_in(245, 256), 150);
  EXPECT_GT(edges_in(345, 356), 150);
}

TEST(ContourDetection, BrightnessEdgesAreAddedOnRequest) {
  // A grey shaft over the dark, achromatic box floor next to red tissue: no
  // chroma edge on the floor side, a brightness edge there.
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(40, 40, 170));
  cv::rectangle(img, cv::Rect(0, 180, 800, 70), cv::Scalar(8, 8, 8), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 250, 800, 100), cv::Scalar(70, 70, 70), cv::FILLED);
  const std::vector<cv::Point2d> pts = {{200, 300}, {600, 300}};
  ContourOptions o;
  o.variant = ContourVariant::kCannyChroma;
  o.roi_margin_px = 200;  // mostly tissue in the box: the chroma edges are used
  const ContourDetector detector(o);
  ContourResult c = detector.Process(img, pts);
  auto edges_in = [&](int y0, int y1) { return cv::countNonZero(c.edges.rowRange(y0, y1).colRange(300, 500)); };
  EXPECT_EQ(edges_in(240, 260), 0);
  EXPECT_GT(edges_in(345, 356), 150);
  cv::Mat grey;
  cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
  detector.AddBrightnessEdges(grey, &c);
  EXPECT_TRUE(c.brightness_added);
  EXPECT_GT(edges_in(245, 256), 150);
  EXPECT_GT(edges_in(345, 356), 150);  // the chroma edges stay
  EXPECT_EQ(cv::countNonZero(c.edges.rowRange(260, 345)), 0);  // nothing on the shaft
}

TEST(ContourDetection, AMostlyGreyBoxKeepsItsColourEdges) {
  // A dark shaft (rows 250-350) under a grey wall, with dark red tissue of
  // the shaft's own grey level along its lower side (rows 350-420): most of
  // the box is achromatic, so brightness edges are added, but the shaft's
  // lower border is only a colour edge and must stay.
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(90, 90, 90));
  cv::rectangle(img, cv::Rect(0, 350, 800, 70), cv::Scalar(10, 10, 80), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 250, 800, 100), cv::Scalar(31, 31, 31), cv::FILLED);
  const auto [fast, chroma] = FastAndChromaEdges(img, {{200, 300}, {600, 300}});
  EXPECT_EQ(EdgesIn(fast, 340, 360), 0);      // no brightness step at the lower border
  EXPECT_GT(EdgesIn(chroma, 340, 360), 150);  // the colour edge
  EXPECT_GT(EdgesIn(chroma, 245, 256), 150);  // and the brightness edge at the wall
}

TEST(ContourDetection, SegmentationKeepsTheColourEdgesNearTheLearnedOutline) {
  // A dark grey shaft (rows 250-350) with a bright stripe (rows 290-310) on
  // dark blue tissue of nearly its grey level: only a colour edge at its
  // borders. The learned mask is 8 px too wide on each side, as the
  // network's are on dark floors.
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(110, 30, 20));
  cv::rectangle(img, cv::Rect(0, 250, 800, 100), cv::Scalar(30, 30, 30), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 290, 800, 20), cv::Scalar(235, 235, 235), cv::FILLED);
  cv::Mat mask = cv::Mat::zeros(img.size(), CV_8U);
  cv::rectangle(mask, cv::Rect(100, 242, 600, 116), cv::Scalar(255), cv::FILLED);
  ContourOptions o;
  o.variant = ContourVariant::kSegmentation;
  const ContourDetector detector(o);
  ContourResult c = detector.ProcessSegmentation(img, mask, {{200, 300}, {600, 300}});
  auto edges_in = [&](int y0, int y1) { return cv::countNonZero(c.edges.rowRange(y0, y1).colRange(300, 500)); };
  // The image's borders, not the mask's outline (rows 242 and 357) nor the stripe.
  EXPECT_GT(edges_in(245, 256), 150);
  EXPECT_GT(edges_in(345, 356), 150);
  EXPECT_EQ(edges_in(238, 244), 0);
  EXPECT_EQ(edges_in(356, 362), 0);
  EXPECT_EQ(edges_in(260, 340), 0);
  // The edge stage's second chance adds brightness edges within the band
  // only: the stripe's stay out.
  cv::Mat grey;
  cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
  detector.AddBrightnessEdges(grey, &c);
  EXPECT_TRUE(c.brightness_added);
  EXPECT_EQ(edges_in(280, 320), 0);
  EXPECT_GT(edges_in(245, 256), 150);
}

TEST(ContourDetection, OptionsAreChecked) {
  ContourOptions o;
  o.median_ksize = 24;
  EXPECT_THROW(o.Check(), InputError);
  EXPECT_THROW(ParseContourVariant("sam"), InputError);
  EXPECT_EQ(ParseContourVariant("canny_paper"), ContourVariant::kCannyPaper);
}

}  // namespace
}  // namespace lapose
