#include "lapose/pixel_detection/fast_layers.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/dnn/all_layers.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace lapose {
namespace {

std::atomic<bool> g_fast{true};

// One output row of the horizontal 2× pass: o[2j] = t[j-1]/4 + 3t[j]/4,
// o[2j+1] = 3t[j]/4 + t[j+1]/4, the ends replicated (cv::resize's clamp).
void HorizontalRow(const float* t, int w, float* o) {
  auto at = [&](int j) { return t[std::clamp(j, 0, w - 1)]; };
  int j = 0;
  // The ends (and a row too short for one vector) one value at a time.
  auto scalar = [&](int k) {
    o[2 * k] = 0.25f * at(k - 1) + 0.75f * t[k];
    o[2 * k + 1] = 0.75f * t[k] + 0.25f * at(k + 1);
  };
  scalar(j++);
#if CV_SIMD
  const int lanes = cv::v_float32::nlanes;
  const cv::v_float32 q = cv::vx_setall_f32(0.25f), tq = cv::vx_setall_f32(0.75f);
  for (; j + lanes < w; j += lanes) {
    const cv::v_float32 c = cv::vx_load(t + j);
    const cv::v_float32 even = cv::v_muladd(cv::vx_load(t + j - 1), q, c * tq);
    const cv::v_float32 odd = cv::v_muladd(cv::vx_load(t + j + 1), q, c * tq);
    cv::v_float32 lo, hi;
    cv::v_zip(even, odd, lo, hi);
    cv::v_store(o + 2 * j, lo);
    cv::v_store(o + 2 * j + lanes, hi);
  }
#endif
  for (; j < w; ++j) scalar(j);
}

// Plane [h, w] → [2h, 2w]: each input row blended with its neighbour above
// (even output row) or below (odd), then widened.
void UpsamplePlane(const float* src, int h, int w, float* dst, std::vector<float>& tmp) {
  tmp.resize(w);
  for (int i = 0; i < h; ++i) {
    const float* row = src + static_cast<size_t>(i) * w;
    const float* neighbours[2] = {src + static_cast<size_t>(std::max(i - 1, 0)) * w,
                                  src + static_cast<size_t>(std::min(i + 1, h - 1)) * w};
    for (int k = 0; k < 2; ++k) {
      const float* nb = neighbours[k];
      for (int j = 0; j < w; ++j) tmp[j] = 0.25f * nb[j] + 0.75f * row[j];
      HorizontalRow(tmp.data(), w, dst + static_cast<size_t>(2 * i + k) * 2 * w);
    }
  }
}

// The one float NCHW input and output of a layer's forward() (headers on
// OpenCV's buffers), checked: the CPU target, continuous blobs.
std::pair<cv::Mat, cv::Mat> FloatInOut(cv::InputArrayOfArrays inputs_arr, cv::OutputArrayOfArrays outputs_arr,
                                       const char* what) {
  std::vector<cv::Mat> inputs, outputs;
  inputs_arr.getMatVector(inputs);
  outputs_arr.getMatVector(outputs);
  if (inputs[0].type() != CV_32F) CV_Error(cv::Error::StsUnsupportedFormat, what);
  CV_Assert(inputs[0].isContinuous() && outputs[0].isContinuous());
  return {inputs[0], outputs[0]};
}

class Upsample2xLayer final : public cv::dnn::Layer {
 public:
  explicit Upsample2xLayer(const cv::dnn::LayerParams& params) { setParamsFrom(params); }

  bool getMemoryShapes(const std::vector<cv::dnn::MatShape>& inputs, const int /*required_outputs*/,
                       std::vector<cv::dnn::MatShape>& outputs,
                       std::vector<cv::dnn::MatShape>& /*internals*/) const override {
    CV_CheckEQ(inputs.size(), static_cast<size_t>(1), "lapose 2x upsampling: one input");
    CV_CheckEQ(inputs[0].size(), static_cast<size_t>(4), "lapose 2x upsampling: an NCHW input");
    outputs.assign(1, inputs[0]);
    outputs[0][2] *= 2;
    outputs[0][3] *= 2;
    return false;
  }

  void forward(cv::InputArrayOfArrays inputs_arr, cv::OutputArrayOfArrays outputs_arr,
               cv::OutputArrayOfArrays /*internals*/) override {
    auto [in, out] = FloatInOut(inputs_arr, outputs_arr, "lapose 2x upsampling: float input (CPU target)");
    const int h = in.size[2], w = in.size[3], planes = in.size[0] * in.size[1];
    const float* src = in.ptr<float>();
    float* dst = out.ptr<float>();
    cv::parallel_for_(cv::Range(0, planes), [&](const cv::Range& r) {
      std::vector<float> tmp;
      for (int p = r.start; p < r.end; ++p)
        UpsamplePlane(src + static_cast<size_t>(p) * h * w, h, w, dst + static_cast<size_t>(p) * 4 * h * w, tmp);
    });
  }
};

// The Resize that the importer makes of PyTorch's 2× bilinear
// F.interpolate (OpenCV 4.6: interpolation "opencv_linear", zoom factors 2,
// no target size, no second input).
bool IsHalfPixelBilinear2x(const cv::dnn::LayerParams& p) {
  const std::string mode = p.get<std::string>("coordinate_transformation_mode", "half_pixel");
  return p.get<std::string>("interpolation", "") == "opencv_linear" &&
         (mode == "half_pixel" || mode == "pytorch_half_pixel") && !p.get<bool>("align_corners", false) &&
         !p.get<bool>("has_dynamic_shapes", false) && !p.has("width") && !p.has("height") &&
         p.get<float>("zoom_factor_x", 0.f) == 2.f && p.get<float>("zoom_factor_y", 0.f) == 2.f;
}

cv::Ptr<cv::dnn::Layer> CreateResize(cv::dnn::LayerParams& params) {
  if (g_fast.load() && IsHalfPixelBilinear2x(params)) return cv::makePtr<Upsample2xLayer>(params);
  return cv::dnn::ResizeLayer::create(params);
}

class DilatedDepthwiseLayer final : public cv::dnn::Layer {
 public:
  DilatedDepthwiseLayer(const cv::dnn::LayerParams& params, int dilation) : dilation_(dilation) {
    setParamsFrom(params);
    weights_ = params.blobs[0].clone();  // [C, 1, 3, 3]
    const int c = weights_.size[0];
    bias_ = params.blobs.size() > 1 ? params.blobs[1].reshape(1, 1).clone() : cv::Mat::zeros(1, c, CV_32F);
  }

  bool getMemoryShapes(const std::vector<cv::dnn::MatShape>& inputs, const int /*required_outputs*/,
                       std::vector<cv::dnn::MatShape>& outputs,
                       std::vector<cv::dnn::MatShape>& /*internals*/) const override {
    CV_CheckEQ(inputs.size(), static_cast<size_t>(1), "lapose depthwise convolution: one input");
    CV_CheckEQ(inputs[0].size(), static_cast<size_t>(4), "lapose depthwise convolution: an NCHW input");
    CV_CheckEQ(inputs[0][1], weights_.size[0], "lapose depthwise convolution: one filter per input channel");
    outputs.assign(1, inputs[0]);  // stride 1, padding = dilation: the same size
    return false;
  }

  // The ReLU after it, fused as OpenCV fuses one into its own convolution
  // (the net then skips the ReLU layer).
  bool setActivation(const cv::Ptr<cv::dnn::ActivationLayer>& layer) override {
    const auto* relu = dynamic_cast<const cv::dnn::ReLULayer*>(layer.get());
    if (relu_ || !relu || relu->negativeSlope != 0.f) return false;
    relu_ = true;
    return true;
  }

  void forward(cv::InputArrayOfArrays inputs_arr, cv::OutputArrayOfArrays outputs_arr,
               cv::OutputArrayOfArrays /*internals*/) override {
    auto [in, out] = FloatInOut(inputs_arr, outputs_arr, "lapose depthwise convolution: float input (CPU target)");
    const int channels = in.size[1], h = in.size[2], w = in.size[3], d = dilation_;
    const float* src = in.ptr<float>();
    float* dst = out.ptr<float>();
    cv::parallel_for_(cv::Range(0, in.size[0] * channels), [&](const cv::Range& r) {
      for (int p = r.start; p < r.end; ++p) {
        const int c = p % channels;
        const float* kernel = weights_.ptr<float>(c);
        const float* plane = src + static_cast<size_t>(p) * h * w;
        float* o = dst + static_cast<size_t>(p) * h * w;
        std::fill(o, o + h * w, bias_.at<float>(c));
        // Tap (ky, kx) adds weight × the input shifted by its offset, over
        // the outputs whose input lies inside (zero padding elsewhere).
        for (int ky = 0; ky < 3; ++ky)
          for (int kx = 0; kx < 3; ++kx) {
            const int dy = (ky - 1) * d, dx = (kx - 1) * d;
            const float k = kernel[3 * ky + kx];
            const int x0 = std::max(0, -dx), x1 = std::min(w, w - dx);
            for (int y = std::max(0, -dy); y < std::min(h, h - dy); ++y) {
              const float* row = plane + static_cast<size_t>(y + dy) * w + dx;
              float* orow = o + static_cast<size_t>(y) * w;
              for (int x = x0; x < x1; ++x) orow[x] += k * row[x];
            }
          }
        if (relu_)
          for (int i = 0; i < h * w; ++i) o[i] = std::max(o[i], 0.f);
      }
    });
  }

 private:
  int dilation_;
  cv::Mat weights_, bias_;
  bool relu_ = false;
};

// A DictValue of one or more ints, every one equal to `want` (want < 0:
// equal to each other); the common value, or 0.
int AllEqual(const cv::dnn::LayerParams& p, const char* key, int want) {
  if (!p.has(key)) return 0;
  const cv::dnn::DictValue& v = p.get(key);
  if (!v.isInt() || v.size() < 1) return 0;
  const int first = v.get<int>(0);
  for (int i = 0; i < v.size(); ++i)
    if (v.get<int>(i) != first) return 0;
  return want < 0 || first == want ? first : 0;
}

// The importer's parameters for a 3×3 depthwise convolution, stride 1,
// dilation d ≥ 2, padding d all round (the output the input's size), float
// weights [C, 1, 3, 3] and an optional bias [C]; any key beyond those it
// writes for one means another case. Returns d, or 0.
int DilatedDepthwise3x3(const cv::dnn::LayerParams& p) {
  static const std::set<std::string> known = {"kernel_size", "stride",     "dilation",          "pad",
                                              "group",       "num_output", "has_dynamic_shapes"};
  for (auto it = p.begin(); it != p.end(); ++it)
    if (!known.count(it->first)) return 0;
  if (p.blobs.empty() || p.blobs.size() > 2 || p.get<bool>("has_dynamic_shapes", false)) return 0;
  const cv::Mat& w = p.blobs[0];
  if (w.type() != CV_32F || w.dims != 4 || w.size[1] != 1 || w.size[2] != 3 || w.size[3] != 3) return 0;
  const int c = w.size[0];
  if (p.blobs.size() == 2 && (p.blobs[1].type() != CV_32F || static_cast<int>(p.blobs[1].total()) != c)) return 0;
  if (p.get<int>("group", 1) != c || p.get<int>("num_output", 0) != c) return 0;
  if (!AllEqual(p, "kernel_size", 3) || !AllEqual(p, "stride", 1)) return 0;
  const int d = AllEqual(p, "dilation", -1);
  if (d < 2 || AllEqual(p, "pad", d) != d) return 0;
  return d;
}

cv::Ptr<cv::dnn::Layer> CreateConvolution(cv::dnn::LayerParams& params) {
  if (g_fast.load())
    if (const int d = DilatedDepthwise3x3(params)) return cv::makePtr<DilatedDepthwiseLayer>(params, d);
  return cv::dnn::ConvolutionLayer::create(params);
}

}  // namespace

void RegisterFastLayers() {
  static std::once_flag once;
  std::call_once(once, [] {
    cv::dnn::LayerFactory::registerLayer("Resize", CreateResize);
    cv::dnn::LayerFactory::registerLayer("Convolution", CreateConvolution);
  });
}

void UseFastLayers(bool on) {
  RegisterFastLayers();
  g_fast.store(on);
}

}  // namespace lapose
