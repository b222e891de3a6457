"""Trustworthy references that the fast methods are measured against.

Independent of the modal code (never imports ``rodsim.modal.modes``, ``rodsim.methods`` or
``rodsim.fem.elements``), SI units throughout:

- ``beam``: linear Euler-Bernoulli cantilever formulas (static tip response; bending,
  torsion and axial frequencies, the bending roots computed from 1 + cos cosh = 0).
- ``elastica``: the planar inextensible large-deflection cantilever under a tip force,
  self weight or both, by a boundary-value solve.
- ``pendulum``: a rigid uniform rod pinned at one end (the rigid-body limit), exact
  large-amplitude period and motion by elliptic functions.
- ``dynamic``: a geometrically exact planar rod (inextensible, unshearable), a chain of
  rigid links integrated by the implicit midpoint rule, for large motion.
- ``ring``: the pinched ring, a closed circular ring (inextensible or extensible) under
  two opposite point forces along a diameter, large deflection, by a boundary-value
  solve on a symmetric quarter.
- ``clamped_beam``: a rod clamped at both ends (held L apart) sagging under its own
  weight, extensible, from the linear beam to the membrane (taut-string) regime, by a
  boundary-value solve on the symmetric half.
- ``catenary``: a cable between two pinned supports, inextensible or elastic (Irvine's
  elastic catenary), in closed form up to two 1-D root finds.
- ``rotating_beam``: a cantilever clamped to a hub spinning about an axis normal to it,
  its flapwise and lagwise bending frequencies (centrifugal stiffening) and Southwell
  coefficients, by Rayleigh-Ritz.
"""
