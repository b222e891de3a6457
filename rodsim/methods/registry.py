"""Method names and their steppers: the one place a new method is registered.

``make_stepper(method, model)`` imports the method's module only when it is asked for, so
a run loads the code (and the compiled kernels) of its own method only. A per-component
basis (hair: every strand its own modes) steps in ``warping.components`` whatever its
method, but for ``WHOLE_GRAPH_METHODS`` (``modal_exact`` refuses it). ``METHOD_NAMES``
is what the scenario reader accepts, the default first.

Kernels: a stepper's ``kernels`` attribute names the code it steps with ("numpy",
"numba", "ahead": the chain's kernels compiled ahead of time, or "python": the chain's
kernels interpreted, see ``chain.kernels``), which a
trajectory records; ``make_stepper(..., kernels=...)`` asks for that code again (a resumed
run), ``steps`` tells a method that chooses by the run's length how long it will be.
"""

from __future__ import annotations

import importlib

# name -> (module, class, keyword options of its constructor)
_CHOOSING = {"rodsim.methods.warping.stepper": ("kernels",),
             "rodsim.methods.chain.stepper": ("kernels", "steps")}  # what they accept
_STEPPERS = {
    "modal_warping": ("rodsim.methods.warping.stepper", "WarpingStepper",
                      {"implicit": True}),
    "modal_warping_edges": ("rodsim.methods.warping.stepper", "WarpingStepper",
                            {"implicit": True, "stitched": True}),
    "modal_warping_explicit": ("rodsim.methods.warping.stepper", "WarpingStepper",
                               {"implicit": False}),
    "linear_modal": ("rodsim.methods.linear_modal", "LinearModalStepper", {}),
    "linear_full": ("rodsim.methods.linear_full", "FullStepper", {}),
    "modal_chain": ("rodsim.methods.chain.stepper", "ChainStepper", {}),
    "nonlinear_full": ("rodsim.methods.nonlinear_full.stepper", "stepper_for_model", {}),
    "modal_exact": ("rodsim.methods.exact.stepper", "ExactStepper", {}),
}
# Methods that step every DOF and need no modes.
FULL_METHODS = ("linear_full", "nonlinear_full")
MODELESS_METHODS = ("nonlinear_full",)
# Methods that take (or refuse) a per-component basis themselves.
WHOLE_GRAPH_METHODS = ("nonlinear_full", "modal_exact")
METHOD_NAMES = tuple(_STEPPERS)


def make_stepper(method: str, model, *, kernels: str | None = None, steps: int | None = None):
    """The stepper of ``method`` (one of ``METHOD_NAMES``) bound to ``model``
    (a ``rodsim.methods.base.Model``); ``kernels`` and ``steps`` as in the module
    docstring (None: the method chooses)."""
    per_component = getattr(model.basis, "node_component", None) is not None
    if per_component and method not in WHOLE_GRAPH_METHODS:
        from rodsim.methods.warping.components import ComponentStepper

        return ComponentStepper(model, method=method)
    if method not in _STEPPERS:
        raise ValueError(f"unknown method {method!r}; expected one of "
                         f"{', '.join(METHOD_NAMES)}")
    module, name, options = _STEPPERS[method]
    given = {"kernels": kernels, "steps": steps}
    options = {**options, **{key: given[key] for key in _CHOOSING.get(module, ())}}
    return getattr(importlib.import_module(module), name)(model, **options)
