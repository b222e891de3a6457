# SPEC experiment 2 (paper fig. 3): the rubber helix of configs/structures/paper_helix.yaml
# hangs from node 0, which is fixed to a sphere of radius 3.6 cm centred at (0, 0, -0.03).
# The sphere rocks about the horizontal x axis through its centre: angular rate
# 1.645 sin(2 pi 0.5 t) rad/s, so its angle is 0.524 (1 - cos(pi t)) rad, swinging from
# 0 to 60 degrees and back every 2 s. Gravity is +z, so the helix hangs below the sphere
# (the camera's up is -z). The run is done in the sphere's frame with its inertial forces;
# pipelines/rigid_ghost.py makes the helix's rigid-only motion for the ghost overlay.
loads:
  gravity: [0.0, 0.0, 9.8]
support:
  rotation:
    axis: [1.0, 0.0, 0.0]
    rate: 1.645
    center: [0.0, 0.0, -0.03]
    profile: {sine: {frequency: 0.5, phase: 0.0}}
  # the sphere itself, drawn by rodsim render (node 0 at (0.02, 0, 0) is on its surface)
  body: {sphere: {radius: 0.036, center: [0.0, 0.0, -0.03]}}
damping: {mass: 1.0, stiffness: 0.0}
time: {dt: 0.0333333333333333, duration: 8.0}
method: modal_warping
output: {every: 1}
render:
  camera: {up: [0.0, 0.0, -1.0]}
