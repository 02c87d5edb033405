"""Is exact force balance reachable within a box of k?  (docs/tuning.md, "D != 0")

Under the tuning's pre-strain the inner nodes' weighted forces are linear in k, r = W A k
(W = 1 / w_n at kL const).  Exact balance within lo <= k / k_start <= hi is the linear
feasibility problem A s = 0; this solves min |W A diag(k_start) s|_1 over the box, with
sum s fixed (the scale), exactly with HiGHS (``scipy.optimize.linprog``), and prints the
optimum, S_kL there and what kL-tune reaches with the same box.  A is built explicitly
(sparse) from the kernel's two passes and checked against ``Prestrain.response``.

    PYTHONPATH=. python benchmarks/tuning_feasibility.py [--box 5] [--nu 0.25 0.4 0.45] [--boxes 0.5,1.5 default]
"""

import numpy as np
import scipy.sparse as sp
from common import argument_parser
from scipy.optimize import linprog

from ase_msm import Material, random_network, tuning
from ase_msm.analysis.measures import balance_score
from ase_msm.tuning import descent


def force_matrix(prestrain):
    """f = A k as a sparse (3N, P) matrix: S = T k (direct and redistributed), f = E S."""
    arrays = prestrain.arrays
    P, N, D = arrays.a_p.size, arrays.n_nodes, arrays.D
    rows, ends = np.r_[np.arange(P), np.arange(P)], np.r_[arrays.a_p, arrays.b_p]
    incidence = sp.csr_matrix((np.ones(2 * P), (ends, rows)), shape=(N, P))
    T = sp.diags(-(1 - abs(D)) * prestrain.dL_p)
    if D != 0:
        T = T + (sp.diags(1 / arrays.L0_p) @ incidence.T @ sp.diags(np.asarray(arrays.inv_degree_n)) @ incidence
                 @ sp.diags(-0.5 * D * prestrain.dL_p * arrays.L0_p))
    E = [sp.csr_matrix((np.r_[-prestrain.u_p3[:, c], prestrain.u_p3[:, c]], (ends, rows)), shape=(N, P))
         for c in range(3)]
    return [e @ T for e in E]


def feasibility(network, material, lo, hi):
    start, _ = tuning.kl_const(network, material)
    k0 = np.array(start.stiffness_p)
    prestrain = tuning.Prestrain(network, start, material.D, tuning.EPS)
    f_n3, S_p = prestrain.response(k0)
    A_c = force_matrix(prestrain)
    assert np.allclose(np.stack([a @ k0 for a in A_c], 1), f_n3, atol=1e-12 * np.abs(f_n3).max())
    balance = tuning.ForceBalance(prestrain, network.inner, S_p)
    use = balance.w_n > 0
    A = sp.vstack([(sp.diags(balance.w_n) @ a)[use] for a in A_c]).tocsr() @ sp.diags(k0)
    m, P = A.shape
    A_eq = sp.vstack([sp.hstack([A, -sp.identity(m), sp.identity(m)]),
                      sp.hstack([sp.csr_matrix(np.ones((1, P))), sp.csr_matrix((1, 2 * m))])]).tocsr()
    res = linprog(np.r_[np.zeros(P), np.ones(2 * m)], A_eq=A_eq, b_eq=np.r_[np.zeros(m), P],
                  bounds=[(lo, hi)] * P + [(0, None)] * (2 * m), method="highs")
    f_n3, S_p = prestrain.response(k0 * res.x[:P])
    return res.fun, balance_score(f_n3, balance.scale(S_p), network.inner), start


def main(argv=None):
    parser = argument_parser(__doc__)
    parser.add_argument("--box", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--nu", type=float, nargs="+", default=[0.25, 0.4, 0.45])
    parser.add_argument("--boxes", nargs="+", default=["0.5,1.5", "0.1,1.9", "0.5,10", "default"],
                        help="lo,hi of k / k_start, or 'default' (tuning.clamp_box)")
    args = parser.parse_args(argv)
    network = random_network(box=(args.box,) * 3, seed=args.seed)
    print(f"{args.box}^3 cube, seed {args.seed}: {network.inner.sum()} inner nodes, {len(network.springs)} springs")
    print(f"{'nu':>6} {'box':>10} {'min L1':>9} {'S_kL LP':>9} {'S_kL kL-tune':>12} {'stop':>6}")
    for nu in args.nu:
        material = Material(K=100.0, nu=nu)
        for box in args.boxes:
            if box == "default":  # tuning.clamp_box
                lo, hi = descent.clamp_box(1.0, tuning.CLAMP, material.D)
                box = f"{lo:.3g},{hi:.3g}"
            lo, hi = (float(v) for v in box.split(","))
            l1, score, start = feasibility(network, material, lo, hi)
            original = descent.clamp_box
            descent.clamp_box = lambda k, clamp, D: (lo * k, hi * k)  # the same box for the descent
            try:
                _, report = tuning.kl_tune(network, start, material, max_iter=300)
            finally:
                descent.clamp_box = original
            print(f"{nu:6.2f} {box:>10} {l1:9.3g} {score:9.2g} {report.s_kl[-1]:12.2g} {report.stop_reason:>6}")


if __name__ == "__main__":
    main()
