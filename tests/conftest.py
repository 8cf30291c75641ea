import site
from pathlib import Path

import pytest

# The helpers that run real services (ports from the operating system, bounded waits, `serve`
# subprocesses) are defined once in the package, where `beatguard bench` uses them too.
from beatguard.service.harness import free_port, free_ports, loopback, wait_until  # noqa: F401  (re-exported)

DATA = Path(__file__).parent / "data"


def without(x, keys: set[str]):
    """A reply (nested dicts and lists) without the fields named `keys`, at every depth."""
    if isinstance(x, dict):
        return {k: without(v, keys) for k, v in x.items() if k not in keys}
    if isinstance(x, list):
        return [without(v, keys) for v in x]
    return x


def robot_data_share() -> Path:
    """example-robot-data's `share` folder (the test extra: URDFs, SRDFs and meshes of real
    robots); fails, saying so, when it is not installed."""
    for root in site.getsitepackages():
        share = Path(root) / "cmeel.prefix" / "share"
        if (share / "example-robot-data").is_dir():
            return share
    pytest.fail("example-robot-data (the test extra) is not installed: no cmeel.prefix/share/example-robot-data")


@pytest.fixture(scope="session")
def planar_cell():
    from beatguard import load_cell

    return load_cell(DATA / "planar_cell.toml")


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile (or load) every kernel before the first test: a fresh checkout's first command
    would otherwise print the one-time compile notice into the output a test reads."""
    from beatguard import Workspace, load_cell

    Workspace(load_cell("dual-ur5"))


def bowed_spline(cell, duration: float = 4.0, tries: int = 400, seed: int = 23):
    """Two samples `duration` s apart whose straight line is approved, with velocities (within
    the limits) that bow the cubic spline between them below the margin somewhere (dense
    samples): (t, q (2, n), qd (2, n), the curve), searched from a fixed seed; None if not found."""
    import numpy as np
    from beatguard import check_batch
    from beatguard.approval import approve_trajectory
    from beatguard.curves import hermite
    from beatguard.detector import CheckMode

    vmax = np.array([j.max_velocity for j in cell.joints])
    amax = np.array([j.max_acceleration for j in cell.joints])
    rng = np.random.default_rng(seed)
    t = np.array([0.0, duration])
    for _ in range(tries):
        qa = cell.home + rng.uniform(-0.6, 0.6, cell.n_joints)
        qb = qa + rng.uniform(-0.3, 0.3, cell.n_joints)
        if not approve_trajectory(cell, t, [qa, qb]).approved:
            continue
        v = rng.normal(size=(2, cell.n_joints)) * 0.8
        curve = hermite(t, [qa, qb], v)
        q, qd, qdd = curve.sample(np.linspace(0.0, duration, 4000))
        if (np.abs(qd) > vmax).any() or (np.abs(qdd) > amax).any():
            continue
        if check_batch(cell, q, mode=CheckMode.MINIMUM).distance.min() < cell.margin:
            return t, np.array([qa, qb]), v, curve
    return None
