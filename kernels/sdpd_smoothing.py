"""SDPD smoothing functions in 3D: W(r) [µm⁻³] and F(r) = −W'(r)/r [µm⁻⁵], support h [µm].

Both are normalised exactly in 3D, ∫W d³r = 1, and satisfy the second-moment identity
∫F(r) r² d³r = 3 that turns the SDPD pair sums into η∇²v (reference formulas §1.1):

- Lucy:         W = 105/(16π h³) (1+3q)(1−q)³,   F = 315/(4π h⁵) (1−q)²
- Wendland C2:  W = 21/(2π h³) (1+4q)(1−q)⁴,     F = 210/(π h⁵) (1−q)³

with q = r/h < 1 (both vanish for q ≥ 1). ``kind`` selects the kernel at run time (a uniform branch,
free on the GPU) so that one compiled force kernel serves both.
"""
import math

import numpy as np
import warp as wp

LUCY = wp.constant(0)
WENDLAND_C2 = wp.constant(1)
KERNEL_KINDS = {"lucy": 0, "wendland_c2": 1}


@wp.func
def lucy_w(r: float, h: float) -> float:
    q = r / h
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    return 105.0 / (16.0 * wp.pi * h * h * h) * (1.0 + 3.0 * q) * om * om * om


@wp.func
def lucy_f(r: float, h: float) -> float:
    q = r / h
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    return 315.0 / (4.0 * wp.pi * h * h * h * h * h) * om * om


@wp.func
def wendland_w(r: float, h: float) -> float:
    q = r / h
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    return 21.0 / (2.0 * wp.pi * h * h * h) * (1.0 + 4.0 * q) * om * om * om * om


@wp.func
def wendland_f(r: float, h: float) -> float:
    q = r / h
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    return 210.0 / (wp.pi * h * h * h * h * h) * om * om * om


@wp.func
def smoothing_w(kind: int, r: float, h: float) -> float:
    if kind == WENDLAND_C2:
        return wendland_w(r, h)
    return lucy_w(r, h)


@wp.func
def smoothing_f(kind: int, r: float, h: float) -> float:
    if kind == WENDLAND_C2:
        return wendland_f(r, h)
    return lucy_f(r, h)


def smoothing_w0(kind: str, h: float) -> float:
    """W(0) [µm⁻³], the self term of the number density."""
    return {"lucy": 105.0 / (16.0 * math.pi), "wendland_c2": 21.0 / (2.0 * math.pi)}[kind] / h**3


def smoothing_f_integral(kind: str, h: float) -> float:
    """∫F d³r [µm⁻²]: sets the pair-friction rate (Lucy 315/30, Wendland 840/60, over h²)."""
    return {"lucy": 10.5, "wendland_c2": 14.0}[kind] / h**2


def smoothing_f_host(kind: str, r: np.ndarray, h: float) -> np.ndarray:
    """F(r) [µm⁻⁵] on the host (numpy, r < h assumed: callers pass pairs within the cutoff)."""
    q = np.asarray(r) / h
    if kind == "lucy":
        return 315.0 / (4.0 * np.pi * h**5) * (1.0 - q) ** 2
    return 210.0 / (np.pi * h**5) * (1.0 - q) ** 3
