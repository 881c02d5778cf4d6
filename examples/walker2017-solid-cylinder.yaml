# Walker et al. 2017, section 3.3: a solid PPF cylinder, Ø 4.5 mm × 9 mm, 50 µm layers,
# 350 mW/dm², 180 s per layer on a Perfactory Micro Advantage. Tilted: ...-45.yaml.
name: walker2017-solid-cylinder
printer: envisiontec-perfactory-micro-advantage
resin: ppf-def
object:
  cylinder: {diameter_mm: 4.5, height_mm: 9}
orientation: vertical
layer_um: 50
exposure:
  layer_s: 180
output:
  path: out/walker2017-solid-cylinder.zip
