# Walker et al. 2017, section 3.3: the solid cylinder tilted 45° about x.
name: walker2017-solid-cylinder-45
printer: envisiontec-perfactory-micro-advantage
resin: ppf-def
object:
  cylinder: {diameter_mm: 4.5, height_mm: 9}
orientation: 45
layer_um: 50
exposure:
  layer_s: 180
output:
  path: out/walker2017-solid-cylinder-45.zip
