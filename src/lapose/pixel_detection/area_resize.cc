#include "lapose/pixel_detection/area_resize.h"

#include <cstdint>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace lapose {

void ResizeArea(const cv::Mat& src, cv::Mat& dst) {
  CV_Assert(!dst.empty());
  if (src.type() != CV_8UC3 || dst.type() != CV_8UC3 || src.cols != 3 * dst.cols || src.rows != 3 * dst.rows) {
    cv::resize(src, dst, dst.size(), 0, 0, cv::INTER_AREA);
    return;
  }
  const int w = dst.cols, row_values = 3 * src.cols;
  cv::parallel_for_(cv::Range(0, dst.rows), [&](const cv::Range& r) {
    std::vector<uint16_t> column_sums(row_values);
    for (int y = r.start; y < r.end; ++y) {
      const uint8_t* a = src.ptr<uint8_t>(3 * y);
      const uint8_t* b = src.ptr<uint8_t>(3 * y + 1);
      const uint8_t* c = src.ptr<uint8_t>(3 * y + 2);
      uint16_t* s = column_sums.data();
      for (int i = 0; i < row_values; ++i) s[i] = static_cast<uint16_t>(a[i] + b[i] + c[i]);  // vectorised by the compiler
      uint8_t* out = dst.ptr<uint8_t>(y);
      for (int x = 0; x < w; ++x)
        for (int ch = 0; ch < 3; ++ch) {
          const int k = 9 * x + ch;
          out[3 * x + ch] = static_cast<uint8_t>((s[k] + s[k + 3] + s[k + 6] + 4) / 9);
        }
    }
  });
}

}  // namespace lapose
