// cv::resize(src, dst, dst.size(), 0, 0, cv::INTER_AREA), byte for byte,
// with a faster path for the one shrink the detector makes on every frame:
// 3× on 8-bit BGR (1080p: 1920×1080 → 960×540 by OpenCV's own vectorised 2×
// area path, then 960×540 → 320×180 here).
//
// Why by hand: OpenCV 4.6 has a SIMD path for 2× area shrinks only; its 3×
// goes through a generic tap table (0.53 ms of module 1's ~0.9 ms letterbox
// here, for 0.17 M output values). An output value is round(sum / 9) of its
// 3×3 block, as OpenCV rounds it (the ninths of a sum are never a half), so
// the detector's input, and train/lapose_detector.py's letterbox() which
// makes the same two cv2.resize calls, are unchanged.
#pragma once

#include <opencv2/core.hpp>

namespace lapose {

// dst must be allocated (a view into the letterbox canvas, say); its size is
// the target. Other types and factors go to cv::resize.
void ResizeArea(const cv::Mat& src, cv::Mat& dst);

}  // namespace lapose
