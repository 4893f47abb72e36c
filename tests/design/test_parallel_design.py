"""The design's independent tasks (uncertainty chunks, envelope cases) give the same numbers however they
are run: in order, in reverse order, or on a Dask cluster (mba design --workers / --scheduler)."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.design import uncertainty as un


def _entries(seed=0, n=6, m=3):
    rng = np.random.default_rng(seed)
    a0 = rng.normal(size=(n, n)) - 3.0 * np.eye(n)  # stable nominal
    b0 = rng.normal(size=(n, m))
    lo_a, hi_a = a0 - 0.3 * abs(rng.normal(size=a0.shape)), a0 + 0.3 * abs(rng.normal(size=a0.shape))
    lo_b, hi_b = b0 - 0.2, b0 + 0.2
    return un.classify(a0, b0, lo_a, hi_a, lo_b, hi_b, threshold=0.1)


def _reverse_mapper(fn, *its):
    """Runs the tasks last to first, returns the results in order (as any scheduler must)."""
    args = list(zip(*its))
    out = [fn(*a) for a in reversed(args)]
    return list(reversed(out))


def _direct(entries, values, c, outputs, inputs, omega):
    """sigma_max(G_k - G_0) model by model, frequency by frequency: the definition, no batching."""
    n = entries.a0.shape[0]

    def g(a, b, w):
        return c[outputs] @ np.linalg.solve(1j * w * np.eye(n) - a, b[:, inputs])

    out = np.empty((len(values), len(omega)))
    for k, v in enumerate(values):
        a, b = un.perturbed(entries, v[None])
        for j, w in enumerate(omega):
            out[k, j] = np.linalg.svd(g(a[0], b[0], w) - g(entries.a0, entries.b0, w), compute_uv=False)[0]
    return out


def test_chunked_envelope_equals_the_definition_in_any_task_order():
    e = _entries()
    values = un.sample(e, 23, seed=3)
    c = np.random.default_rng(1).normal(size=(4, e.a0.shape[0]))
    omega = np.logspace(-2, 1, 7)
    ref = _direct(e, values, c, [0, 2, 3], [0, 2], omega)
    for chunk, mapper in ((512, map), (5, map), (4, _reverse_mapper)):
        env = un.difference_envelope(e, values, c, [0, 2, 3], [0, 2], omega=omega, chunk=chunk, progress=False,
                                     mapper=mapper)
        np.testing.assert_allclose(env.sigma, ref, rtol=1e-10, atol=1e-13)


@pytest.mark.slow
def test_envelope_chunks_on_a_dask_cluster_equal_the_local_run():
    from sitl.jobs.campaign.engine import dask_mapper

    e = _entries(seed=5)
    values = un.sample(e, 40, seed=2)
    c = np.eye(e.a0.shape[0])
    omega = np.logspace(-2, 1, 5)
    local = un.difference_envelope(e, values, c, [0, 1], [1], omega=omega, chunk=8, progress=False)
    with dask_mapper(workers=2) as mapper:
        assert mapper is not map
        remote = un.difference_envelope(e, values, c, [0, 1], [1], omega=omega, chunk=8, progress=False,
                                        mapper=mapper)
    np.testing.assert_array_equal(remote.sigma, local.sigma)
