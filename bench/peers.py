"""The paper's MPC problem solved by refrig and by the tools a control engineer would otherwise use.

Usage: ``python bench/peers.py [--stride 5] [--write]`` after ``pip install -e .[bench]``.

The problem is the one the ``rmpc`` controller solves at every sample: the identified
4th-order model (``data/generated/models/identified_4th_order.json``), the paper's cost (the paper's output weight,
from refrig.published, on the integral over the 10-s horizon and on the end point), ten 1-s intervals of
piecewise-constant inputs, the input bounds of the benchmark. It is given to every tool in the
same exact discrete-time form: the model sampled with a zero-order hold, and the integral of
each interval's cost written as a quadratic form in (state, input, reference) by Van Loan's
formula (the same matrices as refrig's condensed QP), so that every tool solves the same
problem and their first moves can be compared.

The problems are the ones of a recorded closed-loop run: ``rmpc`` on the plant over
``pid2018``, every ``--stride``-th sample (its state estimate and r_MPC). Each tool solves them
in order, warm-started the way it does by default, built once:

* refrig: :class:`refrig.control.ocp.CondensedQP` with DAQP (what ``rmpc`` calls);
* do-mpc: ``do_mpc.controller.MPC`` on a discrete-time model, the reference as a time-varying
  parameter, IPOPT (``make_step``);
* python-control: ``control.optimal.OptimalControlProblem`` on the sampled system, SciPy's
  SLSQP (``compute_trajectory``, what ``solve_ocp`` calls, without re-building the problem);
* CasADi ``Opti`` with IPOPT: the same problem written by hand, states as functions of the
  inputs, parameters for the initial state and the reference.

Prints, for each, the median and 90th-percentile time of a solve, the ratio of its median to
refrig's (measured in the same run) and the largest difference of its first control move from
refrig's. python-control takes seconds per solve, so it solves only ``--slow-problems`` (10)
consecutive problems from the first change of the reference. Its first moves disagree: SLSQP works with finite-difference
gradients and stops early on this ill-conditioned problem (the condition number of the
condensed Hessian is about 4e5: the last intervals barely move the outputs); tightening its ``ftol`` to
1e-10 made it slower and still left moves 1e-2 off, so it runs with SciPy's defaults, as a
user gets it. ``--write`` stores the result in ``refrig.paths.PEERS_FILE`` (``data/results/bench/peers.json``), which the book's
"Performance" appendix reads (the peers are not run when the book is built).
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
