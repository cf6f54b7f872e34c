#include "lapose/synth/background.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

cv::Mat RandomField(cv::Size size, Rng& rng) {
  cv::Mat m(size, CV_32F);
  for (int y = 0; y < m.rows; ++y) {
    float* p = m.ptr<float>(y);
    for (int x = 0; x < m.cols; ++x) p[x] = static_cast<float>(rng.Uniform(-1, 1));
  }
  return m;
}

struct Painter {
  FloorTexture& tex;
  Rng& rng;
  cv::Point2f ToPx(const Eigen::Vector2d& mm) const {
    return {static_cast<float>((mm.x() - tex.origin_mm.x()) / tex.mm_per_px),
            static_cast<float>((mm.y() - tex.origin_mm.y()) / tex.mm_per_px)};
  }
  double Px(double mm) const { return mm / tex.mm_per_px; }

  // Random smooth closed outline around `c` (mm) with radii rx, ry, as a 0..1 mask.
  cv::Mat BlobMask(const Eigen::Vector2d& c, double rx, double ry, double wobble, double soft_mm) {
    const int n = 72;
    const double rot = rng.Uniform(0, M_PI);
    double amp[4], ph[4];
    for (int k = 0; k < 4; ++k) {
      amp[k] = wobble * rng.Uniform(0.2, 1.0) / (k + 1);
      ph[k] = rng.Uniform(0, 2 * M_PI);
    }
    std::vector<cv::Point> poly;
    for (int i = 0; i < n; ++i) {
      const double a = 2 * M_PI * i / n;
      double s = 1;
      for (int k = 0; k < 4; ++k) s += amp[k] * std::sin((k + 2) * a + ph[k]);
      const Eigen::Vector2d local(rx * s * std::cos(a), ry * s * std::sin(a));
      const Eigen::Vector2d q(c.x() + std::cos(rot) * local.x() - std::sin(rot) * local.y(),
                              c.y() + std::sin(rot) * local.x() + std::cos(rot) * local.y());
      const cv::Point2f px = ToPx(q);
      poly.emplace_back(cvRound(px.x * 16), cvRound(px.y * 16));
    }
    cv::Mat mask(tex.albedo.size(), CV_8U, cv::Scalar(0));
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(255), cv::LINE_AA, 4);
    cv::Mat f;
    mask.convertTo(f, CV_32F, 1.0 / 255);
    const double sigma = std::max(0.5, Px(soft_mm));
    cv::GaussianBlur(f, f, cv::Size(), sigma);
    return f;
  }

  // Height dome (0..1) rising over `rise_mm` from the mask's edge.
  cv::Mat Dome(const cv::Mat& mask, double rise_mm) {
    cv::Mat bin;
    cv::compare(mask, 0.5, bin, cv::CMP_GT);
    cv::Mat dist;
    cv::distanceTransform(bin, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    dist *= 1.0 / Px(rise_mm);
    cv::min(dist, 1.0, dist);
    cv::Mat dome;
    cv::sqrt(dist, dome);
    cv::GaussianBlur(dome, dome, cv::Size(), 4.0);
    return dome;
  }

  // Smooth random curve through `n` points scattered around c within `spread` mm.
  std::vector<cv::Point> Curve(const Eigen::Vector2d& c, double spread, int n, double step_mm) {
    std::vector<Eigen::Vector2d> ctrl;
    Eigen::Vector2d p = c + Eigen::Vector2d(rng.Uniform(-spread, spread), rng.Uniform(-spread, spread));
    double heading = rng.Uniform(0, 2 * M_PI);
    for (int i = 0; i < n; ++i) {
      ctrl.push_back(p);
      heading += rng.Uniform(-1.2, 1.2);
      p += step_mm * Eigen::Vector2d(std::cos(heading), std::sin(heading));
      // Pull back toward the centre so curves stay on the phantom.
      p += 0.15 * (c - p);
    }
    std::vector<cv::Point> pts;
    for (size_t i = 0; i + 3 < ctrl.size(); ++i) {
      for (int k = 0; k < 12; ++k) {  // Catmull-Rom through the control points
        const double t = k / 12.0, t2 = t * t, t3 = t2 * t;
        const Eigen::Vector2d q = 0.5 * ((2 * ctrl[i + 1]) + (-ctrl[i] + ctrl[i + 2]) * t +
                                         (2 * ctrl[i] - 5 * ctrl[i + 1] + 4 * ctrl[i + 2] - ctrl[i + 3]) * t2 +
                                         (-ctrl[i] + 3 * ctrl[i + 1] - 3 * ctrl[i + 2] + ctrl[i + 3]) * t3);
        const cv::Point2f px = ToPx(q);
        pts.emplace_back(cvRound(px.x * 16), cvRound(px.y * 16));
      }
    }
    return pts;
  }

  cv::Mat StrokeMask(const std::vector<cv::Point>& pts, double width_mm, double soft_mm) {
    cv::Mat mask(tex.albedo.size(), CV_8U, cv::Scalar(0));
    cv::polylines(mask, std::vector<std::vector<cv::Point>>{pts}, false, cv::Scalar(255),
                  std::max(1, cvRound(Px(width_mm))), cv::LINE_AA, 4);
    cv::Mat f;
    mask.convertTo(f, CV_32F, 1.0 / 255);
    cv::GaussianBlur(f, f, cv::Size(), std::max(0.5, Px(soft_mm)));
    return f;
  }

  // albedo = albedo (1 - a) + colour(x) a, colour modulated by noise.
  void Paint(const cv::Mat& alpha, cv::Vec3f colour, const cv::Mat& noise, float noise_amp, float gloss) {
    for (int y = 0; y < alpha.rows; ++y) {
      const float* a = alpha.ptr<float>(y);
      const float* nz = noise.empty() ? nullptr : noise.ptr<float>(y);
      cv::Vec3f* al = tex.albedo.ptr<cv::Vec3f>(y);
      float* gl = tex.gloss.ptr<float>(y);
      for (int x = 0; x < alpha.cols; ++x) {
        if (a[x] <= 0.002f) continue;
        const float m = nz ? 1.0f + noise_amp * nz[x] : 1.0f;
        al[x] = al[x] * (1 - a[x]) + colour * (m * a[x]);
        gl[x] = gl[x] * (1 - a[x]) + gloss * a[x];
      }
    }
  }
  void Raise(const cv::Mat& shape, double mm) { cv::scaleAdd(shape, mm, tex.height_mm, tex.height_mm); }
};

}  // namespace

cv::Vec3f LinearBgr(int r, int g, int b) {
  auto lin = [](int v) { return static_cast<float>(std::pow(v / 255.0, 2.2)); };
  return {lin(b), lin(g), lin(r)};
}

cv::Mat FractalNoise(cv::Size size, double cell_px, int octaves, uint64_t seed) {
  Rng rng(seed);
  cv::Mat sum(size, CV_32F, cv::Scalar(0));
  double amp = 1.0, total = 0.0, cell = cell_px;
  for (int o = 0; o < octaves && cell >= 1.0; ++o) {
    const cv::Size small(std::max(2, cvCeil(size.width / cell) + 3), std::max(2, cvCeil(size.height / cell) + 3));
    cv::Mat r = RandomField(small, rng), up;
    cv::resize(r, up, cv::Size(cvRound(small.width * cell), cvRound(small.height * cell)), 0, 0, cv::INTER_CUBIC);
    sum += amp * up(cv::Rect(0, 0, size.width, size.height));
    total += amp;
    amp *= 0.5;
    cell *= 0.5;
  }
  return sum / std::max(total * 0.6, 1e-9);
}

const char* BackgroundName(BackgroundKind kind) {
  switch (kind) {
    case BackgroundKind::kSuturingPad: return "suturing_pad";
    case BackgroundKind::kCholecystectomy: return "cholecystectomy";
    case BackgroundKind::kAbdomen: return "abdomen";
    case BackgroundKind::kPlainScreen: return "plain_screen";
    case BackgroundKind::kUserImage: return "user_images";
  }
  return "?";
}

std::optional<BackgroundKind> ParseBackgroundName(const std::string& name) {
  for (BackgroundKind k : {BackgroundKind::kSuturingPad, BackgroundKind::kCholecystectomy, BackgroundKind::kAbdomen,
                           BackgroundKind::kPlainScreen, BackgroundKind::kUserImage})
    if (name == BackgroundName(k)) return k;
  return std::nullopt;
}

std::vector<std::string> ListImages(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw InputError("background folder '" + dir + "' does not exist or is not a folder");
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
                                ext == ".tiff"))
      out.push_back(e.path().string());
  }
  if (ec) throw InputError("cannot read background folder '" + dir + "': " + ec.message());
  if (out.empty())
    throw InputError("background folder '" + dir + "' has no images (.png, .jpg, .jpeg, .bmp, .tif); add frames of "
                     "your box without instruments, or drop user_images from appearance.backgrounds");
  std::sort(out.begin(), out.end());
  return out;
}

FloorTexture MakeFloorTexture(BackgroundKind kind, const Eigen::Vector2d& floor_size_mm,
                              const Eigen::Vector2d& phantom_center_mm, uint64_t seed, double mm_per_px) {
  Rng rng(seed);
  FloorTexture tex;
  tex.mm_per_px = mm_per_px;
  tex.origin_mm = -0.5 * floor_size_mm;
  const cv::Size size(cvCeil(floor_size_mm.x() / mm_per_px), cvCeil(floor_size_mm.y() / mm_per_px));
  // Monochromatic screen: green, blue, black or grey cloth.
  const cv::Vec3f screens[] = {LinearBgr(38, 140, 72), LinearBgr(32, 78, 160), LinearBgr(28, 28, 32),
                               LinearBgr(112, 112, 108)};
  tex.screen_albedo = screens[rng.Int(4)];
  tex.albedo = cv::Mat(size, CV_32FC3, tex.screen_albedo);
  tex.gloss = cv::Mat(size, CV_32F, cv::Scalar(0.04));
  // Cloth folds: low relief and a faint weave.
  tex.height_mm = FractalNoise(size, 60.0 / mm_per_px, 3, rng.Next()) * 0.8f;
  {
    cv::Mat shade = FractalNoise(size, 25.0 / mm_per_px, 3, rng.Next());
    std::vector<cv::Mat> ch;
    cv::split(tex.albedo, ch);
    for (auto& c : ch) c = c.mul(1.0f + 0.08f * shade);
    cv::merge(ch, tex.albedo);
  }
  Painter p{tex, rng};
  const cv::Mat mottle = FractalNoise(size, 8.0 / mm_per_px, 5, rng.Next());
  const cv::Mat fine = FractalNoise(size, 1.2 / mm_per_px, 3, rng.Next());
  const Eigen::Vector2d c = phantom_center_mm + Eigen::Vector2d(rng.Uniform(-15, 15), rng.Uniform(-15, 15));

  switch (kind) {
    case BackgroundKind::kPlainScreen:
    case BackgroundKind::kUserImage:
      break;
    case BackgroundKind::kSuturingPad: {
      cv::Mat pad = p.BlobMask(c, rng.Uniform(70, 85), rng.Uniform(50, 62), 0.03, 0.6);
      const cv::Vec3f skin = LinearBgr(226 + rng.Int(20), 168 + rng.Int(20), 150 + rng.Int(15));
      p.Paint(pad, skin, mottle + 0.3 * fine, 0.12f, 0.22f);
      p.Raise(p.Dome(pad, 2.0), 6.0);
      p.Raise(fine.mul(pad), 0.08);
      const int n_cuts = 3 + rng.Int(4);
      for (int i = 0; i < n_cuts; ++i) {
        const Eigen::Vector2d a = c + Eigen::Vector2d(rng.Uniform(-50, 50), rng.Uniform(-35, 35));
        const double ang = rng.Uniform(0, M_PI), len = rng.Uniform(18, 45);
        const Eigen::Vector2d d(std::cos(ang), std::sin(ang));
        const cv::Point2f p0 = p.ToPx(a - 0.5 * len * d), p1 = p.ToPx(a + 0.5 * len * d);
        std::vector<cv::Point> seg = {cv::Point(cvRound(p0.x * 16), cvRound(p0.y * 16)),
                                      cv::Point(cvRound(p1.x * 16), cvRound(p1.y * 16))};
        p.Paint(p.StrokeMask(seg, 2.0, 0.5), LinearBgr(236, 150, 140), cv::Mat(), 0, 0.3f);
        cv::Mat cut = p.StrokeMask(seg, 0.7, 0.15);
        p.Paint(cut, LinearBgr(120, 28, 34), cv::Mat(), 0, 0.5f);
        p.Raise(cut, -1.0);
        // Stitches across the cut.
        const int n_st = static_cast<int>(len / 5);
        const Eigen::Vector2d nrm(-d.y(), d.x());
        const cv::Vec3f thread = rng.Chance(0.5) ? LinearBgr(60, 45, 140) : LinearBgr(30, 30, 36);
        for (int k = 1; k < n_st; ++k) {
          const Eigen::Vector2d m = a + (k * len / n_st - 0.5 * len) * d;
          const cv::Point2f s0 = p.ToPx(m - 2.5 * nrm + 0.6 * d), s1 = p.ToPx(m + 2.5 * nrm - 0.6 * d);
          std::vector<cv::Point> st = {cv::Point(cvRound(s0.x * 16), cvRound(s0.y * 16)),
                                       cv::Point(cvRound(s1.x * 16), cvRound(s1.y * 16))};
          cv::Mat sm = p.StrokeMask(st, 0.35, 0.08);
          p.Paint(sm, thread, cv::Mat(), 0, 0.5f);
          p.Raise(sm, 0.3);
        }
      }
      break;
    }
    case BackgroundKind::kCholecystectomy: {
      cv::Mat liver = p.BlobMask(c, rng.Uniform(70, 90), rng.Uniform(45, 60), 0.12, 0.8);
      p.Paint(liver, LinearBgr(112 + rng.Int(25), 34, 30), mottle, 0.18f, 0.6f);
      p.Raise(p.Dome(liver, 25.0), 12.0);
      const int n_fat = 2 + rng.Int(3);
      for (int i = 0; i < n_fat; ++i) {
        cv::Mat fat = p.BlobMask(c + Eigen::Vector2d(rng.Uniform(-60, 60), rng.Uniform(-40, 40)), rng.Uniform(8, 20),
                                 rng.Uniform(6, 14), 0.2, 1.5);
        p.Paint(fat, LinearBgr(232, 204, 128), mottle, 0.15f, 0.35f);
        p.Raise(p.Dome(fat, 4.0), 1.5);
      }
      cv::Mat gb = p.BlobMask(c + Eigen::Vector2d(rng.Uniform(-30, 30), rng.Uniform(-20, 20)), rng.Uniform(26, 34),
                              rng.Uniform(13, 17), 0.05, 0.5);
      p.Paint(gb, LinearBgr(118, 142, 62), mottle, 0.2f, 0.7f);
      p.Raise(p.Dome(gb, 10.0), 6.0);
      for (int i = 0; i < 4; ++i) {
        const bool duct = i == 0;
        cv::Mat v = p.StrokeMask(p.Curve(c, 40, 7, 12), duct ? 2.6 : rng.Uniform(0.8, 1.6), 0.3);
        p.Paint(v, duct ? LinearBgr(222, 210, 170) : LinearBgr(150 + rng.Int(40), 30, 45), cv::Mat(), 0, 0.6f);
        p.Raise(v, duct ? 1.2 : 0.4);
      }
      break;
    }
    case BackgroundKind::kAbdomen: {
      cv::Mat base = p.BlobMask(c, rng.Uniform(100, 120), rng.Uniform(75, 90), 0.08, 2.0);
      p.Paint(base, LinearBgr(232, 196, 120), mottle, 0.2f, 0.35f);  // omentum / fat
      p.Raise(p.Dome(base, 15.0), 4.0);
      const int loops = 7 + rng.Int(5);
      for (int i = 0; i < loops; ++i) {
        const double w = rng.Uniform(11, 18);
        cv::Mat tube = p.StrokeMask(p.Curve(c, 55, 8, 22), w, 0.6);
        cv::Mat dome = p.Dome(tube, 0.5 * w);
        const cv::Vec3f bowel = LinearBgr(214 + rng.Int(30), 112 + rng.Int(30), 104 + rng.Int(20));
        p.Paint(tube, bowel, mottle + 0.5 * fine, 0.15f, 0.65f);
        // Tubes lie over each other: a later loop covers the relief below.
        tex.height_mm = tex.height_mm.mul(1 - tube) + (4.0 + dome * (0.35 * w)).mul(tube);
        cv::Mat vessel = p.StrokeMask(p.Curve(c, 55, 6, 10), 0.5, 0.15).mul(tube);
        p.Paint(vessel, LinearBgr(160, 40, 60), cv::Mat(), 0, 0.65f);
      }
      break;
    }
  }
  cv::Sobel(tex.height_mm, tex.grad_x, CV_32F, 1, 0, 3, 1.0 / (8.0 * mm_per_px));
  cv::Sobel(tex.height_mm, tex.grad_y, CV_32F, 0, 1, 3, 1.0 / (8.0 * mm_per_px));
  return tex;
}

}  // namespace lapose
