"""The 3-D plant (``--model quad3d``): the quad3d state and the compiled 3-D closed-loop block."""

from __future__ import annotations

import numpy as np

from vehicle_sim.model.quad3d import DEFAULT_PARAMS, Quad3DParams, hover_state
from vehicle_sim.plant.control3d import DEFAULT_GAINS_3D, Gains3D, closed_loop_block_function_3d
from vehicle_sim.plant.physics import BlockPlant, PhysicsConfig

UP_INDEX = 2
"""State row of the height above home (:data:`vehicle_sim.model.quad3d.STATE_NAMES`)."""


class Plant3D(BlockPlant):
    """The quadrotor in three dimensions, resting level at home (heading north, rotors at rest) to begin with."""

    def __init__(
        self,
        config: PhysicsConfig = PhysicsConfig(),
        params: Quad3DParams = DEFAULT_PARAMS,
        gains: Gains3D = DEFAULT_GAINS_3D,
    ) -> None:
        self.params = params
        x0 = hover_state(p=params)
        x0[13:] = 0.0  # rotors at rest on the ground
        super().__init__(
            closed_loop_block_function_3d(config.dt_s, config.steps_per_block, params, gains),
            np.asarray(x0),
            config,
            UP_INDEX,
        )
