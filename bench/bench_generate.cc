// Generator speed at 1920x1080 with every effect on (shadows, antialiasing,
// motion blur, noise, vignetting, distortion, image circle), and the cost of
// each effect by switching it off. Run: build/lapose_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <opencv2/dnn.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "lapose/contour_detection/contour_detection.h"
#include "lapose/edge_detection/edge_detection.h"
#include "lapose/edge_detection/edge_refiner.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/pixel_detection/area_resize.h"
#include "lapose/pixel_detection/fast_layers.h"
#include "lapose/tip_detection/tip_detection.h"
#include "lapose/util/memory.h"
#include "lapose/synth/generator.h"

namespace lapose {
namespace {

struct Scene {
  GeneratorOptions o;
  CameraSetup cam;
  FloorTexture tex;
  ToolMotion motion;
  Scene()
      : motion(ToolMotion::Create(PathKind::kSpiral, WorkspaceOptions{}, MotionOptions{}, 50, 10, 4)) {
    o.scopes.resize(1);
    o.scopes[0].circular_field_probability = 1.0;
    cam = MakeCameraSetups(o)[0];
    tex = MakeFloorTexture(BackgroundKind::kAbdomen, {340, 280}, {0, 0}, 8);
  }
  FrameRequest Request(int i) const {
    FrameRequest q;
    auto pose = [&](double t) { return ToolPoseInCam(cam, motion.At(t)); };
    const double t = i / 30.0;
    q.pose = pose(t);
    q.pose_exposure_start = pose(t - 1 / 120.0);
    q.pose_exposure_end = pose(t + 1 / 120.0);
    q.noise_seed = i;
    return q;
  }
};

const Scene& TheScene() {
  static const Scene s;
  return s;
}

// arg: 0 all effects, 1 no shadows, 2 no antialiasing, 3 no motion blur, 4 no noise
void BM_RenderFrame1080p(benchmark::State& state) {
  const Scene& s = TheScene();
  RenderOptions ro = s.o.render;
  switch (state.range(0)) {
    case 1: ro.shadows = false; break;
    case 2: ro.antialias = false; break;
    case 3: ro.motion_blur = false; break;
    case 4: ro.read_noise = ro.shot_noise = 0; break;
    default: break;
  }
  ToolGeometry tool(s.o.tool);
  SceneRenderer r(s.cam, tool, ro);
  r.SetBackground(s.tex);
  int i = 0;
  for (auto _ : state) {
    RenderedFrame f = r.Render(s.Request(i++ % 300), ToolAppearance{});
    benchmark::DoNotOptimize(f.bgr.data);
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RenderFrame1080p)->Arg(0)->Arg(1)->Arg(2)->Arg(3)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_EncodeJpegAndMask1080p(benchmark::State& state) {
  const Scene& s = TheScene();
  ToolGeometry tool(s.o.tool);
  SceneRenderer r(s.cam, tool, s.o.render);
  r.SetBackground(s.tex);
  const RenderedFrame f = r.Render(s.Request(5), ToolAppearance{});
  std::vector<uint8_t> buf;
  for (auto _ : state) {
    cv::imencode(".jpg", f.bgr, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
    cv::imencode(".png", f.labels, buf, {cv::IMWRITE_PNG_COMPRESSION, 1});
    benchmark::DoNotOptimize(buf.data());
  }
}
BENCHMARK(BM_EncodeJpegAndMask1080p)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FloorTexture(benchmark::State& state) {
  uint64_t seed = 0;
  for (auto _ : state) {
    FloorTexture t = MakeFloorTexture(static_cast<BackgroundKind>(state.range(0)), {340, 280}, {0, 0}, seed++);
    benchmark::DoNotOptimize(t.albedo.data);
  }
}
BENCHMARK(BM_FloorTexture)->DenseRange(0, 3)->Unit(benchmark::kMillisecond)->UseRealTime();

// Module 2 on one rendered 1080p abdomen frame, points from its ground truth.
// arg: 0 canny_paper (whole frame), 1 canny_fast, 2 canny_chroma,
// 3 canny_chroma + AddBrightnessEdges (its second chance), 4 segmentation
// (the shipped detector's mask logits rasterized around the points, then
// the chroma edges near its outline: the contour stage as the pipeline runs
// it; the network itself is module 1's time, BM_Detect1080p).
struct ModuleFrame {
  cv::Mat bgr, grey;
  std::vector<cv::Point2d> points;
  EdgeSearchResult edges;  // the default contour's and edge search's pair
  ModuleFrame() {
    const Scene& s = TheScene();
    ToolGeometry tool(s.o.tool);
    SceneRenderer r(s.cam, tool, s.o.render);
    r.SetBackground(s.tex);
    const FrameRequest q = s.Request(40);
    const RenderedFrame f = r.Render(q, ToolAppearance{});
    bgr = f.bgr;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    const GroundTruthRow gt = MakeGroundTruth(s.cam, q.pose, true, s.o.tool.shaft_radius_mm, 10.0, f.labels);
    for (const auto& p : gt.points)
      if (p.present) points.emplace_back(p.u_px, p.v_px);
    const ContourResult c = ContourDetector(ContourOptions{}).Process(bgr, points, grey);
    edges = EdgeDetector(EdgeSearchOptions{}).Process(c.edges, points, grey);
  }
};
const ModuleFrame& TheModuleFrame() {
  static const ModuleFrame f;
  return f;
}
// False (and the benchmark marked skipped) when the frame gave no edge pair.
bool HasEdges(const ModuleFrame& f, benchmark::State& state) {
  if (!f.edges.ok) state.SkipWithError("no edge pair on the benchmark frame");
  return f.edges.ok;
}

void BM_Contour1080p(benchmark::State& state) {
  const ModuleFrame& f = TheModuleFrame();
  ContourOptions o;
  const int v = static_cast<int>(state.range(0));
  o.variant = v == 0   ? ContourVariant::kCannyPaper
              : v == 1 ? ContourVariant::kCannyFast
              : v == 4 ? ContourVariant::kSegmentation
                       : ContourVariant::kCannyChroma;
  const ContourDetector d(o);
  ShaftMaskLogits logits;
  if (v == 4) {
    DetectorOptions detector_options;
    detector_options.compute_mask = false;
    logits = MakePixelDetector(detector_options)->Detect(f.bgr).mask_logits;
    if (logits.empty()) {
      state.SkipWithError("the shipped detector gave no mask");
      return;
    }
  }
  for (auto _ : state) {
    ContourResult c;
    if (v == 4)
      c = d.ProcessSegmentation(f.bgr, logits.FrameMask(f.bgr.size(), d.PointsBox(f.points, f.bgr.size())), f.points,
                                f.grey);
    else
      c = d.Process(f.bgr, f.points, f.grey);
    if (v == 3) d.AddBrightnessEdges(f.grey, &c);
    benchmark::DoNotOptimize(c.edges.data);
  }
  state.counters["points"] = static_cast<double>(f.points.size());
}
BENCHMARK(BM_Contour1080p)->DenseRange(0, 4)->Unit(benchmark::kMillisecond)->UseRealTime();

// Module 3 on the chroma contour of the same frame. arg: 0 literal, 1 fast,
// 2 map, 3 map without runner-up pairs (what the tracker runs without the
// point spacing: nothing judges runners-up there); 4 and 5: Algorithm 1
// alone, as the paper times it (map, no runner-ups, no sub-pixel
// refinement) at θ_rotate-step 0.5° and 0.1°.
void BM_EdgeSearch1080p(benchmark::State& state) {
  const ModuleFrame& f = TheModuleFrame();
  const ContourResult c = ContourDetector(ContourOptions{}).Process(f.bgr, f.points, f.grey);
  EdgeSearchOptions o;
  o.impl = state.range(0) == 0 ? EdgeSearchImpl::kLiteral : state.range(0) == 1 ? EdgeSearchImpl::kFast : EdgeSearchImpl::kMap;
  if (state.range(0) >= 3) o.max_alternatives = 0;
  if (state.range(0) >= 4) o.subpixel_refine = false;
  if (state.range(0) == 5) o.theta_rotate_step_deg = 0.1;
  const EdgeDetector d(o);
  for (auto _ : state) {
    EdgeSearchResult r = d.Process(c.edges, f.points, f.grey);
    benchmark::DoNotOptimize(r.left_score);
  }
}
BENCHMARK(BM_EdgeSearch1080p)->DenseRange(0, 5)->Unit(benchmark::kMillisecond)->UseRealTime();

// The learned edge refiner (the shipped models/lapose-edge-refiner.onnx) on
// the pair the default edge search finds there: cutting 2 × 8 strips,
// the network on them as one batch, and the two line fits; arg 1 fits them
// in the undistorted image of a barrel-distorting scope (k1 = -0.12, the
// frame's own intrinsics otherwise), as the pipeline does with one: the
// undistortion's cost (the frame itself is rendered without distortion).
void BM_EdgeRefiner1080p(benchmark::State& state) {
  const ModuleFrame& f = TheModuleFrame();
  if (!HasEdges(f, state)) return;
  const EdgeSearchResult& e = f.edges;
  EdgeRefinerOptions o;
  o.model = "model";
  auto refiner = MakeEdgeRefiner(o);
  const CameraModel& c = TheScene().cam.model;
  const CameraModel distorted(c.width(), c.height(), c.fx(), c.fy(), c.cx(), c.cy(), {-0.12, 0.03, 0, 0, 0});
  int moved = 0;
  for (auto _ : state) {
    ImageSegment left = e.left, right = e.right;
    const EdgeRefinement r = refiner->Refine(f.bgr, &left, &right, state.range(0) == 1 ? &distorted : nullptr);
    moved += r.moved[0] + r.moved[1];
    benchmark::DoNotOptimize(left.tip_px.x);
  }
  state.counters["sides_moved"] = static_cast<double>(moved) / std::max<int64_t>(1, state.iterations());
}
BENCHMARK(BM_EdgeRefiner1080p)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// Module 4 on the same frame's default edge pair: arg 0 the median profile's
// step alone (rim_fit off), 1 with the rim fit (the default).
void BM_Tip1080p(benchmark::State& state) {
  const ModuleFrame& f = TheModuleFrame();
  if (!HasEdges(f, state)) return;
  const EdgeSearchResult& e = f.edges;
  TipDetectionOptions o;
  o.rim_fit = state.range(0) == 1;
  const TipDetector d(o);
  int fitted = 0;
  for (auto _ : state) {
    const TipDetectionResult r = d.Process(f.grey, e.left, e.right);
    fitted += r.rim_fitted;
    benchmark::DoNotOptimize(r.junction_px.x);
  }
  state.counters["rim_fitted"] = static_cast<double>(fitted) / std::max<int64_t>(1, state.iterations());
}
BENCHMARK(BM_Tip1080p)->DenseRange(0, 1)->Unit(benchmark::kMillisecond)->UseRealTime();

// Module 1, the shipped models on the same frame (letterbox, network,
// decoding, point-1 refiner), OpenCV's default threads (all cores).
// arg: 0 as the tracker runs it by default (refiner; no frame-size mask:
// the width bound reads the mask logits); 1 without the refiner; 2 with the
// frame-size mask too (what --contour segmentation needs); 3 as 0 with the
// network at its training size 384x224 instead of the shipped 320x192; 4 and
// 5 as 0 with two and four views of the frame (--detector-views 2, 4).
void BM_Detect1080p(benchmark::State& state) {
  const ModuleFrame& f = TheModuleFrame();
  DetectorOptions o;
  o.compute_mask = state.range(0) == 2;
  if (state.range(0) == 1) o.refiner = "none";
  if (state.range(0) == 3) o.input_width = 384, o.input_height = 224;
  if (state.range(0) == 4) o.detector_views = 2;
  if (state.range(0) == 5) o.detector_views = 4;
  auto d = MakePixelDetector(o);
  for (int i = 0; i < 3; ++i) d->Detect(f.bgr);  // OpenCV DNN allocates on the first runs
  int found = 0;
  for (auto _ : state) {
    PixelDetection p = d->Detect(f.bgr);
    found += p.NumPresent();
    benchmark::DoNotOptimize(p.points[0].px.x);
  }
  state.counters["points"] = static_cast<double>(found) / std::max<int64_t>(1, state.iterations());
}
BENCHMARK(BM_Detect1080p)->DenseRange(0, 5)->Unit(benchmark::kMillisecond)->UseRealTime();

// The steps of module 1 timed in turn within every iteration, so that they
// share the machine's state: this CPU's speed drifts by up to 30 % between
// runs minutes apart, which makes separate cases hard to compare. Counters
// are per-step medians (ms): the letterbox resize (one-step area, two-step
// by cv::resize, and two-step as the detector makes it, resize320_lapose),
// the network at 320x192 and 384x224, the refiner (crop resize + network)
// and the dark-shaft orientation rule;
// the network and the refiner also with OpenCV's own layers
// (*_opencv_layers), the baseline of lapose's (fast_layers.h).
void BM_DetectSteps1080p(benchmark::State& state) {
  using Clock = std::chrono::steady_clock;
  const ModuleFrame& f = TheModuleFrame();
  // The nets as the detector reads them (LoadOnnxNet: lapose's upsampling
  // and dilated depthwise layers, fast_layers.h), and their baselines with
  // OpenCV's own layers, timed side by side.
  cv::dnn::Net net320 = LoadOnnxNet(ResolveModelPath("model"), "model");
  cv::dnn::Net net384 = LoadOnnxNet(ResolveModelPath("model"), "model");
  cv::dnn::Net refiner = LoadOnnxNet(ResolveModelPath("model", "lapose-refiner.onnx"), "refiner");
  UseFastLayers(false);
  cv::dnn::Net net320_opencv_layers = LoadOnnxNet(ResolveModelPath("model"), "model");
  cv::dnn::Net refiner_opencv_layers = LoadOnnxNet(ResolveModelPath("model", "lapose-refiner.onnx"), "refiner");
  UseFastLayers(true);
  cv::Mat c320 = cv::Mat::zeros(192, 320, CV_8UC3), c384 = cv::Mat::zeros(224, 384, CV_8UC3), half, crop, b320, b384, bref;
  std::map<std::string, std::vector<double>> ms;
  auto timed = [&](const char* name, auto&& step) {
    const auto t = Clock::now();
    step();
    ms[name].push_back(std::chrono::duration<double, std::milli>(Clock::now() - t).count());
  };
  const cv::Rect tip(static_cast<int>(f.points[0].x) - 64, static_cast<int>(f.points[0].y) - 64, 128, 128);
  for (auto _ : state) {
    timed("resize320_one_step", [&] { cv::resize(f.bgr, c320(cv::Rect(0, 0, 320, 180)), {320, 180}, 0, 0, cv::INTER_AREA); });
    timed("resize320", [&] {
      cv::resize(f.bgr, half, {960, 540}, 0, 0, cv::INTER_AREA);
      cv::resize(half, c320(cv::Rect(0, 0, 320, 180)), {320, 180}, 0, 0, cv::INTER_AREA);
    });
    timed("resize320_lapose", [&] {  // the detector's: the 3x step by lapose::ResizeArea
      cv::resize(f.bgr, half, {960, 540}, 0, 0, cv::INTER_AREA);
      cv::Mat content = c320(cv::Rect(0, 0, 320, 180));
      ResizeArea(half, content);
    });
    timed("resize384", [&] { cv::resize(f.bgr, c384(cv::Rect(0, 0, 384, 216)), {384, 216}, 0, 0, cv::INTER_AREA); });
    cv::dnn::blobFromImage(c320, b320, 1.0 / 255.0);
    cv::dnn::blobFromImage(c384, b384, 1.0 / 255.0);
    std::vector<cv::Mat> outs;
    const auto forward = [&](cv::dnn::Net& net, const cv::Mat& blob) {
      net.setInput(blob);
      net.forward(outs, net.getUnconnectedOutLayersNames());
    };
    timed("net320", [&] { forward(net320, b320); });
    timed("net320_opencv_layers", [&] { forward(net320_opencv_layers, b320); });
    timed("net384", [&] { forward(net384, b384); });
    timed("orient", [&] {
      // Points 2-5 laid on the head side, so that the rule reads both sides
      // and reflects them (its full cost).
      PixelDetection det;
      for (int k = 0; k < 5; ++k) {
        det.points[k].present = true;
        det.points[k].px = 2.0 * f.points[0] - f.points[std::min<int>(k, static_cast<int>(f.points.size()) - 1)];
      }
      det.points[0].px = f.points[0];
      benchmark::DoNotOptimize(OrientPointsByShading(f.bgr, 25, &det));
    });
    const auto refine = [&](cv::dnn::Net& net) {
      cv::resize(f.bgr(tip), crop, {64, 64}, 0, 0, cv::INTER_AREA);
      cv::dnn::blobFromImage(crop, bref, 1.0 / 255.0);
      net.setInput(bref);
      benchmark::DoNotOptimize(net.forward().data);
    };
    timed("refiner", [&] { refine(refiner); });
    timed("refiner_opencv_layers", [&] { refine(refiner_opencv_layers); });
  }
  for (auto& [name, v] : ms) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    state.counters[name + "_ms"] = v[v.size() / 2];
  }
}
BENCHMARK(BM_DetectSteps1080p)->Iterations(60)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace lapose

// BENCHMARK_MAIN with the allocator set as the lapose CLI sets it, so that
// the benchmarks time what the tool runs.
int main(int argc, char** argv) {
  lapose::KeepFreedMemory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
