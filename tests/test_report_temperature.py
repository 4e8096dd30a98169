"""The report's temperature (``driver.thermal_kinetic``) is the thermal part of the motion: a driven
flow's profile, which the plain ⟨m|v − ⟨v⟩|²⟩/3 counts as heat, is taken off bin by bin, and the
estimator is unbiased (each bin's mean takes its three degrees of freedom)."""
import numpy as np
import pytest

from warpdld.driver import THERMAL_BIN_UM, thermal_kinetic

BOX = (35.0, 35.0, 10.0)  # the paper's DLD cell [µm]


def thermal_sample(n, rng):
    """Positions in BOX (some outside it, as unwrapped membrane vertices are), masses 1 and 4, and
    velocities at k_BT = 1."""
    x = rng.uniform(-0.2, 1.2, (n, 3)) * np.asarray(BOX)
    mass = np.where(rng.random(n) < 0.5, 1.0, 4.0)
    return x, mass, rng.normal(size=(n, 3)) / np.sqrt(mass)[:, None]


def test_a_flow_profile_is_not_counted_as_heat():
    rng = np.random.default_rng(7)
    x, mass, v = thermal_sample(300_000, rng)
    h = BOX[2]
    z = np.mod(x[:, 2], h)
    u_max = 0.5  # half the lighter particles' thermal speed: the profile adds ≈ 2 % to the plain estimate
    v[:, 0] += u_max * 4.0 * z * (h - z) / h**2
    plain = thermal_kinetic(v, mass)
    binned = thermal_kinetic(v, mass, x, BOX)
    err = np.sqrt(2.0 / (3.0 * len(v)))  # relative standard error of the estimate
    assert plain > 1.0 + 10 * err
    # what is left: the profile's spread inside a 1 µm bin, ≈ (4 u_max / h)² bin² / 12 × ⟨m⟩ / 3
    left = (4.0 * u_max / h) ** 2 * THERMAL_BIN_UM**2 / 12.0 * mass.mean() / 3.0
    assert binned == pytest.approx(1.0, abs=4 * err + left)


def test_the_estimator_is_unbiased_with_few_particles_per_bin():
    """~2 particles per bin: dividing by 3n instead of 3(n − bins) would read 0.5 k_BT."""
    rng = np.random.default_rng(3)
    estimates = []
    for _ in range(20):
        x, mass, v = thermal_sample(25_000, rng)
        v += rng.normal(size=(1, 3)) * 5.0  # a uniform drift is no heat either
        estimates.append(thermal_kinetic(v, mass, x, BOX, bin_um=THERMAL_BIN_UM))
    mean = np.mean(estimates)
    assert mean == pytest.approx(1.0, abs=4 * np.std(estimates) / np.sqrt(len(estimates)))


def test_grouped_replicas_report_their_temperatures_alone_bit_for_bit():
    """A batch's report bins all replicas in one pass (``group_thermal_kinetic``); each replica's value
    is its own particles' ``thermal_kinetic``, in array order, bit for bit, also for a replica whose
    particles each have a bin of their own (the one-bin fallback) and for an empty one (NaN)."""
    from warpdld.driver import group_thermal_kinetic

    rng = np.random.default_rng(11)
    x, mass, v = thermal_sample(40_000, rng)
    group = rng.integers(0, 3, len(v))
    group[:4] = 3  # replica 3: four particles in four distant bins
    x[:4] = [[1.0, 1.0, 1.0], [10.0, 10.0, 5.0], [20.0, 20.0, 2.0], [30.0, 30.0, 8.0]]
    grouped = group_thermal_kinetic(v, mass, group, 5, x, BOX)
    for g in range(4):
        mine = group == g
        assert grouped[g] == thermal_kinetic(v[mine], mass[mine], x[mine], BOX), g
    assert grouped[3] == thermal_kinetic(v[:4], mass[:4])  # the fallback: one bin
    assert np.isnan(grouped[4])
