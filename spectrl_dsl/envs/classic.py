"""Gymnasium's classic-control physics, batched: CartPole-v1, Pendulum-v1, Acrobot-v1.

Each ``step`` performs exactly gymnasium 1.x's arithmetic, in the same order,
on a whole batch, with every physical parameter optionally given per row
(derived quantities such as CartPole's ``total_mass`` are recomputed per row).
Differences from gymnasium, on purpose:

* no episode termination or truncation: the horizon is the caller's;
* states and observations stay float64 (gymnasium casts observations to float32);
* actions are in [-1, 1]: CartPole pushes right iff ``a > 0`` (gym action 1);
  Pendulum applies torque ``max_torque * a``; Acrobot applies the torque
  ``round(1.5 a)`` in {-1, 0, +1}: the three equal thirds of [-1, 1] (gym
  action ``round(1.5 a) + 1``; numpy rounds half to even, so +-1/3 give
  torque 0). With plain ``round(a)`` the middle action took half the range,
  and a freshly initialised MLP (outputs near 0) never moved the acrobot: ARS
  saw a flat reward on instance 0 (docs/environments.md).

Default initial distributions (``values.EnvDefault``) are gymnasium's reset
distributions: CartPole U(-0.05, 0.05)^4; Pendulum angle U(-pi, pi), velocity
U(-1, 1); Acrobot U(-0.1, 0.1)^4 rounded to float32 as gymnasium does.
A Uniform/Normal over the full state (dimension 4, 2, 4) is also accepted.
"""

from __future__ import annotations

import numpy as np

from spectrl_dsl.envs.base import BuiltinEnv, Params

__all__ = ["CartPole", "Pendulum", "Acrobot", "ACROBOT_DT"]

#: Acrobot-v1's integration step and gravity (not parameters in gymnasium's API).
ACROBOT_DT = 0.2
_ACROBOT_G = 9.8
_ACROBOT_MAX_VEL_1 = 4 * np.pi
_ACROBOT_MAX_VEL_2 = 9 * np.pi
_ACROBOT_MAX_VEL = np.array([[_ACROBOT_MAX_VEL_1], [_ACROBOT_MAX_VEL_2]])   # per velocity row
_ACROBOT_MIN_VEL = -_ACROBOT_MAX_VEL


class CartPole(BuiltinEnv):
    """Batched CartPole-v1. State ``(x, x_dot, theta, theta_dot)``."""

    name = "cartpole"
    state_dim = 4

    def _default_init(self, n, rng):
        return rng.uniform(low=-0.05, high=0.05, size=(n, 4))

    def step(self, states, actions, rng=None, params: Params | None = None):
        n = states.shape[0]
        p = self.resolve(params, n)
        a = self._actions(actions, n, 1)[:, 0]
        gravity, masscart, masspole = p["gravity"], p["masscart"], p["masspole"]
        length, force_mag, tau = p["length"], p["force_mag"], p["tau"]
        total_mass = masspole + masscart
        polemass_length = masspole * length
        x, x_dot, theta, theta_dot = np.asarray(states, dtype=np.float64).T
        force = np.where(a > 0, force_mag, -force_mag)
        costheta = np.cos(theta)
        sintheta = np.sin(theta)
        # gymnasium's expressions, evaluated in place (same operations, same order)
        temp = np.square(theta_dot)
        temp *= polemass_length
        temp *= sintheta
        temp += force
        temp /= total_mass  # (force + polemass_length * theta_dot^2 * sin) / total_mass
        den = np.square(costheta)
        den *= masspole
        den /= total_mass
        np.subtract(4.0 / 3.0, den, out=den)
        den *= length
        thetaacc = gravity * sintheta
        thetaacc -= costheta * temp
        thetaacc /= den
        xacc = polemass_length * thetaacc
        xacc *= costheta
        xacc /= total_mass
        np.subtract(temp, xacc, out=xacc)
        out = np.empty((4, n))
        np.multiply(tau, x_dot, out=out[0]); out[0] += x
        np.multiply(tau, xacc, out=out[1]); out[1] += x_dot
        np.multiply(tau, theta_dot, out=out[2]); out[2] += theta
        np.multiply(tau, thetaacc, out=out[3]); out[3] += theta_dot
        return out.T

    def observe(self, states, params: Params | None = None):
        return np.asarray(states, dtype=np.float64)

    def quantities(self, states, params: Params | None = None):
        s = np.asarray(states, dtype=np.float64)
        return {"pole_angle": s[..., 2], "obs": s}


class Pendulum(BuiltinEnv):
    """Batched Pendulum-v1. State ``(theta, theta_dot)``; obs ``(cos, sin, theta_dot)``."""

    name = "pendulum"
    state_dim = 2

    def _default_init(self, n, rng):
        high = np.array([np.pi, 1.0])
        return rng.uniform(low=-high, high=high, size=(n, 2))

    def step(self, states, actions, rng=None, params: Params | None = None):
        """One step of gymnasium's Pendulum-v1."""
        n = states.shape[0]
        p = self.resolve(params, n)
        g, m, l, dt = p["g"], p["m"], p["l"], p["dt"]
        max_torque, max_speed = p["max_torque"], p["max_speed"]
        # gymnasium's expressions in its order (np.clip as maximum, then minimum: the same
        # values without the wrapper's cost), written into one array
        u = np.minimum(np.maximum(max_torque * self._actions(actions, n, 1)[:, 0], -max_torque),
                       max_torque)
        th, thdot = states[:, 0], states[:, 1]
        out = np.empty((2, n))
        newthdot = out[1]
        np.add(thdot, (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt, out=newthdot)
        np.maximum(newthdot, -max_speed, out=newthdot)
        np.minimum(newthdot, max_speed, out=newthdot)
        np.multiply(newthdot, dt, out=out[0])
        out[0] += th     # th + newthdot * dt
        return out.T

    @staticmethod
    def observe(states, params: Params | None = None):
        """``(cos th, sin th, th_dot)`` of states of any leading shape."""
        s = np.asarray(states, dtype=np.float64)
        out = np.empty(s.shape[:-1] + (3,))
        np.cos(s[..., 0], out=out[..., 0])
        np.sin(s[..., 0], out=out[..., 1])
        out[..., 2] = s[..., 1]
        return out

    def quantities(self, states, params: Params | None = None):
        s = np.asarray(states, dtype=np.float64)
        return self.quantities_from_obs(s, self.observe(s), params)

    def quantities_from_obs(self, states, obs, params: Params | None = None):
        """:meth:`quantities` of ``states`` whose observations ``obs`` are already known."""
        return {"angle": np.asarray(states, dtype=np.float64)[..., 0], "obs": obs}


def acrobot_torque(a: np.ndarray) -> np.ndarray:
    """Acrobot's torque in {-1, 0, +1} for actions ``a`` in [-1, 1]: the thirds of the range."""
    return np.rint(1.5 * np.asarray(a, dtype=np.float64))   # = np.round(x), without its wrapper


def _wrap(x, m, M):
    """gymnasium's acrobot ``wrap`` (repeated shifts by M - m), vectorised exactly, in place
    on ``x``: every entry above ``M`` shifted down, as long as one is, then every entry
    below ``m`` shifted up (the rows that need no shift cost one comparison)."""
    diff = M - m
    for above, shift in ((True, np.subtract), (False, np.add)):
        while True:
            mask = np.greater(x, M) if above else np.less(x, m)
            if not mask.any():
                break
            shift(x, diff, out=x, where=mask)
    return x


class Acrobot(BuiltinEnv):
    """Batched Acrobot-v1 ("book" dynamics, rk4 over one step of 0.2 s).

    State ``(theta1, theta2, dtheta1, dtheta2)``; obs ``(cos t1, sin t1,
    cos t2, sin t2, dt1, dt2)``; ``tip_height = -cos t1 - cos(t1 + t2)``.
    """

    name = "acrobot"
    state_dim = 4

    def _default_init(self, n, rng):
        return rng.uniform(low=-0.1, high=0.1, size=(n, 4)).astype(np.float32).astype(np.float64)

    @staticmethod
    def _constants(p) -> tuple:
        """The parts of the equations of motion that depend on the parameters only (scalars,
        or per-row arrays), computed once per step, each with the operations, in the order,
        that the full formulas in :meth:`_dsdt` apply to them (the same bits)."""
        m1, m2 = p["link_mass_1"], p["link_mass_2"]
        l1 = p["link_length_1"]
        lc1, lc2 = p["link_com_pos_1"], p["link_com_pos_2"]
        I1 = I2 = p["link_moi"]
        g = _ACROBOT_G
        return (m1 * lc1**2, l1**2 + lc2**2, 2 * l1 * lc2,     # d1
                m2, I1, I2, lc2**2, l1 * lc2,                   # d2
                m2 * lc2 * g,                                   # phi2
                -m2 * l1 * lc2, 2 * m2 * l1 * lc2,              # phi1
                (m1 * lc1 + m2 * l1) * g,
                m2 * l1 * lc2, m2 * lc2**2 + I2)                # ddtheta2

    @staticmethod
    def _dsdt(y, a, c, work=None, trig=None):
        """``d y / dt`` of states laid out by component, ``y (4, B)`` -> a new ``(4, B)``
        (contiguous rows: every operation below reads and writes unit-stride arrays);
        ``c``: :meth:`_constants`; ``work``: a ``(7, B)`` scratch array (made if None);
        ``trig``: ``(cos theta2, sin theta2)`` where the caller has them already.
        The book dynamics:

            d1 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos t2) + I1 + I2
            d2 = m2 (lc2^2 + l1 lc2 cos t2) + I2
            phi2 = m2 lc2 g cos(t1 + t2 - pi/2)
            phi1 = -m2 l1 lc2 dt2^2 sin t2 - 2 m2 l1 lc2 dt2 dt1 sin t2
                   + (m1 lc1 + m2 l1) g cos(t1 - pi/2) + phi2
            ddt2 = (a + d2/d1 phi1 - m2 l1 lc2 dt1^2 sin t2 - phi2) / (m2 lc2^2 + I2 - d2^2/d1)
            ddt1 = -(d2 ddt2 + phi1) / d1

        Each value is computed with the operations, in the order, of these formulas read
        left to right (the same bits as gymnasium's expressions, which the tests check),
        in place: ``x op= v`` stands for ``v op x`` only where ``op`` is ``+`` or ``*``,
        which IEEE arithmetic makes commutative bit for bit."""
        (m1_lc1sq, l1sq_lc2sq, two_l1_lc2, m2, I1, I2, lc2sq, l1_lc2, m2_lc2_g,
         neg_m2_l1_lc2, two_m2_l1_lc2, m1lc1_m2l1_g, m2_l1_lc2, m2_lc2sq_I2) = c
        theta1, theta2, dtheta1, dtheta2 = y
        if work is None:
            work = np.empty((7, y.shape[1]))
        cos_t2, sin_t2, d1, d2, phi2, phi1, tmp = work
        if trig is None:
            np.cos(theta2, out=cos_t2)
            np.sin(theta2, out=sin_t2)
        else:   # copied into the scratch rows: the formulas below read unit-stride arrays
            np.copyto(cos_t2, trig[0])
            np.copyto(sin_t2, trig[1])
        np.multiply(cos_t2, two_l1_lc2, out=d1)         # d1
        d1 += l1sq_lc2sq
        d1 *= m2
        d1 += m1_lc1sq
        d1 += I1
        d1 += I2
        np.multiply(cos_t2, l1_lc2, out=d2)             # d2
        d2 += lc2sq
        d2 *= m2
        d2 += I2
        np.add(theta1, theta2, out=phi2)                # phi2
        phi2 -= np.pi / 2.0
        np.cos(phi2, out=phi2)
        phi2 *= m2_lc2_g
        np.square(dtheta2, out=phi1)                    # phi1 (x**2 is np.square: x * x)
        phi1 *= neg_m2_l1_lc2
        phi1 *= sin_t2
        np.multiply(dtheta2, two_m2_l1_lc2, out=tmp)
        tmp *= dtheta1
        tmp *= sin_t2
        phi1 -= tmp
        np.subtract(theta1, np.pi / 2, out=tmp)
        np.cos(tmp, out=tmp)
        tmp *= m1lc1_m2l1_g
        phi1 += tmp
        phi1 += phi2
        out = np.empty_like(y)
        ddtheta2 = out[3]
        np.divide(d2, d1, out=ddtheta2)                 # ddtheta2's numerator
        ddtheta2 *= phi1
        ddtheta2 += a
        np.square(dtheta1, out=tmp)
        tmp *= m2_l1_lc2
        tmp *= sin_t2
        ddtheta2 -= tmp
        ddtheta2 -= phi2
        np.square(d2, out=tmp)                          # its denominator
        tmp /= d1
        np.subtract(m2_lc2sq_I2, tmp, out=tmp)
        ddtheta2 /= tmp
        ddtheta1 = out[2]
        np.multiply(d2, ddtheta2, out=ddtheta1)
        ddtheta1 += phi1
        np.negative(ddtheta1, out=ddtheta1)
        ddtheta1 /= d1
        out[0] = dtheta1
        out[1] = dtheta2
        return out

    def _step_constants(self, params: Params | None, n: int):
        """:meth:`_constants` of ``params`` for ``n`` rows, kept for the last mapping seen
        while it holds the same values (training steps one mapping of read-only per-row
        arrays, ``RowParams.rows``, for a whole rollout); a mapping with an array that could
        change (writable, or a view of another array) is computed afresh each time."""
        values = tuple(params.values()) if params else ()
        if any(isinstance(v, np.ndarray) and (v.flags.writeable or not v.flags.owndata)
               for v in values):
            return self._constants(self.resolve(params, n))
        key = (n, tuple(self.params.items()), tuple(params) if params else (),
               tuple(map(id, values)))
        kept = getattr(self, "_kept_constants", None)
        if kept is None or kept[0] != key:
            c = self._constants(self.resolve(params, n))
            kept = (key, values, c)   # the values held: their ids stay theirs
            self._kept_constants = kept
        return kept[2]

    #: :meth:`step` takes ``observed``, the observations of ``states`` (a rollout observes
    #: every state before it steps it; looked up on the class, so a wrapper that observes
    #: something else never passes its own).
    steps_observed = True

    def step(self, states, actions, rng=None, params: Params | None = None, observed=None):
        """One RK4 step of 0.2 s, as numpy array operations on the components. ``observed``:
        :meth:`observe` of ``states``, if the caller has it: its ``cos t2`` and ``sin t2``
        are those the first stage needs (numpy's float64 ``cos`` and ``sin`` do not depend
        on the layout: the same bits), two of the step's 16 transcendental calls."""
        n = states.shape[0]
        c = self._step_constants(params, n)
        torque = acrobot_torque(self._actions(actions, n, 1)[:, 0])
        dt = ACROBOT_DT
        dt2 = dt / 2.0
        y0 = np.asarray(states, dtype=np.float64).T.copy()   # (4, n): a row per component
        work = np.empty((7, n))
        y = np.empty_like(y0)
        k1 = self._dsdt(y0, torque, c, work,
                        None if observed is None else (observed[:, 2], observed[:, 3]))
        np.multiply(k1, dt2, out=y)                          # y0 + dt2 * k1
        y += y0
        k2 = self._dsdt(y, torque, c, work)
        np.multiply(k2, dt2, out=y)
        y += y0
        k3 = self._dsdt(y, torque, c, work)
        np.multiply(k3, dt, out=y)
        y += y0
        k4 = self._dsdt(y, torque, c, work)
        ns = k2                                              # y0 + dt/6 (k1 + 2 k2 + 2 k3 + k4)
        ns *= 2
        ns += k1
        k3 *= 2
        ns += k3
        ns += k4
        ns *= dt / 6.0
        ns += y0
        _wrap(ns[:2], -np.pi, np.pi)        # both angles, each entry on its own
        velocities = ns[2:]                  # = np.clip per row, without its wrapper
        np.maximum(velocities, _ACROBOT_MIN_VEL, out=velocities)
        np.minimum(velocities, _ACROBOT_MAX_VEL, out=velocities)
        return ns.T

    @staticmethod
    def observe(states, params: Params | None = None):
        """``(cos t1, sin t1, cos t2, sin t2, dt1, dt2)`` of states of any leading shape."""
        s = np.asarray(states, dtype=np.float64)
        out = np.empty(s.shape[:-1] + (6,))
        np.cos(s[..., 0], out=out[..., 0])
        np.sin(s[..., 0], out=out[..., 1])
        np.cos(s[..., 1], out=out[..., 2])
        np.sin(s[..., 1], out=out[..., 3])
        out[..., 4:] = s[..., 2:]
        return out

    def quantities(self, states, params: Params | None = None):
        s = np.asarray(states, dtype=np.float64)
        return self.quantities_from_obs(s, self.observe(s), params)

    def quantities_from_obs(self, states, obs, params: Params | None = None):
        """:meth:`quantities` of ``states`` whose observations ``obs`` (:meth:`observe`) are
        already known: ``cos t1`` is the first.  The same bits as computing it again, since
        numpy's float64 ``cos`` does not depend on the array's layout
        (``tests/envs/test_dynamics.py`` checks a rollout's step-by-step observations)."""
        s = np.asarray(states, dtype=np.float64)
        tip = np.negative(obs[..., 0])
        tip -= np.cos(s[..., 1] + s[..., 0])
        return {"tip_height": tip, "obs": obs}
