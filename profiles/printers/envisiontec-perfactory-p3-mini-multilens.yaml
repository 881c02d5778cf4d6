# Walker et al. 2017, section 3.4: porous PPF cubes (50 um layers, 350 mW/dm2, 30 s).
vendor: EnvisionTEC
model: Perfactory 3 Mini Multi Lens
machine_type: EnvisionTEC Perfactory P3 Mini
notes: >-
  The Multi Lens model swaps lenses to trade field for pixel size; this profile is the 60 um-class
  lens setting at SXGA+ resolution. Pixel pitch and field are nominal (not verifiable from a
  current vendor source): calibrate. Irradiance and exposure are the paper's.
projector:
  resolution_px: [1400, 1050]
  pixel_pitch_um: [50, 50]
  nominal: true
build:
  area_mm: [70, 52.5]
  max_height_mm: 230
  layer_heights_um: [25, 50, 100]
  nominal: true
light:
  # light source 405 nm: the resin's working curve must be measured at it (not read)
  irradiance_mw_dm2: 350
  source: Walker et al. 2017, section 3.4 (irradiance = 350 mW/dm2)
exposure:
  layer_s: 30
  burn_in_layers: 3
  burn_in_s: 60
  source: Walker et al. 2017, section 3.4 (layer projection time = 30 s); burn-in nominal
motion:
  lift_mm: 3
  lift_speed_mm_min: 30
  retract_speed_mm_min: 60
  wait_before_exposure_s: 3
  nominal: true
serial:
  baud: 115200
  nominal: true
