"""QoS profiles the nodes share.

``LATCHED``: results (TRANSIENT_LOCAL + RELIABLE + KEEP_LAST 1), on the publisher and
on the subscriber: a late subscriber still gets the last one.

``STREAM``: what a run publishes at up to 1 kHz and the recorder must get whole
(commands, desired and plant outputs, /clock, /joint_states, markers, diagnostics):
RELIABLE with a writer history of STREAM_DEPTH samples. A reliable writer whose
KEEP_LAST history is full overwrites the oldest sample even if a reader has not
acknowledged it yet; with the default depth 10 a recorder process kept off the CPU
for 10 ms at 1 kHz (its middleware threads included) lost samples for good
(README "Reliability"). 1000 samples are a second at 1 kHz.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM_DEPTH = 1000

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
