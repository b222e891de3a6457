"""``modal_exact``: reduced dynamics in rotation-strain coordinates driven by the full
model's exact forces.

``stitch``: the map from reduced coordinates to node positions and rotations and its
derivatives; ``basis``: the Ritz basis (modes, rigid motions, static shapes, loop
correctors); ``stepper``: the method (Kane's equations, generalized-alpha, Newton).
"""
