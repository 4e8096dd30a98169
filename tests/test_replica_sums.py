"""The per-replica fluid sums of the drive and the walls (``kernels/walls.py``: accumulate_replica_velocity,
accumulate_fluid_pressure), summed per block of SUM_CHUNK particles, equal one fixed-point term per fluid
particle summed exactly: for replicas in blocks of slots (the cell order) whose bounds fall inside chunks,
for replicas in any order, with a frozen replica (left out), and nothing on a step that is not due.
Warp's default device: on a GPU machine the blocks of SUM_BLOCK threads, on the CPU one thread each."""
import numpy as np
import pytest
import warp as wp

from warpdld.kernels import walls as kw
from warpdld.kernels.particle_types import FLUID_INNER, FLUID_OUTER, MEMBRANE, WALL

wp.config.log_level = wp.LOG_WARNING
QUANTUM = 3.0e-6  # not a power of two: v / quantum rounds in float32, as on the device


def fixed_point(values: np.ndarray) -> np.ndarray:
    """kernels.walls.fixed_point in numpy: float32 division, then round half away from zero."""
    x = (values.astype(np.float32) / np.float32(QUANTUM)).astype(np.float64)
    return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)


def particles(layout: str, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = 5 * int(kw.SUM_CHUNK) + 123
    types = rng.choice([FLUID_OUTER, FLUID_INNER, WALL, MEMBRANE], n, p=[0.6, 0.1, 0.2, 0.1]).astype(np.int32)
    if layout == "blocks":  # replica 1 lies inside one chunk, replica 2's bounds inside two others
        bounds = [0, 1500, 1600, 4100, n]
        replica = np.repeat(np.arange(4), np.diff(bounds)).astype(np.int32)
    else:
        replica = rng.integers(0, 4, n).astype(np.int32)
    v = rng.normal(0.0, 3.0, (n, 3)).astype(np.float32)
    return types, replica, v


def expected(types, replica, active, columns):
    fluid = (types == FLUID_OUTER) | (types == FLUID_INNER)
    out = np.zeros((len(active), len(columns) + 1), np.int64)
    for r in range(len(active)):
        mine = fluid & (replica == r)
        if active[r]:
            out[r, :-1] = [fixed_point(c[mine]).sum() for c in columns]
            out[r, -1] = mine.sum()
    return out


def launch(kernel, values, types, replica, active, step: int, interval: int, columns: int):
    n = len(types)
    sums = wp.zeros((len(active), columns), dtype=wp.int64)
    wp.launch_tiled(kernel, dim=[kw.sum_blocks(n)],
                    inputs=[values, wp.array(types, dtype=wp.int32), wp.array(replica, dtype=wp.int32),
                            wp.array(np.asarray(active, np.int32), dtype=wp.int32), QUANTUM,
                            wp.array([step], dtype=wp.int32), interval],
                    outputs=[sums], block_dim=kw.SUM_BLOCK)
    return sums.numpy()


@pytest.mark.parametrize("layout", ["blocks", "random"])
@pytest.mark.parametrize("active", [[1, 1, 1, 1], [1, 0, 1, 1]])
def test_block_sums_equal_the_exact_per_particle_sums(layout, active):
    types, replica, v = particles(layout)
    got = launch(kw.accumulate_replica_velocity, wp.array(v, dtype=wp.vec3), types, replica, active, 6, 3, 4)
    assert np.array_equal(got, expected(types, replica, active, [v[:, 0], v[:, 1], v[:, 2]]))
    terms = np.stack([v[:, 0], v[:, 1]], axis=1)
    got = launch(kw.accumulate_fluid_pressure, wp.array(terms, dtype=wp.vec2), types, replica, active, 6, 3, 2)
    assert np.array_equal(got, expected(types, replica, active, [terms[:, 0]]))


def test_nothing_is_summed_on_a_step_that_is_not_due():
    for layout in ("blocks", "random"):
        types, replica, v = particles(layout)
        got = launch(kw.accumulate_replica_velocity, wp.array(v, dtype=wp.vec3), types, replica, [1] * 4, 7, 3, 4)
        assert not got.any()
        got = launch(kw.accumulate_fluid_pressure, wp.array(v[:, :2].copy(), dtype=wp.vec2), types, replica,
                     [1] * 4, 7, 3, 2)
        assert not got.any()
