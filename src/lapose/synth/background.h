// Procedural tissue phantoms on a monochromatic screen: the box trainer's floor.
//
// A FloorTexture maps floor coordinates (world x, y in mm) to a linear-light
// albedo (BGR), a relief height (mm; used for shading normals, not geometry)
// and a glossiness. The kinds follow the reference paper's test backgrounds
// (suturing pad, cholecystectomy phantom, abdomen phantom) plus a bare screen.
// Photographs of the user's own box (BackgroundKind::kUserImage) are used in
// screen space by the renderer instead of a floor texture.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace lapose {

enum class BackgroundKind { kSuturingPad, kCholecystectomy, kAbdomen, kPlainScreen, kUserImage };
const char* BackgroundName(BackgroundKind kind);
std::optional<BackgroundKind> ParseBackgroundName(const std::string& name);

struct FloorTexture {
  cv::Mat albedo;     // CV_32FC3, linear BGR in [0, 1]
  cv::Mat height_mm;  // CV_32F relief
  cv::Mat grad_x, grad_y;  // CV_32F, d height / d mm
  cv::Mat gloss;      // CV_32F in [0, 1]
  double mm_per_px = 0.2;
  Eigen::Vector2d origin_mm;  // world (x, y) of texel (0, 0)
  cv::Vec3f screen_albedo;    // colour of the bare screen (outside the phantom)
};

// A texture covering a floor of `floor_size_mm` centred at the origin, with the
// phantom placed near `phantom_center_mm` (the tip cube's foot). Deterministic in seed.
FloorTexture MakeFloorTexture(BackgroundKind kind, const Eigen::Vector2d& floor_size_mm,
                              const Eigen::Vector2d& phantom_center_mm, uint64_t seed, double mm_per_px = 0.2);

// Smooth fractal noise in about [-1, 1], `cell_px` the largest feature.
cv::Mat FractalNoise(cv::Size size, double cell_px, int octaves, uint64_t seed);

// sRGB bytes to linear BGR.
cv::Vec3f LinearBgr(int r, int g, int b);

// Image files (png, jpg, jpeg, bmp, tif, tiff) in a folder, sorted by name.
// Throws InputError when the folder is missing, unreadable or has none.
std::vector<std::string> ListImages(const std::string& dir);

}  // namespace lapose
