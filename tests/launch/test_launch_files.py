"""The launch_testing tests of the launch files, run with `launch_test` wherever it is on PATH (in
the image, or with launch built from source); elsewhere they skip and say why."""
import os
import shutil
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
LAUNCH_TEST_S = 300.0


@pytest.mark.parametrize("name, profile", [("eha_fdi_launchtest.py", "steps"), ("eha_fdi_launchtest.py", "active")])
def test_launch_testing(commands, name, profile):
    launch_test = shutil.which("launch_test")
    if launch_test is None:
        pytest.skip("launch_test (launch_testing) is not on PATH: launch is not on PyPI; this runs in the image "
                    "(scripts/docker_test.sh) and wherever launch is installed or built from source")
    run = commands.start([launch_test, str(HERE / name)], env={**os.environ, "EHAFDI_LAUNCH_PROFILE": profile})
    assert run.wait(LAUNCH_TEST_S) == 0, run.tail(6000)
    assert not run.left_running(), run.tail()
