# Detector training data, part A (of two; see docs/detector.md).
# 960×540 frames (the network sees 384×216, so full HD buys nothing here and
# costs 4× the render time), 5 fps so that neighbouring frames differ (25 mm/s
# → 5 mm apart), four scopes with 60–84° fields of view, tool-free sequences
# for negatives.  Regenerate: ./build/lapose generate --config configs/train-a.yaml --out data/train-a
frames: 1600
seed: 101
sequence_frames: 40
fps: 5.0
image_width: 960
image_height: 540
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.06
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [-125.0, 20.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -75.0, elevation_deg: 58.0, distance_mm: 105.0, roll_deg: 0.0, hfov_deg: 70.0, distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 10.0, elevation_deg: 62.0, distance_mm: 120.0, roll_deg: 8.0, hfov_deg: 60.0}
  - {azimuth_deg: 80.0, elevation_deg: 50.0, distance_mm: 90.0, roll_deg: -6.0, hfov_deg: 84.0, distortion: [-0.06, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -160.0, elevation_deg: 66.0, distance_mm: 140.0, roll_deg: 20.0, hfov_deg: 64.0, look_at_offset_mm: [10.0, -8.0, 0.0]}
