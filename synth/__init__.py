"""The paper's splice synthesizer: library frames → 64-frame sequences anywhere on Earth.

numpy only (no torch, no Mitsuba), so data loaders and the command line
share it. Public surface:

* :func:`aop3_from_stokes`, :func:`stokes_from_aop3`, :func:`rotate_aop3`: the
  frame representation (cos 2θ, sin 2θ, DoLP) and its exact in-plane rotation;
* :class:`SynthConfig`, :class:`FramePool`, :func:`plan_block`: the planner
  (Arvo locations, four-day bins, 64-sample trajectories, 5-nearest picks);
* :class:`SequenceStream`: seeded per-(rank, worker) streams of sequence dicts;
* :func:`write_synth_sequence`, :func:`synthesize_folders`: sequence folders that
  ``polargeo locate`` reads.

It lives in its own package rather than in ``render/``: it needs neither
Mitsuba nor the renderer, and training imports it in every data worker.
"""

from synth.aop3 import aop3_from_stokes, image_circle, rotate_aop3, stokes_from_aop3
from synth.plan import FramePool, Plan, SynthConfig, plan_block
from synth.stream import SequenceStream, block_seed
from synth.writer import synthesize_folders, write_synth_sequence

__all__ = ["aop3_from_stokes", "stokes_from_aop3", "rotate_aop3", "image_circle", "SynthConfig",
           "FramePool", "Plan", "plan_block", "SequenceStream", "block_seed", "write_synth_sequence",
           "synthesize_folders"]
