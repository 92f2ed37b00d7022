import os

os.environ.setdefault("MPLBACKEND", "Agg")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # pyproject runs two test processes on the 2 cores: each keeps to one core (no forked fit
    # workers, one BLAS thread) instead of four processes fighting over two. Measured on the
    # 2-core machine: 900 s in one process, 634 s on two, 578 s on two kept to one core each.
    # Commands run as their own process (helpers.run_process) get the user's environment back.
    for name in ("TPMS_CAD_WORKERS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):  # helpers.ONE_CORE_SETTINGS
        os.environ.setdefault(name, "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def step_file(tmp_path_factory):
    """step_file(name, porosity, cells=1, **options) -> (spec, result, path): the build of
    helpers.built written to STEP once per session. Copy the file before changing it."""
    from helpers import built

    from tpms_cad import export_step

    cache = {}

    def make(name, porosity, cells=1, **options):
        key = (name, porosity, cells, tuple(sorted(options.items())))
        spec, result = built(name, porosity, cells, **options)
        if key not in cache:
            path = tmp_path_factory.mktemp("bodies") / f"{name}_{porosity}.step"
            export_step(result.shape, path, spec.describe())
            cache[key] = path
        return spec, result, cache[key]

    return make
