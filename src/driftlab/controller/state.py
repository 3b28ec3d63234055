"""The controller's phases and the layout of its packed state, shared by
:class:`~driftlab.controller.waypoint.Controller` (NumPy) and its fused kernel
(:mod:`driftlab.controller.waypoint_kernel`)."""

ALIGNING, CALIBRATING, SETTLING, DRIVING = 0, 1, 2, 3
PHASES = ("aligning", "calibrating", "settling", "driving")

#: The rows of the controller's parameter table, the parameters as the fused kernel reads them
#: (booleans as 0/1, ``cos_straight`` the cosine of ``straight_tolerance_deg``).
KERNEL_PARAMS = ("update_distance_px", "radius_px", "min_speed", "max_speed", "dis_max_px", "periodic_calibration",
                 "recalibration_samples", "align_time_s", "calibration_speed", "calibration_time_s", "settle_time_s",
                 "min_calibration_px", "lost_timeout_s", "feed_raw", "substep_px", "cos_straight")
# The controller's state, packed so that the fused kernel takes three arrays: the rows of
# ``_ints`` (N,), ``_floats`` (N,) and ``_pairs`` (N, 2); the public attributes are views.
INT_ROWS = ("phase", "target_index", "samples", "samples_since_calibration", "passes_since_calibration",
            "calibrations")
FLOAT_ROWS = ("gamma_rad", "_phase_start_s", "_last_seen_s", "_travelled")
PAIR_ROWS = ("_origin", "_position", "_anchor", "_aim", "_command", "_acc_residual", "_acc_raw", "_acc_command_raw",
             "_acc_command_residual")
