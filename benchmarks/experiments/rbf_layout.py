"""Experiment: the RBF hidden layer, neuron by neuron against joint by joint.

``row_per_neuron`` is the former kernel (centres (m, n), one neuron's sum at a
time); ``ftcarm.components.controllers.smc.rbf_hidden`` takes the centres one column per neuron,
(n, m), and sums joint by joint over all neurons at once. Both give the same
numbers bit for bit (checked here); the script prints ns per call at m = 100,
n = 4, on changing inputs, one thread.

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/rbf_layout.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from ftcarm.components.controllers.smc import rbf_hidden


@njit
def row_per_neuron(q, qd, mu1, mu2, width, H):
    m, n = mu1.shape
    inv_b2 = 1.0 / (width * width)
    for j in range(m):
        acc = 0.0
        for i in range(n):
            d1 = q[i] - mu1[j, i]
            d2 = qd[i] - mu2[j, i]
            acc += d1 * d1 + d2 * d2
        H[j] = np.exp(-acc * inv_b2)


@njit
def _loop_old(q, qd, mu1, mu2, H, n):
    for _ in range(n):
        row_per_neuron(q, qd, mu1, mu2, 10.0, H)
        q[0] += 1e-9 * H[3]


@njit
def _loop_new(q, qd, mu1T, mu2T, H, n):
    for _ in range(n):
        rbf_hidden(q, qd, mu1T, mu2T, 10.0, H)
        q[0] += 1e-9 * H[3]


def best_ns(fn, *args, n=100_000, repeat=5) -> float:
    fn(*args, 10)
    best = 1e9
    for _ in range(repeat):
        t = time.process_time()
        fn(*args, n)
        best = min(best, time.process_time() - t)
    return best / n * 1e9


def main() -> None:
    rng = np.random.default_rng(0)
    mu1, mu2 = rng.uniform(size=(100, 4)), rng.uniform(size=(100, 4))
    mu1T, mu2T = np.ascontiguousarray(mu1.T), np.ascontiguousarray(mu2.T)
    q, qd = rng.uniform(size=4), rng.uniform(size=4)
    H_old, H_new = np.empty(100), np.empty(100)
    row_per_neuron(q, qd, mu1, mu2, 10.0, H_old)
    rbf_hidden(q, qd, mu1T, mu2T, 10.0, H_new)
    assert np.array_equal(H_old, H_new), "the two layouts must give the same numbers"
    old = best_ns(_loop_old, q.copy(), qd, mu1, mu2, H_old)
    new = best_ns(_loop_new, q.copy(), qd, mu1T, mu2T, H_new)
    print(f"hidden layer, m = 100: neuron by neuron {old:.0f} ns, joint by joint {new:.0f} ns "
          f"({old / new:.2f}x); same numbers bit for bit")  # fmt: skip


if __name__ == "__main__":
    main()
