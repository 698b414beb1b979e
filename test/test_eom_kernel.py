"""The equations of motion's one-call right-hand side (core.eom_kernel.accelerations_fn): qdd = A^-1 (Q - D)
of (7.17) in one compiled call, held to an independent assembly and solve (A, D by the thesis' 14 inverse
dynamics (7.21)-(7.24), numpy's LU solve), and its refusals."""
import numpy as np
import pytest

from handarm_ros.core import AssemblyError, load_motion
from handarm_ros.core.eom import THESIS, mass_matrix_and_bias
from handarm_ros.core.errors import DynamicsError
from handarm_ros.core.dynamics import Loads
from handarm_ros.core.eom_kernel import accelerations_fn


def test_one_call_right_hand_side_is_the_thesis_assembly_solved(model):
    """Over the thesis scenario, with and without tip loads: qdd of one call against the thesis' A and D
    solved by numpy, to 1e-10 of the accelerations' scale (the two A agree to 1e-12: test_direct)."""
    motion = load_motion()
    q, qd, qdd = motion.evaluate(motion.sample_times(0.04))
    rng = np.random.default_rng(3)
    for loads in (None, Loads(tip_force=rng.normal(size=(5, 3)), tip_moment=0.01 * rng.normal(size=(5, 3)))):
        rhs = accelerations_fn(model, loads)
        worst = 0.0
        for i in range(q.shape[0]):
            Q = rng.normal(size=13)
            A, D = mass_matrix_and_bias(model, q[i], qd[i], loads, method=THESIS)
            ref = np.linalg.solve(A, Q - D)
            got = rhs(q[i], qd[i], Q)
            worst = max(worst, float(np.abs(got - ref).max() / np.abs(ref).max()))
        assert worst <= 1e-10, worst


def test_one_call_right_hand_side_refusals(model):
    """A pose whose loop cannot close names the loop; a non-finite state names the argument; a mass matrix
    that is not positive definite (a non-finite effort) raises DynamicsError."""
    rhs = accelerations_fn(model)
    q = np.mean(model.admissible_ranges, axis=1)
    z = np.zeros(13)
    bad = q.copy()
    bad[9] = 0.2  # finger 2's rod far beyond its stroke
    with pytest.raises(AssemblyError, match="finger 2"):
        rhs(bad, z, z)
    qd = z.copy()
    qd[2] = np.nan
    with pytest.raises(ValueError, match="qd"):
        rhs(q, qd, z)
    Q = z.copy()
    Q[0] = np.inf
    with pytest.raises(DynamicsError):
        rhs(q, z, Q)
    with pytest.raises(ValueError, match="gravity"):
        accelerations_fn(model, Loads(gravity=np.array([0.0, np.nan, -9.81])))
