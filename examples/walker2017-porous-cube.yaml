# Walker et al. 2017, section 3.4: a 10 mm porous PPF cube, 400 µm struts and 1400 µm pores
# (designed porosity 88.2 %), 50 µm layers, 350 mW/dm², 30 s per layer on a Perfactory P3 Mini.
# The same cube at 45° and 90°: walker2017-porous-cube-45.yaml, walker2017-porous-cube-90.yaml.
name: walker2017-porous-cube
printer: envisiontec-perfactory-p3-mini-multilens
resin: ppf-def
object:
  box: {size_mm: [10, 10, 10]}
scaffold:
  type: gyroid
  pore_um: 1400
  strut_um: 400
  method: exact
orientation: vertical
boundary: prune      # strut stubs cut by the side walls would start in mid-air
layer_um: 50
exposure:
  layer_s: 30
  burn_in: {layers: 3, s: 60}
output:
  path: out/walker2017-porous-cube.zip
  format: zip
