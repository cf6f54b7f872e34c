#include "lapose/contour_detection/contour_detection.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"

namespace lapose {

const char* ContourVariantName(ContourVariant v) {
  switch (v) {
    case ContourVariant::kCannyPaper: return "canny_paper";
    case ContourVariant::kCannyFast: return "canny_fast";
    case ContourVariant::kMask: return "mask";
    case ContourVariant::kCannyChroma: return "canny_chroma";
    case ContourVariant::kSegmentation: return "segmentation";
  }
  return "?";
}

ContourVariant ParseContourVariant(const std::string& name) {
  if (name == "canny_paper") return ContourVariant::kCannyPaper;
  if (name == "canny_fast") return ContourVariant::kCannyFast;
  if (name == "mask") return ContourVariant::kMask;
  if (name == "canny_chroma") return ContourVariant::kCannyChroma;
  if (name == "segmentation") return ContourVariant::kSegmentation;
  throw InputError("unknown contour variant '" + name +
                   "' (use canny_paper, canny_fast, canny_chroma, segmentation or mask)");
}

void ContourOptions::Check() const {
  if (median_ksize < 3 || median_ksize % 2 == 0) throw InputError("contour.median_ksize must be odd and >= 3");
  if (!(blend_low > 0 && blend_high > 0)) throw InputError("contour.blend_low and blend_high must be positive");
  if (!(canny_low > 0 && canny_high >= canny_low)) throw InputError("contour: need 0 < canny_low <= canny_high");
  if (!(roi_margin_px >= 0)) throw InputError("contour.roi_margin_px must be >= 0");
  if (!(saturation_eps > 0)) throw InputError("contour.saturation_eps must be > 0 (grey levels)");
  if (!(second_chance_canny_low > 0 && second_chance_canny_high >= second_chance_canny_low))
    throw InputError("contour: need 0 < second_chance_canny_low <= second_chance_canny_high");
}

ContourDetector::ContourDetector(const ContourOptions& options) : o_(options) { o_.Check(); }

void ContourDetector::WarmUp() {
  static const bool ready = [] {
    // The colour variant and its brightness edges on a synthetic grey frame:
    // every OpenCV call the default contour makes, once, over a shaft-sized
    // box, so that the size-dependent paths start here too (~10 ms, once).
    cv::Mat frame(720, 1280, CV_8UC3, cv::Scalar::all(90));
    cv::line(frame, {200, 600}, {1000, 100}, cv::Scalar(30, 30, 200), 60);
    ContourOptions o;
    o.variant = ContourVariant::kCannyChroma;
    const ContourDetector d(o);
    ContourResult c = d.Process(frame, {{300, 540}, {800, 220}});
    cv::Mat grey;
    cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
    d.AddBrightnessEdges(grey, &c);
    return true;
  }();
  (void)ready;
}

ContourResult ContourDetector::ProcessMask(const cv::Mat& shaft_mask) const {
  if (shaft_mask.empty() || shaft_mask.type() != CV_8U) throw std::invalid_argument("ProcessMask: expected a CV_8U mask");
  return Outline(shaft_mask, cv::Rect(0, 0, shaft_mask.cols, shaft_mask.rows));
}

ContourResult ContourDetector::Outline(const cv::Mat& shaft_mask, const cv::Rect& within) const {
  ContourResult out;
  out.edges = cv::Mat::zeros(shaft_mask.size(), CV_8U);
  // Only the mask's box (+2 px) is filtered: the morphology of a whole 1080p
  // frame costs milliseconds for a shaft that covers a few percent of it.
  const cv::Rect frame(0, 0, shaft_mask.cols, shaft_mask.rows);
  const cv::Rect area = within & frame;
  if (area.area() == 0) return out;
  const cv::Rect box = cv::boundingRect(shaft_mask(area)) + area.tl();
  if (box.area() == 0) return out;
  out.roi = cv::Rect(box.tl() - cv::Point(2, 2), box.br() + cv::Point(2, 2)) & area;
  cv::Mat bin = shaft_mask(out.roi) != 0;
  // Outline: the last pixels inside and the first outside (a 2-px band whose
  // centre line is the mask's boundary). The inner ring alone would sit half
  // a pixel inside each edge: a shaft 1 px too narrow, ~2 mm too deep.
  // The border replicated: where `within` cuts the mask, the cut is no outline.
  cv::Mat eroded, dilated;
  cv::erode(bin, eroded, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  cv::dilate(bin, dilated, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  out.edges(out.roi).setTo(255, dilated & ~eroded);
  return out;
}

cv::Rect ContourDetector::PointsBox(const std::vector<cv::Point2d>& points, cv::Size frame_size) const {
  if (points.empty()) return cv::Rect();
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const auto& p : points) {
    x0 = std::min(x0, p.x);
    y0 = std::min(y0, p.y);
    x1 = std::max(x1, p.x);
    y1 = std::max(y1, p.y);
  }
  const double m = o_.roi_margin_px;
  return cv::Rect(cv::Point(cvFloor(x0 - m), cvFloor(y0 - m)), cv::Point(cvCeil(x1 + m) + 1, cvCeil(y1 + m) + 1)) &
         cv::Rect(0, 0, frame_size.width, frame_size.height);
}

ContourResult ContourDetector::ProcessSegmentation(const cv::Mat& bgr, const cv::Mat& shaft_mask,
                                                   const std::vector<cv::Point2d>& points,
                                                   const cv::Mat& grey_frame) const {
  if (shaft_mask.empty() || shaft_mask.type() != CV_8U || shaft_mask.size() != bgr.size())
    throw std::invalid_argument("ProcessSegmentation: expected a CV_8U mask of the frame's size");
  // Only around the shaft points, as kCannyChroma: the edge search never
  // looks farther, and a stray blob of the mask elsewhere would grow the box.
  const cv::Rect near_points = PointsBox(points, bgr.size());
  const ContourResult outline = Outline(shaft_mask, near_points);
  if (outline.roi.area() == 0) return Process(bgr, points, grey_frame);  // no mask: the Canny variant alone
  if (o_.segmentation_band_px <= 0) return outline;                       // the learned outline alone
  // The image's own edges (chroma Canny, or brightness Canny on grey
  // surroundings) where the learned outline says the shaft's border is: the
  // mask removes the stripe and shadow edges, the image gives the sub-pixel
  // position that a mask upsampled from the network's half resolution lacks.
  const int band = std::max(1, static_cast<int>(std::lround(o_.segmentation_band_px)));
  const cv::Rect roi =
      cv::Rect(outline.roi.tl() - cv::Point(band, band), outline.roi.br() + cv::Point(band, band)) & near_points;
  ContourResult canny = CannyInRoi(bgr, roi, grey_frame);
  cv::Mat near_outline;
  cv::dilate(outline.edges(roi), near_outline, cv::Mat::ones(2 * band + 1, 2 * band + 1, CV_8U));
  ContourResult out;
  out.edges = cv::Mat::zeros(bgr.size(), CV_8U);
  out.roi = roi;
  cv::Mat gated = canny.edges(roi) & near_outline;
  // Too few image edges along the outline (a shaft edge without contrast):
  // the outline itself is the better evidence.
  if (cv::countNonZero(gated) < o_.segmentation_min_edge_fraction * cv::countNonZero(outline.edges(roi)) / 2) {
    outline.edges(roi).copyTo(out.edges(roi));
  } else {
    gated.copyTo(out.edges(roi));
    out.band = near_outline;  // the second chance's brightness edges keep to the band as well
  }
  return out;
}

ContourResult ContourDetector::Process(const cv::Mat& bgr, const std::vector<cv::Point2d>& points,
                                       const cv::Mat& grey_frame) const {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw std::invalid_argument("ContourDetector: expected an 8-bit BGR frame");
  ContourResult out;
  const cv::Rect frame(0, 0, bgr.cols, bgr.rows);
  if (o_.variant == ContourVariant::kCannyPaper) {
    cv::Mat blur, low, high, e1, e2;
    cv::medianBlur(bgr, blur, o_.median_ksize);
    blur.convertTo(low, -1, o_.blend_low, 0);  // linear blend with black: saturating gain
    blur.convertTo(high, -1, o_.blend_high, 0);
    cv::cvtColor(low, low, cv::COLOR_BGR2GRAY);
    cv::cvtColor(high, high, cv::COLOR_BGR2GRAY);
    cv::Canny(low, e1, o_.canny_low, o_.canny_high);
    cv::Canny(high, e2, o_.canny_low, o_.canny_high);
    cv::bitwise_or(e1, e2, out.edges);
    out.roi = frame;
    return out;
  }
  out.edges = cv::Mat(bgr.size(), CV_8U, cv::Scalar(0));
  const cv::Rect roi = PointsBox(points, bgr.size());
  if (roi.area() == 0) return out;
  return CannyInRoi(bgr, roi, grey_frame);
}

void ContourDetector::AddBrightnessEdges(const cv::Mat& grey, ContourResult* contour) const {
  if (grey.empty() || grey.type() != CV_8U || contour->edges.size() != grey.size())
    throw std::invalid_argument("AddBrightnessEdges: expected the grey frame of the contour's size");
  const cv::Rect frame(0, 0, grey.cols, grey.rows);
  const cv::Rect roi = contour->roi & frame;
  contour->brightness_added = true;
  if (roi.area() == 0) return;
  const int pad = o_.median_ksize / 2 + 2;
  const cv::Rect padded = cv::Rect(roi.tl() - cv::Point(pad, pad), roi.br() + cv::Point(pad, pad)) & frame;
  const cv::Mat e = BrightnessCanny(grey(padded), o_.second_chance_canny_low, o_.second_chance_canny_high);
  cv::Mat added = e(cv::Rect(roi.tl() - padded.tl(), roi.size()));
  // kSegmentation: only near the learned outline, as its first edges (the
  // faint brightness edges include the specular stripe's, mid-shaft).
  if (!contour->band.empty() && contour->band.size() == roi.size() && roi == contour->roi) added = added & contour->band;
  cv::Mat dst = contour->edges(roi);
  cv::bitwise_or(dst, added, dst);
}

cv::Mat ContourDetector::BrightnessCanny(const cv::Mat& grey, double canny_low, double canny_high) const {
  cv::Mat blur, low, high, e1, e2;
  cv::medianBlur(grey, blur, o_.median_ksize);
  blur.convertTo(low, -1, o_.blend_low, 0);  // linear blend with black: saturating gain
  blur.convertTo(high, -1, o_.blend_high, 0);
  cv::Canny(low, e1, canny_low, canny_high);
  cv::Canny(high, e2, canny_low, canny_high);
  cv::bitwise_or(e1, e2, e1);
  return e1;
}

ContourResult ContourDetector::CannyInRoi(const cv::Mat& bgr, const cv::Rect& roi, const cv::Mat& grey_frame) const {
  ContourResult out;
  out.edges = cv::Mat(bgr.size(), CV_8U, cv::Scalar(0));
  const cv::Rect frame(0, 0, bgr.cols, bgr.rows);
  // Padding by the median's radius (and Canny's 3×3 Sobel) so that the box's
  // pixels are filtered from the same neighbourhood as in the full frame.
  const int pad = o_.median_ksize / 2 + 2;
  const cv::Rect padded = cv::Rect(roi.tl() - cv::Point(pad, pad), roi.br() + cv::Point(pad, pad)) & frame;
  cv::Mat grey, blur, e1, e2;
  const cv::Rect inner(roi.tl() - padded.tl(), roi.size());
  // kSegmentation gates these same edges by the learned outline: the colour
  // edges find a dark shaft's side on dark tissue, where brightness has none.
  if (o_.variant == ContourVariant::kCannyChroma || o_.variant == ContourVariant::kSegmentation) {
    // Two colour maps from one Lab conversion: chroma |a| + |b|, and
    // saturation = chroma relative to lightness. A shadow on tissue lowers
    // chroma and lightness together, so saturation has no edge at the
    // shadow's border and keeps the shaft's (achromatic) outline inside the
    // shadow; chroma keeps the outline where saturation is noisy (dark,
    // nearly grey surroundings). Each map is median-filtered and Canny-ed on
    // its own; the edges are OR-ed (measured on the standard benchmark, 300
    // frames: depth error mean 2.0 mm with both, 2.2 with saturation alone,
    // 4.9 with chroma alone).
    // Speed: the two 25-px medians of a 1080p shaft's box cost ~35 ms on
    // two cores. With chroma_half_resolution the maps are made from the box
    // at half size (area average) and filtered there by repeated 5×5 medians
    // with the same footprint (three passes of radius 2 at half size reach
    // 12 px, the 25-px median's radius), then brought back to full size
    // (bilinear) for Canny, so edges keep full-resolution positions.
    cv::Mat src = bgr(padded);
    if (o_.chroma_half_resolution) cv::resize(src, src, cv::Size((padded.width + 1) / 2, (padded.height + 1) / 2), 0, 0, cv::INTER_AREA);
    cv::Mat lab, chroma(src.size(), CV_8U), saturation(src.size(), CV_8U);
    cv::cvtColor(src, lab, cv::COLOR_BGR2Lab);
    int hist[256] = {0};
    for (int y = 0; y < lab.rows; ++y) {
      const cv::Vec3b* l = lab.ptr<cv::Vec3b>(y);
      uint8_t* c = chroma.ptr<uint8_t>(y);
      uint8_t* sat = saturation.ptr<uint8_t>(y);
      for (int x = 0; x < lab.cols; ++x) {
        const int raw = std::abs(l[x][1] - 128) + std::abs(l[x][2] - 128);
        ++hist[std::min(raw, 255)];
        c[x] = cv::saturate_cast<uint8_t>(o_.chroma_gain * raw);
        // L is 0..255 here; 100 / (L + eps) brings mid-grey tissue to about
        // the chroma map's scale, so both share the Canny thresholds.
        sat[x] = cv::saturate_cast<uint8_t>(o_.chroma_gain * raw * 100.0 / (l[x][0] + o_.saturation_eps));
      }
    }
    int median = 0;
    for (int acc = 0; median < 255 && (acc += hist[median]) < lab.rows * lab.cols / 2;) ++median;
    auto filter = [&](const cv::Mat& map, cv::Mat* edges) {
      cv::Mat f;
      if (o_.chroma_half_resolution) {
        f = map;
        for (int radius = 0; radius < o_.median_ksize / 2; radius += 4) cv::medianBlur(f, f, 5);
        cv::resize(f, f, padded.size(), 0, 0, cv::INTER_LINEAR);
      } else {
        cv::medianBlur(map, f, o_.median_ksize);
      }
      cv::Canny(f, *edges, o_.chroma_canny_low, o_.chroma_canny_high);
    };
    filter(chroma, &e1);
    filter(saturation, &e2);
    cv::bitwise_or(e1, e2, e1);
    e1(inner).copyTo(out.edges(roi));
    out.roi = roi;
    if (median >= o_.min_median_chroma) return out;
    // Mostly grey surroundings: brightness edges as kCannyFast, added to the
    // colour edges rather than replacing them. A box that is mostly grey
    // wall or black floor often still has tissue along part of the shaft,
    // where the shaft's border is a colour edge and no brightness edge (a
    // dark shaft on dark red tissue), while the brightness edges there are
    // the specular stripe's. Replacing them lost the shaft on those frames
    // (four 360-frame unseen-scope runs: depth error median of run means
    // 3.8 -> 2.4 mm, orientation 3.7 -> 2.4 deg; docs/geometry-pipeline.md).
  }
  if (!grey_frame.empty())
    grey = grey_frame(padded);
  else
    cv::cvtColor(bgr(padded), grey, cv::COLOR_BGR2GRAY);
  cv::Mat dst = out.edges(roi);
  cv::bitwise_or(dst, BrightnessCanny(grey, o_.canny_low, o_.canny_high)(inner), dst);
  out.roi = roi;
  return out;
}

}  // namespace lapose
