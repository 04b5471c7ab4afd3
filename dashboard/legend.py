"""The Scene folder: a legend of the colours the scene draws (a robot's controller state, where
its agent believes it is, its comm-chain link) and the box that shows the sensing ranges.

The legend is written from :data:`dashboard.scene.STATE_COLOURS` and the scene's other colour
constants, so it cannot drift from what is drawn.
"""

from __future__ import annotations

import html

import viser

from dashboard.chain import LINK_BROKEN, LINK_OK
from dashboard.scene import STATE_COLOURS, UNKNOWN_COLOUR, SwarmScene

#: what a state name means where the controller's name does not say it
STATE_NOTES = {
    "lost": "not localised: heading home",
    "agent_lost": "the world has no word from its agent",
    "immobile": "alive, but its wheels no longer move it",
    "wait_operator": "waits in the zone for the operator",
}
#: the scene's other marks: (colour, what it is)
OTHER_MARKS = (
    (UNKNOWN_COLOUR, "robot: no agent state yet"),
    ((255, 255, 255), "dot: where its agent believes it is"),
    (LINK_BROKEN, "dot / link: agent not localised"),
    (LINK_OK, "link: comm chain towards the beacon"),
)


def _swatch(colour: tuple[int, int, int], text: str, note: str = "") -> str:
    r, g, b = colour
    title = f' title="{html.escape(note)}"' if note else ""
    return (
        f'<span style="display:inline-flex;align-items:center;margin:0 10px 2px 0"{title}>'
        f'<span style="display:inline-block;width:12px;height:12px;border-radius:3px;'
        f'border:1px solid #777;margin-right:4px;background:rgb({r},{g},{b})"></span>'
        f"{html.escape(text)}</span>"
    )


def legend_html(
    states: dict[str, tuple[int, int, int]] | None = None,
    marks: tuple[tuple[tuple[int, int, int], str], ...] = OTHER_MARKS,
) -> str:
    """The legend as HTML: a swatch per controller state (named as the robot table names it,
    with a note on hover where the name needs one), then the scene's other marks."""
    states = STATE_COLOURS if states is None else states
    robots = "".join(_swatch(c, s, STATE_NOTES.get(s, "")) for s, c in states.items())
    others = "".join(_swatch(c, text) for c, text in marks)
    return (
        '<div style="font-size:0.8em;line-height:1.5">'
        f"<div><b>robot colour: controller state</b></div><div>{robots}</div>"
        f'<div style="margin-top:4px">{others}</div></div>'
    )


def add_scene_folder(server: viser.ViserServer, scene: SwarmScene, order: float) -> None:
    """The Scene folder (every client's): the legend, and "sensing ranges" (off by default:
    five 2.5 m rings dominate a 2 m site and hide the chain)."""
    with server.gui.add_folder("Scene", order=order):
        server.gui.add_html(legend_html())
        ranges = server.gui.add_checkbox("sensing ranges", initial_value=False)

    @ranges.on_update
    def _(_: viser.GuiEvent) -> None:
        scene.show_ranges(ranges.value)
