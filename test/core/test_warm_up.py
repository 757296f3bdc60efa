"""The warm-up compiles every kernel with the types the core passes it, so a real-time node
never compiles (a 15 s stall) at its first contact or frame."""

import importlib
import pkgutil
import re
from pathlib import Path

import numpy as np
from numba.core.registry import CPUDispatcher

from planar_batting_ros.core import shapes
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.experiments.lockstep import run_lockstep


def _core_modules():
    import planar_batting_ros.core as core
    return [importlib.import_module(f"{core.__name__}.{info.name}")
            for info in pkgutil.iter_modules(core.__path__)]


def _kernels():
    return {f"{module.__name__}.{name}": value
            for module in _core_modules()
            for name, value in vars(module).items()
            if isinstance(value, CPUDispatcher) and value.__module__ == module.__name__}


def test_the_makefile_recompiles_when_any_file_with_kernels_changes():
    """numba checks only a kernel's own file for staleness, so the Makefile clears the cache
    when any of them changes: it must list every core module that defines a kernel."""
    listed = re.search(r"KERNEL_SOURCES := \$\(addprefix planar_batting_ros/core/,([^)]*)\)",
                       (Path(__file__).parents[2] / "Makefile").read_text())
    files = set(listed.group(1).replace("\\", " ").split())
    defining = {name.rsplit(".", 2)[1] + ".py" for name in _kernels()}
    assert defining <= files, sorted(defining - files)


def test_a_run_after_the_warm_up_compiles_nothing():
    compile_kernels()
    kernels = _kernels()
    assert {"planar_batting_ros.core.contact_geometry.first_contacts",
            "planar_batting_ros.core.camera._project_many"} <= set(kernels)
    before = {name: len(k.signatures) for name, k in kernels.items()}
    # The rig, the camera model and the filter, through impacts (seeded: 4 s include some).
    run = run_lockstep(WorldConfig(), EstimatorConfig(particle_count=300, random_seed=3), 4.0,
                       seed=3)
    assert len(run.frames) == 200
    assert {name: len(k.signatures) for name, k in kernels.items()} == before


def test_a_hinted_point_distance_is_the_scanned_one():
    """The search from a nearby direction (what the contact-time search does) finds the same
    distance as the scan, whatever the hint's quality."""
    catalog = shapes.ShapeCatalog()
    h, dh, step = catalog.tables
    rng = np.random.default_rng(5)
    for _ in range(2000):
        shape = int(rng.integers(0, len(catalog)))
        phi = rng.uniform(-np.pi, np.pi)
        distance = rng.uniform(0.3, 1.5)
        rx, ry = distance * np.cos(b := rng.uniform(-np.pi, np.pi)), distance * np.sin(b)
        scanned, direction = shapes.point_distance_at(h, dh, step, rx, ry, phi, shape)
        hint = direction + rng.normal(0.0, 0.3)
        hinted, _ = shapes.point_distance_from(h, dh, step, rx, ry, phi, shape, hint)
        cold, _ = shapes.point_distance_from(h, dh, step, rx, ry, phi, shape, np.nan)
        assert abs(hinted - scanned) < 1e-9 and abs(cold - scanned) < 1e-9, (shape, rx, ry, phi)
