"""Problem-file texts the tests share: the paper's SDOF tendon structure (Table 1) under its
Table 2 LQR gains, through the random delay, without limit states or back-ends (each test adds
its own)."""

SDOF_LQR = """\
[parameters]
m = { distribution = "normal", mean = 16.69, std = 1.669 }
c = { distribution = "normal", mean = 9.02, std = 0.902 }
k = { distribution = "normal", mean = 7934.0, std = 793.4 }
tau = { distribution = "normal", mean = 0.020, std = 0.002 }
k_c = 2124.0
alpha = 36.0

[structure]
kind = "shear_building"
mass = ["m"]
damping = ["c"]
stiffness = ["k"]

[[structure.devices]]
kind = "active_tendon"
floor = 1

[delay]
parameter = "tau"

[controllers.lqr]
kind = "static_gain"
gain = [-1.0969, -0.07169]
sensors = ["x", "v"]
"""


#: The two limit states of the SDOF runs: stability, and RMS control force above 0.055.
SDOF_STABILITY_AND_RMS_CONTROL = """
[limit_states.stability]
kind = "stability"

[limit_states.rms_control]
kind = "rms_control"
threshold = 0.055
"""
