"""Every topic, service, parameter, node, joint and frame name of fivebar, spelled once.

Pure Python (no rclpy): nodes, tests and scripts import these constants and never spell a name
again. Relative names resolve inside the node's namespace, so two rigs can run side by side in
``/robot1`` and ``/robot2``; ``~/`` names are private to their node.
"""

# Nodes
DRIVER_NODE = 'fivebar_driver'
INTERFEROMETER_NODE = 'interferometer'
CALIBRATION_NODE = 'fivebar_calibration'

# Frames and joints
BASE_FRAME = 'fivebar_base'
INTERFEROMETER_FRAME = 'interferometer'
JOINT_NAMES = ('motor_1', 'motor_2')

# Driver topics
JOINT_STATES = 'joint_states'            # sensor_msgs/JointState, rad, rad/s (pub)
CORRECTED_POSE = 'corrected_pose'        # geometry_msgs/PoseStamped, fivebar_base, m (pub)
JOINT_COMMAND = 'joint_command'          # sensor_msgs/JointState, believed angles, rad (sub)
TARGET_POSE = 'target_pose'              # geometry_msgs/PoseStamped, fivebar_base, m (sub)
SIM_GROUND_TRUTH = 'sim/ground_truth'    # geometry_msgs/PointStamped, true end point, m (pub)
DRIVER_STATUS = '~/status'               # diagnostic_msgs/DiagnosticStatus (pub, latched)

# Driver services (std_srvs/Trigger)
HOME = '~/home'
STOP = '~/stop'
# Driver motion-request services answer whether a command was accepted (std_srvs/Trigger is
# used only for home/stop; commands go over the topics above and their outcome on ~/status).

# Interferometer
MEASURED_POSITION = 'measured_position'  # geometry_msgs/PointStamped, interferometer frame, m
DIAGNOSTICS = '/diagnostics'             # diagnostic_msgs/DiagnosticArray
ZERO = '~/zero'                          # std_srvs/Trigger
INTERRUPT_BEAM = '~/interrupt_beam'      # std_srvs/Trigger (fault injection)

# Calibration node
CAL_START = '~/start'                    # std_srvs/Trigger
CAL_CANCEL = '~/cancel'                  # std_srvs/Trigger
CAL_PROGRESS = '~/progress'              # diagnostic_msgs/DiagnosticStatus
CAL_RESULT = '~/result'                  # std_msgs/String (JSON), transient local

# Driver parameters (SI)
P_HOME_POSITION = 'home_position'        # double[2], rad
P_LINK_LENGTHS = 'link_lengths'          # double[3]: e, l1, l2; m
P_LINK_LENGTHS_EXTENDED = 'link_lengths_extended'  # double[5]: e, l11, l12, l21, l22; m ([] = off)
P_CALIBRATION_FILE = 'calibration_file'  # string, parameters YAML loaded at start
P_NOMINAL_HOME = 'nominal_home_position'  # double[2], rad (read only)
P_NOMINAL_LENGTHS = 'nominal_link_lengths'  # double[3], m (read only)
P_HOME_BOUND = 'home_position_bound'     # double, rad: max |home - nominal home| accepted
P_LENGTH_BOUND = 'link_length_bound'     # double, m: max |length - nominal| accepted
P_PUBLISH_RATE = 'publish_rate'          # double, Hz
P_TIME_SCALE = 'time_scale'              # double, simulated s per wall s
P_MAX_VELOCITY = 'max_velocity'          # double, rad/s
P_MAX_ACCELERATION = 'max_acceleration'  # double, rad/s^2
P_JOINT_LOWER = 'joint_lower_limits'     # double[2], rad
P_JOINT_UPPER = 'joint_upper_limits'     # double[2], rad
P_SINGULARITY_MARGIN = 'singularity_margin'  # double, |sin| below which a pose is near-singular
P_COUNTS_PER_REV = 'counts_per_revolution'   # int
P_INDEX_PER_REV = 'index_pulses_per_revolution'  # int (64)
P_SWITCH_SIGMA = 'home_switch_sigma'     # double, rad: trigger noise of the home switch
P_INDEX_MARGIN = 'index_margin'          # double, rad: switch this close to an index is a risk
P_REFUSE_INDEX_RISK = 'refuse_index_risk'  # bool: refuse homing (true) or warn (false)
P_SIM_PROFILE = 'sim_profile'            # string: simulation profile name or YAML path
P_SIM_SEED = 'sim_seed'                  # int

# Interferometer parameters
P_MODE = 'mode'                          # 'displacement' | 'absolute'
P_NOISE_SIGMA = 'noise_sigma'            # double[2], m
P_RESOLUTION = 'resolution'              # double, m
P_MISALIGNMENT = 'beam_misalignment'     # double, rad
P_RATE = 'rate'                          # double, Hz
P_BEAM_INTERRUPTED = 'beam_interrupted'  # bool (fault injection)

MODES = ('displacement', 'absolute')
