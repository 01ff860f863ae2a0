"""Closed-loop physics of the SITL: advances the vehicle one block of fixed steps per call.

The block (inner control loops + model RK4 + ground contact, ``n_steps`` steps)
is one CasADi function (see :mod:`vehicle_sim.plant.control`); it is evaluated through
CasADi's zero-copy buffer interface into preallocated numpy arrays, which costs
a few microseconds per block instead of the ~40 us of a DM round trip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehicle_sim.model.planar import DEFAULT_PARAMS, IZ, N_STATE, VehicleParams
from vehicle_sim.plant.control import DEFAULT_GAINS, ControllerGains, closed_loop_block_function

PHYSICS_RATE_HZ = 400
"""Fixed integration rate of the physics (and of the inner control loops)."""
STEPS_PER_BLOCK = 8
"""Physics steps per autopilot tick: 8 steps at 400 Hz = 20 ms, the autopilot runs at 50 Hz."""


@dataclass(frozen=True)
class PhysicsConfig:
    """Fixed-step integration settings."""

    rate_hz: int = PHYSICS_RATE_HZ
    steps_per_block: int = STEPS_PER_BLOCK

    @property
    def dt_s(self) -> float:
        """One physics step."""
        return 1.0 / self.rate_hz

    @property
    def block_s(self) -> float:
        """One block (one autopilot tick)."""
        return self.steps_per_block / self.rate_hz


class BlockPlant:
    """A state vector plus a compiled closed-loop block ``block(x, c) -> (x_end, thrust_mean)``.

    ``up_index`` is the state row of the height (ground contact holds it at exactly 0 on the floor).
    """

    def __init__(self, fn, x0: np.ndarray, config: PhysicsConfig, up_index: int) -> None:
        self.config = config
        self._fn = fn
        self._up = up_index
        self._x_in = np.array(x0, dtype=float).reshape(fn.size1_in(0))
        self._c_in = np.zeros(fn.size1_in(1))
        self._x_out = np.zeros(fn.size1_out(0))
        self._thrust_out = np.zeros(fn.size1_out(1))
        self.thrust_mean_n = np.zeros(fn.size1_out(1))
        self._trigger = None
        try:
            buf, trigger = self._fn.buffer()
            buf.set_arg(0, memoryview(self._x_in))  # type: ignore[arg-type]  # numpy types __buffer__ for 3.12+ only
            buf.set_arg(1, memoryview(self._c_in))  # type: ignore[arg-type]  # numpy types __buffer__ for 3.12+ only
            buf.set_res(0, memoryview(self._x_out))  # type: ignore[arg-type]  # numpy types __buffer__ for 3.12+ only
            buf.set_res(1, memoryview(self._thrust_out))  # type: ignore[arg-type]  # numpy types __buffer__ for 3.12+ only
            self._buf, self._trigger = buf, trigger
        except (AttributeError, TypeError, RuntimeError):  # older CasADi: plain calls
            self._buf = None

    @property
    def state(self) -> np.ndarray:
        """Current state (a copy)."""
        return self._x_in.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Overwrite the state (carried mode, resets)."""
        self._x_in[:] = x

    def advance(self, setpoint: np.ndarray) -> np.ndarray:
        """Advance one block with ``setpoint`` held; returns the new state (a view; do not keep)."""
        self._c_in[:] = setpoint
        if self._trigger is not None:
            self._trigger()
            self._x_in[:] = self._x_out
            self.thrust_mean_n[:] = self._thrust_out
        else:
            x_end, thrust = self._fn(self._x_in, self._c_in)
            self._x_in[:] = np.asarray(x_end).ravel()
            self.thrust_mean_n[:] = np.asarray(thrust).ravel()
        return self._x_in

    @property
    def on_ground(self) -> bool:
        """True when resting on the floor (ground contact holds the height at exactly 0)."""
        return bool(self._x_in[self._up] <= 1e-9)


class Plant(BlockPlant):
    """The planar vehicle: state ``(y, z, theta, vy, vz, omega, t1, t2)`` and the planar inner loops."""

    def __init__(
        self,
        x0: np.ndarray,
        config: PhysicsConfig = PhysicsConfig(),
        params: VehicleParams = DEFAULT_PARAMS,
        gains: ControllerGains = DEFAULT_GAINS,
    ) -> None:
        self.params = params
        super().__init__(
            closed_loop_block_function(config.dt_s, config.steps_per_block, params, gains),
            np.asarray(x0, float).reshape(N_STATE),
            config,
            IZ,
        )
