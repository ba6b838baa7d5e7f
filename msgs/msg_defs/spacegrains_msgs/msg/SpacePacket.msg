# A CCSDS Space Packet that the twin's PUS gateway took from or sent to the ground, recorded
# on <ns>/pus/packets when the run has a gateway (`sim_node run --pus`, docs/pus.md), so that
# a rehearsal replays together with its ground traffic.

# Values of the direction field.
# A telecommand from the ground.
uint8 UPLINK = 0
# A telemetry packet to the ground.
uint8 DOWNLINK = 1

# header.stamp: simulated time when the gateway took (TC) or sent (TM) the packet;
# header.frame_id: "" (none).
std_msgs/Header header

# UPLINK or DOWNLINK.
uint8 direction

# The whole packet as on the wire: primary header, PUS secondary header, data, CRC.
uint8[] data
