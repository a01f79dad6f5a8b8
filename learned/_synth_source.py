"""Training and validation streams from the splice synthesizer over site libraries.

Sites are split three ways: ``exclude_sites`` contribute no frame to either
stream (the cross-site test site); ``val_sites`` contribute frames only to
the validation stream; every other site only to the training stream.
Without ``val_sites`` the validation stream draws fresh locations, days
and frame picks from the training sites (a fit monitor, not a cross-site
measure). Exclusion is enforced by the synthesizer at the frame-index
level.

Speed: the synthesizer's in-plane rotation costs ~0.1 s per 64-frame
sequence at the library's 64×64, more than a training step of the default
model, which area-averages its input to 32×32 anyway. So when the model's
input is an integer fraction of the library size the streams draw frames
unrotated, area-average them to the model's size first and then apply
the same :func:`synth.rotate_aop3` with the sequence's own rotation angles
(5–6× cheaper). Averaging and rotating commute up to the bilinear
interpolation of the rotation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formats import InputError


class _SmallFrames:
    """A stream whose frames are area-averaged by ``factor`` and then rotated (see the module docstring)."""

    def __init__(self, stream, factor: int):
        self.stream, self.factor = stream, int(factor)
        self.sites = stream.sites

    def iter_stream(self, **kw):
        from synth import rotate_aop3

        k = self.factor
        for seq in self.stream.iter_stream(**kw):
            f = seq["frames"]
            T, C, H, W = f.shape
            small = f.reshape(T, C, H // k, k, W // k, k).mean(axis=(3, 5))
            m = np.asarray(seq["mask"], bool)
            small[m] = rotate_aop3(small[m], seq["rotation_deg"][m])
            yield {**seq, "frames": small}


def synth_streams(data: dict[str, Any], seq_len: int, seed: int, image_size: int | None = None):
    """(train, validation) :class:`synth.SequenceStream` for the ``data`` description of :func:`learned.train.make_streams`."""
    from formats.library import Library
    from synth import SequenceStream, SynthConfig

    paths = list(data.get("libraries") or [])
    if not paths:
        raise InputError("--library", "no library given", "pass --library FILE (repeatable)")
    libs = [Library(p) for p in paths]
    sites: list[str] = []
    for lib in libs:
        sites += [s for s in lib.sites if s not in sites]
    exclude = list(data.get("exclude_sites") or [])
    val_sites = list(data.get("val_sites") or [])
    for name, given in (("--exclude-site", exclude), ("--val-site", val_sites)):
        unknown = [s for s in given if s not in sites]
        if unknown:
            raise InputError(name, f"unknown site(s) {', '.join(unknown)}; the libraries hold {', '.join(sites)}")
    both = set(exclude) & set(val_sites)
    if both:
        raise InputError("--val-site", f"{', '.join(sorted(both))} is also excluded", "choose one")
    train_sites = [s for s in sites if s not in exclude and s not in val_sites]
    if not train_sites:
        raise InputError("--exclude-site", "no site left for training", "exclude fewer sites")
    extra = {"min_present": min(SynthConfig.min_present, int(seq_len)), **(data.get("synth") or {})}
    size = libs[0].height
    factor = size // image_size if image_size and size % image_size == 0 and size > image_size else 1
    if factor > 1:
        extra["rotate"] = False
    train = SequenceStream(libs, SynthConfig(n_samples=seq_len, exclude_sites=tuple(exclude + val_sites), **extra),
                           seed=seed)
    if val_sites:
        held = tuple(s for s in sites if s not in val_sites)
        val = SequenceStream(libs, SynthConfig(n_samples=seq_len, exclude_sites=held, **extra), seed=seed + 1_000_003)
    else:
        val = SequenceStream(libs, SynthConfig(n_samples=seq_len, exclude_sites=tuple(exclude), **extra),
                             seed=seed + 1_000_003)
    if factor > 1:
        train, val = _SmallFrames(train, factor), _SmallFrames(val, factor)
    return train, val


__all__ = ["synth_streams"]
