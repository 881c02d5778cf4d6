name: sheet-aa
printer: generic-dlp-1080p
object: {cylinder: {diameter_mm: 6, height_mm: 3}}
scaffold: {type: gyroid-sheet, pore_um: 800, porosity: 0.75}
orientation: {rx: 20, ry: 10, rz: 5}
slicing: {antialias: gradient}
layer_um: 50
exposure: {layer_s: 8}
