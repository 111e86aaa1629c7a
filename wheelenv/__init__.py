"""The pybullet sidewalk simulator: world, chair, simulated sensors and users, Gymnasium envs.

Importing the package registers ``wheelenv/Sidewalk-v0`` (:class:`wheelenv.env.SidewalkEnv`); the env
module itself (pybullet, gymnasium) is imported only by ``gymnasium.make``.
"""

import gymnasium

if "wheelenv/Sidewalk-v0" not in gymnasium.registry:
    gymnasium.register(id="wheelenv/Sidewalk-v0", entry_point="wheelenv.env:SidewalkEnv", disable_env_checker=False)
if "wheelenv/SharedControl-v0" not in gymnasium.registry:
    gymnasium.register(
        id="wheelenv/SharedControl-v0",
        entry_point="wheelenv.shared_control:SharedControlEnv",
        disable_env_checker=False,
    )
