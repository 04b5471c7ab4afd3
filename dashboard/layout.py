"""Where the dashboard's parts sit, so that a 1280 × 800 window shows them unclipped.

The control panel is docked to the window's right edge, not floated over the scene (a floating
panel hid the tunnel's soil face on a laptop's screen), at a width the robot table fits in: its
columns' headers are short, with a key under the table for what they mean, and its long cells
wrap (a robot's flags at their commas, its dc at their slashes) before the table would widen.
"""

from __future__ import annotations

import viser

#: the control panel's width: the robot table's eight columns fit in it (viser's widest
#: preset, "large", is 384 px and cut off its last column)
PANEL_WIDTH_PX = 480

#: between a robot's three dc in the table: a slash where a narrow column may break the line
#: (``<wbr>``: no character of its own)
DC_SEP = "/<wbr>"
#: under the robot table: what its short headers and its cells mean
ROBOT_KEY = (
    "<small>batt: battery · load: payload · hops: to the beacon · dc: sensor / motor (the "
    "worse wheel) / excavation, true (the world's) and as PFDDR's medians imply</small>"
)


def place_panel(gui: viser.GuiApi) -> None:
    """Dock the control panel to the right, at :data:`PANEL_WIDTH_PX` (every client's)."""
    gui.configure_theme(control_width="large")
    gui.main_panel.dock_right()
    gui.main_panel.set_width(PANEL_WIDTH_PX)
