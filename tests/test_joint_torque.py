"""A torque-level command (Command.joint_torque) and the arm's own gravity compensation."""

from __future__ import annotations

import mujoco
import numpy as np

from handoverkit.party import Command, Role
from handoverkit.runner import RunOptions, build_config, build_world


def test_arm_gravity_is_the_bias_at_rest():
    world = build_world(build_config(RunOptions(scenario="r2h")))
    sc = world.scene
    arm = sc.bodies["robot"].arm
    for q in (arm.q().copy(), arm.q() + np.array([0.1, -0.2, 0.1, 0.2, -0.1, 0.1, 0.3])):
        arm.set_q(q)
        sc.data.qvel[:] = 0.0
        mujoco.mj_forward(sc.model, sc.data)
        np.testing.assert_allclose(arm.gravity(), arm.bias(), atol=1e-9)


class _ZeroTorque:
    """A torque-level party that sends nothing but gravity compensation."""

    role = Role.GIVER

    def reset(self, obs):
        self.p = obs.p_world_ee.copy()

    def step(self, obs):
        return Command(
            p_world_target=obs.p_world_ee,
            q_world_target=obs.q_world_ee,
            joint_torque=np.zeros(7),
            grip_force_N=20.0,
        )


def test_zero_joint_torque_leaves_the_arm_floating_under_its_own_gravity_compensation():
    party = _ZeroTorque()
    config = build_config(RunOptions(scenario="r2h", overrides={"timeout_s": 1.0}))
    world = build_world(config, robot_wrapper=lambda _: party)
    res = world.run()
    p = np.asarray(res.trial.series("/giver/ee/pose").values)[:, :3]
    tau = np.asarray(res.trial.series("/giver/joint/effort").values)
    # The bottle's weight (not compensated) pulls the free arm down, slowly: the
    # arm holds itself, and nothing else acts.
    assert 0.0 < p[0, 2] - p[-1, 2] < 0.3
    q = np.asarray(res.trial.series("/giver/joint/position").values)
    arm = world.scene.bodies["robot"].arm
    assert np.all(np.isfinite(tau)) and q.shape[1] == arm.n_joints
