# A drive command for the pistons of the SpaceGrains cell.
#
# Published to <ns>/drive/command (or sent as the request of
# spacegrains_msgs/srv/SetDrive); answered by a spacegrains_msgs/CommandAck
# with the same id on <ns>/drive/ack.
#
# Each piston follows z(t) = amplitude_m * sin(2 pi frequency_hz t + phase_rad)
# about its rest position. The frequency is common to both pistons: a command
# for one piston also sets the frequency of the other. The twin moves from the
# current drive state to the commanded one along a smooth ramp of ramp_s (the
# piston never steps); the ramp queues behind a running ramp of the pistons it
# moves (docs/ICD.md "Commands accepted by the twin").
# The command is validated against the cell geometry (the pistons never meet
# or leave the cell) and the motor envelope; a rejected command changes nothing.
# SI units throughout.

# Values of the piston field.
uint8 PISTON_BOTTOM = 0
uint8 PISTON_TOP = 1
uint8 PISTON_BOTH = 2

# Identifier chosen by the sender, echoed in the acknowledgement.
uint32 id

# Piston(s) addressed: one of the PISTON_* values above.
uint8 piston

# Zero-to-peak displacement amplitude [m]; 0 stops the addressed piston(s).
float64 amplitude_m

# Drive frequency [Hz], common to both pistons.
float64 frequency_hz

# Phase of the addressed piston(s) relative to the drive clock [rad].
float64 phase_rad

# Duration of the ramp to the new state [s]: 0.001 to 600, or 0 for the
# shortest ramp within the motor envelope (none if nothing changes).
float64 ramp_s
