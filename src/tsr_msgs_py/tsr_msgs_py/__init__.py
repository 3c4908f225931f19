"""TSR wire and log format: typed views over standard messages, topics, QoS, validation, MCAP bags."""
from .views import (COMMAND_NAMES, FRAME_ID, STATE_JOINTS, Command, State, Trajectory,  # noqa: F401
                    ValidationError)
