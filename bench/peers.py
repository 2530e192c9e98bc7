"""The paper's MPC problem solved by refrig and by the tools a control engineer would otherwise use.

Usage: ``python bench/peers.py [--stride 5] [--write]`` after ``pip install -e .[bench]``.

The problem is the one the ``rmpc`` controller solves at every sample: the identified
4th-order model (``data/generated/models/identified_4th_order.json``), the paper's cost (the
paper's output weight, from refrig.published, on the integral over the 10-s horizon and on the
end point), ten 1-s intervals of piecewise-constant inputs, the input bounds of the benchmark.
The problems are the ones of a recorded closed-loop run: ``rmpc`` on the plant over
``pid2018``, every ``--stride``-th sample (its state estimate and r_MPC). Each tool is built
once and solves them in order. Three groups, kept apart (``GROUPS`` of ``peer_adapters.py``):

* **qp, like for like**: the recorded condensed QPs exactly as refrig states them (dense
  Hessian, box bounds), solved by refrig's DAQP and by ProxQP, PIQP, OSQP, HiGHS, quadprog and
  DAQP again through ``qpsolvers``, and by qpOASES through ``casadi.conic``
  (``peer_qp.py``). The same QP, so the times compare solvers (with their wrappers' costs);
* **structured, like for like**: the same MPC problem with the states as variables (sparse,
  multiple-shooting form), solved by HPIPM through ``casadi.conic``: the same optimum from a
  different formulation;
* **nlp**: do-mpc, CasADi ``Opti`` (both IPOPT) and python-control (SciPy's SLSQP) on the same
  problem in the same exact discrete-time form (the model sampled with a zero-order hold, each
  interval's cost integral by Van Loan's formula). They solve it as a nonlinear program: their
  times are those of general-purpose NLP tools, not of QP solvers.

Prints, for each, the median and 90th-percentile time of a solve, its ratio to DAQP's
(measured in the same run), the largest difference of its first control move from DAQP's and
its failures. python-control takes seconds per solve, so it solves only ``--slow-problems``
(10) consecutive problems from the first change of the reference; its first moves disagree
(SLSQP with finite-difference gradients and its default tolerance stops early on this
ill-conditioned problem). ``--write`` stores the result in ``refrig.paths.PEERS_FILE``
(``data/results/bench/peers.json``), which the book's "Performance" appendix reads (the peers
are not run when the book is built).
"""

from __future__ import annotations

import argparse
import json
import sys

from peer_adapters import compare

from refrig.files import write_text_atomic
from refrig.paths import PEERS_FILE
from refrig.report.performance import machine_load


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stride", type=int, default=5,
                        help="use every stride-th problem of the recorded run (default 5)")
    parser.add_argument("--slow-problems", type=int, default=10,
                        help="python-control (seconds per solve) takes only N consecutive "
                             "problems from the first reference change (default 10)")
    parser.add_argument("--write", action="store_true", help=f"store the result in {PEERS_FILE}")
    args = parser.parse_args(argv)
    if args.stride < 1 or args.slow_problems < 1:
        parser.error("--stride and --slow-problems must be at least 1")
    load_before = machine_load()
    print(load_before)
    out = compare(args.stride, args.slow_problems)
    load_after = machine_load()
    print(load_after)
    out = {"command": f"python bench/peers.py --stride {args.stride} --slow-problems "
                      f"{args.slow_problems} --write",
           "load_before": load_before, "load_after": load_after, **out}
    if args.write:
        PEERS_FILE.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(json.dumps(out, indent=1) + "\n", PEERS_FILE)
        print(f"written: {PEERS_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
