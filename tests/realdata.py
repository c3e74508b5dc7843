"""The real sonar recordings in ../shared/data (beside the repository; a user's fresh clone has
none): tests that read them skip, saying so, where they are absent."""

from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def real(*parts: str) -> Path:
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent: the real recordings live beside the repository, in shared/data")
    return path
