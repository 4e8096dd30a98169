"""The cell's start shape (``cells.relaxed_shape``) is relaxed once per mesh, parameters and membrane
code: a second build, in a fresh process, reads it from the result cache; other inputs relax again;
a shape that did not relax is refused from the cache as when computed. FIRE is replaced by a
stand-in that counts its calls (the real relaxation, 14 s, is exercised by every cell test)."""
import numpy as np
import pytest

from warpdld import cells, disk_cache
from warpdld.cells import RBCMesh, load_cell_mesh, relaxed_shape
from warpdld.errors import InputError
from warpdld.membrane import MembraneParameters, Relaxation
from warpdld.units import UnitSystem


@pytest.fixture
def fake_fire(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPDLD_CACHE", str(tmp_path))
    calls = []

    def relax(model, x, external, max_steps, tolerance):
        calls.append(x.copy())
        return Relaxation(x * 0.99 + 1e-3 * len(calls), 10, 0.5 * tolerance if len(x) > 3 else 2.0 * tolerance)

    monkeypatch.setattr(cells, "relax_fire", relax)
    return calls


def _inputs():
    mesh = load_cell_mesh("builtin:rbc_1000")
    units = UnitSystem.from_viscosity(310.0, 1.2e-3, 40.0)
    return mesh, MembraneParameters(), units


def test_second_build_reads_the_cached_shape(fake_fire):
    mesh, physical, units = _inputs()
    first = relaxed_shape(mesh.vertices, mesh, physical, units, 135.0, 94.0)
    disk_cache._MEMORY.clear()  # as a new process (a sweep point, a batch replica)
    again = relaxed_shape(mesh.vertices, mesh, physical, units, 135.0, 94.0)
    assert len(fake_fire) == 1 and np.array_equal(first, again)
    # the Ca rule changes µ alone, with Γ fixed: the ratios, hence the shape, stay
    stiffer = physical.with_shear_modulus(2.0 * physical.shear_modulus)
    assert np.array_equal(relaxed_shape(mesh.vertices, mesh, stiffer, units, 135.0, 94.0), first)
    relaxed_shape(mesh.vertices, mesh, physical, units, 140.0, 94.0)  # another area: relaxed anew
    relaxed_shape(mesh.vertices * 1.01, mesh, physical, units, 135.0, 94.0)  # another start
    assert len(fake_fire) == 3


def test_a_shape_that_did_not_relax_is_refused_also_from_the_cache(fake_fire):
    mesh, physical, units = _inputs()
    tiny = RBCMesh(vertices=mesh.vertices[:3], stress_free=mesh.stress_free[:3], triangles=np.array([[0, 1, 2]]))
    for _ in range(2):
        disk_cache._MEMORY.clear()
        with pytest.raises(InputError, match="cells.mesh"):
            relaxed_shape(tiny.vertices, tiny, physical, units, 135.0, 94.0)
    assert len(fake_fire) == 1
