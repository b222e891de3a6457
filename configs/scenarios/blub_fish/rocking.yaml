# SPEC experiment 5 (paper fig. 6): the whole mesh of configs/structures/blub_fish.yaml as 8 mm
# rubber rods, clamped at its 20 lowest vertices to a base that rocks about the vertical
# axis through their centroid (1.682, -0.315, -0.016) m: angular rate 0.8 sin(2 pi 0.4 t) rad/s, so
# the base turns from 0 to 36 degrees and back every 2.5 s, and the mesh sways behind it.
# No gravity: under its own weight this soft a network (1.4 m of 8 mm rubber) slumps far
# beyond small strain.
support:
  rotation:
    axis: [0.0, 1.0, 0.0]
    rate: 0.8
    center: [1.682, -0.315, -0.016]
    profile: {sine: {frequency: 0.4, phase: 0.0}}
  # the base plate, drawn by rodsim render: 2 cm thick (along y, the mesh's up), centred
  # under the clamped vertices' centroid, their extent (0.028 x 0.130 m in x, z) plus
  # 10 cm a side, its top 2 mm below the lowest of them (y -0.3181) so the rods stand on it
  body: {box: {size: [0.228, 0.02, 0.33], center: [1.682, -0.3301, -0.016]}}
damping: {mass: 1.0, stiffness: 0.0}
time: {dt: 0.0333333333333333, duration: 10.0}
method: modal_warping
output: {every: 1}
