// The learned edge refiner (beyond the paper): a small network that places
// each side of the found edge pair on the shaft's silhouette, from strips cut
// across the side at full resolution.
//
// Why: depth is the pair's width (1 px of a 60 px shaft is ~1.6 mm at
// 100 mm), and where the silhouette lies in a side's profile depends on the
// shading of the rim and of the shadow beside it together: a shadowed side
// whose soft border looks like the edge, a dark shaft whose rim fades into a
// dark surround. The hand-made refinement (EdgeDetector::Refine, the ramp
// rule) is 2-3 px off on the frames that carry half the depth error; a
// network trained on exact silhouettes of generated frames learns what no
// threshold says (train/lapose_edge_refiner.py; measured in models/README.md,
// "Edge refiner").
//
// Strip geometry (train/lapose_edge_refiner.py must agree; checked by
// train/parity.py --edge-refiner): a strip is `along` × `across` px sampled
// bilinearly (border replicated) on the grid
//   frame(i, j) = p + (i − (along − 1)/2)·t + (j − (across − 1)/2)·n,
// t the side's unit direction toward the handle, n its unit normal into the
// shaft. The network gives (offset, log scale) per strip: the silhouette at
// p + offset·n, with a Laplace scale in px. Each side becomes the weighted
// line fit (weights 1/scale², Huber-reweighted) through its strips' points,
// in the undistorted image when the frame's camera is given.
//
// A paired model (ONNX metadata paired = 1; train_edge_refiner.py --paired)
// also sees the opposite side: each input is the opposite side's strip, cut
// the same way across that side at the foot of the station on it, then the
// side's own strip (2·across px wide). Why: where one side's silhouette is
// ambiguous the other shows how the scene lights the shaft, and the
// single-strip network's lean per scene is what biases a scene's depth
// (models/README.md, "Not good enough yet").
//
// Not thread-safe (the network keeps buffers): one instance per thread.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"
#include "lapose/pose_estimation/pose_estimation.h"

namespace lapose {

struct EdgeRefinerOptions {
  // "model" (the shipped models/lapose-edge-refiner.onnx), "none" (off), or
  // PATH.onnx. On by default: it halves the depth error of live runs
  // (models/README.md, "Edge refiner"). Off for the ground-truth mask
  // contour (an exact outline) and with --paper-edges.
  std::string model = "model";
  // Strips per side, evenly spaced between the start (below) and the side's
  // base end, max_span_widths or the frame's border. Measured with the undistorted fit (live
  // replicates, median of run means; benchmark, learned points): 8: Z
  // 0.451 mm, 0.352° (0.383 mm, 0.63°); 16: 0.448 mm, 0.345° (0.365 mm,
  // 0.67°). Strips continued 300 px beyond the base end: 0.465 mm, 0.358°
  // (0.363 mm, 0.55°). Eight cost half as much as sixteen. Since the strips
  // stop at max_span_widths (below) they lie closer together and more of
  // them pay: with 8 widths, 8 -> **12** strips (fourth model): replicates
  // 0.318 -> 0.316 mm, 0.212 -> 0.240° (to the far end with 8: 0.328 mm,
  // 0.259°), each frame alone 0.950 -> 0.878° (0.881°), benchmark 0.256 ->
  // 0.221 mm, 0.561 -> 0.486° (0.242 mm, 0.668°), held-out instruments
  // 0.283 -> 0.249° (0.245°), quick moves 0.469 -> 0.355° (0.412°), the
  // demo scene 0.512 -> 0.360° (0.404°), 640x360 0.79 -> 0.69 mm.
  int strips_per_side = 12;
  // The first strip sits this many pair widths from the tip end: the head's
  // insulation ring and clevis are wider than the shaft (the network was
  // trained 2.5 mm, half a shaft width, and more behind the tip).
  double tip_margin_widths = 0.6;
  // The strips reach at most this many pair widths from the tip (0: to the
  // side's base end). Why: far from the tip the refined pair comes out too
  // narrow (benchmark, learned points, medians: the base end -0.29 px, -0.34
  // on pairs 700-1000 px long, -1.1 over 1000; the tip end +0.09), which
  // tilts the axis away from the camera on nearly every frame alike, and the
  // run's incision estimate learns that lean (models/README.md, "Where the
  // strips reach"). Measured with 8 strips (live; replicates = median of
  // four run means; 12 strips: strips_per_side above):
  // to the base end: replicates 0.328 mm, 0.259°, benchmark 0.242 mm,
  // 0.668°; 12: benchmark 0.247 mm, 0.654°; 10: 0.251 mm, 0.659°; **8:
  // replicates 0.318 mm, 0.212°, benchmark 0.256 mm, 0.561°**, 640x360
  // 1.38 -> 1.14°, 640x480 0.94 -> 0.74°, but held-out instruments 0.245
  // -> 0.283°, quick moves 0.41 -> 0.47° and the `lapose demo` scene 0.40
  // -> 0.51°; 6: replicates 0.343 mm, 0.222°, benchmark 0.280 mm, 0.454°;
  // 10 and 12: replicates 0.240° / 0.252°, no gain on the benchmark or the
  // small frames.
  double max_span_widths = 8.0;
  // Strip centres at least this far inside the frame (px).
  double border_px = 30.0;
  // A side with fewer usable strips stays where it was.
  int min_strips = 3;
  // A side moves by at most this much at either end (px, all passes
  // together); a larger move is refused and the side stays (its strips then
  // saw something other than this side).
  // 24: the shipped model is trained on strips displaced up to ±20 px and
  // returns offsets up to 24 px (its max_offset_px metadata). Measured with
  // it (live replicates, median of run means Z; benchmark, learned points):
  // 20 px 0.53 / 0.73 mm, 24 px 0.45 / 0.73, 30 px 0.46 / 0.73; benchmark
  // 14 px 0.76 (the first model, trained to ±10 px: 14).
  double max_move_px = 24.0;
  // Passes: a side that moved more than repeat_move_px (px) at either end
  // was looked at off centre, where the network is least precise, and is
  // looked at again from where it landed, up to `passes` times in all.
  // Measured (live, median of the four replicate runs' mean Z and
  // orientation): 1 pass, 8 px: 0.82 mm, 0.84°; 1 pass, 5 px: 0.99 mm;
  // 1 pass, 14 px: 0.70 mm, 0.71°; 2 passes, 8 px: 0.82 mm; **2 passes,
  // 14 px: 0.62 mm, 0.62°**; 2 passes, 20 px: 0.62 mm; 3 passes, 20 px:
  // 0.61 mm, 0.61° (all with the first model, trained to ±10 px). The
  // strips reach ±24 px across, so a side 8-20 px off is still in view
  // (benchmark, learned points: 0.86 → 0.78 mm; oracle points unchanged,
  // 0.34 mm).
  int passes = 2;
  double repeat_move_px = 3.0;
  // Fit each side's line in the undistorted image (needs the frame's
  // camera; see Refine): a straight 3D edge is straight there, a curve in
  // the distorted frame. false: fit in the frame, as before (for A/B).
  bool undistorted_fit = true;
  // Frames upscaled to the working width (camera/working_resolution.h) by
  // at least small_frame_min_upscale are refined by small_frame_model
  // instead of `model`: "model" (the shipped
  // models/lapose-edge-refiner-small.onnx), "none" (`model` on every
  // frame), or PATH.onnx. Why: a frame blown up 3x has blurred sides that
  // the refiner trained on native frames places too far in (384x288
  // upscaled 3.3x: the pair 1.65 px narrow at the tip, the range 3.8 % too
  // far); one model trained on both kinds of strip halved that but cost
  // the native unseen scope a quarter of its depth accuracy. The
  // small-frame model, trained only on upscaled 320-640 px frames
  // (scripts/train-detector.sh), on the unseen-scope set rendered small,
  // mean depth error: 384x288 3.80 -> 1.27 mm, 320x240 8.18 -> 1.97,
  // 480x360 2.16 -> 1.12 (models/README.md, "Small frames").
  // 2.5 (frames 512 px wide and under), chosen on the selection set
  // rendered small, mean depth error native -> small-frame model: 640x360
  // (2x) 0.66 -> 0.74 mm, 560x420 (2.29x) 0.82 -> 0.91, 512x384 (2.5x)
  // even (1.04 -> 1.01 mm, poses over 3 mm off 21 -> 13, but the median
  // 0.56 -> 0.65 mm and orientation 0.69 -> 0.88 deg), 384x288 (3.33x)
  // 2.06 -> 1.15.
  std::string small_frame_model = "model";
  double small_frame_min_upscale = 2.5;
  // These options for frames upscaled `upscale` times (1: native): `model`
  // replaced by the small-frame model where that applies (its shipped
  // name resolved, as EdgeRefiner resolves `model`).
  EdgeRefinerOptions ForUpscale(double upscale) const;
  // small_frame_model with its shipped name resolved ("none" stays).
  std::string SmallFrameModelPath() const;
  // For a `model` named without a small_frame_model (a flag or a config
  // key): a model other than the shipped one applies to every frame
  // (whoever names a model means that model, not ours on small frames).
  void NamedWithoutSmallFrameModel();
  // Whether frames upscaled `upscale` times get small_frame_model.
  bool UsesSmallFrameModel(double upscale) const;
  void Check() const;
};

struct EdgeRefinement {
  bool moved[2] = {false, false};        // left, right
  double move_px[2][2] = {{0, 0}, {0, 0}};  // per side, signed move at its tip and base ends (+ into the shaft)
  // Set by the pipeline (evaluation.cc): the moves left a pair no shaft
  // makes (EdgeDetector::RefinedPairImplausible), and the frame has none.
  bool implausible = false;
};

// Where the strips sit along a side: distances from its tip end (px), from
// tip_margin_widths to max_span_widths pair widths (or the side's length),
// strips_per_side of them evenly spaced; before the frame-border test.
std::vector<double> StripStationsPx(double side_length_px, double pair_width_px, const EdgeRefinerOptions& o);

// Where a paired model's opposite strip is cut for a strip centred at `c`
// on one side: `*foot`, the foot of c on the other side's line (training
// cut both strips at one axial sample; the two places differ by a few px
// along the side, within the ±4 px the training strips were shifted).
// False where the foot falls beyond the other side's ends (no side there
// to see) or the other side has no length.
bool OppositeStripCentre(const ImageSegment& other, const cv::Point2d& c, cv::Point2d* foot);

class EdgeRefiner {
 public:
  // Loads the model; throws InputError naming the file and what is wrong.
  explicit EdgeRefiner(const EdgeRefinerOptions& options);
  ~EdgeRefiner();
  EdgeRefiner(const EdgeRefiner&) = delete;
  EdgeRefiner& operator=(const EdgeRefiner&) = delete;
  // Moves each side of the pair onto the silhouette its strips show. `bgr`
  // is the full-resolution frame; `camera` (may be null: none known) is the
  // frame's calibration, whose distortion the line fits undo.
  EdgeRefinement Refine(const cv::Mat& bgr, ImageSegment* left, ImageSegment* right,
                        const CameraModel* camera = nullptr);
  const std::string& path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// nullptr when options.model is "none".
std::unique_ptr<EdgeRefiner> MakeEdgeRefiner(const EdgeRefinerOptions& options);

}  // namespace lapose
