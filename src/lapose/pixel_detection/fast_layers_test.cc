#include "lapose/pixel_detection/fast_layers.h"

#include <gtest/gtest.h>

#include <opencv2/dnn.hpp>
#include <opencv2/dnn/all_layers.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "lapose/pixel_detection/pixel_detection.h"

namespace lapose {
namespace {

// A net of one Resize layer with the parameters OpenCV 4.6's importer gives
// PyTorch's 2× bilinear F.interpolate (see fast_layers.h).
cv::dnn::Net OneResize(bool fast, double zoom = 2, const std::string& interpolation = "opencv_linear") {
  UseFastLayers(fast);
  cv::dnn::LayerParams p;
  p.set("interpolation", interpolation);
  p.set("coordinate_transformation_mode", "half_pixel");
  p.set("align_corners", false);
  p.set("zoom_factor_x", zoom);
  p.set("zoom_factor_y", zoom);
  cv::dnn::Net net;
  net.addLayerToPrev("up", "Resize", p);
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.getLayer(net.getLayerId("up"));  // made now, under this setting (a net makes its layers when first asked)
  UseFastLayers(true);
  return net;
}

bool IsOpenCvsResize(cv::dnn::Net& net, const std::string& layer = "up") {
  return dynamic_cast<cv::dnn::ResizeLayer*>(net.getLayer(net.getLayerId(layer)).get()) != nullptr;
}

// The names of a net's layers of one type.
std::vector<std::string> LayersOfType(cv::dnn::Net& net, const std::string& type) {
  std::vector<std::string> names;
  for (const std::string& n : net.getLayerNames())
    if (net.getLayer(net.getLayerId(n))->type == type) names.push_back(n);
  return names;
}

cv::Mat RandomBlob(std::vector<int> shape, int seed) {
  cv::Mat m(static_cast<int>(shape.size()), shape.data(), CV_32F);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, -5.0, 5.0);
  return m;
}

cv::Mat Forward(cv::dnn::Net& net, const cv::Mat& blob) {
  net.setInput(blob);
  return net.forward().clone();
}

TEST(UpsampleLayer, MatchesCvResizePlaneByPlaneAtEverySize) {
  // Sizes below one SIMD vector, odd, the detector's own; batch of two.
  for (const auto& hw : std::vector<cv::Size>{{1, 1}, {5, 1}, {1, 7}, {3, 7}, {9, 4}, {20, 12}, {80, 48}, {33, 17}}) {
    const cv::Mat in = RandomBlob({2, 3, hw.height, hw.width}, hw.area());
    cv::dnn::Net net = OneResize(true);
    ASSERT_FALSE(IsOpenCvsResize(net));
    const cv::Mat out = Forward(net, in);
    ASSERT_EQ(out.size[2], 2 * hw.height);
    ASSERT_EQ(out.size[3], 2 * hw.width);
    double worst = 0;
    for (int n = 0; n < 2; ++n)
      for (int c = 0; c < 3; ++c) {
        const cv::Mat plane(hw.height, hw.width, CV_32F, const_cast<float*>(in.ptr<float>(n, c)));
        const cv::Mat got(2 * hw.height, 2 * hw.width, CV_32F, const_cast<float*>(out.ptr<float>(n, c)));
        cv::Mat want;
        cv::resize(plane, want, got.size(), 0, 0, cv::INTER_LINEAR);  // half-pixel centres, edges clamped
        worst = std::max(worst, cv::norm(got, want, cv::NORM_INF));
      }
    // Values up to 5: float rounding only (the two sum in another order).
    EXPECT_LT(worst, 5e-6) << hw;
  }
}

TEST(UpsampleLayer, EqualsOpenCvsLayerAndLeavesOtherResizesToIt) {
  const cv::Mat in = RandomBlob({1, 4, 6, 10}, 7);
  cv::dnn::Net fast = OneResize(true), builtin = OneResize(false);
  ASSERT_TRUE(IsOpenCvsResize(builtin));
  EXPECT_LT(cv::norm(Forward(fast, in), Forward(builtin, in), cv::NORM_INF), 5e-6);
  // Another factor and nearest neighbour are OpenCV's layer, as before.
  cv::dnn::Net three = OneResize(true, 3), nearest = OneResize(true, 2, "nearest");
  EXPECT_TRUE(IsOpenCvsResize(three));
  EXPECT_TRUE(IsOpenCvsResize(nearest));
  EXPECT_EQ(Forward(three, in).size[3], 30);
}

// A 3×3 depthwise convolution over `channels`, with the parameters OpenCV
// 4.6's importer writes for an ONNX Conv, then (relu) a ReLU.
cv::dnn::Net OneDepthwise(bool fast, int channels, int dilation, int stride, bool bias, bool relu) {
  UseFastLayers(fast);
  cv::dnn::LayerParams p;
  const int three[] = {3, 3}, strides[] = {stride, stride}, dil[] = {dilation, dilation};
  const int pads[] = {dilation, dilation, dilation, dilation};
  p.set("kernel_size", cv::dnn::DictValue::arrayInt(three, 2));
  p.set("stride", cv::dnn::DictValue::arrayInt(strides, 2));
  p.set("dilation", cv::dnn::DictValue::arrayInt(dil, 2));
  p.set("pad", cv::dnn::DictValue::arrayInt(pads, 4));
  p.set("group", channels);
  p.set("num_output", channels);
  p.blobs.push_back(RandomBlob({channels, 1, 3, 3}, 11 * dilation + channels));
  if (bias) p.blobs.push_back(RandomBlob({channels, 1}, 5));
  cv::dnn::Net net;
  net.addLayerToPrev("conv", "Convolution", p);
  if (relu) {
    cv::dnn::LayerParams r;
    net.addLayerToPrev("relu", "ReLU", r);
  }
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.getLayer(net.getLayerId("conv"));
  UseFastLayers(true);
  return net;
}

bool IsOpenCvsConvolution(cv::dnn::Net& net) {
  return dynamic_cast<cv::dnn::ConvolutionLayer*>(net.getLayer(net.getLayerId("conv")).get()) != nullptr;
}

TEST(DilatedDepthwiseLayer, EqualsOpenCvsConvolutionWithAndWithoutBiasAndReLU) {
  // The detector's (128 channels at 12×20, dilations 2 and 4), planes
  // smaller than the dilation, a batch of two.
  struct Case {
    std::vector<int> shape;
    int dilation;
    bool bias, relu;
  };
  const std::vector<Case> cases = {{{1, 128, 12, 20}, 2, true, true}, {{1, 128, 12, 20}, 4, true, true},
                                   {{2, 5, 9, 7}, 3, false, true},    {{1, 4, 3, 2}, 4, true, false},
                                   {{1, 3, 1, 1}, 2, true, true},     {{2, 6, 17, 33}, 2, false, false}};
  for (const Case& c : cases) {
    const int ch = c.shape[1];
    cv::dnn::Net fast = OneDepthwise(true, ch, c.dilation, 1, c.bias, c.relu);
    cv::dnn::Net builtin = OneDepthwise(false, ch, c.dilation, 1, c.bias, c.relu);
    ASSERT_FALSE(IsOpenCvsConvolution(fast));
    ASSERT_TRUE(IsOpenCvsConvolution(builtin));
    const cv::Mat in = RandomBlob(c.shape, c.dilation + ch);
    const cv::Mat a = Forward(builtin, in), b = Forward(fast, in);
    ASSERT_EQ(a.size, b.size);
    const double scale = std::max(1.0, cv::norm(a, cv::NORM_INF));
    EXPECT_LT(cv::norm(a, b, cv::NORM_INF) / scale, 2e-6) << c.shape[2] << "x" << c.shape[3] << " d" << c.dilation;
    if (c.relu) {
      double lo = 0;
      cv::minMaxLoc(b.reshape(1, 1), &lo);
      EXPECT_GE(lo, 0.0);  // the fused ReLU ran
      EXPECT_GT(cv::countNonZero(b.reshape(1, 1) == 0), 0);
    }
  }
}

TEST(DilatedDepthwiseLayer, LeavesEveryOtherConvolutionToOpenCv) {
  cv::dnn::Net undilated = OneDepthwise(true, 8, 1, 1, true, false), strided = OneDepthwise(true, 8, 2, 2, true, false);
  EXPECT_TRUE(IsOpenCvsConvolution(undilated));
  EXPECT_TRUE(IsOpenCvsConvolution(strided));
}

TEST(FastLayers, ShippedNetworksGiveOpenCvsOutputs) {
  // Every output of the shipped detector and point-1 refiner, each read
  // once with the fast layers and once without.
  for (const auto& [file, shape] : std::vector<std::pair<std::string, std::vector<int>>>{
           {"lapose-detector.onnx", {1, 3, 192, 320}}, {"lapose-refiner.onnx", {2, 3, 64, 64}}}) {
    const std::string path = ResolveModelPath("model", file);
    UseFastLayers(false);
    cv::dnn::Net builtin = LoadOnnxNet(path, "model");
    UseFastLayers(true);
    cv::dnn::Net fast = LoadOnnxNet(path, "model");
    // The importer makes each layer as it reads it (the setting at that time).
    const std::vector<std::string> resizes = LayersOfType(fast, "Resize");
    ASSERT_EQ(resizes.size(), file == "lapose-detector.onnx" ? 3u : 2u);
    for (const std::string& r : resizes) {
      EXPECT_TRUE(IsOpenCvsResize(builtin, r)) << file << " " << r;
      EXPECT_FALSE(IsOpenCvsResize(fast, r)) << file << " " << r;
    }
    // The dilated depthwise layers (the detector's three at 1/16, the
    // refiner's two at 1/4) are lapose's; every other convolution OpenCV's.
    int lapose_convolutions = 0;
    for (const std::string& c : LayersOfType(fast, "Convolution"))
      lapose_convolutions += !dynamic_cast<cv::dnn::ConvolutionLayer*>(fast.getLayer(fast.getLayerId(c)).get());
    EXPECT_EQ(lapose_convolutions, file == "lapose-detector.onnx" ? 3 : 2);
    cv::Mat in = RandomBlob(shape, 3);
    in = (in + 5.0) / 10.0;  // pixels in [0, 1], as blobFromImage gives them
    std::vector<cv::Mat> a = WarmUpOnnxNet(builtin, in), b = WarmUpOnnxNet(fast, in);
    ASSERT_EQ(a.size(), b.size()) << file;
    for (size_t i = 0; i < a.size(); ++i) {
      const double scale = std::max(1.0, cv::norm(a[i], cv::NORM_INF));
      // Logits of size ~10-40: a few float ulps through ~20 layers.
      EXPECT_LT(cv::norm(a[i], b[i], cv::NORM_INF) / scale, 2e-6) << file << " output " << i;
    }
  }
}

TEST(FastLayers, TheEdgeRefinerKeepsOpenCvsLayersAndOutputs) {
  // Full 3x3 convolutions, padding and pooling only: nothing of it is
  // lapose's, and its outputs are OpenCV's bit for bit.
  const std::string path = ResolveModelPath("model", "lapose-edge-refiner.onnx");
  UseFastLayers(false);
  cv::dnn::Net builtin = LoadOnnxNet(path, "edge refiner");
  UseFastLayers(true);
  cv::dnn::Net fast = LoadOnnxNet(path, "edge refiner");
  const std::vector<std::string> convolutions = LayersOfType(fast, "Convolution");
  ASSERT_FALSE(convolutions.empty());
  for (const std::string& c : convolutions)
    EXPECT_NE(dynamic_cast<cv::dnn::ConvolutionLayer*>(fast.getLayer(fast.getLayerId(c)).get()), nullptr) << c;
  cv::Mat in = (RandomBlob({6, 3, 16, 48}, 4) + 5.0) / 10.0;
  const std::vector<cv::Mat> a = WarmUpOnnxNet(builtin, in), b = WarmUpOnnxNet(fast, in);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(cv::norm(a[i], b[i], cv::NORM_INF), 0.0) << "output " << i;
}

}  // namespace
}  // namespace lapose
