# Detector training data, part C: every sequence its own instrument
# (appearance.instrument_variety 1: head lengths, radius ratios and finish
# drawn per sequence, docs/dataset-format.md), a third incision point, two
# scopes of part A and two of part B. Added for fine-tuning after the in-vivo
# frames showed the single-instrument model taking long real jaws for shaft.
#   ./build/lapose generate --config configs/train-c.yaml --out data/train-c
frames: 1600
seed: 303
sequence_frames: 40
fps: 5.0
image_width: 960
image_height: 540
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.06
  instrument_variety: 1.0
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [20.0, 125.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -75.0, elevation_deg: 58.0, distance_mm: 105.0, roll_deg: 0.0, hfov_deg: 70.0, distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 80.0, elevation_deg: 50.0, distance_mm: 90.0, roll_deg: -6.0, hfov_deg: 84.0, distortion: [-0.06, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 40.0, elevation_deg: 68.0, distance_mm: 130.0, roll_deg: 4.0, hfov_deg: 62.0}
  - {azimuth_deg: -30.0, elevation_deg: 75.0, distance_mm: 115.0, roll_deg: -25.0, hfov_deg: 68.0, look_at_offset_mm: [-8.0, 6.0, 0.0]}
