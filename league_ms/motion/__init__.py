"""Transition motion primitive: OMPL approach motions with pinocchio/coal collision checking.

Modules, lowest first: `robot_model` (the Panda for pinocchio/coal), `ik`, `collision`,
`scene_model` (picklable snapshots of a live env's collision scene), `planner` (OMPL), `trajectory`
(time parameterisation), `approach` (one plan, SAPIEN-free, and the `PlanningPool` of worker
processes), `primitive` (the simulator side: targets, batched execution), `result`.

Import names from their modules (`from league_ms.motion.approach import plan_approach`): planning
worker processes unpickle functions of `league_ms.motion.approach`, and this package imports
nothing, so they start without torch or SAPIEN. The transition primitive the LEAGUE loop runs is
`league_ms.envs.primitives.MotionPrimitive`, built on these.
"""
