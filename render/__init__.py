"""polargeo render library: the Mitsuba 3 polarized water world and its frames and sequences.

Mitsuba itself is loaded only when a scene is first built
(:func:`render.mitsuba_setup.setup_mitsuba`), so importing the package stays cheap. Frame and sequence
files are :mod:`formats`.
"""

from render.mitsuba_setup import setup_mitsuba
from render.preview import save_preview, water_types_figure
from render.render_frame import RenderRequest, render_frame, render_frame_to_file, render_stokes, sun_from_time
from render.sequence import render_sequence, render_site_sequence, sequence_times
from render.scene import SceneSettings, WaterScene

__all__ = ["setup_mitsuba", "save_preview", "water_types_figure",
           "RenderRequest", "render_frame", "render_frame_to_file", "render_sequence",
           "render_site_sequence", "sequence_times", "render_stokes", "sun_from_time", "SceneSettings", "WaterScene"]
