# SPEC experiment 5 (paper fig. 6): the whole mesh of configs/structures/cgal_dino.yaml as 8 mm
# rubber rods, clamped at its 20 lowest vertices (the soles of its feet; the mesh's up is
# +z) to a base that rocks about the vertical axis through their centroid
# (-0.195, 0.112, -0.713) m: angular rate 0.8 sin(2 pi 0.4 t) rad/s, so the base turns from
# 0 to 36 degrees and back every 2.5 s, and the mesh sways behind it.
# No gravity: under its own weight this soft a network (1.4 m of 8 mm rubber) slumps far
# beyond small strain (see the README: the full model's static path).
support:
  rotation:
    axis: [0.0, 0.0, 1.0]
    rate: 0.8
    center: [-0.195, 0.112, -0.713]
    profile: {sine: {frequency: 0.4, phase: 0.0}}
  # the base plate, drawn by rodsim render: 2 cm thick, centred under the clamped
  # vertices' centroid, their extent (0.225 x 0.011 m) plus 10 cm a side, its top 2 mm
  # below the lowest of them (z -0.7158) so the 8 mm rods stand on it
  body: {box: {size: [0.425, 0.211, 0.02], center: [-0.195, 0.112, -0.7278]}}
damping: {mass: 1.0, stiffness: 0.0}
time: {dt: 0.0333333333333333, duration: 10.0}
method: modal_warping
output: {every: 1}
render:
  camera: {up: [0.0, 0.0, 1.0]}
