"""The ``gcs`` process starts numpy without transparent-huge-page advice, unless the user chose otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = (
    "import groundstation.cli.main, numpy\n"
    "from numpy._core import multiarray\n"
    "print(multiarray._get_madvise_hugepage())\n"
)


def _advice_in_fresh_process(env_value: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if env_value is not None:
        env["NUMPY_MADVISE_HUGEPAGE"] = env_value
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120, check=True
    )
    return out.stdout.strip()


def test_gcs_turns_the_advice_off_before_numpy_is_imported() -> None:
    assert _advice_in_fresh_process(None) == "False"


@pytest.mark.parametrize(("value", "expected"), [("1", "True"), ("0", "False")])
def test_a_value_the_user_set_is_kept(value: str, expected: str) -> None:
    assert _advice_in_fresh_process(value) == expected
