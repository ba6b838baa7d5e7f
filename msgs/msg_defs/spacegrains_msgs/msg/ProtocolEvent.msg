# An event of the experiment protocol runner, published on
# <ns>/protocol/events when it happens.

# Values of the kind field.
uint8 STEP_STARTED = 0
uint8 STEP_ENDED = 1
uint8 CHECK_PASSED = 2
uint8 CHECK_FAILED = 3
# An operator prompt of the timeline (text: what the operator is told).
uint8 PROMPT = 4
# A wait_until step timed out and the timeline went on (on_timeout = continue).
uint8 WAIT_TIMED_OUT = 5
# A fault of the protocol's [[faults]] began / ended (step_index: its index there; step_name:
# its name; text: its kind and target).
uint8 FAULT_STARTED = 6
uint8 FAULT_ENDED = 7

# header.stamp: time of the event (mission time: the run's epoch plus simulated time).
std_msgs/Header header

# What happened: one of the values above.
uint8 kind

# Zero-based index of the protocol step and its name.
uint32 step_index
string step_name

# Human-readable description, e.g. the check and the measured value.
string text
