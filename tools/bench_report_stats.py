"""Host time of a batch report's temperatures: 16 replicas × 90 000 particles (synthetic positions in the
paper's 35 × 35 × 10 µm cell, masses 1–2, k_BT = 1), grouped in one pass (``driver.group_thermal_kinetic``)
against a mask and a ``thermal_kinetic`` call per replica; both must agree bit for bit.

    python3 tools/bench_report_stats.py
"""
import numpy as np, time
from warpdld.driver import group_thermal_kinetic, thermal_kinetic
R,n=16,90000
rng=np.random.default_rng(0)
N=R*n
x=rng.uniform(0,35,(N,3)); x[:,2]*=10/35
v=rng.normal(size=(N,3)); m=rng.uniform(1,2,N); rep=rng.permutation(np.repeat(np.arange(R),n))
for k in range(3):
    t=time.perf_counter(); g=group_thermal_kinetic(v,m,rep,R,x,[35,35,10]); t1=time.perf_counter()-t
    t=time.perf_counter(); a=[thermal_kinetic(v[rep==r],m[rep==r],x[rep==r],[35,35,10]) for r in range(R)]; t2=time.perf_counter()-t
    print(f"grouped {t1:.3f} s, per replica (masks + calls) {t2:.3f} s, equal {np.array_equal(g,np.array(a))}")
