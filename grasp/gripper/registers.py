"""The DH Robotics PGI holding-register map (Modbus RTU, 115200 8N1, device id 1; 0x03 reads, 0x06 writes)."""

INIT = 0x0100            # write 1 to initialise, 0xA5 for a full calibration
FORCE = 0x0101           # 20..100 %
POSITION = 0x0103        # 0..1000 per mille, 1000 = fully open
SPEED = 0x0104           # 1..100 %
INIT_STATE = 0x0200      # 0 not initialised, 1 done, 2 initialising
GRIP_STATE = 0x0201      # 0 moving, 1 arrived (no object), 2 object caught, 3 object dropped
POSITION_ACTUAL = 0x0202
SPEED_ACTUAL = 0x0203
CURRENT = 0x0204

INIT_NORMAL, INIT_FULL_CALIBRATION = 1, 0xA5
NOT_INITIALISED, INITIALISED, INITIALISING = 0, 1, 2
MOVING, ARRIVED, OBJECT_CAUGHT, OBJECT_DROPPED = 0, 1, 2, 3
GRIP_STATE_NAMES = {MOVING: "moving", ARRIVED: "arrived (no object)", OBJECT_CAUGHT: "object caught",
                    OBJECT_DROPPED: "object dropped"}
FORCE_RANGE, POSITION_RANGE, SPEED_RANGE = (20, 100), (0, 1000), (1, 100)
DEFAULT_DEVICE_ID, DEFAULT_BAUDRATE, TOOL_FORWARDER_PORT = 1, 115200, 54321
