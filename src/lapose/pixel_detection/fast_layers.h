// Faster OpenCV DNN layers for two operations that the lapose networks use
// and that OpenCV 4.6 runs far below its own speed elsewhere. Each does the
// same arithmetic as OpenCV's layer, to float rounding (fast_layers_test.cc).
//
//  * 2× bilinear upsampling with half-pixel centres (PyTorch's
//    F.interpolate(scale_factor=2, mode="bilinear", align_corners=False)).
//    OpenCV imports it as Resize "opencv_linear" and runs one cv::resize per
//    channel plane, one plane after another; on the detector's small planes
//    the per-call setup dominates (its three Resize layers: 0.80 of the
//    network's 5.3 ms here). Here: weights 1/4 and 3/4, edges replicated as
//    cv::resize clamps them, SIMD rows, planes spread over the threads.
//  * Dilated 3×3 depthwise convolution, stride 1, "same" padding (the
//    detector's dilated context at 1/16, the refiner's at 1/4). OpenCV's fast
//    depthwise path takes dilation 1 only; dilated, each channel becomes a
//    one-channel GEMM: 0.20 ms a layer for 0.28 M multiply-adds, 8× its
//    undilated neighbour. Here: nine shifted row sums per channel, the
//    following ReLU fused in as OpenCV fuses it.
//
// They replace OpenCV's "Resize" and "Convolution" constructors for the
// whole process (cv::dnn::LayerFactory keeps one per type name) and hand
// every other case (other factors or sizes, nearest, align_corners, a second
// input; any other convolution) to OpenCV's own layer unchanged, so a user's
// YOLO model or any other ONNX file loads as before.
#pragma once

namespace lapose {

// Registers the layers (once per process; later calls do nothing). Called by
// LoadOnnxNet before any lapose network is read.
void RegisterFastLayers();

// Whether nets read from now on get the fast layers (default true). False
// gives OpenCV's own layers to every net read until it is set again: the
// benchmark's side-by-side baseline and the tests' equality checks use it.
// A net makes its layers as it reads them; not thread-safe against a net
// being read at the same time.
void UseFastLayers(bool on);

}  // namespace lapose
