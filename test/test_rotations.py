"""(4.4)-(4.9) and (5.1) of the thesis, checked against independent forms."""
import numpy as np

from scipy.spatial.transform import Rotation

from handarm_ros.core.rotations import omega_from_rates, txyz


def test_composed_rotation_is_the_matrix_of_4_9():
    # (4.9) written out element by element; element (3, 2) is
    # s(phi) c(psi) + c(phi) s(theta) s(psi) (the abstract drops the c(phi)).
    rng = np.random.default_rng(1)
    for phi, th, ps in rng.uniform(-3, 3, (50, 3)):
        cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
        expected = np.array([
            [ct * cp, -ct * sp, st],
            [cf * sp + sf * st * cp, cf * cp - sf * st * sp, -sf * ct],
            [sf * sp - cf * st * cp, sf * cp + cf * st * sp, cf * ct],
        ])
        np.testing.assert_allclose(txyz(phi, th, ps), expected, atol=1e-15)  # rounding of a few products
        # and the intrinsic x-y-z sequence of an independent implementation (scipy's quaternions)
        np.testing.assert_allclose(txyz(phi, th, ps), Rotation.from_euler("XYZ", [phi, th, ps]).as_matrix(),
                                   atol=1e-15)


def test_omega_from_rates_is_poisson_of_the_rotation():
    # (5.1) against R^T dR/dt = [omega]x, by central differences of (4.9)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(50):
        a, ad = rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 3)
        rd = (txyz(*(a + h * ad)) - txyz(*(a - h * ad))) / (2 * h)
        w = txyz(*a).T @ rd
        omega_fd = np.array([w[2, 1], w[0, 2], w[1, 0]])
        omega = omega_from_rates(a[1], a[2], *ad)
        assert np.abs(omega - omega_fd).max() < 1e-8 * max(1.0, np.abs(omega).max())  # O(h^2) + rounding / h

