"""One package per study, each named after its command and holding its run, its result types and its figures:
`verification` (softarm verify), `calibration` (softarm calibrate, static and in time), `fidelity` (softarm
validate), `evaluation` (softarm evaluate, static and in time, and the controller registry), `training_in_time` (the
fidelity ladder and training efficiency in time), `measurements` (the measurement file format and the simulated
experiment of softarm measure), `identification` (softarm identify) and `workspace` (softarm workspace).
"""

__all__: list[str] = []
