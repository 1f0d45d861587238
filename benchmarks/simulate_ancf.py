"""Benchmark of the ANCF forward simulation and convergence of the element.

    .venv/bin/python benchmarks/simulate_ancf.py [--input FILE.npz] [--repeat 3]

1. Real-time factor (simulated s per wall s, best of --repeat) for N = 4, 10, 20 at
   the default step, with the tip-angle error of that step against a 20x finer step.
   Input: the rigid-beam inverse u = z_d' (0 -> 30 deg in 1 s, to t = 3 s: the worst
   case, a 5.4 deg residual oscillation) or the input of a solver result (--input).
2. First bending frequency of the held arm for N = 1, 2, 4, 8, 10, 16
   (Timoshenko, shear factor 1: 1.66174 Hz; numerics.md Sec. 3).
3. Tip deflection under 1 N (Timoshenko 5.1011e-3 m) and under the large tip load
   P L^2 / EI = 10 for the same N (inextensible Euler-Bernoulli elastica: 0.8106 L).
4. Energy drift of the undamped free vibration with rho_inf = 1.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stableinv_ros.models.ancf.manipulator import AncfManipulator  # noqa: E402
from stableinv_ros.models.ancf.modes import first_of_kind, held_modes  # noqa: E402
from stableinv_ros.models.ancf.statics import static_tip_load, tip_deflection  # noqa: E402
from stableinv_ros.models.rigid_beam import RigidBeamInverse  # noqa: E402
from stableinv_ros.results import Result  # noqa: E402
from stableinv_ros.simulation import Simulator, default_step, simulate  # noqa: E402
from stableinv_ros.trajectories import RestToRest  # noqa: E402

F1_REF = 1.66174


def load_input(path):
    if path is None:
        tr = RestToRest.from_degrees(0.0, 30.0, 1.0)
        t, u = RigidBeamInverse(tr).samples()
        return t, u, tr, 3.0, 'rigid-beam input'
    res = Result.load_npz(path)
    tf = float(res.meta.get('trajectory', {}).get('tf', res.t[-1]))
    return res.t, res.u, (res.t, res.z_d), tf + 2.0, f'solver input {path}'


def realtime_table(t_u, u, z_d, t_end, repeat):
    rows = []
    for N in (4, 10, 20):
        model = AncfManipulator(N)
        h = default_step(model)
        best, res = np.inf, None
        for _ in range(repeat):
            res = simulate(model, t_u, u, t_end, step=h, z_d=z_d)
            best = min(best, res.meta['simulation']['wall_time_s'])
        fine = simulate(model, t_u, u, t_end, step=h / 20, z_d=z_d, tol=1e-10)
        err = np.degrees(np.abs(res.z[:, 0] - np.interp(res.t, fine.t, fine.z[:, 0])).max())
        st = res.meta['simulation']
        rows.append((N, model.n, h, (t_end - t_u[0]) / best, err,
                     st['newton_iterations'] / st['steps'], st['jacobians'],
                     np.degrees(np.abs(res.tracking_error).max())))
    return rows


def frequency_table():
    rows = []
    for N in (1, 2, 4, 8, 10, 16):
        modes = held_modes(AncfManipulator(N), count=8)
        rows.append((N, first_of_kind(modes, 'bending'), first_of_kind(modes, 'axial')))
    return rows


def load_table():
    """(N, 1 N tip deflection [m], u_x/L and u_y/L under P L^2/EI = 10)."""
    rows = []
    for N in (1, 2, 4, 8, 10, 16):
        m = AncfManipulator(N)
        small = tip_deflection(m, [0.0, 1.0])[1]
        P = 10.0 * m.E * m.second_moment / m.length ** 2
        d = tip_deflection(m, [0.0, P], load_steps=10)
        rows.append((N, small, d[0] / m.length, d[1] / m.length))
    return rows


def energy_table():
    """Relative energy drift max |E(t)/E(0) - 1| over 10 s of free vibration (u = 0,
    rho_inf = 1), released from the static deflection under a 50 N tip load."""
    rows = []
    for N in (2, 10):
        m = AncfManipulator(N)
        q0 = static_tip_load(m, [0.0, 50.0], load_steps=2)
        for h in (2.5e-3, 5e-3):
            sim = Simulator(m, step=h, rho_inf=1.0).reset(q0)

            def energy():
                return (m.kinetic_energy(sim.v[None]) + m.strain_energy(sim.q[None]))[0]
            E0, drift = energy(), 0.0
            for t in np.arange(0.1, 10.0 + 1e-9, 0.1):
                sim.advance(t, [0.0])
                drift = max(drift, abs(energy() / E0 - 1))
            rows.append((N, h, E0, drift))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--input', help='solver result .npz (default: rigid-beam input)')
    ap.add_argument('--repeat', type=int, default=3, help='timing runs, best kept')
    args = ap.parse_args(argv)

    t_u, u, z_d, t_end, label = load_input(args.input)
    print(f'1. Real-time factor, {label}, t = {t_u[0]:g} .. {t_end:g} s '
          f'(error vs step/20)')
    print(f'{"N":>4} {"n":>5} {"step [s]":>9} {"RTF":>8} {"tip err [deg]":>14} '
          f'{"Newton/step":>12} {"Jacobians":>10} {"max|z-z_d| [deg]":>17}')
    for N, n, h, rtf, err, it, jac, track in realtime_table(t_u, u, z_d, t_end, args.repeat):
        print(f'{N:>4} {n:>5} {h:>9.4g} {rtf:>8.1f} {err:>14.2e} {it:>12.2f} {jac:>10d} '
              f'{track:>17.4f}')

    print(f'\n2. First bending / axial frequency of the held arm '
          f'(Timoshenko f1 = {F1_REF} Hz, axial {np.sqrt(1.2e7 / 910) / 4:.3f} Hz)')
    print(f'{"N":>4} {"f1 [Hz]":>10} {"f1/ref - 1":>11} {"axial [Hz]":>11}')
    for N, f1, fa in frequency_table():
        print(f'{N:>4} {f1:>10.5f} {f1 / F1_REF - 1:>11.2e} {fa:>11.4f}')

    print('\n3. Tip deflection: 1 N (Timoshenko 5.1011e-3 m) and P L^2/EI = 10 '
          '(elastica, inextensible EB: v/L = 0.8106)')
    print(f'{"N":>4} {"1 N: v [m]":>12} {"v/ref - 1":>10} {"large: u_x/L":>13} '
          f'{"large: u_y/L":>13}')
    for N, small, ux, uy in load_table():
        print(f'{N:>4} {small:>12.5e} {small / 5.1011e-3 - 1:>10.2e} {ux:>13.5f} {uy:>13.5f}')

    print('\n4. Energy drift, free vibration 10 s, rho_inf = 1, released from a 50 N tip load')
    print(f'{"N":>4} {"step [s]":>9} {"E0 [J]":>9} {"max|E/E0-1|":>12}')
    for N, h, E0, drift in energy_table():
        print(f'{N:>4} {h:>9.4g} {E0:>9.4f} {drift:>12.2e}')
    return 0


if __name__ == '__main__':
    t0 = time.perf_counter()
    code = main()
    print(f'\n(benchmark wall time {time.perf_counter() - t0:.1f} s)')
    sys.exit(code)
