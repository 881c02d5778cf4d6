# Original Prusa SL1S SPEED. The display is 2560 x 1620 px (128 x 81 mm) mounted in portrait:
# PrusaSlicer writes each layer PNG 1620 px wide x 2560 px tall, which is what resolution_px
# gives here (the image as sent). Build-area x is the PNG's width. Checked against PrusaSlicer
# 2.5 (tests/test_sl1.py): a bed point (X, Y) is PNG column Y/p, row (128 - X)/p, a rotation of
# dlpprep's frame, so no mirror here (display_mirror_x 1 is already in PrusaSlicer's PNG).
vendor: Prusa Research
model: Original Prusa SL1S SPEED
machine_type: SL1S
archive_format: sl1
archive_suffix: .sl1s    # the SL1S lists only files ending in .sl1s
firmware: prusa-sl1      # current firmware (PrusaSlicer 2.6+): first layer at expTimeFirst, then a numFade ramp
notes: Uses the SL1 archive format, named .sl1s (dlpprep build --format sl1).
projector:
  resolution_px: [1620, 2560]
  pixel_pitch_um: [50, 50]
  mirror_x: false
  mirror_y: false
  orientation: portrait
  source: PrusaSlicer 2.5 PrusaResearch.ini [printer:Original Prusa SL1S SPEED] (display_width 128, display_height 81, display_pixels_x 2560, display_pixels_y 1620, display_orientation portrait, display_mirror_x 1)
build:
  area_mm: [81, 128]
  max_height_mm: 150
  layer_heights_um: [25, 35, 50, 100]
  source: PrusaSlicer 2.5 PrusaResearch.ini (max_print_height 150)
light:
  # light source 405 nm: the resin's working curve must be measured at it (not read)
  irradiance_mw_dm2: 350
  nominal: true
exposure:
  layer_s: 2
  burn_in_layers: 1
  burn_in_s: 25
  fade_layers: 10
  source: PrusaSlicer 2.5 PrusaResearch.ini (Prusa Orange Tough @0.05 SL1S exposure 2 s, initial 25 s; faded_layers 10); the current SL1 firmware (sla-fw, slafw/project/project.py, after PrusaSlicer 2.6) exposes layer 1 with expTimeFirst and ramps linearly to expTime over numFade layers; burn_in_layers 1 says so
motion:
  lift_mm: 5
  lift_speed_mm_min: 300
  retract_speed_mm_min: 300
  wait_before_exposure_s: 1
  nominal: true
serial:
  baud: 115200
  nominal: true
