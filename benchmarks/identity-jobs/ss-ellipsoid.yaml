name: ss-ellipsoid
printer: generic-dlp-1080p
object: {ellipsoid: {size_mm: [6, 4, 3]}}
scaffold: {type: schwarz-d, pore_um: 800, strut_um: 300, frame: machine, origin_mm: [0.3, 0.1, 0]}
orientation: 45
slicing: {antialias: supersample, supersample: 3}
layer_um: 50
exposure: {layer_s: 8}
