"""Fill numba's cache with every compiled kernel the nodes use, at build time.

    python3 -m ehafdi_monitor.tools.compile_kernels

scripts/build_workspace.sh runs it after the colcon build, natively and in the image. Without it
the first monitor on a new machine spends some 20 s compiling before its start-up line, while
the feature node's kept windows (FEATURES_QOS depth) age out; with it, that start takes seconds.
The kernels are compiled by running what the nodes run: the simulator's block, the monitor's
start-up, and one diagnosis of a simulated noisy window.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm import tqdm

PROG = "compile_kernels"


def _simulator() -> None:
    from ehafdi_sim.core import model
    model.warm_up()


def _monitor_start():
    from ..core import prognosis
    from ..core.diagnosis import Diagnoser
    diagnoser = Diagnoser.from_file()       # warms the refinement and the batch model
    prognosis.warm_up()
    return diagnoser


def _first_window(diagnoser) -> None:
    from .evaluation import diagnoses
    case = {"clogging_pct": np.array([10.0]), "gain_loss_pct": np.array([10.0]), "noise_jack_um": np.array([1.0]),
            "noise_spool_um": np.array([1.0]), "seed": np.array([0])}
    for _, _, result, _ in diagnoses(case, diagnoser):
        if isinstance(result, str):
            raise RuntimeError(f"the compile window was not diagnosed: {result}")


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv:
        print(f"{PROG}: takes no arguments, got {' '.join(argv)}", file=sys.stderr)
        return 2
    started = time.monotonic()
    with tqdm(total=3, desc="compiling kernels", unit="stage", file=sys.stderr) as bar:
        _simulator()
        bar.update()
        diagnoser = _monitor_start()
        bar.update()
        _first_window(diagnoser)
        bar.update()
    import numba
    print(f"{PROG}: simulator and monitor kernels in numba's cache ({numba.config.CACHE_DIR or 'beside their modules'}),"
          f" {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
