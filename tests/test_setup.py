"""notebook_setup() and data_path(): the notebook conventions of DESIGN.md."""

import os
from pathlib import Path

import numpy as np
import pytest

import labkit


def test_setup_returns_seeded_generator():
    a = labkit.notebook_setup(seed=7).normal(size=3)
    b = labkit.notebook_setup(seed=7).normal(size=3)
    c = labkit.notebook_setup(seed=8).normal(size=3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert isinstance(labkit.notebook_setup(), np.random.Generator)


def test_setup_sets_plot_style_and_printing():
    import matplotlib as mpl

    labkit.notebook_setup()
    assert mpl.rcParams["axes.grid"] is True
    assert np.get_printoptions()["precision"] == 4


@pytest.mark.parametrize("bad", [1.5, 1.0, "1", None, True])
def test_setup_rejects_a_seed_of_the_wrong_type(bad):
    with pytest.raises(TypeError, match="seed must be an integer"):
        labkit.notebook_setup(seed=bad)


def test_setup_rejects_a_negative_seed():
    with pytest.raises(ValueError, match="seed must be >= 0, got -1"):
        labkit.notebook_setup(seed=-1)


def test_data_path_finds_the_data_folder_and_reports_missing_files():
    root = labkit.data_path()
    assert root.is_dir() and root.name == "data"
    assert (root / "README.md").is_file()
    with pytest.raises(FileNotFoundError, match="holds"):
        labkit.data_path("no-such-file.csv")


def test_setup_raises_when_the_plot_style_is_missing(monkeypatch):
    import matplotlib.pyplot as plt

    def broken(style):
        raise OSError("no such style")

    monkeypatch.setattr(plt.style, "use", broken)
    with pytest.raises(RuntimeError, match="plot style"):
        labkit.notebook_setup()


# --- data_path: confined to its folders --------------------------------------------


@pytest.fixture
def folders(tmp_path, monkeypatch):
    """A data folder and a data sets folder of our own, and a file outside both."""
    data, datasets = tmp_path / "data", tmp_path / "datasets"
    (data / "runs").mkdir(parents=True)
    (data / "runs" / "step.csv").write_text("t,x\n")
    (datasets / "visp-images" / "calibration").mkdir(parents=True)
    (datasets / "visp-images" / "calibration" / "grid36-01.png").write_bytes(b"png")
    (tmp_path / "secret.txt").write_text("outside")
    monkeypatch.setenv("LABKIT_DATA", str(data))
    monkeypatch.setenv("LABKIT_DATASETS", str(datasets))
    return tmp_path


@pytest.mark.parametrize("parts", [
    ("/etc/passwd",),
    ("..", "..", "etc", "passwd"),
    ("..", "secret.txt"),
    ("runs", "..", "..", "secret.txt"),
    ("runs/step.csv",),
    (".",),
    ("runs", ""),
    ("",),
    ("runs\x00",),
], ids=repr)
def test_data_path_refuses_parts_that_are_not_one_name_inside_the_folder(folders, parts):
    with pytest.raises(ValueError, match=r"data_path part \d"):
        labkit.data_path(*parts)


@pytest.mark.parametrize("bad", [3, None, b"runs", Path("runs")], ids=repr)
def test_data_path_refuses_parts_that_are_not_strings(folders, bad):
    with pytest.raises(TypeError, match="data_path part 1 must be a file or folder name"):
        labkit.data_path(bad)


def test_data_path_refuses_a_symbolic_link_out_of_the_folder(folders):
    os.symlink(folders / "secret.txt", folders / "data" / "link-out.txt")
    os.symlink(folders, folders / "data" / "up")
    with pytest.raises(ValueError, match="outside"):
        labkit.data_path("link-out.txt")
    with pytest.raises(ValueError, match="outside"):
        labkit.data_path("up", "secret.txt")
    # a link that stays inside the folder is followed
    os.symlink(folders / "data" / "runs", folders / "data" / "latest")
    assert labkit.data_path("latest", "step.csv").read_text() == "t,x\n"


def test_data_path_looks_in_data_then_in_the_shared_data_sets(folders):
    assert labkit.data_path("runs", "step.csv") == folders / "data" / "runs" / "step.csv"
    found = labkit.data_path("visp-images", "calibration", "grid36-01.png")
    assert found == folders / "datasets" / "visp-images" / "calibration" / "grid36-01.png"
    # the same name in data/ comes first
    (folders / "data" / "visp-images").mkdir()
    assert labkit.data_path("visp-images") == folders / "data" / "visp-images"


def test_data_path_says_where_it_looked_and_which_variable_to_set(folders, monkeypatch):
    with pytest.raises(FileNotFoundError) as info:
        labkit.data_path("visp-images", "cube", "image.0000.png")
    message = str(info.value)
    assert str(folders / "data") in message and str(folders / "datasets") in message
    assert "LABKIT_DATASETS" in message
    assert "calibration" in message  # what the nearest existing folder holds
    monkeypatch.setenv("LABKIT_DATASETS", str(folders / "nowhere"))
    with pytest.raises(FileNotFoundError, match=r"nowhere \(LABKIT_DATASETS\) does not exist"):
        labkit.data_path("visp-images")


def test_data_path_without_a_data_folder(folders, monkeypatch):
    monkeypatch.setenv("LABKIT_DATA", str(folders / "nowhere"))
    with pytest.raises(FileNotFoundError, match="LABKIT_DATA"):
        labkit.data_path()
    # the shared data sets are still found
    assert labkit.data_path("visp-images").is_dir()


def test_data_path_default_folders(monkeypatch):
    # The documented defaults: data/ in the project, datasets/ in shared/ beside it; an
    # empty variable counts as unset.
    from labkit import _setup

    project = Path(labkit.__file__).resolve().parents[1]
    monkeypatch.setenv("LABKIT_DATA", "")
    monkeypatch.delenv("LABKIT_DATASETS", raising=False)
    assert labkit.data_path() == project / "data"
    assert _setup.datasets_folder() == project.parent / "shared" / "datasets"


def test_the_package_offers_the_names_a_student_uses_most_as_the_modules_do():
    import importlib

    from labkit import _LAZY

    assert {"design_plant", "simulate", "proportional", "pole_placement", "SmithPredictor", "PID",
            "closed_loop", "step_metrics", "loop_step_metrics"} <= set(labkit.__all__)
    for name, where in _LAZY.items():
        module, _, attribute = where.partition(":")
        assert getattr(labkit, name) is getattr(importlib.import_module(module), attribute), name
        assert name in dir(labkit)
