#!/usr/bin/env python3
"""Independent reference of the discrete linear ADRC (second order), after G. Herbst.

    tools/ladrc_reference.py --write CSV [SPEEDUP]   the reference sequence (inputs, outputs) to CSV
    tools/ladrc_reference.py --check CSV [SPEEDUP]   exit 1 if CSV differs from what --write gives
    tools/ladrc_reference.py --loop WC WO [SPEEDUP [DELAY_STEPS]]
                                             closed-loop figures on the rig (motor lag, delay);
                                             SPEEDUP > 0: the lag-model variant LagLadrc

The plant is taken as y'' = b0 u + f. Herbst, "A Simulative Study on Active Disturbance Rejection
Control (ADRC) as a Control Tool for Practitioners", Electronics 2013, section 6 (discrete
implementation), recommends the ESO discretised by zero-order hold and run as a current
(delay-free) estimator, so that u(k) uses the estimate corrected by y(k):

    x^(k|k)   = x^(k|k-1) + L (y(k) - C x^(k|k-1))
    x^(k+1|k) = A_d x^(k|k) + b_d u(k)
    u(k)      = (k_p (r(k) - x^1(k|k)) - k_d x^2(k|k) - x^3(k|k)) / b0

with A_d = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]], b_d = [b0 T^2/2, b0 T, 0], C = [1, 0, 0], the
controller gains of the continuous law (k_p = wc^2, k_d = 2 wc) and, for all three observer poles
at beta = exp(-wo T) (his table for the current observer, n = 2):

    L = [1 - beta^3, 3/(2T) (1 - beta)^2 (1 + beta), (1 - beta)^3 / T^2].

Herbst, "Practical active disturbance rejection control: bumpless transfer, rate limitation and
incremental algorithm", IEEE TIE 2016, uses the same current form; bumpless start initialises
x^ at the measured output with zero rate and disturbance, which is what reset() does here.

This file is written from the equations above only, with numpy; tests/control/test_ladrc_reference
drives the C++ LinearAdrcController with the CSV's inputs and compares every output.
"""
import sys

import numpy as np

T = 0.020  # control step, s (AxisModelParams default)
J = 0.04  # inertia, kg m^2; b0 = 1/J
LIMIT = 1.5  # torque limit, N m
WC, WO = 3.0, 20.0  # LinearAdrcParams defaults
ACTUATOR_POLE = 13.8  # the rig's motor lag, rad/s (AxisModelParams default)
COLUMNS = ["increment", "target", "applied", "u_unlimited", "u_cmd", "z1", "z2", "z3"]


def herbst_gain(wo, t):
    beta = np.exp(-wo * t)
    return np.array([1.0 - beta**3, 1.5 / t * (1.0 - beta) ** 2 * (1.0 + beta), (1.0 - beta) ** 3 / t**2])


def discrete_model(b0, t):
    a_d = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
    b_d = np.array([0.5 * b0 * t * t, b0 * t, 0.0])
    return a_d, b_d


class Ladrc:
    """Herbst's current-form LADRC; y is the angle (the running sum of the increments)."""

    def __init__(self, wc=WC, wo=WO, b0=1.0 / J, t=T, limit=LIMIT):
        self.kp, self.kd, self.b0, self.limit = wc * wc, 2.0 * wc, b0, limit
        self.a_d, self.b_d = discrete_model(b0, t)
        self.gain = herbst_gain(wo, t)
        self.reset(0.0)

    def reset(self, y0):
        self.x = np.array([y0, 0.0, 0.0])  # x^(k|k-1) before the first correction
        self.y = y0
        self.first = True

    def step(self, increment, target, applied):
        """One step: `applied` is u(k-1) as the plant received it; NaN increment: no y(k)."""
        if not self.first:
            self.x = self.a_d @ self.x + self.b_d * applied
            if np.isfinite(increment):
                self.y += increment
                self.x = self.x + self.gain * (self.y - self.x[0])
        self.first = False
        u = (self.kp * (target - self.x[0]) - self.kd * self.x[1] - self.x[2]) / self.b0
        return u, float(np.clip(u, -self.limit, self.limit))


def inputs(steps=400):
    """Deterministic open-loop inputs: target steps, a torque and increments that excite all modes."""
    k = np.arange(steps)
    target = np.where(k < 20, 0.0, np.where(k < 200, 0.2, -0.1))
    applied = np.clip(0.8 * np.sin(0.05 * k) + 0.3 * np.sign(np.sin(0.31 * k)), -LIMIT, LIMIT)
    increment = 0.004 * np.sin(0.07 * k) + 0.001 * np.cos(0.9 * k)
    increment[150] = np.nan  # one step without a measurement: prediction only
    return increment, target, applied


def reference_rows(speedup):
    """Herbst's LADRC (speedup 0) or LagLadrc on the inputs() sequence, at the default bandwidths."""
    ladrc = LagLadrc(speedup=speedup) if speedup > 0 else Ladrc()
    rows = []
    for inc, r, a in zip(*inputs()):
        u, u_cmd = ladrc.step(inc, r, a)
        rows.append([inc, r, a, u, u_cmd, *ladrc.x])
    return rows


def to_csv(rows):
    lines = [",".join(COLUMNS)]
    lines += [",".join("nan" if not np.isfinite(v) else repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def plant_zoh(pole=ACTUATOR_POLE, t=T, j=J):
    """Exact ZOH of J y'' = tau + d, tau' = p (u - tau): states (angle, rate, torque), inputs (u, d)."""
    m = np.zeros((5, 5))
    m[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / j], [0.0, 0.0, -pole]]) * t
    m[2, 3], m[1, 4] = pole * t, t / j
    e = _expm(m)
    return e[:3, :3], e[:3, 3:5]


class LagLadrc(Ladrc):
    """LADRC with the actuator's known lag (pole p) in its model: the ESO is fed the modelled
    torque's mean over the step instead of the command, and the law asks the modelled torque to
    reach the desired one with the faster pole `speedup` x p (speedup 1: no lead on the lag)."""

    def __init__(self, wc=WC, wo=WO, b0=1.0 / J, t=T, pole=ACTUATOR_POLE, speedup=1.0):
        super().__init__(wc, wo, b0, t)
        self.a = np.exp(-pole * t)
        self.mean = (1.0 - self.a) / (pole * t)  # mean of the lag's step response over one step
        self.lead = (1.0 - np.exp(-speedup * pole * t)) / (1.0 - self.a)

    def reset(self, y0):
        super().reset(y0)
        self.tau = 0.0

    def step(self, increment, target, applied):
        mean_torque = applied + (self.tau - applied) * self.mean
        if not self.first:
            self.tau = self.a * self.tau + (1.0 - self.a) * applied
        u_desired, _ = super().step(increment, target, mean_torque)
        u = self.tau + self.lead * (u_desired - self.tau)
        return u, float(np.clip(u, -self.limit, self.limit))


def _linear_controller(make):
    """(A, B, C, D) of y -> u of a controller built by make(), by unit perturbations."""
    def run(state, y):
        c = make()
        c.x, c.y, c.first = state[:3].copy(), 0.0, False
        if hasattr(c, "tau"):
            c.tau = state[4]
        u, _ = c.step(y, 0.0, state[3])
        return np.array([*c.x, u, getattr(c, "tau", 0.0)]), u
    n = 5
    a, b, cc, d = np.zeros((n, n)), np.zeros(n), np.zeros(n), 0.0
    for col in range(n):
        e = np.zeros(n)
        e[col] = 1.0
        a[:, col], cc[col] = run(e, 0.0)
    b, d = run(np.zeros(n), 1.0)
    return a, b, cc, d


def loop_figures(make, delay_steps=0, pole=ACTUATOR_POLE):
    """Closed loop of a controller (y -> u, y the measured angle `delay_steps` late) on the rig:
    spectral radius, gain and phase margins at the plant input, peak angle after a 0.2 N m step."""
    ac, bc, cc, dc = _linear_controller(make)
    ap, bp = plant_zoh(pole)
    nd, nc = delay_steps, len(ac)
    n = 3 + nd + nc
    # Closed loop: plant, delay line (oldest first), controller; y = oldest or the plant angle.
    a, bd = np.zeros((n, n)), np.zeros(n)
    y_row = np.zeros(n)
    y_row[3 if nd else 0] = 1.0
    u_row = dc * y_row
    u_row[3 + nd :] += cc
    a[:3, :] = np.outer(bp[:, 0], u_row)
    a[:3, :3] += ap
    bd[:3] = bp[:, 1]
    for i in range(nd):
        a[3 + i, 3 + i + 1 if i + 1 < nd else 0] = 1.0
    a[3 + nd :, :] = np.outer(bc, y_row)
    a[3 + nd :, 3 + nd :] += ac
    radius = max(abs(np.linalg.eigvals(a)))
    x, peak = np.zeros(n), 0.0
    for _ in range(int(5.0 / T)):
        x = a @ x + bd * 0.2
        peak = max(peak, abs(x[0]))
    gm, pm = _margins(ac, bc, cc, dc, ap, bp[:, 0], nd)
    return radius, gm, pm, peak


def _margins(ac, bc, cc, dc, ap, bp, nd):
    """Gain margin (factor) and phase margin (deg) of L = -K P z^-nd on a frequency grid."""
    thetas = np.pi * np.logspace(-4, 0, 20000)
    loop = []
    for th in thetas:
        z = np.exp(1j * th)
        p = (np.linalg.solve(z * np.eye(3) - ap, bp))[0] * z**-nd
        k = cc @ np.linalg.solve(z * np.eye(len(ac)) - ac, bc) + dc
        loop.append(-k * p)
    loop = np.array(loop)
    gm, pm = np.inf, np.inf
    for i in range(len(loop) - 1):
        if loop[i].imag * loop[i + 1].imag < 0.0 and loop[i].real < 0.0:
            if abs(loop[i]) < 1.0:  # the upper gain margin (a crossing above 1 is a reduction)
                gm = min(gm, 1.0 / abs(loop[i]))
        if (abs(loop[i]) - 1.0) * (abs(loop[i + 1]) - 1.0) < 0.0:
            pm = min(pm, 180.0 + np.degrees(np.angle(loop[i])))
    return gm, pm


def _expm(m, terms=30):
    out, term = np.eye(len(m)), np.eye(len(m))
    for i in range(1, terms):
        term = term @ m / i
        out = out + term
    return out


def main(argv):
    if len(argv) in (3, 4) and argv[1] in ("--write", "--check"):
        text = to_csv(reference_rows(float(argv[3]) if len(argv) == 4 else 0.0))
        if argv[1] == "--write":
            with open(argv[2], "w") as f:
                f.write(text)
            return 0
        with open(argv[2]) as f:
            same = f.read() == text
        print("ladrc reference CSV " + ("matches" if same else "differs: rerun --write"))
        return 0 if same else 1
    if len(argv) >= 4 and argv[1] == "--loop":
        wc, wo = float(argv[2]), float(argv[3])
        speedup = float(argv[4]) if len(argv) >= 5 else 0.0
        delay = int(argv[5]) if len(argv) >= 6 else 0
        make = (lambda: LagLadrc(wc, wo, speedup=speedup)) if speedup > 0 else (lambda: Ladrc(wc, wo, limit=np.inf))
        radius, gm, pm, peak = loop_figures(make, delay)
        kind = f"lag model, speedup {speedup:g}" if speedup > 0 else "Herbst"
        print(f"wc {wc:g} wo {wo:g} ({kind}, {delay} delay steps): spectral radius {radius:.4f} "
              f"gain margin {gm:.2f} phase margin {pm:.1f} deg 0.2 N m step peak {peak:.3f} rad")
        return 0
    sys.exit(__doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
