# Quarter-PAL (384x288) training data for the small-frame edge refiner
# (models/lapose-edge-refiner-small.onnx, scripts/train-detector.sh): the
# eight scopes of configs/train-edges.yaml rendered at 384x288 (seed 316),
# 160 frames per scope (1,280), then upscaled to 1280 wide by
# train/upscale_dataset.py, as the tracker's working resolution upscales
# small frames before the geometry (src/lapose/camera/working_resolution.h):
# the refiner learns the blurred, upscaled edge of a small scope's frame
# (models/README.md, "Small frames").
#   ./build/lapose generate --config configs/train-edges-384.yaml --out data/train-edges-384
#   /usr/bin/python3 train/upscale_dataset.py data/train-edges-384 data/train-edges-384up --width 1280
frames: 160
seed: 316
sequence_frames: 40
fps: 5.0
image_width: 384
image_height: 288
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.0
  instrument_variety: 0.5
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [20.0, 110.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -75.0, elevation_deg: 58.0, distance_mm: 105.0, roll_deg: 0.0, hfov_deg: 70.0, distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 10.0, elevation_deg: 62.0, distance_mm: 120.0, roll_deg: 8.0, hfov_deg: 60.0}
  - {azimuth_deg: 80.0, elevation_deg: 50.0, distance_mm: 90.0, roll_deg: -6.0, hfov_deg: 84.0, distortion: [-0.06, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -160.0, elevation_deg: 66.0, distance_mm: 140.0, roll_deg: 20.0, hfov_deg: 64.0, look_at_offset_mm: [10.0, -8.0, 0.0]}
  - {azimuth_deg: -100.0, elevation_deg: 55.0, distance_mm: 100.0, roll_deg: -10.0, hfov_deg: 72.0, distortion: [-0.10, 0.02, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 40.0, elevation_deg: 68.0, distance_mm: 130.0, roll_deg: 4.0, hfov_deg: 62.0}
  - {azimuth_deg: 150.0, elevation_deg: 48.0, distance_mm: 85.0, roll_deg: 14.0, hfov_deg: 80.0, distortion: [-0.04, 0.0, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -30.0, elevation_deg: 75.0, distance_mm: 115.0, roll_deg: -25.0, hfov_deg: 68.0, look_at_offset_mm: [-8.0, 6.0, 0.0]}
