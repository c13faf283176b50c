"""pytest set-up shared by the unit tests and the notebooks."""

from pathlib import Path

SANITIZE = Path(__file__).resolve().parent / "notebooks" / "sanitize.cfg"


def pytest_configure(config):
    # nbval reads its sanitize file relative to the working directory; anchor it at the
    # project so `pytest` works from any folder (e.g. inside notebooks/)
    if hasattr(config.option, "nbval_sanitize_with"):
        config.option.nbval_sanitize_with = str(SANITIZE)
