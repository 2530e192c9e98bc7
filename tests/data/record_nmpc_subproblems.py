"""How ``nmpc_subproblems.npz`` was made: the real-time iterations of the nmpc of commit 7243157
(exact sensitivities, the condensed problem solved by ``scipy.optimize.lsq_linear``'s BVLS),
recorded every 60th sample on pid2018, for ``nmpc`` and ``nmpc-of``, clean and under the sensor
noise at seed 1. Run with that commit's package on the path (it wraps that version's
``NonlinearMPC._rti`` and its ``lsq_linear``):
``PYTHONPATH=<checkout of 7243157> python record_nmpc_subproblems.py 60 nmpc_subproblems.npz``.

Per iteration: its inputs (estimate ``x_hat``, guess ``Xbar``, ``Ubar``, disturbances ``d``,
the reference ``r`` less the biases), the least-squares problem it solved (``A``, ``b`` without
the Levenberg-Marquardt rows, which are ``sqrt(lm) I`` and 0, the bounds ``lb``, ``ub``), BVLS's
moves ``dU`` and the first control ``u0``.
"""
import sys

import numpy as np


def main(argv):
    # imported here: the script wraps the nmpc of commit 7243157, whose module this is not, and
    # pytest's --doctest-modules imports this file without running it
    import refrig.control.nmpc as nm
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import run_closed_loop
    from refrig.benchmark.scenario import load_scenario

    STRIDE, out = int(argv[0]), argv[1]
    recs = []
    cur = {}
    orig_lsq = nm.lsq_linear
    def lsq(A, b, bounds, method):
        res = orig_lsq(A, b, bounds=bounds, method=method)
        cur.update(A=A.copy(), b=b.copy(), lb=bounds[0].copy(), ub=bounds[1].copy(), dU=res.x.copy())
        return res
    nm.lsq_linear = lsq
    orig_rti = nm.NonlinearMPC._rti
    def rti(self, d, r):
        k = len(self.history)
        cur.clear()
        inp = {"x_hat": self._x_hat.copy(), "Xbar": self._Xbar.copy(), "Ubar": self._Ubar.copy(), "d": d.copy(), "r": r.copy()}
        U, s = orig_rti(self, d, r)
        if k % STRIDE == 0:
            recs.append(dict(inp, U=U.copy(), **cur, name=self.name, k=k, case=self._case))
        return U, s
    nm.NonlinearMPC._rti = rti
    sc = load_scenario("pid2018")
    for name in ("nmpc", "nmpc-of"):
        for noise in (None, "sensor"):
            c = make_controller(name)
            c._case = f"{name}/{noise or 'clean'}"
            kw = {}
            if noise:
                from refrig.benchmark.noise import parse_noise
                kw = {"noise_std": parse_noise(noise), "seed": 1}
            run_closed_loop(c, sc, **kw)
            print(c._case, len(recs), c.n_failures, flush=True)
    N = recs[0]["Ubar"].shape[1]
    arr = {k: np.stack([r[k] for r in recs]) for k in ("k", "x_hat", "Xbar", "Ubar", "d", "r", "lb",
                                                         "ub", "dU")}
    arr.update(case=np.array([r["case"] for r in recs]), u0=np.stack([r["U"][:, 0] for r in recs]),
               A=np.stack([r["A"][:2 * N] for r in recs]), b=np.stack([r["b"][:2 * N] for r in recs]))
    np.savez_compressed(out, **arr)


if __name__ == "__main__":
    main(sys.argv[1:])
