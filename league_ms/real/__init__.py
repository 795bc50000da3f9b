"""The real-robot loop (paper Sec. IV-E): perceive, sync into the simulator, run the skill there,
execute its joint trajectory open-loop on the robot.

    perception (league_ms.perception) -> `sync` (poses, drawer joints, robot joints; settle;
    re-parse) -> plan -> `SimSkillRunner` (one ground operator in sim, trajectory recorded)
    -> `fit_to_robot` (time scale; `check_trajectory`'s joint / velocity / workspace limits and
    the robot's own check, slowing down where only its velocities, accelerations or jerks are
    refused) -> `RobotInterface.execute` (exactly what passed)

Modules: `trajectory` (JointTrajectory, JSON/CSV, LimitViolation), `limits` (TrajectoryLimits,
`check_trajectory`), `recording` (record a sim env's joints), `robot` (RobotInterface,
RobotState), `streaming` (what a robot checks before it streams: ROBOT_LIMITS), `retiming`
(slowing a trajectory down until those checks pass), the robots
`sim_robot` (SimRobot), `dry_run` (RecordingRobot) and `franka` (FrankaRobot), `bindings`
(which sim entity a perceived object is), `sync` and its `fixups`, `sim_camera` (tagged renders
of a sim env: `--source sim`), `skill_run`, `annotate`, `loop` (RealLoop) and `cli`
(`league-ms real`).

Import names from their modules (`from league_ms.real.trajectory import JointTrajectory`): the
package imports nothing, so loading a trajectory file or the CLI's config class does not start
SAPIEN or torch.
"""
