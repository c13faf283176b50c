"""Every parameter of labkit's public functions, classes and methods is documented.

In the style of python-control's ``docstrings_test.py``: each public object of the
modules in ``MODULES`` (the names in the module's ``__all__``, or those not starting
with ``_``), and each public method of a public class, is looked up, its docstring
parsed as numpydoc, and every parameter of its signature must appear in the
"Parameters" section (``a, b : float`` documents both; ``**options`` documents a
keyword catch-all). A class is checked against its constructor; a record (a named
tuple, a dataclass that checks nothing, an exception) may document its fields under
"Attributes" instead. Every function or method that takes arguments, and every class
that checks them, must also say what it raises ("Raises").

``MODULES`` lists the modules explicitly: the others are being refactored; add a module
here once its docstrings are in order.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import warnings

import pytest

try:
    from numpydoc.docscrape import NumpyDocString
except ImportError:  # numpydoc is not a dependency; scipy ships the same parser
    from scipy._lib._docscrape import NumpyDocString

MODULES = [
    "labkit",
    "labkit.alter.arm",
    "labkit.pbvs",
    "labkit.pbvs_arm",
    "labkit.servo",
    "labkit.widgets",
    "labkit.diagrams",
    "labkit.alter.commands",
    "labkit.alter.driver",
    "labkit.alter.emulator",
    "labkit.alter.limits",
    "labkit.alter.protocol",
    "labkit.alter.serial_link",
    "labkit.alter.server",
    "labkit.experiment",
    "labkit.validation",
    "labkit.identification",
    "labkit.loop_vision",
    "labkit.geometry",
    "labkit.ibvs",
    "labkit.analysis",
    "labkit.arm_plot",
    "labkit.batch",
    "labkit.cli",
    "labkit.controllers",
    "labkit.design",
    "labkit.kinematics",
    "labkit.lab",
    "labkit.metrics",
    "labkit.report",
    "labkit.recording",
    "labkit.reproduce",
    "labkit.sim",
    "labkit.start",
    "labkit._setup",
    "labkit.bench",
    "labkit.models",
    "labkit.motion",
    "labkit.polynomials",
    "labkit.params",
    "labkit.plots",
    "labkit.vision",
    "labkit.vision.calibration",
    "labkit.vision.camera",
    "labkit.vision.centre_correction",
    "labkit.vision.clicks",
    "labkit.vision.exposure",
    "labkit.vision.frames",
    "labkit.vision.grid",
    "labkit.vision.hand_eye",
    "labkit.vision.layouts",
    "labkit.vision.moments",
    "labkit.vision.pose",
    "labkit.vision.poses",
    "labkit.vision.render",
    "labkit.vision.scenes",
    "labkit.vision.spot_tracker",
    "labkit.vision.spots",
    "labkit.vision.target",
    "labkit.vision.target_detect",
    "labkit.vision.template_calibration",
    "labkit.vision.track_checks",
    "labkit.vision.tracking",
]


def _public_names(module):
    names = getattr(module, "__all__", None)
    return names if names is not None else [n for n in vars(module) if not n.startswith("_")]


def _is_record(cls) -> bool:
    """A named tuple, a dataclass without checks, an enumeration or an exception: its fields are its doc."""
    if issubclass(cls, (BaseException, enum.Enum)) or (issubclass(cls, tuple) and hasattr(cls, "_fields")):
        return True
    return dataclasses.is_dataclass(cls) and "__post_init__" not in vars(cls)


def _objects():
    """``(name, object)`` of every public function, class and method, each once."""
    seen = set()
    for module_name in MODULES:
        module = importlib.import_module(module_name)
        for name in _public_names(module):
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)) or obj in seen:
                continue
            if not getattr(obj, "__module__", "").startswith("labkit"):
                continue
            if getattr(obj, "_is_protocol", False) or (inspect.isclass(obj) and issubclass(obj, enum.Enum)):
                continue  # a Protocol or an enumeration is described by its members, not called
            seen.add(obj)
            yield f"{module_name}.{name}", obj
            if inspect.isclass(obj):
                for attr, raw in vars(obj).items():
                    if attr.startswith("_") or not isinstance(raw, (staticmethod, classmethod)) and \
                            not inspect.isfunction(raw):
                        continue
                    yield f"{module_name}.{name}.{attr}", getattr(obj, attr)


OBJECTS = list(_objects())


def _documented(doc: NumpyDocString, section: str) -> set[str]:
    names = set()
    for entry in doc[section]:
        for part in entry.name.split(","):
            names.add(part.strip().lstrip("*"))
    return names


def _parameters(obj) -> list[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    # (a leading underscore marks a parameter as not part of the interface)
    return [p.name for p in sig.parameters.values() if p.name not in ("self", "cls") and not p.name.startswith("_")]


def _parse(obj) -> NumpyDocString:
    text = inspect.getdoc(obj)
    assert text, "no docstring"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unknown sections are sphinx's business, not this test's
        return NumpyDocString(text)


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[n for n, _ in OBJECTS])
def test_every_parameter_is_documented(name, obj):
    doc = _parse(obj)
    documented = _documented(doc, "Parameters")
    if inspect.isclass(obj) and _is_record(obj):
        documented |= _documented(doc, "Attributes")
    missing = [p for p in _parameters(obj) if p not in documented]
    assert not missing, f"{name}: parameters missing from its docstring's Parameters section: {missing}"


#: Public functions that take arguments yet cannot raise (their names as in the ids).
RAISES_NOTHING: set[str] = {
    "labkit.cli.main",  # every failure is an exit status and one line on stderr
    "labkit.start.main",  # likewise: a usage error is status 2, a failed set-up status 1
    "labkit.recording.Recording",  # made by load, which checks what it holds
    "labkit.alter.driver.InProcessLink.tick",  # hands the emulator's bytes on; expect's errors are its own
}


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[n for n, _ in OBJECTS])
def test_what_is_raised_is_documented(name, obj):
    if not _parameters(obj) or (inspect.isclass(obj) and _is_record(obj)) or name in RAISES_NOTHING:
        return  # nothing to check, nothing to raise
    assert _parse(obj)["Raises"], f"{name} takes arguments but its docstring has no Raises section"


def test_the_walk_finds_the_public_api():
    # The walk itself: functions, classes, methods and class methods are all found.
    names = {n for n, _ in OBJECTS}
    assert {"labkit.models.AlterLowLevel.arm_step", "labkit.vision.Camera.pal", "labkit.vision.detect_grid",
            "labkit.vision.grid.lattice", "labkit.params.Constant", "labkit.motion.as_motion"} <= names
