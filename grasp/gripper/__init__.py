"""The DH Robotics PGI gripper over Modbus RTU (pymodbus): `grasp.gripper.pgi.PgiGripper`."""
