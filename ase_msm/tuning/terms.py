"""The pre-strain of the tunings and the terms of their objective (Kot 2021, Sections 5.2-5.3).

``Prestrain`` holds the nodes at the network's positions and shortens every rest length to
L0 = L / (1 + eps), so the kernel's node forces and tensions are linear in the stiffness,
f = A k and S = T k; ``Prestrain.response(k_p)`` gives (f_n3, S_p) for any k (of any
sign: search directions go through it too) and ``Prestrain.adjoint(y_n3, z_p)`` gives
A^T y + T^T z with one more kernel call.

The term protocol
-----------------
The descent engine (``descent._Descent``) minimises Phi = 0.5 sum_terms |r_term|^2 over k.
A term is any object with these three methods; its weight is folded into its residual
(a factor sqrt(weight)):

``residual(f_n3, S_p) -> r``
    The term's residual array (any shape) at the pre-strain's forces f_n3 (n, 3) and
    tensions S_p (p,) for some k.  It must be affine in (f_n3, S_p):
    r = linear(f_n3, S_p) - r0 with r0 independent of k.
``linear(f_n3, S_p) -> r``
    The linear part of ``residual`` (``residual`` without its constant r0).  The engine
    calls it on the response to a search direction dk and steps exactly:
    r(k + alpha dk) = r(k) + alpha linear(A dk, T dk), with no further kernel call.
``gradient(r) -> (y_n3, z_p)``
    The transposes of the residual's derivatives over f and S applied to r, so that
    grad_k 0.5 |r|^2 = A^T y + T^T z (``Prestrain.adjoint``); either part may be the
    scalar 0.0 when the residual does not depend on f or on S.

The engine keeps one residual per term, in the order of its ``terms`` list, in
``_State.residual``; nothing else of a term is read by it.  The methods (``methods``)
use two optional extras: ``score(state)``, a stopping score and the descent's
``monitor`` (``ForceBalance``: S_kL, cached on ``state.score``), and ``error(r)``, a
figure for the log and the report (``ProbeStress``: the RMS of Eq. 21).  The Eq. 23
stepper (``descent._PaperStep``) also reads ``ProbeStress``'s ``bonds``, ``volume``,
``Q_p6`` and ``error_tensor``.  So a new term whose residual is affine in the
pre-strain's (f, S) is one new class passed in ``terms``; a term that is not (e.g. the
relaxed elastic response, which needs a relaxation per k) breaks the exact line search
and needs the engine to re-evaluate states instead.
"""
import numba
import numpy as np

from ..analysis.measures import balance_score
from ..kernel.forces import SpringArrays, compiled_kernel, spring_virials

EPS = 0.01           # the pre-strain (L - L0) / L0 of Section 5.2
VOIGT_WEIGHT = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])  # A : B = sum_c w_c A_c B_c on Voigt rows
IDENTITY_6 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def _vdot(x, y):
    """x . y without BLAS: OpenBLAS's threads spin and stall by orders of magnitude when
    the cores are shared (np.dot of 54k doubles: 4 us idle, ~5 ms on a loaded 2-core box)."""
    return float(np.einsum("i,i->", np.ravel(x), np.ravel(y)))


def target_stress(material, eps=EPS):
    """Stress of the tuning's pre-strain: 3 K eps / (1 + eps) on the diagonal.

    The nodes stay put and the rest lengths shrink to L / (1 + eps): tensions k eps L0,
    lever arms L, volume unchanged.  (Scaling a network by 1 + eps at fixed rest lengths
    gives 1 / (1 + eps) of this, ``measures.uniform_expansion_theory``.)
    """
    return 3.0 * material.K * eps / (1.0 + eps)


class Prestrain:
    """The network at its positions with rest lengths L / (1 + eps): forces linear in k.

    ``response(k_p)``: the kernel's node forces and tensions for stiffnesses k_p (any
    sign: search directions go through it too); ``adjoint(y_n3, z_p)``: the gradient
    over k of <y, f(k)> + <z, S(k)>.
    """

    def __init__(self, network, springs, D, eps):
        self.positions, self.cell = network.positions, network.cell
        d_p3 = springs.vectors(self.positions, self.cell)
        self.L_p = np.linalg.norm(d_p3, axis=1)
        self.arrays = SpringArrays(springs, D).replace(rest_length=self.L_p / (1.0 + eps))
        self.u_p3 = d_p3 / self.L_p[:, None]
        self.dL_p = self.L_p - self.arrays.L0_p

    def response(self, k_p):
        f_n3, S_p, *_ = compiled_kernel(self.positions, self.arrays.replace(stiffness=k_p), cell=self.cell)
        return f_n3, S_p

    def adjoint(self, y_n3, z_p=0.0):
        """A^T y + T^T z.

        <y, f> = sum_p S_p (y_b - y_a).u_p, so both reduce to T^T q.  T = M diag(-dL)
        with M = (1-|D|) I + R the kernel's redistribution, and R^T = L0^2 R L0^-2
        (pass 2 of Section 3 divides by L0 what pass 1 multiplied by it), so
        T^T q = -dL L0^2 M(q / L0^2): one more kernel call, no second force code.
        """
        L0_p = self.arrays.L0_p
        q_p = z_p + _project(np.ascontiguousarray(y_n3), self.arrays.a_p, self.arrays.b_p, self.u_p3)
        if self.arrays.D == 0.0:
            return -self.dL_p * q_p
        _, MF_p = self.response(-q_p / (L0_p**2 * self.dL_p))
        return -self.dL_p * L0_p**2 * MF_p


@numba.njit(cache=True)
def _project(y_n3, a_p, b_p, u_p3):
    """(y_b - y_a) . u_p per spring: the transpose of spreading tensions onto nodes."""
    q_p = np.empty(a_p.size)
    for p in range(a_p.size):
        a, b = a_p[p], b_p[p]
        q_p[p] = ((y_n3[b, 0] - y_n3[a, 0]) * u_p3[p, 0] + (y_n3[b, 1] - y_n3[a, 1]) * u_p3[p, 1]
                  + (y_n3[b, 2] - y_n3[a, 2]) * u_p3[p, 2])
    return q_p


class ForceBalance:
    """Residual sqrt(weight) f_n / w_n on inner nodes, w_n = sum_b |S_b| at the start."""

    def __init__(self, prestrain, inner_n, S0_p, weight=1.0):
        self.prestrain, self.inner = prestrain, inner_n
        scale_n = self.scale(S0_p)
        use = inner_n & (scale_n > 0)
        self.count = int(np.count_nonzero(use))
        self.w_n = np.sqrt(weight) * np.divide(1.0, scale_n, out=np.zeros_like(scale_n), where=use)

    def scale(self, S_p):
        a, arrays = np.abs(S_p), self.prestrain.arrays
        return np.bincount(arrays.a_p, a, arrays.n_nodes) + np.bincount(arrays.b_p, a, arrays.n_nodes)

    def linear(self, f_n3, S_p):
        return f_n3 * self.w_n[:, None]

    residual = linear

    def gradient(self, r):
        """(y, z) with grad_k 0.5 |r|^2 = A^T y + T^T z."""
        return r * self.w_n[:, None], 0.0

    def score(self, state):
        """The force-balance score of a state, computed once per state."""
        if state.score is None:
            state.score = balance_score(state.f_n3, self.scale(state.S_p), self.inner)
        return state.score


class ProbeStress:
    """Residual sqrt(weight) (sigma_m / sigma0 - I), Frobenius-weighted, at Hardy probes (Eq. 21).

    sigma_m = (1/V) sum_p B_mp S_p Q_p with Q_p = -L_p u_p (x) u_p (Eqs 16, 22).
    """

    def __init__(self, prestrain, bonds, volume, sigma0, weight=1.0):
        self.bonds = bonds
        self.volume, self.sigma0, self.weight = volume, sigma0, weight
        self.Q_p6 = spring_virials(prestrain.positions, prestrain.arrays, np.ones_like(prestrain.L_p),
                                   prestrain.L_p, prestrain.cell)
        self.root_6 = np.sqrt(weight * VOIGT_WEIGHT)

    def linear(self, f_n3, S_p):
        B = self.bonds
        sum_m6 = _bonded_sum(B.indptr, B.indices, B.data, np.ascontiguousarray(S_p), self.Q_p6)
        return sum_m6 * (self.root_6 / (self.volume * self.sigma0))

    def residual(self, f_n3, S_p):
        return self.linear(f_n3, S_p) - self.root_6 * IDENTITY_6

    def gradient(self, r):
        B = self.bonds
        weighted_m6 = np.ascontiguousarray(r * (self.root_6 / (self.volume * self.sigma0)))
        return 0.0, _bonded_adjoint(B.indptr, B.indices, B.data, weighted_m6, self.Q_p6)

    def error(self, r):
        """RMS over the probes of |sigma_err|_F / sigma0, from a residual (weight 1 / M)."""
        return float(np.sqrt(_vdot(r, r) / (self.weight * len(r))))

    def error_tensor(self, r):
        """sigma_m - sigma0 I (M, 6) from a residual."""
        return r / self.root_6 * self.sigma0


@numba.njit(cache=True)
def _bonded_sum(indptr, indices, data, S_p, Q_p6):
    """sum_p B_mp S_p Q_p per probe: B @ (S Q) in one pass over the csr bond matrix."""
    out_m6 = np.zeros((indptr.size - 1, 6))
    for m in range(indptr.size - 1):
        s0 = s1 = s2 = s3 = s4 = s5 = 0.0
        for j in range(indptr[m], indptr[m + 1]):
            p = indices[j]
            w = data[j] * S_p[p]
            s0 += w * Q_p6[p, 0]
            s1 += w * Q_p6[p, 1]
            s2 += w * Q_p6[p, 2]
            s3 += w * Q_p6[p, 3]
            s4 += w * Q_p6[p, 4]
            s5 += w * Q_p6[p, 5]
        out_m6[m, 0], out_m6[m, 1], out_m6[m, 2] = s0, s1, s2
        out_m6[m, 3], out_m6[m, 4], out_m6[m, 5] = s3, s4, s5
    return out_m6


@numba.njit(cache=True)
def _bonded_adjoint(indptr, indices, data, r_m6, Q_p6):
    """sum_m B_mp Q_p . r_m per spring: the transpose of ``_bonded_sum``."""
    out_p = np.zeros(Q_p6.shape[0])
    for m in range(indptr.size - 1):
        r0, r1, r2, r3, r4, r5 = r_m6[m, 0], r_m6[m, 1], r_m6[m, 2], r_m6[m, 3], r_m6[m, 4], r_m6[m, 5]
        for j in range(indptr[m], indptr[m + 1]):
            p = indices[j]
            out_p[p] += data[j] * (Q_p6[p, 0] * r0 + Q_p6[p, 1] * r1 + Q_p6[p, 2] * r2
                                   + Q_p6[p, 3] * r3 + Q_p6[p, 4] * r4 + Q_p6[p, 5] * r5)
    return out_p
