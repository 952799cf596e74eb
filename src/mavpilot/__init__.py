"""mavpilot: a MAVLink-speaking software-in-the-loop autopilot.

Two vehicles from two published designs: a miniature helicopter (cascaded
and LQG laws) and an elevon-only flying wing (five discrete PID loops).
"""

__version__ = "0.1.0"
