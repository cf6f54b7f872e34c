#include "lapose/synth/renderer.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

inline Eigen::Vector3d Ray(const cv::Mat& rays, int y, int x) {
  const cv::Vec3f& r = rays.at<cv::Vec3f>(y, x);
  return {r[0], r[1], r[2]};
}

// Bilinear ray at a sub-pixel position, renormalised. The ray field is smooth:
// under the default distortion the interpolation error is far below 0.01 px.
Eigen::Vector3d RayAt(const cv::Mat& rays, double u, double v) {
  const int x0 = std::clamp(static_cast<int>(std::floor(u)), 0, rays.cols - 2);
  const int y0 = std::clamp(static_cast<int>(std::floor(v)), 0, rays.rows - 2);
  const double fx = u - x0, fy = v - y0;
  const Eigen::Vector3d r = (1 - fx) * (1 - fy) * Ray(rays, y0, x0) + fx * (1 - fy) * Ray(rays, y0, x0 + 1) +
                            (1 - fx) * fy * Ray(rays, y0 + 1, x0) + fx * fy * Ray(rays, y0 + 1, x0 + 1);
  return r.normalized();
}

template <typename T>
T Bilinear(const cv::Mat& m, double u, double v) {
  const int x0 = std::clamp(static_cast<int>(std::floor(u)), 0, m.cols - 2);
  const int y0 = std::clamp(static_cast<int>(std::floor(v)), 0, m.rows - 2);
  const float fx = static_cast<float>(std::clamp(u - x0, 0.0, 1.0)), fy = static_cast<float>(std::clamp(v - y0, 0.0, 1.0));
  return m.at<T>(y0, x0) * ((1 - fx) * (1 - fy)) + m.at<T>(y0, x0 + 1) * (fx * (1 - fy)) +
         m.at<T>(y0 + 1, x0) * ((1 - fx) * fy) + m.at<T>(y0 + 1, x0 + 1) * (fx * fy);
}

// Approximately standard normal from one 64-bit hash: the sum of four 16-bit
// uniforms (Irwin-Hall), rescaled. Cheap enough for every pixel and channel,
// and counter-based, so rows can be rendered in any order or thread.
inline float HashNormal(uint64_t h) {
  const double s = static_cast<double>(h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48);
  return static_cast<float>((s / 65535.0 - 2.0) * 1.7320508);
}

}  // namespace

void RenderOptions::Check() const {
  if (!(light_radius_mm > 0)) throw InputError("render.light_radius_mm must be positive");
  if (!(ambient >= 0 && ambient <= 1)) throw InputError("render.ambient must be in [0, 1]");
  if (!(vignetting >= 0 && vignetting <= 1)) throw InputError("render.vignetting must be in [0, 1]");
  if (!(read_noise >= 0 && read_noise < 0.5 && shot_noise >= 0 && shot_noise < 0.5))
    throw InputError("render.read_noise and render.shot_noise must be in [0, 0.5)");
  if (!(exposure_time_s >= 0 && exposure_time_s <= 0.5)) throw InputError("render.exposure_time_s must be in [0, 0.5]");
  if (!(light_spot_exponent >= 0)) throw InputError("render.light_spot_exponent must be >= 0");
}

bool CameraSetup::InField(const cv::Point2d& px) const {
  if (!model.InImage(px)) return false;
  if (!field.enabled) return true;
  return std::hypot(px.x - field.center_u_px, px.y - field.center_v_px) <= field.radius_px;
}

void LookAt(const Eigen::Vector3d& pos, const Eigen::Vector3d& target, double roll_deg, Eigen::Matrix3d* R,
            Eigen::Vector3d* t) {
  const Eigen::Vector3d z = (target - pos).normalized();
  Eigen::Vector3d down = -Eigen::Vector3d::UnitZ();
  down -= down.dot(z) * z;
  if (down.norm() < 1e-6) down = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(z) * z;
  Eigen::Vector3d y = down.normalized();
  Eigen::Vector3d x = y.cross(z);
  const double r = roll_deg * M_PI / 180.0;
  const Eigen::Vector3d xr = std::cos(r) * x + std::sin(r) * y, yr = -std::sin(r) * x + std::cos(r) * y;
  R->row(0) = xr.transpose();
  R->row(1) = yr.transpose();
  R->row(2) = z.transpose();
  *t = -(*R) * pos;
}

SceneRenderer::SceneRenderer(const CameraSetup& camera, const ToolGeometry& tool, const RenderOptions& options)
    : cam_(camera), tool_(tool), o_(options) {
  o_.Check();
  cam_.model.Check();
  light_in_cam_ = Eigen::Vector3d(o_.light_offset_mm[0], o_.light_offset_mm[1], o_.light_offset_mm[2]);
  const int W = cam_.model.width(), H = cam_.model.height();
  // Viewing rays of every pixel centre, distortion undone once per camera.
  std::vector<cv::Point2d> px;
  px.reserve(static_cast<size_t>(W) * H);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) px.emplace_back(x, y);
  // Iterative undistortion of two million points: split across threads.
  std::vector<cv::Point2d> n(px.size());
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    const size_t a = static_cast<size_t>(rows.start) * W, b = static_cast<size_t>(rows.end) * W;
    const std::vector<cv::Point2d> part(px.begin() + a, px.begin() + b);
    const std::vector<cv::Point2d> res = cam_.model.UndistortToNormalized(part);
    std::copy(res.begin(), res.end(), n.begin() + a);
  });
  rays_.create(H, W, CV_32FC3);
  optics_.create(H, W, CV_32F);
  floor_t_.create(H, W, CV_32F);
  const Eigen::Matrix3d world_from_cam = cam_.cam_from_world_R.transpose();
  const Eigen::Vector3d centre_world = -world_from_cam * cam_.cam_from_world_t;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const cv::Point2d& q = n[static_cast<size_t>(y) * W + x];
      const Eigen::Vector3d r = Eigen::Vector3d(q.x, q.y, 1.0).normalized();
      rays_.at<cv::Vec3f>(y, x) = cv::Vec3f(static_cast<float>(r.x()), static_cast<float>(r.y()), static_cast<float>(r.z()));
      const double c4 = std::pow(r.z(), 4);
      double v = (1.0 - o_.vignetting) + o_.vignetting * c4;
      if (cam_.field.enabled) {
        const double d = std::hypot(x - cam_.field.center_u_px, y - cam_.field.center_v_px) - cam_.field.radius_px;
        v *= std::clamp(0.5 - d / (2.0 * cam_.field.soft_px), 0.0, 1.0);
      }
      optics_.at<float>(y, x) = static_cast<float>(v);
      const Eigen::Vector3d rw = world_from_cam * r;
      floor_t_.at<float>(y, x) = rw.z() < -1e-6 ? static_cast<float>(-centre_world.z() / rw.z()) : 0.0f;
    }
  }
  // Light power: the floor straight ahead receives an irradiance of 1.
  const float t_mid = floor_t_.at<float>(H / 2, W / 2);
  const double d_ref = t_mid > 0 ? t_mid : 120.0;
  light_power_ = d_ref * d_ref;
}

void SceneRenderer::SetBackground(const FloorTexture& tex, const cv::Mat& user_image) {
  const int W = cam_.model.width(), H = cam_.model.height();
  floor_direct_.create(H, W, CV_32FC3);
  floor_ambient_.create(H, W, CV_32FC3);
  cv::Mat user_lin;
  if (!user_image.empty()) {
    cv::Mat resized;
    cv::resize(user_image, resized, cv::Size(W, H), 0, 0, cv::INTER_AREA);
    resized.convertTo(user_lin, CV_32FC3, 1.0 / 255);
    cv::pow(user_lin, 2.2, user_lin);
  }
  const Eigen::Matrix3d world_from_cam = cam_.cam_from_world_R.transpose();
  const Eigen::Vector3d centre_world = -world_from_cam * cam_.cam_from_world_t;
  const Eigen::Vector3d light_world = world_from_cam * light_in_cam_ + centre_world;
  const Eigen::Vector3d axis_world = world_from_cam.col(2);
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < W; ++x) {
        const float t = floor_t_.at<float>(y, x);
        cv::Vec3f direct(0, 0, 0), amb(0, 0, 0);
        if (!user_lin.empty()) {
          const cv::Vec3f c = user_lin.at<cv::Vec3f>(y, x);
          // The photograph already holds the scope's lighting; keep a share
          // as "ambient" so shadows darken it but do not blacken it.
          direct = c * static_cast<float>(1.0 - o_.ambient);
          amb = c * static_cast<float>(o_.ambient);
        } else if (t > 0) {
          const Eigen::Vector3d rw = world_from_cam * Ray(rays_, y, x);
          const Eigen::Vector3d p = centre_world + t * rw;
          const double u = (p.x() - tex.origin_mm.x()) / tex.mm_per_px, v = (p.y() - tex.origin_mm.y()) / tex.mm_per_px;
          cv::Vec3f albedo = tex.screen_albedo;
          double gloss = 0.04, gx = 0, gy = 0;
          if (u >= 0 && v >= 0 && u < tex.albedo.cols - 1 && v < tex.albedo.rows - 1) {
            albedo = Bilinear<cv::Vec3f>(tex.albedo, u, v);
            gloss = Bilinear<float>(tex.gloss, u, v);
            gx = Bilinear<float>(tex.grad_x, u, v);
            gy = Bilinear<float>(tex.grad_y, u, v);
          }
          const Eigen::Vector3d nrm = Eigen::Vector3d(-gx, -gy, 1.0).normalized();
          const Eigen::Vector3d l = light_world - p;
          const double d2 = l.squaredNorm();
          const Eigen::Vector3d ln = l / std::sqrt(d2);
          const double spot = std::pow(std::max(0.0, -ln.dot(axis_world)), o_.light_spot_exponent);
          const double irr = light_power_ * spot / d2;
          const double diff = std::max(0.0, nrm.dot(ln));
          const Eigen::Vector3d hv = (ln - rw).normalized();
          const double spec = gloss * std::pow(std::max(0.0, nrm.dot(hv)), 60.0) * 0.8;
          direct = albedo * static_cast<float>(irr * diff) + cv::Vec3f(1, 1, 1) * static_cast<float>(irr * spec);
          amb = albedo * static_cast<float>(o_.ambient * irr);
        }
        floor_direct_.at<cv::Vec3f>(y, x) = direct;
        floor_ambient_.at<cv::Vec3f>(y, x) = amb;
      }
    }
  });
  const cv::Scalar mean = cv::mean(floor_direct_);
  env_colour_ = cv::Vec3f(static_cast<float>(mean[0]), static_cast<float>(mean[1]), static_cast<float>(mean[2]));
}

cv::Vec3f SceneRenderer::ShadeTool(const ToolHit& hit, const Eigen::Vector3d& dir, const ToolAppearance& look) const {
  const Eigen::Vector3d p = hit.t * dir;
  Eigen::Vector3d n = hit.normal_in_cam;
  if (n.dot(dir) > 0) n = -n;
  const Eigen::Vector3d l = light_in_cam_ - p;
  const double d2 = l.squaredNorm();
  const Eigen::Vector3d ln = l / std::sqrt(d2);
  const double spot = std::pow(std::max(0.0, -ln.z()), o_.light_spot_exponent);
  const double irr = light_power_ * spot / d2;
  const double diff = std::max(0.0, n.dot(ln));
  const double nh = std::max(0.0, n.dot((ln - dir).normalized()));
  const bool metal = IsHead(hit.part);
  cv::Vec3f albedo = metal ? look.metal_albedo : look.shaft_albedo;
  double ks = metal ? look.metal_specular : look.shaft_specular;
  const double shin = metal ? look.metal_shininess : look.shaft_shininess;
  if (hit.part == ToolPart::kJaw) {
    // Serrations: fine ridges across the jaws.
    albedo *= static_cast<float>(0.8 + 0.2 * std::sin(hit.z_tool_mm * 2 * M_PI / 0.7));
  } else if (hit.part == ToolPart::kRing) {
    albedo *= 0.75f;  // darker, anodised insulation ring
    ks *= 0.6;
  } else if (hit.part == ToolPart::kShaftCap) {
    ks *= 0.3;
  }
  // Ambient light comes from the box's walls, not from the scope: it does not
  // grow as the tool nears the lens.
  cv::Vec3f c = albedo * static_cast<float>(irr * diff + o_.ambient) +
                cv::Vec3f(1, 1, 1) * static_cast<float>(irr * ks * std::pow(nh, shin));
  if (metal) {
    // Polished metal mirrors the lit tissue around it, most at grazing angles.
    const double fres = 0.25 + 0.75 * std::pow(1.0 - std::max(0.0, -n.dot(dir)), 3.0);
    c += env_colour_ * static_cast<float>(0.5 * fres);
  }
  return c;
}

RenderedFrame SceneRenderer::Render(const FrameRequest& req, const ToolAppearance& look) const {
  if (floor_direct_.empty()) throw std::logic_error("SceneRenderer::Render before SetBackground");
  const int W = cam_.model.width(), H = cam_.model.height();
  RenderedFrame out;
  out.labels = cv::Mat(H, W, CV_8U, cv::Scalar(0));
  cv::Mat cover_full;  // shadow coverage, CV_32F; empty: no shadow
  cv::Mat tool_rgb(H, W, CV_32FC3, cv::Scalar::all(0));  // premultiplied
  cv::Mat alpha(H, W, CV_32F, cv::Scalar(0));
  cv::Rect roi;
  if (req.tool_present) {
    const ToolGeometry::Frame f = tool_.MakeFrame(req.pose);
    // Rays inside a tile of T×T pixels deviate from the tile's centre ray by
    // under (T/√2)/f rad; over the longest distance that matters that bounds
    // how far a pixel's ray can pass from its tile centre's ray. Tiles whose
    // centre ray clears the tool by more than that are skipped.
    constexpr int T = 8;
    const double tile_margin_mm = 0.05 + 600.0 * (T * 0.75) / std::min(cam_.model.fx(), cam_.model.fy());
    const int tw = (W + T - 1) / T, th = (H + T - 1) / T;
    // 1. Soft shadow on the floor, at quarter resolution, only near the tool's shadow.
    if (o_.shadows) {
      constexpr int S = kShadowStep, C = 4;  // coarse cells of C×C shadow samples
      const int sw = (W + S - 1) / S, sh = (H + S - 1) / S;
      cv::Mat cover(sh, sw, CV_32F, cv::Scalar(0));
      const Eigen::Vector3d L = light_in_cam_;
      auto sample = [&](int sx, int sy, double margin) -> float {
        const double u = std::min<double>(W - 1, sx * S + 0.5 * (S - 1));
        const double v = std::min<double>(H - 1, sy * S + 0.5 * (S - 1));
        const float t = Bilinear<float>(floor_t_, u, v);
        if (t <= 0) return 0.0f;
        const Eigen::Vector3d P = t * RayAt(rays_, u, v);
        if (margin > 0) return tool_.ShadowCoverage(f, P, L, o_.light_radius_mm, margin) > 0 ? 1.0f : 0.0f;
        return static_cast<float>(tool_.ShadowCoverage(f, P, L, o_.light_radius_mm));
      };
      // A generous penumbra at the coarse level finds every cell that can be shadowed.
      const double coarse_margin_mm = 0.05 + 600.0 * (S * C * 0.75) / std::min(cam_.model.fx(), cam_.model.fy()) * 2;
      const int cw = (sw + C - 1) / C, ch = (sh + C - 1) / C;
      cv::parallel_for_(cv::Range(0, ch), [&](const cv::Range& rows) {
        for (int cy = rows.start; cy < rows.end; ++cy) {
          for (int cx = 0; cx < cw; ++cx) {
            if (sample(std::min(sw - 1, cx * C + C / 2), std::min(sh - 1, cy * C + C / 2), coarse_margin_mm) == 0.0f)
              continue;
            for (int sy = cy * C; sy < std::min(sh, cy * C + C); ++sy)
              for (int sx = cx * C; sx < std::min(sw, cx * C + C); ++sx) cover.at<float>(sy, sx) = sample(sx, sy, 0);
          }
        }
      });
      cv::resize(cover, cover_full, cv::Size(W, H), 0, 0, cv::INTER_LINEAR);
    }
    // 2. The tool at each pixel centre, in tiles that may hold it.
    std::vector<int> row_min(H, W), row_max(H, -1);
    cv::parallel_for_(cv::Range(0, th), [&](const cv::Range& trows) {
      for (int ty = trows.start; ty < trows.end; ++ty) {
        for (int tx = 0; tx < tw; ++tx) {
          const int x0 = tx * T, y0 = ty * T, x1 = std::min(W, x0 + T), y1 = std::min(H, y0 + T);
          if (!tool_.MayHit(f, RayAt(rays_, 0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1)), tile_margin_mm)) continue;
          for (int y = y0; y < y1; ++y) {
            uint8_t* lab = out.labels.ptr<uint8_t>(y);
            for (int x = x0; x < x1; ++x) {
              const Eigen::Vector3d dir = Ray(rays_, y, x);
              const float tf = floor_t_.at<float>(y, x);
              const auto hit = tool_.Intersect(f, Eigen::Vector3d::Zero(), dir, tf > 0 ? tf : 1e9);
              if (!hit) continue;
              lab[x] = IsHead(hit->part) ? 2 : 1;
              tool_rgb.at<cv::Vec3f>(y, x) = ShadeTool(*hit, dir, look);
              alpha.at<float>(y, x) = 1.0f;
              // Tiles of one tile-row share pixel rows only within this thread.
              row_min[y] = std::min(row_min[y], x);
              row_max[y] = std::max(row_max[y], x);
            }
          }
        }
      }
    });
    int x0 = W, x1 = -1, y0 = H, y1 = -1;
    for (int y = 0; y < H; ++y) {
      if (row_max[y] < 0) continue;
      x0 = std::min(x0, row_min[y]);
      x1 = std::max(x1, row_max[y]);
      y0 = std::min(y0, y);
      y1 = y;
    }
    if (x1 >= 0) roi = cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
    // 3. Outline pixels: kAa×kAa supersampling of coverage and colour.
    constexpr int kAa = 3;
    if (o_.antialias && roi.area() > 0) {
      const cv::Rect r2 = (roi + cv::Size(4, 4) - cv::Point(2, 2)) & cv::Rect(0, 0, W, H);
      cv::Mat edge(H, W, CV_8U, cv::Scalar(0));
      for (int y = r2.y; y < r2.y + r2.height; ++y) {
        for (int x = r2.x; x < r2.x + r2.width; ++x) {
          const uint8_t l = out.labels.at<uint8_t>(y, x);
          if (x + 1 < W && out.labels.at<uint8_t>(y, x + 1) != l) edge.at<uint8_t>(y, x) = edge.at<uint8_t>(y, x + 1) = 1;
          if (y + 1 < H && out.labels.at<uint8_t>(y + 1, x) != l) edge.at<uint8_t>(y, x) = edge.at<uint8_t>(y + 1, x) = 1;
        }
      }
      cv::parallel_for_(cv::Range(r2.y, r2.y + r2.height), [&](const cv::Range& rows) {
        for (int y = rows.start; y < rows.end; ++y) {
          for (int x = r2.x; x < r2.x + r2.width; ++x) {
            if (!edge.at<uint8_t>(y, x)) continue;
            cv::Vec3f sum(0, 0, 0);
            int hits = 0;
            const float tf = floor_t_.at<float>(y, x);
            for (int sy = 0; sy < kAa; ++sy) {
              for (int sx = 0; sx < kAa; ++sx) {
                const Eigen::Vector3d dir =
                    RayAt(rays_, x + (sx - 0.5 * (kAa - 1)) / kAa, y + (sy - 0.5 * (kAa - 1)) / kAa);
                const auto hit = tool_.Intersect(f, Eigen::Vector3d::Zero(), dir, tf > 0 ? tf : 1e9);
                if (!hit) continue;
                sum += ShadeTool(*hit, dir, look);
                ++hits;
              }
            }
            tool_rgb.at<cv::Vec3f>(y, x) = sum * (1.0f / (kAa * kAa));
            alpha.at<float>(y, x) = hits / static_cast<float>(kAa * kAa);
          }
        }
      });
    }
    // 4. Motion blur along the tip's image motion over the exposure.
    if (o_.motion_blur && roi.area() > 0 && o_.exposure_time_s > 0) {
      const cv::Point2d a = cam_.model.Project(req.pose_exposure_start.tip_in_cam_mm);
      const cv::Point2d b = cam_.model.Project(req.pose_exposure_end.tip_in_cam_mm);
      const cv::Point2d d = b - a;
      const double len = std::hypot(d.x, d.y);
      if (len > 0.75 && len < 200) {
        const int k = 2 * static_cast<int>(std::ceil(0.5 * len)) + 1;
        cv::Mat kernel(k, k, CV_32F, cv::Scalar(0));
        const cv::Point2d c(k / 2, k / 2);
        cv::line(kernel, c - 0.5 * d, c + 0.5 * d, cv::Scalar(1), 1, cv::LINE_AA);
        kernel /= cv::sum(kernel)[0];
        const cv::Rect br = (roi + cv::Size(2 * k, 2 * k) - cv::Point(k, k)) & cv::Rect(0, 0, W, H);
        cv::Mat rgb_roi = tool_rgb(br), a_roi = alpha(br);
        cv::filter2D(rgb_roi.clone(), rgb_roi, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_CONSTANT);
        cv::filter2D(a_roi.clone(), a_roi, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_CONSTANT);
        roi = br;
      }
    }
  }
  // 5. Composite, lens, sensor, 8-bit sRGB.
  static const std::vector<uint8_t> lut = [] {
    std::vector<uint8_t> t(4096);
    for (int i = 0; i < 4096; ++i) t[i] = cv::saturate_cast<uint8_t>(255.0 * std::pow(i / 4095.0, 1 / 2.2));
    return t;
  }();
  out.bgr.create(H, W, CV_8UC3);
  const float gain = static_cast<float>(req.gain);
  const float read2 = static_cast<float>(o_.read_noise * o_.read_noise);
  const float shot2 = static_cast<float>(o_.shot_noise * o_.shot_noise);
  const bool noise = o_.read_noise > 0 || o_.shot_noise > 0;
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      const cv::Vec3f* dp = floor_direct_.ptr<cv::Vec3f>(y);
      const cv::Vec3f* amb = floor_ambient_.ptr<cv::Vec3f>(y);
      const float* cov = cover_full.empty() ? nullptr : cover_full.ptr<float>(y);
      const cv::Vec3f* tp = tool_rgb.ptr<cv::Vec3f>(y);
      const float* ap = alpha.ptr<float>(y);
      const float* op = optics_.ptr<float>(y);
      cv::Vec3b* dst = out.bgr.ptr<cv::Vec3b>(y);
      for (int x = 0; x < W; ++x) {
        const cv::Vec3f bgx = cov ? dp[x] * (1.0f - cov[x]) + amb[x] : dp[x] + amb[x];
        const cv::Vec3f lin = (tp[x] + bgx * (1.0f - ap[x])) * (gain * op[x]);
        float nz[3] = {0, 0, 0};
        if (noise && op[x] > 0.01f) {
          // One noise level per pixel (from its mean), three draws from two hashes.
          const float sigma = std::sqrt(read2 + shot2 * std::max((lin[0] + lin[1] + lin[2]) * (1.0f / 3), 0.0f));
          const uint64_t base = req.noise_seed ^ ((static_cast<uint64_t>(y) * W + x) << 1);
          const uint64_t h1 = SplitMix64(base), h2 = SplitMix64(base + 1);
          nz[0] = sigma * HashNormal(h1);
          // Sums of two 16-bit uniforms (triangular, unit variance after scaling).
          nz[1] = sigma * static_cast<float>(((h2 & 0xFFFF) + ((h2 >> 16) & 0xFFFF)) / 65535.0 - 1.0) * 2.4494897f;
          nz[2] = sigma * static_cast<float>((((h2 >> 32) & 0xFFFF) + (h2 >> 48)) / 65535.0 - 1.0) * 2.4494897f;
        }
        for (int c = 0; c < 3; ++c) {
          const float v = lin[c] + nz[c];
          const int idx = std::clamp(static_cast<int>(v * 4095.0f + 0.5f), 0, 4095);
          dst[x][c] = lut[idx];
        }
      }
    }
  });
  return out;
}

}  // namespace lapose
