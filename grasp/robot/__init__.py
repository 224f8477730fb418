"""The UR5 driver: bounded connection through a worker process holding ur_rtde, state, moveJ/moveL, servoJ
streaming, stop, typed faults and the safety envelope. Start with `grasp.robot.link.RobotLink(host)`."""
