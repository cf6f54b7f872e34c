# Detector training data, part B: the instrument enters from the other side of
# the box, four other scopes.  Regenerate: ./build/lapose generate --config configs/train-b.yaml --out data/train-b
frames: 1600
seed: 202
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
  incision_mm: [115.0, -70.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -100.0, elevation_deg: 55.0, distance_mm: 100.0, roll_deg: -10.0, hfov_deg: 72.0, distortion: [-0.10, 0.02, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 40.0, elevation_deg: 68.0, distance_mm: 130.0, roll_deg: 4.0, hfov_deg: 62.0}
  - {azimuth_deg: 150.0, elevation_deg: 48.0, distance_mm: 85.0, roll_deg: 14.0, hfov_deg: 80.0, distortion: [-0.04, 0.0, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -30.0, elevation_deg: 75.0, distance_mm: 115.0, roll_deg: -25.0, hfov_deg: 68.0, look_at_offset_mm: [-8.0, 6.0, 0.0]}
