"""notebook_setup() and data_path(): the notebook conventions of DESIGN.md."""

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


@pytest.mark.parametrize("bad", [-1, 1.5, "1", None, True])
def test_setup_rejects_bad_seed(bad):
    with pytest.raises(ValueError, match="seed"):
        labkit.notebook_setup(seed=bad)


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
