"""Offline simulation: error against real-time factor, plain generalized-alpha against
its Richardson extrapolation (``simulate(..., extrapolate=True)``), both inputs, N = 4,
10, 20 (issue 10).

Inputs: the rigid-beam inverse u = z_d' (0 -> 30 deg in 1 s, to t = 3 s: a 5.4 deg
residual oscillation, the hard case) and the stable-inversion u_ffw of the N = 10
inverse model (approximated BCs, to tf + 2 s). Error: max |z - z_ref| over the run
against the same plant at a 0.125 ms step (tol 1e-10). RTF: simulated s per wall s
of the integration, best of --repeat. The last line per case is the fastest setting
within 0.01 deg (the aim of issue 10: RTF >= 40 for N = 10).

    .venv/bin/python benchmarks/offline_integrators.py [--repeat 2] [--elements 4,10,20]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stableinv_ros.inversion.solve import Problem, solve  # noqa: E402
from stableinv_ros.models.ancf.manipulator import AncfManipulator  # noqa: E402
from stableinv_ros.models.rigid_beam import RigidBeamInverse  # noqa: E402
from stableinv_ros.simulation import simulate  # noqa: E402
from stableinv_ros.trajectories import RestToRest  # noqa: E402

PLAIN_STEPS = (1e-3, 2.5e-3, 5e-3, 1e-2)
EXTRAPOLATED_STEPS = (5e-3, 1e-2, 2e-2, 4e-2)
AIM_DEG = 0.01


def inputs():
    """{name: (t_u, u, t_end, z_d samples or None)}."""
    tr = RestToRest.from_degrees(0.0, 30.0, 1.0)
    t, u = RigidBeamInverse(tr).samples()
    res = solve(Problem(AncfManipulator(10), tr, step=0.01, bc='approx'))
    return {'rigid': (t, u, 3.0, None),
            'stable inversion N=10': (res.t, res.u, 3.0, (res.t, res.z_d))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--elements', default='4,10,20')
    args = ap.parse_args(argv)
    print(f'{"input":>22} {"N":>3} {"integrator":>13} {"step ms":>8} | {"error deg":>10} '
          f'{"RTF":>6}')
    for name, (t_u, u, t_end, z_d) in inputs().items():
        for n in (int(x) for x in args.elements.split(',')):
            model = AncfManipulator(n)
            ref = simulate(model, t_u, u, t_end, step=1.25e-4, tol=1e-10, z_d=z_d,
                           shape_samples=0)
            best = {}
            for kind, steps in (('plain', PLAIN_STEPS), ('extrapolated', EXTRAPOLATED_STEPS)):
                for h in steps:
                    runs = [simulate(model, t_u, u, t_end, step=h, z_d=z_d, shape_samples=0,
                                     extrapolate=kind == 'extrapolated')
                            for _ in range(args.repeat)]
                    r = min(runs, key=lambda x: x.meta['simulation']['wall_time_s'])
                    err = np.degrees(np.abs(r.z[:, 0] - np.interp(r.t, ref.t, ref.z[:, 0])).max())
                    rtf = r.meta['simulation']['real_time_factor']
                    print(f'{name:>22} {n:>3} {kind:>13} {1e3 * h:8.1f} | {err:10.5f} {rtf:6.1f}',
                          flush=True)
                    if err <= AIM_DEG and rtf > best.get(kind, (0, 0, 0))[0]:
                        best[kind] = (rtf, h, err)
            line = ', '.join(f'{k} RTF {v[0]:.1f} ({1e3 * v[1]:g} ms, {v[2]:.4f} deg)'
                             for k, v in best.items())
            ratio = (f'; ratio {best["extrapolated"][0] / best["plain"][0]:.2f}'
                     if len(best) == 2 else '')
            print(f'  within {AIM_DEG} deg, {name}, N = {n}: {line or "none"}{ratio}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
