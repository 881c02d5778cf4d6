# Walker et al. 2017, section 3.3: solid PPF cylinders (50 um layers, 350 mW/dm2, 180 s).
vendor: EnvisionTEC
model: Perfactory Micro Advantage
machine_type: EnvisionTEC Perfactory Micro
notes: >-
  Old SXGA-class Perfactory; the lens sets pixel pitch and field. Resolution and pitch here are
  nominal (not verifiable from a current vendor source): measure a calibration print and set
  projector.pixel_pitch_um. Irradiance and exposure are the paper's.
projector:
  resolution_px: [1280, 1024]
  pixel_pitch_um: [50, 50]
  nominal: true
build:
  area_mm: [64, 51.2]
  max_height_mm: 100
  layer_heights_um: [25, 50, 100]
  nominal: true
light:
  # light source 405 nm: the resin's working curve must be measured at it (not read)
  irradiance_mw_dm2: 350
  source: Walker et al. 2017, section 3.3 (irradiance = 350 mW/dm2)
exposure:
  layer_s: 180
  burn_in_layers: 3
  burn_in_s: 240
  source: Walker et al. 2017, section 3.3 (layer projection time = 180 s); burn-in nominal
motion:
  lift_mm: 3
  lift_speed_mm_min: 30
  retract_speed_mm_min: 60
  wait_before_exposure_s: 3
  nominal: true
serial:
  baud: 115200
  nominal: true
