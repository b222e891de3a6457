# SPEC experiment 2 (paper fig. 3): the rubber helix of configs/structures/paper_helix.yaml
# hangs from node 0, fixed to a sphere that turns about the helix axis (+z, through the
# origin). Gravity points along +z, so the helix hangs below its support (the camera's up
# is -z). The sphere spins up smoothly to half a turn per second over the first second;
# the run is done in the sphere's frame with its inertial forces (centrifugal, Euler,
# Coriolis). Standing on the sphere instead (gravity -z), the slender coil under its own
# weight never settles with modal_warping (measured: it keeps swinging after 8 s).
loads:
  gravity: [0.0, 0.0, 9.8]
support:
  rotation:
    axis: [0.0, 0.0, 1.0]
    rate: 3.14159265358979
    center: [0.0, 0.0, 0.0]
    profile: {smooth_ramp: {start: 0.0, duration: 1.0}}
  # the sphere of swinging_sphere.yaml, drawn by rodsim render (node 0 is on its surface)
  body: {sphere: {radius: 0.036, center: [0.0, 0.0, -0.03]}}
damping: {mass: 1.0, stiffness: 0.0}
time: {dt: 0.0333333333333333, duration: 8.0}
method: modal_warping
output: {every: 1}
render:
  camera: {up: [0.0, 0.0, -1.0]}
