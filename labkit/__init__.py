"""labkit: a Jupyter lab for position-based visual servoing.

The package behind the course in ``notebooks/``: the paper's constants
(:mod:`labkit.params`), the models and the multirate simulator of the 1-DOF loop, the
controllers, image processing, and the link to the ALTER controller.

Every notebook starts with one call::

    import labkit
    rng = labkit.notebook_setup()

Importing the package loads nothing beyond the standard library: the names below are
resolved on first use. That keeps ``python3 -m labkit.start`` (:mod:`labkit.start`)
working with a bare Python, before numpy or anything else is installed.
"""

# Public names and where each lives, as "module:attribute"; resolved on first access.
_LAZY = {
    "data_path": "labkit._setup:data_path",
    "notebook_setup": "labkit._setup:notebook_setup",
    # the names a student designing and checking a 1-DOF loop uses most
    "design_plant": "labkit.models:design_plant",
    "reduced_plant": "labkit.models:reduced_plant",
    "simulate": "labkit.sim:simulate",
    "simulate_batch": "labkit.batch:simulate_batch",
    "proportional": "labkit.controllers:proportional",
    "SmithPredictor": "labkit.controllers:SmithPredictor",
    "PID": "labkit.controllers:PID",
    "best_proportional_gain": "labkit.design:best_proportional_gain",
    "pole_placement": "labkit.design:pole_placement",
    "tune_pid": "labkit.design:tune_pid",
    "closed_loop": "labkit.analysis:closed_loop",
    "is_stable": "labkit.analysis:is_stable",
    "step_metrics": "labkit.metrics:step_metrics",
    "loop_step_metrics": "labkit.metrics:loop_step_metrics",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, _, attribute = _LAZY[name].partition(":")
        value = getattr(importlib.import_module(module), attribute)
    elif name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("labkit")
        except PackageNotFoundError:
            raise AttributeError(
                "labkit has no __version__: it is imported without being installed; run "
                "`python3 -m labkit.start lab` from the project folder"
            ) from None
    else:
        raise AttributeError(f"module 'labkit' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
