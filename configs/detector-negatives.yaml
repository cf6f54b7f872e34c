# Tool-free frames (all four phantoms) for the detector's false-positive rate.
#   ./build/lapose generate --config configs/detector-negatives.yaml --out data/detector-negatives
frames: 160
seed: 9002
sequence_frames: 40
fps: 10.0
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  schedule: "grid"
  tool_absent_probability: 1.0
scopes:
  - {azimuth_deg: 125.0, elevation_deg: 57.0, distance_mm: 98.0, roll_deg: 12.0, hfov_deg: 75.0, circular_field_probability: 0.0}
