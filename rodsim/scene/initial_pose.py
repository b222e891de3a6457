"""A run's start from a turned rest shape (``initial.rotation``), checked against the
model before anything steps: a start far from equilibrium is fine, one the constraints
cannot hold is refused with one line naming the node and the fix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodsim.config.scenario import ScenarioConfig
from rodsim.errors import InputError
from rodsim.rotations import exp_map

# The methods that can start away from the rest shape: the geometrically exact full model.
TURNED_START_METHODS = ("nonlinear_full",)


@dataclass(frozen=True)
class InitialTurn:
    """The rest shape turned by ``rotation`` (3, 3) about ``center`` (3,) m: node positions
    rotation (x0 - center) + center, every node frame turned by ``rotation``."""

    rotation: np.ndarray
    center: np.ndarray

    def positions(self, rest: np.ndarray) -> np.ndarray:
        """(N, 3) m: the turned rest positions ``rest`` (N, 3)."""
        return (rest - self.center) @ self.rotation.T + self.center


def initial_turn(scenario: ScenarioConfig, rest: np.ndarray,
                 fixed_dof: np.ndarray) -> InitialTurn | None:
    """The scenario's ``InitialTurn`` (None without ``initial.rotation``) for rest positions
    (N, 3) m and fixed DOFs (N, 6) bool. Raises ``InputError`` where the method cannot
    start turned, with a moving support, where a clamped or rotation-fixed node would be
    turned off its support, or where a pinned node does not lie on the turn's axis."""
    config = scenario.initial_turn
    if config is None:
        return None
    where = f"{scenario.source}: {config.key_path}"
    if scenario.method not in TURNED_START_METHODS:
        raise InputError(f"{where}: method {scenario.method} starts from the rest shape; use "
                         f"method: {' or '.join(TURNED_START_METHODS)}, or drop it")
    if scenario.support is not None:
        raise InputError(f"{where}: a turned start with a moving support is not supported; "
                         "drop support: or initial.rotation")
    turn = InitialTurn(rotation=exp_map(config.angle * np.asarray(config.axis)),
                       center=np.asarray(config.center, dtype=np.float64))
    if config.angle == 0.0:
        return turn
    turned = np.flatnonzero(fixed_dof[:, 3:].any(axis=1))
    if turned.size:
        raise InputError(f"{where}: node {int(turned[0])} has fixed rotations (clamped), which "
                         "the turn would tear from its support; pin it (fix: position) or "
                         "drop initial.rotation")
    size = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))) or 1.0
    moved = turn.positions(rest) - rest  # only the fixed directions must stay put
    pinned = np.flatnonzero((fixed_dof[:, :3] & (np.abs(moved) > 1e-9 * size)).any(axis=1))
    if pinned.size:
        node = int(pinned[0])
        raise InputError(f"{where}: the turn moves pinned node {node} by "
                         f"{np.linalg.norm(moved[node]):.3g} m along its fixed directions; "
                         f"give center: its position {rest[node].tolist()}")
    return turn
