# Walker et al. 2017, section 3.4: the porous cube of walker2017-porous-cube.yaml, tilted 90° about x.
name: walker2017-porous-cube-90
printer: envisiontec-perfactory-p3-mini-multilens
resin: ppf-def
object:
  box: {size_mm: [10, 10, 10]}
scaffold:
  type: gyroid
  pore_um: 1400
  strut_um: 400
  method: exact
orientation: 90
boundary: prune      # strut stubs cut by the side walls would start in mid-air
layer_um: 50
exposure:
  layer_s: 30
  burn_in: {layers: 3, s: 60}
output:
  path: out/walker2017-porous-cube-90.zip
  format: zip
