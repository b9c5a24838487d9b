#!/usr/bin/env python3
"""Independent reference of the discrete linear ADRC (second order), after G. Herbst.

    tools/ladrc_reference.py --write CSV     the reference sequence (inputs and outputs) to CSV
    tools/ladrc_reference.py --check CSV     exit 1 if CSV differs from what --write would give
    tools/ladrc_reference.py --loop [WC WO [DELAY_STEPS [B0_SCALE]]]
                                             closed-loop poles with the rig's motor lag and delay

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


def reference_rows():
    ladrc = Ladrc()
    rows = []
    for inc, r, a in zip(*inputs()):
        u, u_cmd = ladrc.step(inc, r, a)
        rows.append([inc, r, a, u, u_cmd, *ladrc.x])
    return rows


def to_csv(rows):
    lines = [",".join(COLUMNS)]
    lines += [",".join("nan" if not np.isfinite(v) else repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def loop_poles(wc, wo, delay_steps, b0_scale, pole=ACTUATOR_POLE, t=T, j=J):
    """Closed-loop poles of the LADRC on J y'' = tau, tau' = p (u - tau), with `delay_steps` of
    measurement delay; the ESO is fed u (the command, as the bench's applied torque is)."""
    b0 = b0_scale / j
    a_d, b_d = discrete_model(b0, t)
    gain = herbst_gain(wo, t)
    # Plant exact ZOH: states (angle, rate, torque).
    a_c = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / j], [0.0, 0.0, -pole]])
    b_c = np.array([0.0, 0.0, pole])
    m = np.zeros((4, 4))
    m[:3, :3], m[:3, 3] = a_c * t, b_c * t
    e = _expm(m)
    a_p, b_p = e[:3, :3], e[:3, 3]
    n = 3 + delay_steps + 3 + 1  # plant, delay line, ESO prediction x^(k|k-1), u(k-1)
    # u(k) is a linear function of the closed-loop state; build the one-step map column by column.
    cl = np.zeros((n, n))
    for col in range(n):
        s = np.zeros(n)
        s[col] = 1.0
        cl[:, col] = _loop_step(s, a_p, b_p, a_d, b_d, gain, wc, b0, delay_steps)
    return np.linalg.eigvals(cl)


def _loop_step(s, a_p, b_p, a_d, b_d, gain, wc, b0, delay_steps):
    plant, line, xhat, u_prev = s[:3], s[3 : 3 + delay_steps], s[3 + delay_steps : 6 + delay_steps], s[-1]
    y = line[0] if delay_steps else plant[0]
    x = a_d @ xhat + b_d * u_prev
    x = x + gain * (y - x[0])
    u = (wc * wc * (0.0 - x[0]) - 2.0 * wc * x[1] - x[2]) / b0
    new_line = np.append(line[1:], plant[0]) if delay_steps else line
    return np.concatenate([a_p @ plant + b_p * u, new_line, x, [u]])


def _expm(m, terms=30):
    out, term = np.eye(len(m)), np.eye(len(m))
    for i in range(1, terms):
        term = term @ m / i
        out = out + term
    return out


def main(argv):
    if len(argv) == 3 and argv[1] in ("--write", "--check"):
        text = to_csv(reference_rows())
        if argv[1] == "--write":
            with open(argv[2], "w") as f:
                f.write(text)
            return 0
        with open(argv[2]) as f:
            same = f.read() == text
        print("ladrc reference CSV " + ("matches" if same else "differs: rerun --write"))
        return 0 if same else 1
    if len(argv) >= 2 and argv[1] == "--loop":
        wc, wo = (float(argv[2]), float(argv[3])) if len(argv) >= 4 else (WC, WO)
        delay = int(argv[4]) if len(argv) >= 5 else 0
        scale = float(argv[5]) if len(argv) >= 6 else 1.0
        poles = loop_poles(wc, wo, delay, scale)
        print(f"wc {wc} wo {wo} delay {delay} steps b0 x{scale}: max |pole| {max(abs(poles)):.4f}")
        return 0
    sys.exit(__doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
