# The scope close to the tool: the unseen-scope set's placement (configs/
# detector-test.yaml) moved to 60 mm from the workspace's centre, the cube
# the tip moves in shrunk to 40 mm and the view aimed 25 mm away from the
# incision, so that the tip lies 50-78 mm from the lens (the low end of the
# working distance) and the shaft leaves the frame
# within one to three widths of the head: the detector then often puts its
# points on the long-looking head instead. Laid out like the paper's Table 3
# (three tissue backgrounds x three paths, 40 frames each); a seed no other
# set uses (docs/geometry-pipeline.md, "Close to the scope").
#   ./build/lapose generate --config configs/detector-test-close.yaml --out data/detector-test-close
#   ./build/lapose eval --data data/detector-test-close --detector model --out results/detector-test-close
frames: 360
seed: 9111
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
workspace:
  incision_mm: [-60.0, -120.0, 190.0]
  cube_size_mm: 40.0
scopes:
  - {azimuth_deg: 125.0, elevation_deg: 57.0, distance_mm: 60.0, roll_deg: 12.0, hfov_deg: 75.0, distortion: [-0.09, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0, look_at_offset_mm: [11.2, 22.4, 0.0]}
