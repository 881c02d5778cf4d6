# Walker et al. 2017, section 3.3: the solid cylinder tilted 45° about x, on tapered supports over a
# 0.5 mm base pad (it would otherwise stand on the edge of its rim).
name: walker2017-solid-cylinder-45
printer: envisiontec-perfactory-micro-advantage
resin: ppf-def
object:
  cylinder: {diameter_mm: 4.5, height_mm: 9}
orientation: 45
base: {thickness_mm: 0.5, margin_mm: 1.0}
supports: {enabled: true}
layer_um: 50
exposure:
  layer_s: 180
output:
  path: out/walker2017-solid-cylinder-45.zip
