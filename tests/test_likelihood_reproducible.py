"""The likelihood is the same number in every process: its cells are summed in a fixed order.

They were summed in the iteration order of a set of strings, which Python's hash randomisation
changes from process to process (PYTHONHASHSEED). The floating-point sums then differed in their
last bits, and a fit on a rough objective turned that into different results: the controlled
brake lag was 39.78 + 80.18 ms in one run of the proofs and 39.88 + 80.07 ms in another, on the
same data and code (session 13).
"""

import os
import subprocess
import sys

CODE = """
import numpy as np
from scooter_drake.diagnosis.likelihood import _cell_j
rng = np.random.default_rng(3)
labels = np.array(["pre-onset", "braking onset", "braking", "lock", "stop", "standstill",
                   "acceleration", "cruise"] * 50, dtype=object)
z = rng.normal(size=len(labels)) * rng.uniform(1, 1e3, size=len(labels))
print(repr(_cell_j(z, labels)), repr(_cell_j(z, labels, 4.0)))
"""


def test_the_cells_sum_to_the_same_bits_under_any_hash_seed():
    values = set()
    for seed in range(4):
        env = dict(os.environ, PYTHONHASHSEED=str(seed))
        out = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
        values.add(out.stdout.strip())
    assert len(values) == 1, values
