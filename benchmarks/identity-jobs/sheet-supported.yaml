name: sheet-supported
printer: generic-dlp-1080p
object: {box: {size_mm: [5, 5, 3]}}
scaffold: {type: gyroid-sheet, pore_um: 800, porosity: 0.75}
orientation: 45
base: {thickness_mm: 0.3, margin_mm: 1.0}
supports: {enabled: true}
layer_um: 50
exposure: {layer_s: 8}
